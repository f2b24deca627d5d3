"""Corruptions of the robustness study: track-id swaps between neighbours, IMU noise inflation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adf_vio.errors import ConfigError
from adf_vio.experiments.corrupt import (
    CorruptedDataset,
    SwappingFrontEnd,
    imu_noise_std,
    inflate_imu,
    swap_tracks,
)
from adf_vio.io import open_dataset
from adf_vio.io.types import ImuCalibration, ImuSample
from adf_vio.vio.frontend import FrameFeatures


def _features(m: int = 100, seed: int = 0) -> FrameFeatures:
    rng = np.random.default_rng(seed)
    px = rng.uniform([0, 0], [752, 480], size=(m, 2))
    return FrameFeatures(
        stamp_ns=0,
        ids=np.arange(1000, 1000 + m, dtype=np.int64),
        left_px=px,
        left_norm=px / 450.0,
        right_px=px - 10.0,
        right_norm=(px - 10.0) / 450.0,
    )


def test_swapping_corrupts_the_asked_proportion_between_near_features() -> None:
    f = _features()
    out, n = swap_tracks(f, 0.2, np.random.default_rng(1), max_distance_px=120.0)
    changed = np.flatnonzero(out.ids != f.ids)
    assert n == changed.size == 20
    assert np.unique(out.ids).size == len(f)
    for i in changed:
        j = int(np.flatnonzero(f.ids == out.ids[i])[0])
        assert out.ids[j] == f.ids[i]  # a swap, not a relabelling
        assert np.linalg.norm(f.left_px[i] - f.left_px[j]) <= 120.0
    np.testing.assert_array_equal(out.left_px, f.left_px)


def test_no_swap_at_zero_proportion_or_without_near_partners() -> None:
    f = _features()
    assert swap_tracks(f, 0.0, np.random.default_rng(0))[1] == 0
    out, n = swap_tracks(f, 0.5, np.random.default_rng(0), max_distance_px=1e-3)
    assert n == 0
    np.testing.assert_array_equal(out.ids, f.ids)


def test_the_swapping_front_end_wraps_process_and_counts() -> None:
    class Source:
        calibration = 'kept'

        def process(self, frame: int) -> FrameFeatures:
            return _features(seed=frame)

    fe = SwappingFrontEnd(Source(), 0.1, seed=3)
    assert fe.calibration == 'kept'
    fe.process(0)
    fe.process(1)
    assert fe.swapped == 20


def test_inflated_imu_noise_has_the_extra_standard_deviation() -> None:
    imu = ImuCalibration(1.7e-4, 1.9e-5, 2.0e-3, 3.0e-3, rate_hz=200.0)
    g, a = imu_noise_std(imu, 3.0)
    assert a == pytest.approx(np.sqrt(8.0) * 2.0e-3 * np.sqrt(200.0))
    rng = np.random.default_rng(2)
    s = ImuSample(0, np.zeros(3), np.zeros(3))
    acc = np.array([inflate_imu(s, g, a, rng).accel for _ in range(4000)])
    assert np.std(acc) == pytest.approx(a, rel=0.05)
    assert imu_noise_std(imu, 1.0) == (0.0, 0.0)


def test_the_corrupted_dataset_changes_only_the_imu_samples(euroc_micro: Path) -> None:
    ds = open_dataset(euroc_micro)
    noisy = CorruptedDataset(ds, 4.0, seed=1)
    assert noisy.calibration is ds.calibration
    items = list(zip(ds.stream(), noisy.stream(), strict=True))
    imu = [(a, b) for a, b in items if isinstance(a, ImuSample)]
    assert len(imu) > 100
    diff = np.array([b.accel - a.accel for a, b in imu])
    assert np.std(diff) == pytest.approx(imu_noise_std(ds.calibration.imu, 4.0)[1], rel=0.1)
    frames = [(a, b) for a, b in items if not isinstance(a, ImuSample)]
    assert len(frames) > 10
    for a, b in frames:
        assert a.stamp_ns == b.stamp_ns
        np.testing.assert_array_equal(a.left, b.left)


def test_bad_corruption_levels_are_errors() -> None:
    with pytest.raises(ConfigError, match=r'in \[0, 1\]'):
        swap_tracks(_features(), 1.5, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r'in \[0, 1\]'):
        SwappingFrontEnd(object(), -0.1)
    with pytest.raises(ConfigError, match='>= 1'):
        imu_noise_std(ImuCalibration(1.0, 1.0, 1.0, 1.0), 0.5)
