"""Track in a second process: read the source and run the front end there while the filter works.

:func:`process_stream` is :func:`~adf_vio.run.pipeline.tracked_stream` with a process instead of
a thread. The front end (image decoding, CLAHE, Lucas-Kanade, the numpy around it) then runs on
the second core without sharing the interpreter lock with the filter, which the thread does
(on 2 cores the thread was slower than one thread). The worker opens the dataset itself from
the arguments it was opened with (``Dataset.open_args``), so no image crosses between the
processes; what comes back is the IMU samples and each frame's features, in batches of one
frame interval.

Results are the same as the serial loop's, item for item: the front end does not depend on
the filter, and the worker tracks every frame in order with the same options. When the
estimator resets (which resets the front end in the serial loop), the parent starts a new
epoch: the worker resets its front end and tracks again every item after the reset frame
(it keeps the items it has sent but the parent may not have used yet), and the parent drops
whatever of the old epoch was still queued (``test_vio_process_pipeline.py`` checks both).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import queue
from collections import deque
from collections.abc import Generator, Iterator
from typing import Any

import numpy as np

from adf_vio.errors import DataError
from adf_vio.io.types import ImuSample, Item, StereoFrame
from adf_vio.run.pipeline import feed_tracked, tracked_order
from adf_vio.run.track_worker import END, Entry, worker_main
from adf_vio.vio.estimator import Estimator, Output

__all__ = ['WORKER_NAME', 'can_track_in_process', 'process_stream']

#: The worker process's name (``multiprocessing.Process.name``).
WORKER_NAME = 'adf_vio_track_process'

_NO_IMAGE = np.zeros((0, 0), np.uint8)


def can_track_in_process(dataset: Any) -> bool:
    """Whether ``dataset`` can be reopened by the worker (it came from ``open_dataset``)."""
    return getattr(dataset, 'open_args', None) is not None


def process_stream(
    estimator: Estimator, dataset: Any, depth: int = 8, usage: dict[str, float] | None = None
) -> Generator[tuple[Item, Output | DataError | None], None, None]:
    """Feed ``dataset``'s stream into ``estimator``, its front end running in a second process.

    Args:
        estimator: The estimator; its calibration and ``options.frontend`` build the worker's
            front end (its own front end is not used).
        dataset: A dataset opened by ``open_dataset`` (see :func:`can_track_in_process`).
        depth: Frame intervals (a frame and the IMU samples before it) tracked ahead at most.
        usage: Filled at the end with the worker's ``cpu_s`` and ``peak_rss_mb``.

    Yields:
        ``(item, result)`` for every item in order, as :func:`tracked_stream`; a frame comes
        as a :class:`StereoFrame` without its images (they stay in the worker).

    Raises:
        DataError: What the source raised, after the items before it.
    """
    ctx = mp.get_context('spawn')  # no fork of a process holding OpenCV's and BLAS's threads
    batches = ctx.Queue(maxsize=depth)
    control, worker_end = ctx.Pipe()
    proc = ctx.Process(
        target=worker_main,
        kwargs={
            'open_args': dataset.open_args,
            'open_defects': dataset.open_defects,
            'options': estimator.options,
            'calibration': estimator.calibration,
            'batches': batches,
            'control': worker_end,
            'depth': depth,
            'log_level': logging.getLogger().getEffectiveLevel(),
        },
        name=WORKER_NAME,
        daemon=True,
    )
    proc.start()
    estimator.frontend_reset_deferred = True
    epoch = 0
    feeder = _Feeder(estimator)
    try:
        while True:
            try:
                kind, got_epoch, entries, error, extra = batches.get(timeout=1.0)
            except queue.Empty:
                if not proc.is_alive():
                    msg = f'{dataset.path}: the tracking process ended (exit code {proc.exitcode})'
                    raise DataError(msg) from None
                continue
            if got_epoch != epoch:
                continue  # tracked before the last reset: the worker sends it again
            for entry in [*entries, None] if kind == END else entries:
                feeder.take(entry)
                yield from feeder.feed()
                if feeder.again_after is not None:  # a reset: the worker tracks again
                    epoch += 1
                    control.send((epoch, feeder.again_after))
                    feeder.again_after = None
                    break
            else:
                if kind == END:
                    defects, (cpu_s, rss_mb) = extra
                    if defects is not None:
                        dataset.defects = defects  # counted (and logged) in the worker
                    if usage is not None:
                        usage.update(cpu_s=cpu_s, peak_rss_mb=rss_mb)
                    if error is not None:
                        raise error
                    return
    finally:
        estimator.frontend_reset_deferred = False
        with contextlib.suppress(BrokenPipeError, OSError):
            control.send(None)
        proc.join(timeout=5.0)
        if proc.is_alive():
            proc.terminate()
            proc.join(timeout=5.0)
        batches.cancel_join_thread()


class _Feeder:
    """Feeds the worker's entries into the estimator as the serial loop would, resets too.

    With the time offset estimated the entries go in the IMU clock's order
    (:class:`~adf_vio.run.order.ImuClockOrder`), so when a reset comes, frames the worker
    tracked before it may still be held or waiting here: the serial loop tracks them after
    the reset. They wait (and hold everything behind them) until the worker's new epoch,
    which tracks again every item after :attr:`again_after`, brings them; the IMU samples it
    sends again that were already taken are dropped.
    """

    def __init__(self, estimator: Estimator) -> None:
        self.estimator = estimator
        self.order = tracked_order(estimator, key=_entry_key, may_leave=self._fresh)
        self.ready: deque[list[Any]] = deque()  # to feed, in this order
        self.stale: dict[int, list[Any]] = {}  # index: a frame to be tracked again
        self.taken = -1  # the highest item index taken
        #: After a reset: the worker is to track again every item after this index.
        self.again_after: int | None = None

    def _fresh(self, entry: list[Any]) -> bool:
        return entry[0] not in self.stale

    def take(self, entry: Entry | None) -> None:
        """Take the worker's next entry (None: the stream's end)."""
        order = self.order
        if entry is None:
            if self.stale:  # cannot happen: the worker sends again all it may need to
                msg = f'the tracking process did not send frames {sorted(self.stale)} again'
                raise RuntimeError(msg)
            self.ready.extend(order.flush() if order is not None else [])
            return
        index = entry[0]
        if index in self.stale:  # tracked again after the reset
            self.stale.pop(index)[2] = entry[2]
            self.ready.extend(order.release() if order is not None else [])
        elif index > self.taken:
            self.taken = index
            self.ready.extend(order.push(list(entry)) if order is not None else [list(entry)])

    def feed(self) -> Iterator[tuple[Item, Any]]:
        """Feed what is ready; yield ``(item, result)`` as :func:`process_stream` does."""
        while self.ready and self.ready[0][0] not in self.stale:
            index, item, res = self.ready.popleft()
            out = _feed(self.estimator, item, res)
            if self.estimator.frontend_reset_pending:
                self.estimator.frontend_reset_pending = False
                held = self.order.held() if self.order is not None else []
                for e in [*self.ready, *held]:
                    if not isinstance(e[1], ImuSample):
                        self.stale[e[0]] = e
                self.again_after = min([index, *(i - 1 for i in self.stale)])
            yield out


def _entry_key(entry: list[Any]) -> tuple[bool, int]:
    """:class:`ImuClockOrder`'s key of a batch entry (a frame comes as its stamp)."""
    item = entry[1]
    if isinstance(item, ImuSample):
        return True, item.stamp_ns
    return False, item


def _feed(estimator: Estimator, item: ImuSample | int, res: Any) -> tuple[Item, Any]:
    """Feed one batch entry: ``(item, result)`` as :func:`process_stream` yields it (a frame
    comes as its stamp and goes out without its images)."""
    it = item if isinstance(item, ImuSample) else StereoFrame(item, _NO_IMAGE, _NO_IMAGE)
    return it, feed_tracked(estimator, it, res)
