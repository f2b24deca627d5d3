"""Estimator pieces for real sensors: the vibration noise terms and the track drift term."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adf_vio.cli import main
from adf_vio.experiments.bench import score_run
from adf_vio.io.calibration import default_calibration
from adf_vio.io.types import Trajectory
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.options import NoiseOptions, Options, VisualOptions
from adf_vio.vio.update import TrackMeasurement, drift_noise


def test_vibration_terms_add_in_quadrature_to_the_scaled_datasheet_densities() -> None:
    cal = default_calibration()
    est = Estimator(Options(), cal, frontend=object())
    acc, gyr, acc_rw, _ = est.noise_densities
    no = NoiseOptions()
    assert acc == np.hypot(2.0 * cal.imu.accel_noise_density, no.accel_vibration)
    assert gyr == np.hypot(2.0 * cal.imu.gyro_noise_density, no.gyro_vibration)
    assert acc_rw == no.accel_random_walk_scale * cal.imu.accel_random_walk
    off = Options(noise=dataclasses.replace(no, gyro_vibration=0.0, accel_vibration=0.0))
    acc0, gyr0, _, _ = Estimator(off, cal, frontend=object()).noise_densities
    assert acc0 == 2.0 * cal.imu.accel_noise_density
    assert gyr0 == 2.0 * cal.imu.gyro_noise_density
    # the defaults model the real V1_01 IMU: the gyro at 0.5-2 s (10-14x the datasheet), the
    # accelerometer over a frame (8-12x)
    assert 10.0 < gyr / cal.imu.gyro_noise_density < 14.0
    assert 8.0 < acc / cal.imu.accel_noise_density < 12.0


def _measurement(frames: list[int], stereo: bool) -> TrackMeasurement:
    k = len(frames) * (2 if stereo else 1)
    slots = np.arange(len(frames), dtype=np.intp)
    obs_slot = np.concatenate([slots, slots]) if stereo else slots
    Hf = np.random.default_rng(0).normal(size=(2 * k, 3))
    Q, _ = np.linalg.qr(Hf, mode='complete')
    A = Q[:, 3:]
    z = np.zeros(k)
    return TrackMeasurement(
        slots, obs_slot, (obs_slot * 0).astype(np.intp), np.zeros((k, 2)), z[:3], A, z, z, slots
    )


def test_the_drift_term_is_white_noise_without_drift_and_grows_along_the_track() -> None:
    meas = _measurement([3, 5, 8, 11], stereo=True)
    slot_frame = np.array([3, 5, 8, 11], dtype=np.int64)
    white = drift_noise(meas, slot_frame, 0.01, 0.0)
    assert np.allclose(white, 1e-4 * np.eye(meas.A.shape[1]))
    R = drift_noise(meas, slot_frame, 0.01, 0.005)
    assert np.all(np.linalg.eigvalsh(R) > 0.0)
    assert np.trace(R) > np.trace(white) * 1.2
    # the walk is common to both cameras: the stereo pair at a frame shares it
    assert np.allclose(R, R.T)
    assert VisualOptions().track_drift >= 0.0


def test_the_bench_scores_the_orientation_nees_and_checks_its_new_options(
    caplog: pytest.LogCaptureFixture, tmp_path: Path
) -> None:
    n = 400
    t = np.arange(n) * 0.05
    pos = np.stack([2 * np.cos(0.2 * t), 2 * np.sin(0.2 * t), 1 + 0.2 * np.sin(t)], 1)
    q = Rotation.from_euler('z', 0.2 * t[:, None]).as_quat(scalar_first=True)
    gt = Trajectory((10**18 + t * 1e9).astype(np.int64), pos, q)
    rng = np.random.default_rng(1)
    dth = rng.normal(0.0, 0.01, (n, 3))
    dth[0] = 0.0
    dp = rng.normal(0.0, 0.02, (n, 3))
    dp[0] = 0.0
    q_est = (Rotation.from_rotvec(dth) * Rotation.from_quat(q, scalar_first=True)).as_quat(
        scalar_first=True
    )
    est = Trajectory(gt.stamps_ns, pos + dp, q_est)
    C = np.zeros((n, 6, 6))
    C[:, :3, :3] = 0.02**2 * np.eye(3)
    C[:, 3:, 3:] = 0.01**2 * np.eye(3)
    rec = score_run(
        sequence='s',
        config='ekf-ekf',
        source='/s',
        groundtruth=gt,
        estimate=est,
        position_covariances=C[:, :3, :3],
        pose_covariances=C,
    )
    assert rec.nees_orientation == pytest.approx(3.0, rel=0.2)
    assert rec.nees_position == pytest.approx(3.0, rel=0.2)
    assert 'nees_orientation' in rec.summary()
    assert main(['bench', '--hard', '--out', str(tmp_path)]) == 1
    assert '--hard needs --simulate' in caplog.text
