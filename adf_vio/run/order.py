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

from adf_vio.io.types import ImuSample, Item


class ImuClockOrder:
    """Reorder buffer: each frame right after the first IMU sample at or after its stamp +
    ``offset_ns()``.

    A frame waits for that sample (``td > 0``); IMU samples wait for a frame that belongs
    before them (``td < 0``), at most ``|td|``. The offset is read as each item comes in (it
    moves slowly). With the offset 0 and frames stamped at IMU samples (EuRoC, the simulator)
    the order is the stream's (IMU first on equal stamps).

    Args:
        offset_ns: The current time offset [ns] (:meth:`~adf_vio.vio.estimator.Estimator.
            frame_offset_ns`).
    """

    def __init__(self, offset_ns: Callable[[], int]) -> None:
        self.offset_ns = offset_ns
        self._frames: list[tuple[int, int, Item]] = []  # (stamp + offset, arrival, frame)
        self._imu: deque[ImuSample] = deque()
        self._last_imu: int | None = None  # the stamp of the last sample out
        self._n = 0

    def push(self, item: Item) -> list[Item]:
        """Add the next item of the stream (stamp order); return the items now ready."""
        off = self.offset_ns()
        self._n += 1
        if isinstance(item, ImuSample):
            self._imu.append(item)
        else:
            heapq.heappush(self._frames, (item.stamp_ns + off, self._n, item))
        # a frame still to come has its time at this stamp + offset or later; a sample may
        # leave once no such frame can belong before the sample out before it
        horizon = item.stamp_ns + min(off, 0)
        out: list[Item] = []
        frames, imu = self._frames, self._imu
        while True:
            if frames and self._last_imu is not None and frames[0][0] <= self._last_imu:
                out.append(heapq.heappop(frames)[2])
            elif imu and (self._last_imu is None or self._last_imu < horizon):
                sample = imu.popleft()
                self._last_imu = sample.stamp_ns
                out.append(sample)
            else:
                return out

    def flush(self) -> list[Item]:
        """Everything held, in order, as at the stream's end (no frame is still to come)."""
        out: list[Item] = []
        frames = self._frames
        while self._imu:
            sample = self._imu.popleft()
            self._last_imu = sample.stamp_ns
            out.append(sample)
            while frames and frames[0][0] <= sample.stamp_ns:
                out.append(heapq.heappop(frames)[2])
        out.extend(heapq.heappop(frames)[2] for _ in range(len(frames)))
        return out

    def clear(self) -> None:
        """Forget what is held and the stream position (a time jump)."""
        self._frames.clear()
        self._imu.clear()
        self._last_imu = None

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
    order = ImuClockOrder(offset_ns)
    for it in items:
        yield from order.push(it)
    yield from order.flush()
