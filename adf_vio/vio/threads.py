"""Thread limits of the numeric libraries (light: the tracking worker process uses it too)."""

from __future__ import annotations

import logging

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
