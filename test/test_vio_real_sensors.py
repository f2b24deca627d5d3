"""Estimator pieces for real sensors: the vibration noise terms and the track drift term."""

from __future__ import annotations

import dataclasses

import numpy as np

from adf_vio.io.calibration import default_calibration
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
    assert acc_rw == no.random_walk_scale * cal.imu.accel_random_walk
    off = Options(noise=dataclasses.replace(no, gyro_vibration=0.0, accel_vibration=0.0))
    acc0, gyr0, _, _ = Estimator(off, cal, frontend=object()).noise_densities
    assert acc0 == 2.0 * cal.imu.accel_noise_density
    assert gyr0 == 2.0 * cal.imu.gyro_noise_density
    # the defaults model the real V1_01 IMU over a frame: 6-10x the datasheet
    assert 5.0 < gyr / cal.imu.gyro_noise_density < 10.0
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
