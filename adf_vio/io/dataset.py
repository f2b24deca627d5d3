"""The merged, time-ordered stream of IMU samples and stereo frames, from any source.

:func:`adf_vio.io.source.open_dataset` accepts an EuRoC ASL folder (the folder holding
``mav0/``, or ``mav0`` itself), a ROS 2 bag folder (sqlite3 or mcap storage) or a ROS 1
``.bag`` file and returns a :class:`Dataset` (defined here; the ASL and bag readers
implement it, so this module imports neither). Its :meth:`Dataset.stream` yields
:class:`~adf_vio.io.types.ImuSample` and :class:`~adf_vio.io.types.StereoFrame` in stamp
order (at equal stamps the IMU sample comes first, so the IMU data up to a frame is always
available when the frame arrives).

Partial defects (missing images, malformed rows, unpaired frames, duplicate or out-of-order
stamps, undecodable messages) are skipped, counted in :attr:`Dataset.defects` and logged as
warnings; a summary is logged when a stream ends.
"""

from __future__ import annotations

import copy
import logging
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from adf_vio.errors import DataError
from adf_vio.io.calibration import (
    default_calibration,
    default_calibration_path,
    load_calibration,
    load_calibration_dir,
)
from adf_vio.io.defects import DefectReport
from adf_vio.io.types import Calibration, Item, StereoFrame, Trajectory

_log = logging.getLogger(__name__)

#: Default stereo pairing tolerance [ns]: 5 ms, a tenth of EuRoC's 20 Hz frame period.
DEFAULT_PAIR_TOLERANCE_NS = 5_000_000

DEFAULT_IMU_TOPIC = '/imu0'
DEFAULT_LEFT_TOPIC = '/cam0/image_raw'
DEFAULT_RIGHT_TOPIC = '/cam1/image_raw'
DEFAULT_GROUNDTRUTH_TOPIC = '/groundtruth'

T = TypeVar('T')


@dataclass(frozen=True)
class Counts:
    """How many items a dataset holds, known without decoding it (for progress bars).

    Attributes:
        imu: Number of IMU samples (ASL: valid rows; bags: messages on the IMU topic).
        stereo: Number of stereo frames (ASL: pairs with both image files present; bags: the
            smaller message count of the two image topics, an upper bound before pairing).
    """

    imu: int
    stereo: int

    @property
    def total(self) -> int:
        """IMU samples plus stereo frames."""
        return self.imu + self.stereo


class StampPairer(Generic[T]):
    """Pairs left and right items by stamp within a tolerance, in one pass.

    Feed each camera's items in increasing stamp order (interleaved in any way); a left and a
    right item whose stamps differ by at most ``tolerance_ns`` are paired. An item that can no
    longer be paired (the other camera is already past it) is reported as unpaired.
    """

    def __init__(self, tolerance_ns: int, defects: DefectReport, source: str) -> None:
        """Create a pairer.

        Args:
            tolerance_ns: Largest stamp difference of a pair [ns].
            defects: Where unpaired frames are counted (kind ``'unpaired_frame'``).
            source: Name used in defect messages (file or topic).
        """
        self.tolerance_ns = int(tolerance_ns)
        self.defects = defects
        self.source = source
        self._left: deque[tuple[int, T]] = deque()
        self._right: deque[tuple[int, T]] = deque()

    def push(self, side: int, stamp_ns: int, item: T) -> list[tuple[int, T, T]]:
        """Add a left (``side=0``) or right (``side=1``) item; return the pairs it completes.

        Returns:
            ``(left stamp, left item, right item)`` for every completed pair.
        """
        (self._left if side == 0 else self._right).append((stamp_ns, item))
        out: list[tuple[int, T, T]] = []
        while self._left and self._right:
            (tl, left), (tr, right) = self._left[0], self._right[0]
            if abs(tl - tr) <= self.tolerance_ns:
                out.append((tl, left, right))
                self._left.popleft()
                self._right.popleft()
            elif tl < tr:
                self._unpaired('cam0', self._left.popleft()[0])
            else:
                self._unpaired('cam1', self._right.popleft()[0])
        return out

    def finish(self) -> None:
        """Report the items left without a partner at the end."""
        while self._left:
            self._unpaired('cam0', self._left.popleft()[0])
        while self._right:
            self._unpaired('cam1', self._right.popleft()[0])

    def _unpaired(self, cam: str, stamp_ns: int) -> None:
        self.defects.add(
            'unpaired_frame',
            f'{self.source}: {cam} frame at {stamp_ns} ns has no partner within '
            f'{self.tolerance_ns} ns; skipped',
        )


