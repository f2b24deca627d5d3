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
from collections.abc import Generator, Iterable, Iterator
from typing import Any

from adf_vio.errors import DataError
from adf_vio.io.types import ImuSample, Item, StereoFrame
from adf_vio.run.track_worker import Tracked, track_frame
from adf_vio.vio.estimator import Estimator, Output

__all__ = ['tracked_stream']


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

    source = iter(items)
    worker = _Worker(track, source, depth)
    estimator.frontend_reset_deferred = True
    worker.start()
    try:
        while True:
            item, res = worker.out.get()
            if item is _END:
                if res is not None:
                    raise res
                return
            result: Output | DataError | None = None
            if isinstance(item, ImuSample):
                estimator.feed_imu(item)
            elif isinstance(res, DataError):
                result = res
            else:
                result = estimator.feed_features(item.stamp_ns, res[0], frontend_ms=res[1])
            if estimator.frontend_reset_pending:
                # the serial loop resets the front end here: track the rest again after it
                rest = worker.stop()
                fe.reset()
                estimator.frontend_reset_pending = False
                worker = _Worker(track, itertools.chain(rest, source), depth)
                worker.start()
            yield item, result
    finally:
        worker.stop()
        estimator.frontend_reset_deferred = False
