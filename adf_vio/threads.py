"""Thread settings of the process (light: the tracking worker process uses it too)."""

from __future__ import annotations

import logging
import os
from typing import Any

log = logging.getLogger(__name__)

#: OpenCV's thread pool settings (its parallel_impl.cpp): rounds of active wait of an idle
#: worker after each parallel call, and of the calling thread waiting for the workers; 0:
#: sleep on a condition at once. By default a worker spins (pause instructions and
#: ``sched_yield``) about 2000 rounds after every parallel call, CPU that the filter, the
#: equalising thread and the tracking process need on a small machine (docs/SPEED.md: 22 Dec,
#: OpenCV's idle threads sleep). OpenCV reads them once, when it loads.
OPENCV_POOL_ENV = {
    'OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER': '0',
    'OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN': '0',
}


def quiet_opencv_pool() -> None:
    """Set :data:`OPENCV_POOL_ENV` where the environment does not set it already.

    Effective only before the process first imports cv2: ``adf-vio`` (every subcommand) and
    the node's entry points call it first thing; a spawned tracking process inherits it.
    The results do not depend on it (the LK and CLAHE results do not depend on how the pool
    splits the work).
    """
    for name, value in OPENCV_POOL_ENV.items():
        os.environ.setdefault(name, value)


def limit_blas_threads(n: int) -> bool:
    """Limit the process's BLAS thread pools to ``n`` threads (threadpoolctl).

    Returns:
        False (with a debug log) when threadpoolctl is not installed.
    """
    try:
        from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]
    except ImportError:
        log.debug('threadpoolctl not installed: BLAS threads left as they are')
        return False
    threadpool_limits(limits=n, user_api='blas')
    return True


def apply_thread_options(options: Any) -> None:
    """Apply ``blas_threads`` and ``opencv_threads`` of :class:`~adf_vio.vio.options.Options`
    to the process (0: leave each as it is)."""
    if options.blas_threads > 0:
        limit_blas_threads(options.blas_threads)
    if options.opencv_threads > 0:
        import cv2

        cv2.setNumThreads(options.opencv_threads)
