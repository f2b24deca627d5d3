"""The rotor vibration model: the size and spectrum of the real V1_01_easy IMU residuals."""

from __future__ import annotations

import numpy as np
import pytest

from adf_vio.errors import DataError
from adf_vio.sim.sequence import make_sequence
from adf_vio.sim.vibration import VibrationModel, default_vibration, vibration_noise


def test_packaged_model_has_the_real_residuals_size_per_sample_and_over_a_frame() -> None:
    model = default_vibration()
    g1, a1 = model.std()
    g10, a10 = model.std(10)
    # the shared data README: per sample 0.018 / 0.043 / 0.024 rad/s, 1.07 / 0.52 / 0.86 m/s^2
    assert np.allclose(g1, [0.018, 0.043, 0.024], rtol=0.05)
    assert np.allclose(a1, [1.07, 0.52, 0.86], rtol=0.05)
    # ... and about 0.005 rad/s and 0.09 m/s^2 over 50 ms (a frame interval)
    assert np.all((g10 > 0.0035) & (g10 < 0.006))
    assert np.all((a10 > 0.06) & (a10 < 0.1))
    # most of the gyro vibration averages out within a frame (rotor peaks), not all of it
    assert np.all(g10 < 0.35 * g1)
    gd, ad = model.equivalent_density()
    assert 5e-4 < gd < 2e-3
    assert 5e-3 < ad < 3e-2


def test_drawn_vibration_has_the_model_spectrum() -> None:
    model = default_vibration()
    g, a = vibration_noise(model, 40000, 200.0, np.random.default_rng(4))
    g1, a1 = model.std()
    g10, a10 = model.std(10)
    assert np.allclose(g.std(axis=0), g1, rtol=0.05)
    assert np.allclose(a.std(axis=0), a1, rtol=0.05)
    assert np.allclose(g.reshape(-1, 10, 3).mean(axis=1).std(axis=0), g10, rtol=0.1)
    assert np.allclose(a.reshape(-1, 10, 3).mean(axis=1).std(axis=0), a10, rtol=0.1)
    with pytest.raises(DataError, match='not a vibration table'):
        VibrationModel.from_json('{"rate_hz": 200}')


def test_the_simulator_adds_the_vibration_on_top_of_the_same_white_noise() -> None:
    kw = {'duration': 2.0, 'seed': 5, 'render': False}
    on = make_sequence(**kw)
    off = make_sequence(**kw, vibration=False)
    exact = make_sequence(**kw, imu_noise=False)
    assert np.array_equal(on.imu.gyro_bias, off.imu.gyro_bias)
    d_g = on.imu.gyro - off.imu.gyro
    d_a = on.imu.accel - off.imu.accel
    assert np.allclose(d_g.std(axis=0), default_vibration().std()[0], rtol=0.35)
    assert np.allclose(d_a.std(axis=0), default_vibration().std()[1], rtol=0.35)
    white = off.imu.gyro - exact.imu.gyro - (off.imu.gyro_bias - exact.imu.gyro_bias)
    assert np.all(white.std(axis=0) < 0.005)  # the datasheet's 0.0024 rad/s per sample
