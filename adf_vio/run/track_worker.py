"""The worker process of :mod:`adf_vio.run.process_pipeline`, and the tracking of one frame.

Kept apart from the estimator so that the spawned worker imports only what it runs: the
dataset readers and the front end (not the filter, nor scipy's linear algebra).
"""

from __future__ import annotations

import queue
import time
from collections import deque
from collections.abc import Iterator
from typing import Any

from adf_vio.errors import DataError
from adf_vio.io.types import ImuSample, Item, StereoFrame

#: What tracking made of a frame: its features and the front-end time [ms], or the error.
Tracked = tuple[Any, float] | DataError
#: One entry of a batch: (item index, the IMU sample or the frame's stamp, the tracked result).
Entry = tuple[int, ImuSample | int, Any]

END = 'end'
#: Batches the parent may hold for the IMU clock's order (see ``worker_main``'s history).
HOLD_BATCHES = 24
BATCH = 'batch'
_SENT = 'sent'


def track_frame(frontend: Any, frame: StereoFrame) -> Tracked:
    """``frontend.process(frame)`` and its wall time [ms], or the DataError that rejected it."""
    t0 = time.perf_counter()
    try:
        feats = frontend.process(frame)
    except DataError as exc:
        return exc
    return feats, (time.perf_counter() - t0) * 1e3


def usage() -> tuple[float, float]:
    """This process's CPU time [s] and peak resident memory [MB] so far."""
    import resource

    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime, u.ru_maxrss / 1024.0


def _history_length(options: Any, depth: int) -> int:
    """Batches the worker keeps to send again after a reset: those the queue may hold, and
    with the time offset estimated the frames the parent holds for the IMU clock's order
    (``td`` + 25 ms: 16 frames at 30 Hz and ``td`` 0.5 s)."""
    hold = HOLD_BATCHES if options.online_calibration.estimate_time_offset else 0
    return depth + 4 + hold


def worker_main(
    *,
    open_args: tuple[tuple[Any, ...], dict[str, Any]],
    open_defects: Any = None,
    options: Any,
    calibration: Any,
    batches: Any,
    control: Any,
    depth: int,
    log_level: int,
) -> None:
    """The worker process: read, track, send batches; on a reset message track again."""
    import logging
    import signal

    from adf_vio.io import open_dataset
    from adf_vio.run.ahead import prepare_ahead
    from adf_vio.threads import apply_thread_options
    from adf_vio.vio.frontend import FrontEnd

    # The parent ends this process (Ctrl-C reaches both: only the parent reports it).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.basicConfig(level=log_level, format='%(levelname)s %(name)s: %(message)s')
    apply_thread_options(options)

    def receive() -> Any:
        """The parent's next request: a reset ``(epoch, item index)``, or None: stop."""
        try:
            return control.recv()
        except (EOFError, OSError):  # the parent is gone
            return None

    args, kwargs = open_args
    epoch = 0
    try:
        # no ground truth (0.3 s of a 60 s bag's start); the parent's open-time defects
        # (ground truth included) are the report's start, as they are in the parent
        dataset = open_dataset(*args, **kwargs, groundtruth=False)
        if open_defects is not None:
            dataset.use_open_defects(open_defects)
        frontend = FrontEnd(calibration, options.frontend)
        # Equalised in a thread of its own, also for an ASL folder, whose reader decodes in
        # another: no filter runs in this process, so the one-process reason to prepare in
        # the reader's thread (run.ahead.reader_stream) does not hold here, and preparing
        # there measured 3 % slower (median of 12 interleaved pairs, docs/SPEED.md).
        stream = prepare_ahead(frontend, dataset.stream())
        source: Iterator[tuple[int, Item]] = enumerate(stream)
    except DataError as exc:
        batches.put((END, epoch, [], exc, (None, usage())))
        receive()
        return
    pending: deque[tuple[int, Item]] = deque()  # items to track again after a reset
    history: deque[list[tuple[int, Item]]] = deque(maxlen=_history_length(options, depth))

    def send(message: tuple[Any, ...]) -> Any:
        """Put a message; what the parent asked meanwhile (see receive), or _SENT."""
        while not control.poll():
            try:
                batches.put(message, timeout=0.05)
                return _SENT
            except queue.Full:
                continue
        return receive()

    source_end = False
    error: DataError | None = None  # the source failed: raised after the items before it
    while True:
        raw: list[tuple[int, Item]] = []  # one frame interval: IMU samples and their frame
        while (not raw or not isinstance(raw[-1][1], StereoFrame)) and (pending or not source_end):
            if pending:
                raw.append(pending.popleft())
                continue
            try:
                raw.append(next(source))
            except StopIteration:
                source_end = True
            except DataError as exc:
                source_end, error = True, exc
        entries: list[Entry] = [
            (i, it, None)
            if isinstance(it, ImuSample)
            else (i, it.stamp_ns, track_frame(frontend, it))
            for i, it in raw
        ]
        history.append(raw)
        end = source_end and not pending and not (raw and isinstance(raw[-1][1], StereoFrame))
        extra = (dataset.defects, usage()) if end else None
        reply = send((END if end else BATCH, epoch, entries, error, extra))
        if reply is _SENT and end:  # the end is sent: a reset may still come, or the stop
            reply = receive()
        if reply is None:
            return
        if reply is _SENT:
            continue
        epoch, after = reply  # a reset after item `after`: track what follows it again
        again = [x for batch in history for x in batch if x[0] > after]
        pending = deque(again + list(pending))
        history.clear()
        frontend.reset()
