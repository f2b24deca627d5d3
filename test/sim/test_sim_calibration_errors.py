"""``simulate --time-offset`` and ``--extrinsic-error``: the errors of a user's own rig."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adf_vio.cli import main
from adf_vio.errors import ConfigError
from adf_vio.geometry.camera import relative_transform
from adf_vio.io import StereoFrame, open_dataset
from adf_vio.sim.sequence import extrinsic_error_matrix, make_sequence

ERROR = (1.5, -1.0, 2.0, 0.02, -0.01, 0.015)


def test_a_time_offset_stamps_the_frames_earlier_and_keeps_what_they_show() -> None:
    plain = make_sequence(duration=1.0, seed=3, render=False)
    late = make_sequence(duration=1.0, seed=3, render=False, time_offset=0.015)
    assert np.array_equal(late.frame_stamps_ns, plain.frame_stamps_ns - 15_000_000)
    assert np.array_equal(late.frame_times, plain.frame_times)
    assert np.array_equal(late.imu_stamps_ns, plain.imu_stamps_ns)
    assert np.array_equal(late.imu.gyro, plain.imu.gyro)
    pts = plain.landmarks(200, seed=1)
    a, b = plain.observations(pts), late.observations(pts)
    assert all(np.array_equal(x.left, y.left) for x, y in zip(a, b, strict=True))
    assert [y.stamp_ns for y in b] == [x.stamp_ns - 15_000_000 for x in a]


def test_an_extrinsic_error_is_written_to_the_sensor_files_only() -> None:
    seq = make_sequence(duration=0.5, seed=3, render=False, extrinsic_error=ERROR)
    plain = make_sequence(duration=0.5, seed=3, render=False)
    E = extrinsic_error_matrix(ERROR)
    R = Rotation.from_euler('xyz', ERROR[:3], degrees=True).as_matrix()
    assert np.allclose(E[:3, :3], R)
    assert np.allclose(E[:3, 3], ERROR[3:])
    for cam in ('cam0', 'cam1'):
        true = getattr(plain.calibration, cam).T_BS
        assert np.array_equal(getattr(seq.calibration, cam).T_BS, true)  # rendered with
        assert np.allclose(getattr(seq.sensor_calibration, cam).T_BS, E @ true)
    # the stereo baseline (cam1 in cam0) is kept
    w = seq.sensor_calibration
    assert np.allclose(
        relative_transform(w.cam0.T_BS, w.cam1.T_BS),
        relative_transform(plain.calibration.cam0.T_BS, plain.calibration.cam1.T_BS),
    )
    assert np.allclose(seq.camera_poses(0), plain.camera_poses(0))
    assert plain.sensor_calibration is plain.calibration


def test_simulate_writes_the_errors_and_the_same_images(tmp_path: Path) -> None:
    base = ['simulate', '--duration', '0.2', '--seed', '4', '--no-bag']
    assert main([*base, '--out', str(tmp_path / 'plain')]) == 0
    argv = [*base, '--time-offset', '0.02', '--extrinsic-error', *map(str, ERROR)]
    assert main([*argv, '--out', str(tmp_path / 'err')]) == 0
    plain, err = open_dataset(tmp_path / 'plain'), open_dataset(tmp_path / 'err')
    E = extrinsic_error_matrix(ERROR)
    assert np.allclose(err.calibration.cam0.T_BS, E @ plain.calibration.cam0.T_BS, atol=1e-9)
    assert np.allclose(err.calibration.cam1.T_BS, E @ plain.calibration.cam1.T_BS, atol=1e-9)
    fa = [f for f in plain.stream() if isinstance(f, StereoFrame)]
    fb = [f for f in err.stream() if isinstance(f, StereoFrame)]
    assert len(fa) == len(fb) == 4
    for a, b in zip(fa, fb, strict=True):
        assert b.stamp_ns == a.stamp_ns - 20_000_000
        assert np.array_equal(a.left, b.left)
        assert np.array_equal(a.right, b.right)


@pytest.mark.parametrize(
    ('flags', 'message'),
    [
        (['--time-offset', '5'], 'time offset must be finite and at most 1 s'),
        (['--time-offset', 'nan'], 'time offset must be finite'),
        (['--extrinsic-error', '90', '0', '0', '0', '0', '0'], 'at most 45'),
        (['--extrinsic-error', '1', 'inf', '0', '0', '0', '0'], '6 finite numbers'),
    ],
)
def test_bad_error_values_end_in_one_line_errors(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, flags: list[str], message: str
) -> None:
    caplog.set_level(logging.ERROR)
    assert main(['simulate', '--duration', '0.1', *flags, '--out', str(tmp_path / 'x')]) == 1
    assert message in caplog.text
    assert 'Traceback' not in caplog.text
    with pytest.raises(ConfigError):
        extrinsic_error_matrix((1.0, 2.0))
