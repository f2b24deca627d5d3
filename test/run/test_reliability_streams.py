"""Issue 8, bad streams into the offline runner (``run_dataset``), on the real EuRoC snippet.

A wrapper dataset replays the snippet's 95 real stereo pairs and 200 Hz IMU with one fault
injected. In every case the run completes, never outputs a NaN (pose, velocity, covariance),
flags the state ('lost' / 'reset') when the images give nothing, and a reset, when one is
needed, is in the run's resets and statuses (what ``adf-vio run`` prints and the node's
status topic publishes).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

import cv2
import numpy as np
import pytest
from conftest import EUROC_MICRO

from adf_vio.io import open_dataset
from adf_vio.io.types import Calibration, ImuSample, StereoFrame
from adf_vio.run.runner import RunResult, run_dataset
from adf_vio.vio.options import Options

Item = ImuSample | StereoFrame


@dataclasses.dataclass
class FaultyDataset:
    """What ``run_dataset`` reads of a dataset: a calibration and a stream (here a list)."""

    calibration: Calibration
    items: list[Item]

    def stream(self) -> Iterator[Item]:
        yield from self.items


@pytest.fixture(scope='module')
def micro() -> FaultyDataset:
    if not EUROC_MICRO.is_dir():
        pytest.skip(f'shared EuRoC snippet not found at {EUROC_MICRO} (only on dev/CI machines)')
    ds = open_dataset(EUROC_MICRO)
    return FaultyDataset(ds.calibration, list(ds.stream()))


@pytest.fixture(scope='module')
def clean(micro: FaultyDataset) -> RunResult:
    return run(micro.calibration, micro.items)


def run(calib: Calibration, items: list[Item], options: Options | None = None) -> RunResult:
    return run_dataset(FaultyDataset(calib, items), options or Options(), progress=False)


def frames_of(items: list[Item]) -> list[StereoFrame]:
    return [it for it in items if isinstance(it, StereoFrame)]


def map_frames(
    items: list[Item], first: int, last: int, fn: Callable[[int, StereoFrame], StereoFrame | None]
) -> list[Item]:
    """Replace frames ``first <= j < last`` by ``fn(j, frame)`` (None drops the frame)."""
    out: list[Item] = []
    j = 0
    for it in items:
        if isinstance(it, StereoFrame):
            new = fn(j, it) if first <= j < last else it
            j += 1
            if new is not None:
                out.append(new)
        else:
            out.append(it)
    return out


def assert_finite(result: RunResult) -> None:
    tr = result.trajectory
    assert len(tr) > 0
    for name, arr in (
        ('positions', tr.positions),
        ('orientations', tr.orientations_wxyz),
        ('velocities', tr.velocities),
        ('covariances', result.covariances),
    ):
        assert arr is not None
        assert np.all(np.isfinite(arr)), f'non-finite {name}'
    assert np.allclose(np.linalg.norm(tr.orientations_wxyz, axis=1), 1.0, atol=1e-6)
    assert set(result.statuses) <= {'initialising', 'tracking', 'lost', 'reset'}


@pytest.mark.slow
def test_the_clean_snippet_tracks_without_resets(clean: RunResult) -> None:
    assert_finite(clean)
    assert clean.resets == []
    assert clean.status_counts == {'tracking': len(clean.trajectory)}
    assert len(clean.trajectory) >= 90


def test_nan_inf_backwards_and_duplicated_imu_samples_are_skipped_without_effect(
    micro: FaultyDataset, clean: RunResult, caplog: pytest.LogCaptureFixture
) -> None:
    items = list(micro.items)
    imu_idx = [i for i, it in enumerate(items) if isinstance(it, ImuSample)]
    a, b, c, d = imu_idx[300], imu_idx[301], imu_idx[400], imu_idx[500]
    sa, sb, sc, sd = items[a], items[b], items[c], items[d]
    for s in (sa, sb, sc, sd):
        assert isinstance(s, ImuSample)
    nan_gyro = np.array([np.nan, 0.0, 0.0])
    inf_accel = np.array([0.0, np.inf, -np.inf])
    # extra bad samples next to good ones: NaN, Inf, a duplicate, one going back 20 ms
    items.insert(d + 1, ImuSample(sd.stamp_ns - 20_000_000, sd.gyro + 5.0, sd.accel))
    items.insert(c + 1, ImuSample(sc.stamp_ns, sc.gyro + 5.0, sc.accel + 5.0))
    items.insert(b + 1, ImuSample(sb.stamp_ns + 1, sb.gyro, inf_accel))
    items.insert(a + 1, ImuSample(sa.stamp_ns + 1, nan_gyro, sa.accel))
    with caplog.at_level('WARNING'):
        res = run(micro.calibration, items)
    assert_finite(res)
    assert res.resets == []
    assert res.imu_samples == clean.imu_samples + 4
    assert len(res.trajectory) == len(clean.trajectory)
    assert np.abs(res.trajectory.positions - clean.trajectory.positions).max() < 1e-9
    assert caplog.text.count('is not finite: skipped') == 2
    assert caplog.text.count('is not after the previous one: skipped') == 2


def drop_imu(items: list[Item], t_from: int, gap_ns: int) -> list[Item]:
    """Remove the IMU samples strictly between t_from and t_from + gap_ns."""
    return [
        it
        for it in items
        if not (isinstance(it, ImuSample) and t_from < it.stamp_ns < t_from + gap_ns)
    ]


def test_a_half_second_imu_gap_is_bridged_without_a_nan_or_a_reset(
    micro: FaultyDataset,
) -> None:
    imu = [it for it in micro.items if isinstance(it, ImuSample)]
    items = drop_imu(micro.items, imu[300].stamp_ns, 500_000_000)
    assert len(items) == len(micro.items) - 99
    res = run(micro.calibration, items)
    assert_finite(res)
    assert res.resets == []
    assert 'reset' not in res.statuses
    assert len(res.trajectory) == len(frames_of(micro.items)) - 2


def test_an_imu_gap_longer_than_half_a_second_resets_visibly_while_frames_arrive(
    micro: FaultyDataset,
) -> None:
    imu = [it for it in micro.items if isinstance(it, ImuSample)]
    t_gap = imu[300].stamp_ns
    res = run(micro.calibration, drop_imu(micro.items, t_gap, 800_000_000))
    assert_finite(res)
    assert len(res.resets) == 1
    stamp, reason = res.resets[0]
    assert reason.startswith('IMU gap of 0.8')
    assert stamp >= t_gap + 700_000_000
    k = int(np.searchsorted(res.trajectory.stamps_ns, stamp))
    assert res.statuses[k] == 'reset'


@pytest.mark.slow
def test_dropped_frames_and_a_dead_right_camera_keep_the_filter_tracking(
    micro: FaultyDataset, clean: RunResult
) -> None:
    items = map_frames(micro.items, 30, 40, lambda j, f: None)  # a 0.5 s hole
    items = map_frames(items, 45, 85, lambda j, f: None if j % 3 == 0 else f)
    res = run(micro.calibration, items)
    assert_finite(res)
    assert res.frames == len(frames_of(items)) < len(frames_of(micro.items)) - 20
    assert res.resets == []
    err = np.linalg.norm(res.trajectory.positions[-1] - clean.trajectory.positions[-1])
    assert err < 0.05
    black = np.zeros_like(frames_of(micro.items)[0].right)
    items = map_frames(micro.items, 20, 10**9, lambda j, f: StereoFrame(f.stamp_ns, f.left, black))
    res = run(micro.calibration, items)
    assert_finite(res)
    assert res.resets == []
    assert res.status_counts == {'tracking': len(res.trajectory)}


def test_a_frozen_camera_is_flagged_lost_and_reset_and_tracking_resumes(
    micro: FaultyDataset,
) -> None:
    frozen = frames_of(micro.items)[30]
    items = map_frames(
        micro.items, 31, 80, lambda j, f: StereoFrame(f.stamp_ns, frozen.left, frozen.right)
    )
    res = run(micro.calibration, items)
    assert_finite(res)
    assert 'lost' in res.statuses
    assert len(res.resets) == 1
    assert res.resets[0][1] == 'fewer than 8 tracks for 2.0 s'
    assert 'reset' in res.statuses
    assert res.statuses[-1] == 'tracking'


@pytest.mark.slow
@pytest.mark.parametrize('fault', ['black', 'blur'])
def test_black_frames_reset_and_heavily_blurred_frames_do_not_break_the_filter(
    micro: FaultyDataset, fault: str
) -> None:
    def spoil(j: int, f: StereoFrame) -> StereoFrame:
        if fault == 'black':
            z = np.zeros_like(f.left)
            return StereoFrame(f.stamp_ns, z, z.copy())
        blur = [cv2.GaussianBlur(img, (0, 0), 12.0) for img in (f.left, f.right)]
        return StereoFrame(f.stamp_ns, blur[0], blur[1])

    opts = Options()
    opts = dataclasses.replace(opts, health=dataclasses.replace(opts.health, max_lost_s=1.0))
    res = run(micro.calibration, map_frames(micro.items, 30, 60, spoil), opts)
    assert_finite(res)
    if fault == 'black':
        assert 'lost' in res.statuses
        assert [r for _, r in res.resets] == ['fewer than 8 tracks for 1.0 s']
        assert res.statuses[-1] == 'tracking'
    else:
        assert res.statuses[-1] in ('tracking', 'lost')
        assert len(res.resets) <= 1


def test_one_frame_of_a_wrong_size_is_skipped_and_the_run_continues(
    micro: FaultyDataset,
) -> None:
    def spoil(j: int, f: StereoFrame) -> StereoFrame:
        return StereoFrame(f.stamp_ns, f.left[::2, ::2].copy(), f.right[::2, ::2].copy())

    items = map_frames(micro.items[: len(micro.items) // 2], 20, 21, spoil)
    res = run(micro.calibration, items)
    assert_finite(res)
    assert res.frames == len(frames_of(items))


@pytest.mark.parametrize('encoding', ['rgb8', 'mono16'])
def test_frames_of_another_encoding_are_converted_and_the_run_continues(
    micro: FaultyDataset, clean: RunResult, encoding: str, caplog: pytest.LogCaptureFixture
) -> None:
    def spoil(j: int, f: StereoFrame) -> StereoFrame:
        if encoding == 'rgb8':
            imgs: list[Any] = [np.dstack([img, img, img]) for img in (f.left, f.right)]
        else:
            imgs = [img.astype(np.uint16) * 257 for img in (f.left, f.right)]
        return StereoFrame(f.stamp_ns, imgs[0], imgs[1])

    items = map_frames(micro.items, 20, 25, spoil)
    with caplog.at_level('WARNING'):
        res = run(micro.calibration, items)
    assert_finite(res)
    assert res.frames == len(frames_of(items))
    assert res.resets == []
    assert np.abs(res.trajectory.positions - clean.trajectory.positions).max() < 0.01
