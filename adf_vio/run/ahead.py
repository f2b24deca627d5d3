"""Stereo frames checked and equalised ahead of the tracking, in a worker thread.

:meth:`adf_vio.vio.frontend.FrontEnd.prepare` is pure per frame (it checks and equalises the
images), so it can run ahead of :meth:`~adf_vio.vio.frontend.FrontEnd.process` in another
thread; CLAHE releases the GIL. The frames, and so the results, are the same
(``frontend.equalize_ahead``, docs/SPEED.md).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

from adf_vio.errors import DataError
from adf_vio.io.ahead import map_ahead
from adf_vio.io.dataset import reader_prepares
from adf_vio.io.types import StereoFrame
from adf_vio.vio.frontend import FrontEnd

__all__ = ['prepare_ahead', 'reader_stream']


def _ahead_depth(frontend: Any, depth: int | None) -> int:
    """How far :func:`prepare_ahead` prepares (0: not at all)."""
    equalizes = isinstance(frontend, FrontEnd) and (
        frontend.options.equalize != 'none' or frontend.options.shading_sigma_px > 0
    )
    if not equalizes:
        return 0
    return frontend.options.equalize_ahead if depth is None else depth


def reader_stream(frontend: Any, dataset: Any) -> tuple[Iterator[Any], bool]:
    """``dataset``'s stream, its frames prepared by ``frontend`` in the reader's own decoding
    thread where it has one (``Dataset.stream(prepare=...)``, :func:`~adf_vio.io.dataset.
    reader_prepares`: ASL folders and wrappers of them) and :func:`prepare_ahead` would
    prepare them; and whether they are (the caller then skips :func:`prepare_ahead`).
    Decoding and equalising in that one thread measured faster than one thread for each
    (docs/SPEED.md): the two threads beside the filter's slowed its prediction down. The
    frames, and so the results, are the same."""
    if _ahead_depth(frontend, None) > 0 and reader_prepares(dataset):
        return iter(dataset.stream(prepare=frontend.prepare)), True
    return iter(dataset.stream()), False


def prepare_ahead(frontend: Any, items: Iterable[Any], depth: int | None = None) -> Iterator[Any]:
    """``items`` with each stereo frame made a :class:`PreparedFrame` up to ``depth`` ahead.

    The frames are prepared (:meth:`FrontEnd.prepare`: checked and equalised) in one worker
    thread while the caller tracks the frames before them; IMU samples and anything else pass
    as they are, in order. A frame that ``prepare`` rejects passes unchanged (``process`` then
    raises its DataError in its turn), and an error of the source is raised after the items
    read before it. ``items`` pass unchanged, in the calling thread, with ``depth`` 0 (default:
    ``equalize_ahead``), without equalisation and shading removal, or for another kind of
    front end (e.g. the simulator's projections, which take no images).
    """
    depth = _ahead_depth(frontend, depth)
    if depth <= 0:
        yield from items
        return
    fe: FrontEnd = frontend

    def prepare(frame: StereoFrame) -> StereoFrame:
        try:
            return fe.prepare(frame)
        except DataError:
            return frame

    yield from map_ahead(
        prepare,
        items,
        depth,
        when=lambda item: isinstance(item, StereoFrame),
        max_buffer=64 * depth,
        name='adf_vio_equalize',
    )
