"""Thread settings of the process (light: the tracking worker process uses it too)."""

from __future__ import annotations

import logging
from typing import Any

log = logging.getLogger(__name__)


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
