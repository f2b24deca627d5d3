"""The ``ros2 run`` entry points (``vio_node``, ``bag_replay``), quiet on an early Ctrl-C.

Importing the node takes about a second (rclpy, numpy, OpenCV, the estimator); a Ctrl-C in
that window used to end in a ``KeyboardInterrupt`` traceback (measured: SIGINT 0.3 s after
the start). Here SIGINT means "exit 130, say so" while the modules load; Python's own
handler is back before ``main`` runs (rclpy's, installed by ``rclpy.init``, calls the one it
found).

``vio_node`` (like every ``adf-vio`` subcommand) also tells OpenCV's thread pool to let its
idle threads sleep (:data:`~adf_vio.threads.OPENCV_POOL_ENV`), before the node's modules
load OpenCV, which reads these variables once, when it loads. By default each worker spins
(pause instructions and ``sched_yield``) for about 2000 rounds after every parallel call: in
the node that was 6 s of CPU per minute of a bag at real time, outside the estimator's
thread, for no change in latency (docs/SPEED.md, 22 Dec). A value already in the environment
is kept.
"""

from __future__ import annotations

import os
import signal
import sys
from types import FrameType


def _interrupted(_signum: int, _frame: FrameType | None) -> None:
    # Exit at once: an exception raised here surfaces wherever the import is, and inside a C
    # extension's import (numpy's, a CI run) it came out as an ImportError with a traceback.
    # Nothing needs cleaning up yet: rclpy is not initialised before main runs.
    print('interrupted while starting', file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(130)


def _check_modules(names: tuple[str, ...]) -> bool:
    from adf_vio.ros.deps import missing_module_text, missing_modules

    missing = missing_modules(names)
    if missing:
        print(f'[ERROR] [adf_vio]: {missing_module_text(missing[0])}', file=sys.stderr, flush=True)
    return not missing


def vio_node() -> int:
    """``ros2 run adf_vio vio_node``: :func:`adf_vio.ros.node.main`."""
    signal.signal(signal.SIGINT, _interrupted)
    # every import after the handler: a SIGINT that Python's own handler turns into a
    # KeyboardInterrupt inside importlib's lock callbacks is ignored there, and the node ran on
    # (a fresh-clone dry run, SIGINT 0.05 s after the start)
    from adf_vio.threads import quiet_opencv_pool

    quiet_opencv_pool()  # before anything looks for OpenCV
    if not _check_modules(('numpy', 'cv2', 'yaml', 'scipy')):
        return 1
    from adf_vio.ros.node import main

    signal.signal(signal.SIGINT, signal.default_int_handler)
    return main()


def bag_replay() -> int:
    """``ros2 run adf_vio bag_replay``: :func:`adf_vio.ros.tools.replay.main`."""
    signal.signal(signal.SIGINT, _interrupted)
    if not _check_modules(('numpy', 'yaml', 'rosbags')):
        return 1
    from adf_vio.ros.tools.replay import main

    signal.signal(signal.SIGINT, signal.default_int_handler)
    return main()
