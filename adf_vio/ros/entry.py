"""The ``ros2 run`` entry points (``vio_node``, ``bag_replay``), quiet on an early Ctrl-C.

Importing the node takes about a second (rclpy, numpy, OpenCV, the estimator); a Ctrl-C in
that window used to end in a ``KeyboardInterrupt`` traceback (measured: SIGINT 0.3 s after
the start). Here SIGINT means "exit 130, say so" while the modules load; Python's own
handler is back before ``main`` runs (rclpy's, installed by ``rclpy.init``, calls the one it
found).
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


def vio_node() -> int:
    """``ros2 run adf_vio vio_node``: :func:`adf_vio.ros.node.main`."""
    signal.signal(signal.SIGINT, _interrupted)
    from adf_vio.ros.node import main

    signal.signal(signal.SIGINT, signal.default_int_handler)
    return main()


def bag_replay() -> int:
    """``ros2 run adf_vio bag_replay``: :func:`adf_vio.ros.replay.main`."""
    signal.signal(signal.SIGINT, _interrupted)
    from adf_vio.ros.replay import main

    signal.signal(signal.SIGINT, signal.default_int_handler)
    return main()
