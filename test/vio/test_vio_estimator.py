"""The estimator on the mini simulation: accuracy, consistency, start-up, health checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from vio_minisim import calibration, run_minisim

from adf_vio.io.types import ImuSample
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.options import HealthOptions, Options
from adf_vio.vio.state import BA_, CA_


@pytest.mark.slow
@pytest.mark.parametrize('prediction', ['ekf', 'ukf'])
def test_estimator_tracks_a_moving_start_within_two_centimetres(prediction: str) -> None:
    run = run_minisim(Options(prediction=prediction), 12.0)
    assert run.estimator.reset_count == 0
    assert run.ate_rmse < 0.02
    assert all(o.status == 'tracking' for o in run.outputs[5:])
    assert np.mean([o.n_updates for o in run.outputs]) > 5
    # consistency: average NEES (3 dof) in a loose band, not over-confident
    assert 0.05 < run.nees_position < 6.0
    assert 0.05 < run.nees_orientation < 6.0


@pytest.mark.slow
def test_moment_matching_visual_update_and_hybrid_track_as_well() -> None:
    for update in ('ukf', 'hybrid'):
        run = run_minisim(Options(prediction='ukf', update=update, hybrid_frames=20), 4.0)
        assert run.estimator.reset_count == 0
        assert run.ate_rmse < 0.02


def test_static_start_is_detected_and_zero_velocity_updates_are_applied() -> None:
    run = run_minisim(Options(), 5.0, static=2.0, pixel_sigma=0.1)
    assert run.estimator.start_static
    still = [o for o in run.outputs if o.stamp_ns < 1.5e9]
    assert any(o.zupt for o in still)
    assert not any(o.zupt for o in run.outputs if o.stamp_ns > 4.0e9)
    assert all(np.linalg.norm(o.velocity) < 0.02 for o in still)
    assert run.ate_rmse < 0.02


def test_too_few_tracks_for_too_long_resets_and_reports_it() -> None:
    opts = Options(health=HealthOptions(min_tracks=200, max_lost_s=0.5))
    run = run_minisim(opts, 3.0, max_tracks=50)
    assert run.estimator.reset_count >= 1
    assert 'tracks' in run.estimator.reset_reason
    statuses = {o.status for o in run.outputs}
    assert {'lost', 'reset'} <= statuses
    assert run.outputs[-1].reset_count == run.estimator.reset_count


def test_non_finite_imu_and_out_of_order_samples_are_skipped_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    est = Estimator(Options(), calibration(), frontend=object())
    g = np.zeros(3)
    a = np.array([0.0, 0.0, 9.81])
    for k in range(30):
        est.feed_imu(ImuSample(k * 5_000_000, g, a))
    assert est.initialised
    assert est.feed_imu(ImuSample(200_000_000, np.full(3, np.nan), a)) is None
    assert est.feed_imu(ImuSample(100_000_000, g, a)) is None
    assert 'not finite' in caplog.text
    assert 'not after' in caplog.text
    out = est.feed_imu(ImuSample(150_000_000, g, a))
    assert out is not None
    assert np.linalg.norm(out.velocity) < 1e-3


def test_an_imu_gap_resets_the_filter() -> None:
    est = Estimator(Options(), calibration(), frontend=object())
    g, a = np.zeros(3), np.array([0.0, 0.0, 9.81])
    for k in range(30):
        est.feed_imu(ImuSample(k * 5_000_000, g, a))
    est.feed_imu(ImuSample(2_000_000_000, g, a))
    assert est.reset_count == 1
    assert 'IMU gap' in est.reset_reason
    assert not est.initialised


def test_static_start_aligns_gravity_and_measures_the_gyro_bias_once_images_are_still() -> None:
    from vio_minisim import Features

    from adf_vio.geometry.quaternion import rotate

    est = Estimator(Options(), calibration(), frontend=object())
    tilt = np.array([0.3, -0.2, 9.8])
    bias = np.array([0.002, -0.001, 0.003])
    for k in range(20):
        est.feed_imu(ImuSample(k * 5_000_000, bias, tilt))
    assert est.state is not None
    up = rotate(est.state.x[6:10], tilt / np.linalg.norm(tilt))
    assert np.allclose(up, [0, 0, 1], atol=1e-9)
    assert not est.start_static
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.5, 0.5, size=(30, 2))
    feats = Features(np.arange(30), pts, np.full((30, 2), np.nan))
    stamp = 20 * 5_000_000
    for _ in range(3):
        for _k in range(10):
            stamp += 5_000_000
            est.feed_imu(ImuSample(stamp, bias, tilt))
        out = est.feed_features(stamp, feats)
    assert est.start_static
    assert out is not None
    assert out.zupt
    assert np.allclose(out.gyro_bias, bias, atol=3e-4)
    assert np.linalg.norm(out.velocity) < 0.01
    # the accelerometer's two error states are reported apart, each from its own state block;
    # an offset seen this early is shared in proportion to their prior variances
    assert est.state is not None
    assert np.array_equal(out.accel_slow_error, est.state.x[CA_])
    assert np.array_equal(out.accel_bias, est.state.x[BA_])
    o = est.options
    ratio = (o.init.accel_bias_std / o.noise.accel_markov_std) ** 2
    assert np.abs(out.accel_bias).max() > 1e-4
    assert np.allclose(out.accel_bias, ratio * out.accel_slow_error, rtol=0.02, atol=0.0)
    assert dataclasses.is_dataclass(est.options)
