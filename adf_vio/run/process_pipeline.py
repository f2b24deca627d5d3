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
from collections.abc import Generator
from typing import Any

import numpy as np

from adf_vio.errors import DataError
from adf_vio.io.types import ImuSample, Item, StereoFrame
from adf_vio.run.track_worker import END, worker_main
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
            reset = False
            for index, item, res in entries:
                if isinstance(item, ImuSample):
                    estimator.feed_imu(item)
                    out: tuple[Item, Output | DataError | None] = (item, None)
                else:
                    frame = StereoFrame(item, _NO_IMAGE, _NO_IMAGE)
                    if isinstance(res, DataError):
                        out = (frame, res)
                    else:
                        out = (frame, estimator.feed_features(item, res[0], frontend_ms=res[1]))
                if estimator.frontend_reset_pending:  # the rest of the batch is tracked again
                    estimator.frontend_reset_pending = False
                    epoch += 1
                    control.send((epoch, index))
                    reset = True
                yield out
                if reset:
                    break
            if reset:
                continue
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