class Dataset(ABC):
    """A stereo-inertial sequence: calibration, ground truth and the merged stream.

    Attributes:
        path: The dataset path as given to :func:`~adf_vio.io.source.open_dataset`.
        name: A short name (the folder or bag name without ``mav0``).
        calibration: Stereo + IMU calibration.
        defects: Defects found so far (at open, plus those of the latest :meth:`stream`).
        open_args: The arguments ``open_dataset`` opened it with, or None.
    """

    #: Whether :meth:`stream` takes ``prepare``: the reader decodes its images ahead in a
    #: thread of its own (ASL folders) and can prepare each frame there.
    prepares_frames = False

    def __init__(self, path: Path, name: str, calibration: Calibration) -> None:
        self.path = path
        self.name = name
        self.calibration = calibration
        self.defects = DefectReport(str(path))
        self._open_defects: DefectReport | None = None
        self.open_args: tuple[tuple[Any, ...], dict[str, Any]] | None = None

    @property
    @abstractmethod
    def counts(self) -> Counts:
        """Numbers of IMU samples and stereo frames (see :class:`Counts`)."""

    @property
    @abstractmethod
    def duration_s(self) -> float:
        """Time from the first to the last sensor stamp [s]."""

    @property
    @abstractmethod
    def groundtruth(self) -> Trajectory | None:
        """Ground-truth body poses in the world frame, or None when the dataset has none."""

    @abstractmethod
    def _items(self) -> Iterator[Item]:
        """The stream itself (subclasses); add defects to ``self.defects``."""

    def _prepared_items(self, prepare: Callable[[StereoFrame], StereoFrame]) -> Iterator[Item]:
        """:meth:`_items` with ``prepare`` applied in the reader's decoding thread (readers
        with :attr:`prepares_frames` override it)."""
        msg = f'{type(self).__name__} has no decoding thread to prepare its frames in'
        raise TypeError(msg)

    def _opened(self) -> None:
        """Subclasses call this at the end of ``__init__``: defects so far belong to open."""
        self._open_defects = copy.deepcopy(self.defects)

    @property
    def open_defects(self) -> DefectReport | None:
        """A copy of the defects counted while opening (None if the reader never said)."""
        return None if self._open_defects is None else copy.deepcopy(self._open_defects)

    def use_open_defects(self, report: DefectReport) -> None:
        """Take ``report`` as the open-time defects (a second process's copy of a dataset
        opened elsewhere, e.g. without its ground truth: the report stays the first one's)."""
        self._open_defects = copy.deepcopy(report)
        self.defects = copy.deepcopy(report)

    def stream(
        self, prepare: Callable[[StereoFrame], StereoFrame] | None = None
    ) -> Iterator[Item]:
        """Yield IMU samples and stereo frames in stamp order (IMU first at equal stamps).

        Defects met on the way are skipped, counted in :attr:`defects` (which restarts from the
        open-time defects on each call) and summarised in the log at the end.

        Args:
            prepare: Only for a reader with :attr:`prepares_frames`: applied to each decoded
                stereo frame in the reader's decoding thread, and its result yielded instead
                (:meth:`~adf_vio.vio.frontend.FrontEnd.prepare`: one thread then decodes and
                equalises, which measured faster than one thread for each in one process). A
                :class:`~adf_vio.errors.DataError` of it yields the frame as decoded.

        Yields:
            :class:`ImuSample` and :class:`StereoFrame` items, stamps non-decreasing.

        Raises:
            DataError: The source becomes unreadable (e.g. a truncated bag).
            TypeError: ``prepare`` given to a reader without :attr:`prepares_frames`.
        """
        if self._open_defects is not None:
            self.defects = copy.deepcopy(self._open_defects)
        last = None
        items = self._items() if prepare is None else self._prepared_items(prepare)
        for item in items:
            if last is not None and item.stamp_ns < last:  # pragma: no cover - invariant
                msg = f'{self.path}: internal error, stream not in time order'
                raise DataError(msg)
            last = item.stamp_ns
            yield item
        self.defects.log_summary()

    def __repr__(self) -> str:
        c = self.counts
        return (
            f'{type(self).__name__}({str(self.path)!r}, imu={c.imu}, stereo={c.stereo}, '
            f'duration_s={self.duration_s:.3f})'
        )


