"""The online calibration benchmark's clock: 30 s of flight count from the take-off."""

from __future__ import annotations

import numpy as np

from adf_vio.experiments.online_calibration import flight_start_ns


def _track(rest_s: float, speed: float, jitter_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """200 Hz ground truth: at rest for ``rest_s`` (with a tracker's jitter), then moving."""
    t = np.arange(0.0, 20.0, 0.005)
    x = speed * np.clip(t - rest_s, 0.0, None)
    jitter = np.random.default_rng(0).normal(0.0, jitter_m, (len(t), 3))
    p = np.stack([x, np.zeros_like(t), np.ones_like(t)], axis=1) + jitter
    return (1_000_000_000 + t * 1e9).astype(np.int64), p


def test_a_flight_starting_on_the_ground_starts_at_its_take_off() -> None:
    t, p = _track(rest_s=8.0, speed=0.5, jitter_m=0.001)
    start = (flight_start_ns(t, p) - t[0]) * 1e-9
    # the next second covers more than 0.1 m once 0.2 s of it are in flight at 0.5 m/s
    assert 7.1 < start < 7.3


def test_a_flight_moving_from_the_start_and_one_that_never_moves_start_at_once() -> None:
    t, p = _track(rest_s=0.0, speed=0.5)
    assert flight_start_ns(t, p) == t[0]
    t, p = _track(rest_s=30.0, speed=0.5, jitter_m=0.002)
    assert flight_start_ns(t, p) == t[0]
