"""Track ahead: read the source and run the front end in a worker thread while the filter works.

:func:`tracked_stream` feeds a time-ordered stream into an
:class:`~adf_vio.vio.estimator.Estimator` like a plain loop of ``feed_imu`` / ``feed_stereo``,
but one worker thread reads the next items (bag records, PNG decoding) and tracks the next
frames (``FrontEnd.process``, OpenCV, which releases the GIL) while the calling thread runs the
filter; a bounded queue of ``depth`` items holds what is ready. The front end does not depend
on the filter, so the results are the same as the serial loop's, item for item: the worker
tracks every frame in order, and when the estimator resets (which resets the front end in the
serial loop), the worker is stopped, the front end reset, and the items it had read but not
delivered are tracked again from there (``test_vio_pipeline.py`` checks both).
"""

from __future__ import annotations

import itertools
import queue
import threading
from collections.abc import Callable, Generator, Iterable, Iterator
from typing import Any

from adf_vio.errors import DataError
from adf_vio.io.types import ImuSample, Item, StereoFrame
from adf_vio.run.order import ImuClockOrder, item_key
from adf_vio.run.track_worker import Tracked, track_frame
from adf_vio.vio.estimator import Estimator, Output

__all__ = ['feed_tracked', 'tracked_order', 'tracked_stream']


_END = object()


def _raise(exc: BaseException) -> Iterator[Item]:
    yield from ()
    raise exc


class _Worker(threading.Thread):
    """Reads ``items`` and tracks each frame with ``track``; entries go to a bounded queue."""

    def __init__(self, track: Any, items: Iterator[Item], depth: int) -> None:
        super().__init__(name='adf_vio_track_ahead', daemon=True)
        self._track = track
        self._items = items
        self.out: queue.Queue[tuple[Any, Any]] = queue.Queue(maxsize=depth)
        self._halt = threading.Event()
        self._held: tuple[Any, Any] | None = None

    def run(self) -> None:
        try:
            for it in self._items:
                entry = (it, self._track(it) if isinstance(it, StereoFrame) else None)
                if not self._put(entry):
                    return
            self._put((_END, None))
        except BaseException as exc:  # the source failed: delivered in order, raised there
            self._put((_END, exc))

    def _put(self, entry: tuple[Any, Any]) -> bool:
        while not self._halt.is_set():
            try:
                self.out.put(entry, timeout=0.05)
                return True
            except queue.Full:
                continue
        self._held = entry
        return False

    def stop(self) -> Iterator[Item]:
        """Stop; the items read but not delivered, in order (a source error at their end)."""
        self._halt.set()
        entries: list[tuple[Any, Any]] = []
        while self.is_alive():
            try:
                entries.append(self.out.get(timeout=0.01))
            except queue.Empty:
                continue
        while True:
            try:
                entries.append(self.out.get_nowait())
            except queue.Empty:
                break
        if self._held is not None:
            entries.append(self._held)
        items = [it for it, _ in entries if it is not _END]
        failed = [res for it, res in entries if it is _END and res is not None]
        return itertools.chain(items, _raise(failed[0])) if failed else iter(items)


def tracked_stream(
    estimator: Estimator, items: Iterable[Item], depth: int = 64
) -> Generator[tuple[Item, Output | DataError | None], None, None]:
    """Feed ``items`` into ``estimator`` with the front end running ahead in a worker thread.

    Args:
        estimator: The estimator (its front end is used by the worker thread only, until the
            generator ends).
        items: ImuSample / StereoFrame in stamp order.
        depth: Items (IMU samples and frames) read and tracked ahead at most.

    Yields:
        ``(item, result)`` for every item in order: ``None`` for an IMU sample, the
        ``feed_stereo`` result for a frame (an :class:`Output` or None), or the
        :class:`~adf_vio.errors.DataError` that rejected the frame (as ``feed_stereo`` would
        have raised it).

    Raises:
        Whatever the source raises, after the items before it.
    """
    fe = estimator.frontend

    def track(frame: StereoFrame) -> Tracked:
        return track_frame(fe, frame)

    source: Iterator[Item] = iter(items)
    worker = _Worker(track, source, depth)
    order = tracked_order(estimator, key=lambda e: item_key(e[0]))
    estimator.frontend_reset_deferred = True
    worker.start()
    try:
        ended = False
        while not ended:
            item, res = worker.out.get()
            if item is _END:
                if res is not None and order is None:
                    raise res
                ended, error = True, res
                ready = order.flush() if order is not None else []
            else:
                ready = order.push([item, res]) if order is not None else [[item, res]]
            for k, entry in enumerate(ready):
                result = feed_tracked(estimator, *entry)
                if estimator.frontend_reset_pending:
                    # the serial loop resets the front end here: what was tracked ahead of
                    # it is tracked again, in order: the frames ready or held in the IMU
                    # clock's order (here), then what the worker had read
                    rest = worker.stop()
                    fe.reset()
                    estimator.frontend_reset_pending = False
                    held = order.held() if order is not None else []
                    for again in [*ready[k + 1 :], *held]:
                        if isinstance(again[0], StereoFrame):
                            again[1] = track(again[0])
                    worker = _Worker(track, itertools.chain(rest, source), depth)
                    worker.start()
                yield entry[0], result
            if ended and error is not None:
                raise error
    finally:
        worker.stop()
        estimator.frontend_reset_deferred = False


def tracked_order(
    estimator: Estimator,
    key: Callable[[Any], tuple[bool, int]],
    may_leave: Callable[[Any], bool] | None = None,
) -> ImuClockOrder[Any] | None:
    """With the time offset estimated, the IMU clock's order of the tracking pipelines'
    entries (:class:`~adf_vio.run.order.ImuClockOrder` with ``key`` and ``may_leave``),
    applied after the worker as the serial loop applies it before the filter; else None
    (the stream's order)."""
    if not estimator.options.online_calibration.estimate_time_offset:
        return None
    return ImuClockOrder(estimator.frame_ready_ns, key=key, may_leave=may_leave)


def feed_tracked(estimator: Estimator, item: Item, res: Any) -> Output | DataError | None:
    """Feed one tracked entry (an IMU sample, or a frame and what tracking made of it); the
    frame's result (or the DataError that rejected it), None for IMU."""
    if isinstance(item, ImuSample):
        estimator.feed_imu(item)
        return None
    if isinstance(res, DataError):
        return res
    return estimator.feed_features(item.stamp_ns, res[0], frontend_ms=res[1])
