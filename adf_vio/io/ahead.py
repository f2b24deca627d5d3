"""Work ahead of the caller in one thread: the read-ahead of the readers and the front end.

:func:`map_ahead` runs a function over the next items of a stream in one worker thread while
the caller works on the items before them (PNG decoding, image equalisation: OpenCV releases
the GIL), and yields the results in the stream's order.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Generator, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

__all__ = ['map_ahead']


def map_ahead(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    depth: int,
    *,
    when: Callable[[Any], bool] | None = None,
    max_buffer: int | None = None,
    name: str = 'adf_vio_ahead',
) -> Generator[Any, None, None]:
    """``fn(item)`` of each item (``when(item)``; others pass as they are), in order.

    Up to ``depth`` items are mapped ahead in one worker thread. An error of ``fn`` is raised
    at its item's turn; an error of the source (iterating ``items``) after the items read
    before it. When the caller stops early, what is still queued is cancelled and the thread
    joined.

    Args:
        fn: The function, run in the worker thread.
        items: The stream.
        depth: Items mapped ahead at most (>= 1).
        when: Which items to map (default: all).
        max_buffer: Items (mapped or passed) read ahead at most (default: no more than the
            mapped ones need).
        name: The worker thread's name.
    """
    source = iter(items)
    pool = ThreadPoolExecutor(1, thread_name_prefix=name)
    buffer: deque[Any] = deque()
    n_ahead = 0
    ended = False
    error: Exception | None = None
    try:
        while True:
            while (
                not ended and n_ahead < depth and (max_buffer is None or len(buffer) < max_buffer)
            ):
                try:
                    item = next(source)
                except StopIteration:
                    ended = True
                    break
                except Exception as exc:  # the source failed: after the items before it
                    ended, error = True, exc
                    break
                if when is None or when(item):
                    buffer.append(pool.submit(fn, item))
                    n_ahead += 1
                else:
                    buffer.append(_Passed(item))
            if not buffer:
                break
            entry = buffer.popleft()
            if isinstance(entry, _Passed):
                yield entry.item
                continue
            n_ahead -= 1
            yield entry.result()
        if error is not None:
            raise error
    finally:
        for entry in buffer:
            if isinstance(entry, Future):
                entry.cancel()
        pool.shutdown(wait=True)


class _Passed:
    """An item passed through unchanged (a wrapper, so that any item may be a Future)."""

    __slots__ = ('item',)

    def __init__(self, item: Any) -> None:
        self.item = item
