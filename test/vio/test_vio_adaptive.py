"""The online IMU noise estimate (adf_vio.vio.adaptive) and its use in the Estimator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from vio_minisim import LandmarkTracker, add_imu_noise, calibration, trajectory

from adf_vio.errors import ConfigError
from adf_vio.vio.adaptive import NoiseAdapter, format_noise, rest_densities
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.options import AdaptiveNoiseOptions, Options

#: Configured densities (gyro, accel) per axis: the vibrating-MAV defaults.
CONFIGURED = np.array([[2.03e-3] * 3, [2.04e-2] * 3])
DT = 0.005


def _stream(n: int, density: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth motion (1 rad/s and 3 m/s^2 at 0.3-1.1 Hz) plus white noise of ``density``
    (2, 3) at 200 Hz: gyro and accel samples, each (n, 3)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] * DT
    motion = np.sin(2 * np.pi * np.array([0.3, 0.7, 1.1]) * t)
    white = rng.standard_normal((2, n, 3)) * (density[:, None, :] / np.sqrt(DT))
    return motion + white[0], 9.81 + 3.0 * motion + white[1]


def _feed(ad: NoiseAdapter, gyro: np.ndarray, accel: np.ndarray) -> None:
    for g, a in zip(gyro, accel, strict=True):
        ad.add_imu(g, a, DT)


def test_the_estimate_converges_to_the_noise_density_of_each_axis_under_motion() -> None:
    true = np.array([[1.7e-4, 3.0e-4, 6.0e-4], [2.0e-3, 4.0e-3, 8.0e-3]])
    ad = NoiseAdapter(AdaptiveNoiseOptions(enabled=True), CONFIGURED, 2.0)
    _feed(ad, *_stream(20 * 200, true))
    rep = ad.report()
    measured = np.array([rep['gyro_measured'], rep['accel_measured']])
    np.testing.assert_allclose(measured, true, rtol=0.1)
    # the filter's densities: the measured ones times noise_scale
    np.testing.assert_allclose(ad.densities(), 2.0 * true, rtol=0.1)


def test_the_factor_stays_within_its_bounds() -> None:
    opts = AdaptiveNoiseOptions(enabled=True, min_scale=0.2, max_scale=2.0, warmup_s=0.0)
    loud = NoiseAdapter(opts, CONFIGURED, 2.0)
    _feed(loud, *_stream(4000, 50.0 * CONFIGURED))
    np.testing.assert_array_equal(loud.factor(), 2.0)
    quiet = NoiseAdapter(opts, CONFIGURED, 2.0)
    _feed(quiet, *_stream(4000, 1e-3 * CONFIGURED))
    np.testing.assert_array_equal(quiet.factor(), 0.2)


def test_during_the_warm_up_the_noise_is_lowered_only_gradually() -> None:
    opts = AdaptiveNoiseOptions(enabled=True, warmup_s=3.0)
    prior = CONFIGURED / 20.0  # a clean at-rest start: factor 0.1 learned at once
    ad = NoiseAdapter(opts, CONFIGURED, 2.0, prior)
    f0 = ad.factor()
    np.testing.assert_array_equal(f0, 1.0)  # nothing lowered at t = 0
    _feed(ad, *_stream(300, prior))  # 1.5 s: half way, log-factor halved
    np.testing.assert_allclose(ad.factor(), np.sqrt(0.1), rtol=0.1)
    _feed(ad, *_stream(400, prior, seed=1))
    np.testing.assert_allclose(ad.factor(), 0.1, rtol=0.1)


def test_the_at_rest_window_spread_is_the_white_density() -> None:
    rng = np.random.default_rng(3)
    samples = rng.standard_normal((20000, 3)) * (np.array([1e-4, 2e-4, 4e-4]) / np.sqrt(DT))
    np.testing.assert_allclose(rest_densities(samples, DT), [1e-4, 2e-4, 4e-4], rtol=0.02)


def test_a_gap_in_the_samples_is_not_differenced() -> None:
    ad = NoiseAdapter(AdaptiveNoiseOptions(enabled=True), CONFIGURED, 2.0)
    before = ad.var.copy()
    ad.add_imu(np.zeros(3), np.zeros(3), DT)
    ad.add_imu(np.zeros(3), np.zeros(3), DT)
    ad.add_imu(np.ones(3), np.ones(3), 10 * DT)  # after a gap: not a residual
    np.testing.assert_array_equal(ad.var, before)
    assert ad.samples == 0


def test_out_of_range_options_name_the_option() -> None:
    with pytest.raises(ConfigError, match=r'adaptive_noise\.min_scale must be in \(0, 1\]'):
        AdaptiveNoiseOptions(min_scale=0.0)
    with pytest.raises(ConfigError, match=r'adaptive_noise\.time_constant_s must be > 0'):
        AdaptiveNoiseOptions(time_constant_s=0.0)


@dataclasses.dataclass
class _Run:
    est: Estimator
    rms_m: float  # position error over the frames, relative to the first pose
    nees: float  # mean position NEES over the frames


def _run(options: Options, vibration: bool, duration: float = 6.0) -> _Run:
    """The estimator on the mini simulation (clean datasheet IMU, or with a real MAV's rotor
    vibration added)."""
    rng = np.random.default_rng(1)
    calib = calibration()
    seq = add_imu_noise(trajectory(duration), rng, calib, np.zeros(3), np.zeros(3))
    if vibration:
        from adf_vio.sim.vibration import default_vibration, vibration_noise

        vg, va = vibration_noise(default_vibration(), len(seq.gyro), 200.0, rng)
        seq = dataclasses.replace(seq, gyro=seq.gyro + vg, accel=seq.accel + va)
    est = Estimator(options, calib, frontend=object())
    trk = LandmarkTracker(calib, rng=rng)
    errors, nees = [], []
    offset = None
    for k in range(len(seq.stamps_ns)):
        est.feed_imu(seq.imu(k))
        if k % 10 == 0:
            out = est.feed_features(int(seq.stamps_ns[k]), trk.frame(seq.p[k], seq.q[k]))
            if out is None:
                continue
            offset = seq.p[k] - out.position if offset is None else offset
            e = seq.p[k] - out.position - offset
            errors.append(e)
            nees.append(float(e @ np.linalg.solve(out.pose_covariance[:3, :3], e)))
    rms = float(np.sqrt(np.mean(np.sum(np.square(errors), axis=1))))
    return _Run(est, rms, float(np.mean(nees[1:])))


def test_on_a_clean_imu_q_loses_most_of_its_gyro_white_part_and_keeps_the_accel_walk() -> None:
    opts = Options(prediction='ekf', adaptive_noise=AdaptiveNoiseOptions(time_constant_s=1.0))
    est = _run(opts, vibration=False, duration=4.0).est
    q_configured = np.diag(est._Q1_configured)
    q_used = np.diag(est._Q1)
    assert np.all(q_used[3:6] < 0.2 * q_configured[3:6])  # gyro white: about 0.17**2
    np.testing.assert_array_equal(q_used[6:9], q_configured[6:9])  # accel random walk kept


def test_the_learned_noise_drops_on_a_clean_imu_and_stays_on_a_vibrating_one() -> None:
    opts = Options(adaptive_noise=AdaptiveNoiseOptions(enabled=True, time_constant_s=1.0))
    clean = _run(opts, vibration=False, duration=8.0).est.noise_estimates()
    vib = _run(opts, vibration=True, duration=8.0).est.noise_estimates()
    # clean: about the datasheet's 1.7e-4 and 2e-3 times noise_scale 2
    np.testing.assert_allclose(clean['gyro_density'], 3.4e-4, rtol=0.15)
    np.testing.assert_allclose(clean['accel_density'], 4.0e-3, rtol=0.15)
    # vibrating: the rotor vibration measured above the configured densities, which cap it
    assert min(vib['gyro_measured']) * 2.0 > 2.03e-3 * 0.6
    np.testing.assert_allclose(vib['accel_density'], vib['accel_configured'])
    assert 'trace' in clean
    assert clean['trace']['t_s'][-1] > 7.0
    assert 'learned IMU noise' in format_noise(clean)


@pytest.mark.parametrize('prediction', ['ekf', 'ukf'])
def test_a_factor_pinned_at_one_gives_bit_identical_outputs_to_the_estimate_off(
    prediction: str,
) -> None:
    pinned = AdaptiveNoiseOptions(enabled=True, min_scale=1.0, max_scale=1.0)
    off_opts = Options(prediction=prediction, adaptive_noise=AdaptiveNoiseOptions(enabled=False))
    off = _run(off_opts, vibration=False, duration=3.0).est
    on = _run(
        dataclasses.replace(off_opts, adaptive_noise=pinned), vibration=False, duration=3.0
    ).est
    assert off.noise_estimates() == {}
    assert on.noise_estimates()['gyro_factor'] == [1.0, 1.0, 1.0]
    assert off.state is not None
    assert on.state is not None
    np.testing.assert_array_equal(on.state.x, off.state.x)
    np.testing.assert_array_equal(on.state.P, off.state.P)


@pytest.mark.parametrize(
    ('prediction', 'update'), [('ekf', 'ekf'), ('ukf', 'ekf'), ('ukf', 'ukf')]
)
def test_the_estimate_works_with_both_predictions_and_the_moment_matching_update(
    prediction: str, update: str
) -> None:
    """On a clean IMU the learned noise drops, and the run is as accurate as with the fixed
    MAV noise and consistent (6 s: ~2.2 cm RMS, NEES 2.2-2.3 in either case, here)."""
    off_opts = Options(
        prediction=prediction, update=update, adaptive_noise=AdaptiveNoiseOptions(enabled=False)
    )
    off = _run(off_opts, vibration=False)
    on = _run(dataclasses.replace(off_opts, adaptive_noise=AdaptiveNoiseOptions()), False)
    learned = on.est.noise_estimates()
    assert max(learned['gyro_density']) < 0.35 * min(learned['gyro_configured'])
    assert on.rms_m <= 1.05 * off.rms_m + 1e-3
    assert 1.0 < on.nees < 6.0
