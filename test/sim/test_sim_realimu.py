"""Semi-real sequences: a recorded IMU kept as it is, its alignment to the ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA
from scipy.spatial.transform import Rotation

from adf_vio.cli import main
from adf_vio.errors import ConfigError, DataError
from adf_vio.io import ImuSample, StereoFrame, open_dataset
from adf_vio.io.trajectory import read_trajectory
from adf_vio.io.types import Trajectory
from adf_vio.sim.motion import SplineMotion
from adf_vio.sim.realimu import RecordedImu, estimate_alignment, to_imu_frame
from adf_vio.sim.sequence import SimSequence, make_sequence

V1_01_IMU = SHARED_DATA / 'euroc' / 'V1_01_easy_imu'


@pytest.fixture(scope='module')
def v1_01_imu() -> tuple[Path, Path]:
    """``(imu0/data.csv, groundtruth.txt)`` of the shared V1_01_easy recording."""
    if not V1_01_IMU.is_dir():
        pytest.skip(f'shared V1_01_easy IMU recording not found at {V1_01_IMU}')
    return V1_01_IMU / 'imu0' / 'data.csv', V1_01_IMU / 'groundtruth.txt'


def test_alignment_recovers_a_known_rotation_offset_and_bias() -> None:
    # a wobbling flight (periods 0.8-3 s): rates rich enough to pin the time offset
    tt = np.arange(0.0, 22.0, 0.005)
    rv = np.stack([0.3 * np.sin(2.1 * tt), 0.25 * np.sin(3.3 * tt + 1), 0.3 * np.sin(4.7 * tt)])
    xyzw = Rotation.from_rotvec(rv.T).as_quat()
    base = Trajectory(
        10**18 + np.round(tt * 1e9).astype(np.int64),
        np.stack([np.sin(tt), np.cos(0.5 * tt), 0.1 * tt], axis=1),
        xyzw[:, [3, 0, 1, 2]],
    )
    motion = SplineMotion.from_trajectory(base, 1.0, 20.0, knot_spacing=0.025)
    t = np.arange(0.0, 20.0, 0.005)
    R_IB = Rotation.from_rotvec([0.01, -0.02, 0.015]).as_matrix()
    dt = 0.012  # the ground truth's stamps are 12 ms late on the IMU clock
    rng = np.random.default_rng(0)
    gyro = motion.angular_velocity(t) @ R_IB.T + [0.01, -0.02, 0.05]
    gyro += rng.normal(0.0, 0.005, gyro.shape)
    imu = RecordedImu(motion.t0_ns + np.round(t * 1e9).astype(np.int64), gyro, gyro * 0.0)
    gt = motion.trajectory(t)
    gt = type(gt)(gt.stamps_ns + round(dt * 1e9), gt.positions, gt.orientations_wxyz)
    al = estimate_alignment(imu, gt)
    assert al.time_offset_s == pytest.approx(dt, abs=5e-4)
    assert np.allclose(al.rotvec, [0.01, -0.02, 0.015], atol=1e-3)
    assert np.allclose(al.gyro_bias, [0.01, -0.02, 0.05], atol=2e-3)
    assert np.all(al.gyro_residual_rms < 0.015)
    back = to_imu_frame(gt, al)
    assert np.allclose(back.stamps_ns, imu.stamps_ns, atol=6e5)
    q = back.orientations_wxyz
    R_WI = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    assert np.allclose(R_WI, motion.rotation_matrix(t) @ R_IB.T, atol=2e-3)
    with pytest.raises(DataError, match='overlap by less than 5 s'):
        estimate_alignment(imu.between(imu.stamps_ns[0], imu.stamps_ns[300]), gt)


@pytest.fixture(scope='module')
def v1_01_window(v1_01_imu: tuple[Path, Path]) -> SimSequence:
    """A 2 s semi-real window of V1_01_easy from 60 s (no rendering)."""
    imu_csv, gt_file = v1_01_imu
    return make_sequence(gt_file, start=60.0, duration=2.0, imu=imu_csv, render=False)


def test_v1_01_imu_is_rotated_one_degree_from_its_ground_truth_at_zero_offset(
    v1_01_imu: tuple[Path, Path], v1_01_window: SimSequence
) -> None:
    imu = RecordedImu.load(v1_01_imu[0])
    assert len(imu) == 29120
    assert imu.skipped == 0
    al = v1_01_window.alignment
    assert al is not None
    assert al.angle_deg == pytest.approx(1.0, abs=0.1)
    assert np.allclose(al.rotvec, [0.007, 0.0, 0.016], atol=0.0015)
    assert abs(al.time_offset_s) < 0.001
    # the rotor vibration of the README: 0.018 / 0.043 / 0.024 rad/s per sample
    assert np.allclose(al.gyro_residual_rms, [0.018, 0.043, 0.024], atol=0.004)
    assert np.allclose(al.gyro_bias, [-0.002, 0.021, 0.076], atol=0.003)


def test_semi_real_sequence_keeps_the_recorded_samples_and_the_given_ground_truth(
    v1_01_imu: tuple[Path, Path], v1_01_window: SimSequence
) -> None:
    imu_csv, gt_file = v1_01_imu
    seq = v1_01_window
    imu = RecordedImu.load(imu_csv)
    gt = read_trajectory(gt_file)
    k0 = int(np.searchsorted(imu.stamps_ns, gt.stamps_ns[0] + 60 * 10**9))
    n = seq.imu_stamps_ns.shape[0]
    assert n == 400
    samples = list(seq.imu_samples())
    assert np.array_equal([s.stamp_ns for s in samples], imu.stamps_ns[k0 : k0 + n])
    assert np.array_equal(np.array([s.gyro for s in samples]), imu.gyro[k0 : k0 + n])
    assert np.array_equal(np.array([s.accel for s in samples]), imu.accel[k0 : k0 + n])
    assert np.array_equal(seq.frame_stamps_ns, seq.imu_stamps_ns[::10])
    truth = seq.groundtruth()
    assert seq.semi_real
    g0 = int(np.searchsorted(gt.stamps_ns, truth.stamps_ns[0]))
    assert np.array_equal(truth.stamps_ns, gt.stamps_ns[g0 : g0 + len(truth)])
    assert np.array_equal(truth.positions, gt.positions[g0 : g0 + len(truth)])
    # orientations: the given ones turned into the IMU frame (1 deg)
    q_gt = gt.orientations_wxyz[g0 : g0 + len(truth)]
    r_gt = Rotation.from_quat(q_gt[:, [1, 2, 3, 0]])
    r_est = Rotation.from_quat(truth.orientations_wxyz[:, [1, 2, 3, 0]])
    assert np.allclose(np.degrees((r_gt.inv() * r_est).magnitude()), 1.0, atol=0.1)
    # the camera motion follows the ground truth: spline within 1 mm of the given positions
    p = seq.motion.position((truth.stamps_ns - seq.motion.t0_ns) * 1e-9)
    assert np.max(np.linalg.norm(p - truth.positions, axis=1)) < 1e-3
    with pytest.raises(ConfigError, match='needs the trajectory'):
        make_sequence(None, imu=imu)
    with pytest.raises(DataError, match=r'outside the trajectory|do not overlap'):
        make_sequence(gt_file, start=150.0, duration=5.0, imu=imu, render=False)


@pytest.mark.slow
def test_simulate_with_a_recorded_imu_writes_it_as_it_is(
    v1_01_imu: tuple[Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    imu_csv, gt_file = v1_01_imu
    out = tmp_path / 'sr'
    args = ['simulate', '--imu', str(imu_csv), '--trajectory', str(gt_file), '--no-bag']
    assert main([*args, '--start', '70', '--duration', '0.1', '--out', str(out)]) == 0
    assert 'rotation 1.0' in capsys.readouterr().out
    ds = open_dataset(out)
    items = list(ds.stream())
    imu = [i for i in items if isinstance(i, ImuSample)]
    frames = [i for i in items if isinstance(i, StereoFrame)]
    rec = RecordedImu.load(imu_csv)
    k0 = int(np.searchsorted(rec.stamps_ns, imu[0].stamp_ns))
    assert np.array_equal([s.stamp_ns for s in imu], rec.stamps_ns[k0 : k0 + len(imu)])
    assert np.array_equal(np.array([s.accel for s in imu]), rec.accel[k0 : k0 + len(imu)])
    assert [f.stamp_ns for f in frames] == [s.stamp_ns for s in imu[::10]]
    assert ds.groundtruth is not None
    assert len(ds.groundtruth) >= 19
    truth = np.load(out / 'truth.npz')
    assert truth['imu_rotation_IB'].shape == (3, 3)
    assert main(['simulate', '--imu', str(imu_csv), '--out', str(tmp_path / 'x')]) == 1
    assert '--imu needs --trajectory' in caplog.text
