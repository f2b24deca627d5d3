"""The IMU-clock order of the stream (adf_vio.run.order): each frame right after the first
IMU sample at or after its stamp + the time offset, nothing lost or repeated."""

from __future__ import annotations

import numpy as np
import pytest

from adf_vio.io.types import ImuSample, Item, StereoFrame
from adf_vio.run.order import ImuClockOrder, in_imu_clock_order

MS = 1_000_000
IMAGE = np.zeros((2, 2), np.uint8)


def _stream() -> list[Item]:
    """IMU every 5 ms from 0 to 100 ms, frames every 50 ms from 10 ms, in stamp order (IMU
    first on equal stamps)."""
    imu = [ImuSample(t * MS, np.zeros(3), np.zeros(3)) for t in range(0, 101, 5)]
    frames = [StereoFrame(t * MS, IMAGE, IMAGE) for t in (10, 60)]
    items: list[Item] = [*imu, *frames]
    return sorted(items, key=lambda it: (it.stamp_ns, isinstance(it, StereoFrame)))


def _labels(items: list[Item]) -> list[str]:
    return [f'{"f" if isinstance(it, StereoFrame) else "i"}{it.stamp_ns // MS}' for it in items]


def _after(offset_ms: int) -> dict[int, int]:
    """For each frame: the stamp [ms] of the IMU sample just before it in the output."""
    out = list(in_imu_clock_order(_stream(), lambda: offset_ms * MS))
    assert sorted(_labels(out)) == sorted(_labels(_stream()))  # nothing lost or repeated
    imu = [it.stamp_ns for it in out if isinstance(it, ImuSample)]
    assert imu == sorted(imu)  # the IMU keeps its order
    before: dict[int, int] = {}
    last = -1
    for it in out:
        if isinstance(it, StereoFrame):
            before[it.stamp_ns // MS] = last
        else:
            last = it.stamp_ns // MS
    return before


@pytest.mark.parametrize(
    ('offset_ms', 'expected'),
    [
        (0, {10: 10, 60: 60}),  # the stream's own order
        (3, {10: 15, 60: 65}),  # 13 ms, 63 ms: after the samples at 15, 65
        (-3, {10: 10, 60: 60}),  # 7 ms, 57 ms: after the samples at 10, 60
        (-12, {10: 0, 60: 50}),  # -2 ms: after the first sample (at 0); 48 ms: after 50
        (40, {10: 50, 60: 100}),  # 50 ms; 100 ms: the stream's last sample
    ],
)
def test_each_frame_follows_the_first_sample_at_or_after_its_time(
    offset_ms: int, expected: dict[int, int]
) -> None:
    assert _after(offset_ms) == expected


def test_a_frame_past_the_last_sample_comes_at_the_end() -> None:
    out = list(in_imu_clock_order(_stream(), lambda: 45 * MS))
    assert _labels(out)[-2:] == ['i100', 'f60']  # 105 ms: no sample reaches it


def test_items_are_held_only_as_long_as_the_offset_needs() -> None:
    """Pushed one by one (the node): with td = +3 ms a frame waits for one sample; with
    td = -12 ms a sample waits at most 12 ms of stream for a frame that may come before it."""
    order = ImuClockOrder(lambda: 3 * MS)
    held = []
    for it in _stream():
        order.push(it)
        held.append(sum(order.pending))
    assert max(held) == 1
    order = ImuClockOrder(lambda: -12 * MS)
    most = 0
    for it in _stream():
        order.push(it)
        most = max(most, sum(order.pending))
    assert most <= 4  # samples 5 ms apart over 12 ms, and the frame
    assert order.flush()
    assert order.pending == (0, 0)


def test_a_frame_that_may_not_leave_holds_what_follows_and_release_keeps_the_order() -> None:
    """The tracking process's frames wait so to be tracked again after a reset: held, the
    frame at 10 ms stops everything behind it; let go, the order is the one without it."""
    waiting = {10 * MS}
    order = ImuClockOrder(lambda: 3 * MS, may_leave=lambda f: f.stamp_ns not in waiting)
    out: list[Item] = []
    for it in _stream():
        out.extend(order.push(it))
        if it.stamp_ns == 40 * MS:
            assert _labels(out) == ['i0', 'i5', 'i10', 'i15']  # f10 is due after i15
            assert _labels(order.held()) == ['f10', 'i20', 'i25', 'i30', 'i35', 'i40']
            waiting.clear()
            out.extend(order.release())
    out.extend(order.flush())
    assert _labels(out) == _labels(list(in_imu_clock_order(_stream(), lambda: 3 * MS)))