def reader_prepares(dataset: Any) -> bool:
    """Whether ``dataset.stream(prepare=...)`` prepares the frames in a decoding thread of the
    reader's (:attr:`Dataset.prepares_frames`). Only a class that declares the flag counts:
    a wrapper that forwards its attributes to a reader gets the reader's flag, but its own
    ``stream()`` would not take ``prepare``."""
    declared = any('prepares_frames' in vars(c) for c in type(dataset).__mro__)
    return declared and bool(dataset.prepares_frames)


class ForwardingDataset:
    """A base for a dataset wrapper: the wrapped dataset's attributes, its ``prepare``.

    Subclasses change :meth:`stream` (through :meth:`_inner_stream`) and the attributes that
    it changes (e.g. ``duration_s``); everything else is the wrapped dataset's, except
    ``open_args``: a second tracking process reopens a dataset from them
    (``--track-process``), which would lose what the wrapper changes, so a wrapped dataset
    is tracked in the calling process.

    Args:
        dataset: An opened dataset, or another wrapper.
    """

    open_args = None

    def __init__(self, dataset: Any) -> None:
        self._dataset = dataset

    def __getattr__(self, name: str) -> Any:
        if name == '_dataset' or name.startswith('__'):  # copy and pickle look these up first
            raise AttributeError(name)
        return getattr(self._dataset, name)

    @property
    def prepares_frames(self) -> bool:
        """Whether :meth:`stream` takes ``prepare``: the wrapped reader's."""
        return reader_prepares(self._dataset)

    def _inner_stream(self, prepare: Callable[[StereoFrame], StereoFrame] | None) -> Iterator[Any]:
        if prepare is None:
            return iter(self._dataset.stream())
        return iter(self._dataset.stream(prepare=prepare))

    def stream(self, prepare: Callable[[StereoFrame], StereoFrame] | None = None) -> Iterator[Any]:
        """The wrapped dataset's stream (see :meth:`Dataset.stream`)."""
        return self._inner_stream(prepare)


def _has_sensor_yamls(folder: Path) -> bool:
    return all((folder / s / 'sensor.yaml').is_file() for s in ('cam0', 'cam1', 'imu0'))


def resolve_calibration(
    calibration: Calibration | str | Path | None, candidates: list[Path], source: Path
) -> Calibration:
    """Choose a dataset's calibration: given, found next to it, or the packaged EuRoC one.

    Args:
        calibration: A :class:`Calibration`, a path to a calibration YAML or sensor.yaml
            folder, or None to search ``candidates``.
        candidates: Calibration YAML files, or folders to search for ``calibration.yaml``
            or ``cam0/``, ``cam1/``, ``imu0/`` sensor.yaml files (also under ``mav0/``); the
            first that exists is used.
        source: The dataset path (for the log message).

    Returns:
        The calibration.

    Raises:
        DataError: A given or found calibration file is invalid.
    """
    if isinstance(calibration, Calibration):
        return calibration
    if calibration is not None:
        return load_calibration(calibration)
    for folder in candidates:
        if folder.is_file():
            _log.info('%s: calibration from %s', source, folder)
            return load_calibration(folder)
        if (folder / 'calibration.yaml').is_file():
            _log.info('%s: calibration from %s', source, folder / 'calibration.yaml')
            return load_calibration(folder / 'calibration.yaml')
        for cand in (folder, folder / 'mav0'):
            if _has_sensor_yamls(cand):
                _log.info('%s: calibration from the sensor.yaml files in %s', source, cand)
                return load_calibration_dir(cand)
    _log.warning(
        '%s: no calibration given or found next to it; using the packaged EuRoC calibration %s',
        source,
        default_calibration_path(),
    )
    return default_calibration()
