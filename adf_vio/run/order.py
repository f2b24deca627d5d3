"""Feed IMU samples and frames in the order of the IMU clock when the time offset is estimated.

A stream is sorted by stamp, and a frame's stamp is the camera's clock. With the offset
``td`` estimated (camera stamp + ``td`` = the IMU clock's time of the image), the estimator
puts the frame's trail slot at ``stamp + td``. It gets that pose, and the gyro's mean around
that time, from the IMU samples when the frame comes once the IMU has passed that time by the
estimator's window (:meth:`~adf_vio.vio.estimator.Estimator.frame_ready_ns`, the offset given
here): :class:`ImuClockOrder` reorders the stream so. Otherwise the slot is a pose extrapolated
by about ``td`` with a mean gyro rate, whose noise biases the estimated ``td`` towards zero
(docs/REAL_SENSORS.md, "How `td` got there").
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Generic, TypeVar, cast

from adf_vio.io.types import ImuSample, Item

__all__ = ['ImuClockOrder', 'in_imu_clock_order', 'item_key']

#: What the order holds: stream items, or the tracking pipelines' entries that carry one.
E = TypeVar('E')


def item_key(item: Item) -> tuple[bool, int]:
    """(is an IMU sample, stamp [ns]) of a stream item: :class:`ImuClockOrder`'s default key."""
    return isinstance(item, ImuSample), item.stamp_ns


class ImuClockOrder(Generic[E]):
    """Reorder buffer: each frame right after the first IMU sample at or after its stamp +
    ``offset_ns()``.

    A frame waits for that sample (``td > 0``); IMU samples wait for a frame that belongs
    before them (``td < 0``), at most ``|td|``. The offset is read as each item comes in (it
    moves slowly). With the offset 0 and frames stamped at IMU samples (EuRoC, the simulator)
    the order is the stream's (IMU first on equal stamps).

    Args:
        offset_ns: The current time offset [ns] (:meth:`~adf_vio.vio.estimator.Estimator.
            frame_ready_ns`).
        key: ``(is an IMU sample, stamp [ns])`` of what is pushed; the default
            (:func:`item_key`) takes stream items, the tracking pipelines pass their
            entries' (:mod:`adf_vio.run.pipeline`, :mod:`adf_vio.run.process_pipeline`).
        may_leave: Whether a frame whose time has come may leave now; one that may not
            holds everything behind it until :meth:`release` (the tracking process's frames
            wait so to be tracked again after a reset). Default: always.
    """

    def __init__(
        self,
        offset_ns: Callable[[], int],
        key: Callable[[E], tuple[bool, int]] | None = None,
        may_leave: Callable[[E], bool] | None = None,
    ) -> None:
        self.offset_ns = offset_ns
        self._key = cast(Callable[[E], tuple[bool, int]], item_key if key is None else key)
        self._may_leave = may_leave
        self._horizon: int | None = None  # the last push's: see push
        self._frames: list[tuple[int, int, E]] = []  # (stamp + offset, arrival, frame)
        self._imu: deque[tuple[int, E]] = deque()  # (arrival, sample)
        self._last_imu: int | None = None  # the stamp of the last sample out
        self._n = 0

    def push(self, entry: E) -> list[E]:
        """Add the next item of the stream (stamp order); return the items now ready."""
        off = self.offset_ns()
        self._n += 1
        is_imu, stamp = self._key(entry)
        if is_imu:
            self._imu.append((self._n, entry))
        else:
            heapq.heappush(self._frames, (stamp + off, self._n, entry))
        # a frame still to come has its time at this stamp + offset or later; a sample may
        # leave once no such frame can belong before the sample out before it
        self._horizon = stamp + min(off, 0)
        return self.release()

    def release(self) -> list[E]:
        """The items ready now (after a push, or once a held frame :attr:`may_leave`)."""
        out: list[E] = []
        frames, imu, horizon = self._frames, self._imu, self._horizon
        while True:
            if frames and self._last_imu is not None and frames[0][0] <= self._last_imu:
                if self._may_leave is not None and not self._may_leave(frames[0][2]):
                    return out
                out.append(heapq.heappop(frames)[2])
            elif (
                imu
                and horizon is not None
                and (self._last_imu is None or self._last_imu < horizon)
            ):
                out.append(self._pop_imu())
            else:
                return out

    def _pop_imu(self) -> E:
        sample = self._imu.popleft()[1]
        self._last_imu = self._key(sample)[1]
        return sample

    def flush(self) -> list[E]:
        """Everything held, in order, as at the stream's end (no frame is still to come)."""
        out: list[E] = []
        frames = self._frames
        while self._imu:
            out.append(self._pop_imu())
            while frames and frames[0][0] <= cast(int, self._last_imu):
                out.append(heapq.heappop(frames)[2])
        out.extend(heapq.heappop(frames)[2] for _ in range(len(frames)))
        return out

    def held(self) -> list[E]:
        """What is held, in the order it was pushed (left in place)."""
        held = sorted([*((n, e) for _, n, e in self._frames), *self._imu], key=lambda x: x[0])
        return [e for _, e in held]

    def clear(self) -> None:
        """Forget what is held and the stream position (a time jump)."""
        self._frames.clear()
        self._imu.clear()
        self._last_imu = None
        self._horizon = None

    @property
    def pending(self) -> tuple[int, int]:
        """(IMU samples, frames) held."""
        return len(self._imu), len(self._frames)


def in_imu_clock_order(items: Iterable[Item], offset_ns: Callable[[], int]) -> Iterator[Item]:
    """The items of a stream in :class:`ImuClockOrder`'s order.

    Args:
        items: IMU samples and frames in stamp order.
        offset_ns: The current time offset [ns].

    Yields:
        The same items, reordered.
    """
    order: ImuClockOrder[Item] = ImuClockOrder(offset_ns)
    for it in items:
        yield from order.push(it)
    yield from order.flush()
