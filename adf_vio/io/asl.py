"""EuRoC ASL folders (``mav0/cam0``, ``cam1``, ``imu0``, ``state_groundtruth_estimate0``).

Reading (:class:`AslDataset`, usually through :func:`adf_vio.io.open_dataset`) parses the
CSV indexes when opened and decodes the PNG images lazily while streaming. Writing
(:class:`AslWriter`) streams IMU rows and stereo PNGs in EuRoC's own layout, with
sensor.yaml files, so that EuRoC tools and this reader read the result.
"""

from __future__ import annotations

import functools
import logging
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import TextIO

import cv2
import numpy as np
from numpy.typing import NDArray

from adf_vio.errors import DataError
from adf_vio.io.ahead import map_ahead
from adf_vio.io.calibration import load_calibration_dir, save_sensor_yamls
from adf_vio.io.dataset import (
    DEFAULT_PAIR_TOLERANCE_NS,
    Counts,
    Dataset,
    StampPairer,
    resolve_calibration,
)
from adf_vio.io.defects import DefectReport
from adf_vio.io.trajectory import read_euroc_state_csv, write_euroc_state_csv
from adf_vio.io.types import Calibration, ImuSample, Item, StereoFrame, Trajectory

_log = logging.getLogger(__name__)

_IMU_HEADER = (
    '#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],'
    'a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]'
)
_CAM_HEADER = '#timestamp [ns],filename'

#: Stereo frames whose PNGs are decoded ahead of the stream (in one worker thread).
PREFETCH_FRAMES = 3


def find_mav0(path: Path) -> Path | None:
    """The ``mav0`` folder of an ASL dataset given as ``mav0`` or its parent, else None."""
    if (path / 'mav0').is_dir():
        return path / 'mav0'
    if path.name == 'mav0' or ((path / 'cam0').is_dir() and (path / 'imu0').is_dir()):
        return path
    return None


def to_mono8(image: NDArray[np.generic], source: str = 'image') -> NDArray[np.uint8]:
    """Convert a decoded image to single-channel uint8.

    Args:
        image: Shape (H, W), (H, W, 3) BGR or (H, W, 4) BGRA; dtype uint8 or uint16 (16-bit
            images keep their high byte).
        source: Name for error messages.

    Returns:
        Shape (H, W), uint8, C-contiguous.

    Raises:
        ValueError: Unsupported shape or dtype.
    """
    img = np.asarray(image)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    if img.dtype != np.uint8:
        msg = f'{source}: unsupported image dtype {img.dtype}'
        raise ValueError(msg)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    elif img.ndim == 3 and img.shape[2] in (3, 4):
        code = cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        img = cv2.cvtColor(img, code)
    if img.ndim != 2:
        msg = f'{source}: unsupported image shape {img.shape}'
        raise ValueError(msg)
    return np.ascontiguousarray(img, dtype=np.uint8)


def _data_lines(path: Path) -> Iterator[tuple[int, str]]:
    if not path.is_file():
        msg = f'{path}: file not found'
        raise DataError(msg)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read ({err})'
        raise DataError(msg) from None
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith('#'):
            yield lineno, stripped


def _stamp_ok(
    stamp: int, last: int | None, where: str, defects: DefectReport
) -> bool:  # True when the stamp is strictly after the last kept one
    if last is None or stamp > last:
        return True
    kind = 'duplicate_stamp' if stamp == last else 'out_of_order_stamp'
    defects.add(kind, f'{where}: stamp {stamp} not after {last}; skipped')
    return False


def read_imu_csv(
    path: Path, defects: DefectReport
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Read ``imu0/data.csv``: ``t[ns], w xyz [rad/s], a xyz [m/s^2]``.

    Malformed or non-finite rows and non-increasing stamps are skipped and counted.

    Args:
        path: The CSV file.
        defects: Where skipped rows are counted.

    Returns:
        ``(stamps_ns, values)``: shapes (N,) int64 and (N, 6) float64 (gyro, accel).

    Raises:
        DataError: The file is missing or has no valid row.
    """
    stamps: list[int] = []
    values: list[list[float]] = []
    for lineno, line in _data_lines(path):
        fields = line.split(',')
        where = f'{path}:{lineno}'
        try:
            if len(fields) != 7:
                raise ValueError(f'{len(fields)} columns, expected 7')
            stamp = int(fields[0])
            vals = [float(f) for f in fields[1:]]
        except ValueError as err:
            defects.add('malformed_row', f'{where}: malformed row skipped ({err})')
            continue
        if not all(np.isfinite(vals)):
            defects.add('non_finite_imu', f'{where}: non-finite IMU value; row skipped')
            continue
        if _stamp_ok(stamp, stamps[-1] if stamps else None, where, defects):
            stamps.append(stamp)
            values.append(vals)
    if not stamps:
        msg = f'{path}: no valid IMU rows'
        raise DataError(msg)
    return np.array(stamps, dtype=np.int64), np.array(values, dtype=np.float64)


def read_camera_csv(folder: Path, defects: DefectReport) -> list[tuple[int, Path]]:
    """Read ``camN/data.csv`` (``t[ns], filename``) and check that the images exist.

    Malformed rows, non-increasing stamps and missing image files are skipped and counted.

    Args:
        folder: The ``camN`` folder (holding ``data.csv`` and ``data/``).
        defects: Where skipped rows are counted.

    Returns:
        ``(stamp_ns, image path)`` per valid row, stamps increasing.

    Raises:
        DataError: ``data.csv`` is missing or has no valid row.
    """
    csv = folder / 'data.csv'
    rows: list[tuple[int, Path]] = []
    any_valid = False
    for lineno, line in _data_lines(csv):
        fields = [f.strip() for f in line.split(',')]
        where = f'{csv}:{lineno}'
        try:
            if len(fields) != 2 or not fields[1]:
                raise ValueError(f'{len(fields)} columns, expected 2')
            stamp = int(fields[0])
        except ValueError as err:
            defects.add('malformed_row', f'{where}: malformed row skipped ({err})')
            continue
        any_valid = True
        if not _stamp_ok(stamp, rows[-1][0] if rows else None, where, defects):
            continue
        image = folder / 'data' / fields[1]
        if not image.is_file():
            defects.add('missing_image', f'{image}: image listed in {csv} is missing; skipped')
            continue
        rows.append((stamp, image))
    if not any_valid:
        msg = f'{csv}: no valid image rows'
        raise DataError(msg)
    return rows


class AslDataset(Dataset):
    """An EuRoC ASL folder, indexed when opened (see :func:`adf_vio.io.open_dataset`)."""

    prepares_frames = True  # in its PNG-decoding thread: stream(prepare=...)

    def __init__(
        self,
        mav0: Path,
        *,
        calibration: Calibration | str | Path | None = None,
        pair_tolerance_ns: int = DEFAULT_PAIR_TOLERANCE_NS,
        groundtruth: bool = True,
    ) -> None:
        """Index ``mav0``: parse the CSVs, check the image files, pair the frames.

        Args:
            mav0: The ``mav0`` folder.
            calibration: Overrides the sensor.yaml files when given.
            pair_tolerance_ns: Largest left/right stamp difference of a pair [ns].
            groundtruth: Read ``state_groundtruth_estimate0`` (False: none).

        Raises:
            DataError: A required CSV or sensor.yaml is missing or invalid, or no stereo pair
                remains.
        """
        name = mav0.parent.name if mav0.name == 'mav0' else mav0.name
        cal = (
            resolve_calibration(calibration, [], mav0)
            if calibration is not None
            else load_calibration_dir(mav0)
        )
        super().__init__(mav0, name or str(mav0), cal)
        self._imu_stamps, self._imu_values = read_imu_csv(mav0 / 'imu0' / 'data.csv', self.defects)
        left = read_camera_csv(mav0 / 'cam0', self.defects)
        right = read_camera_csv(mav0 / 'cam1', self.defects)
        pairer: StampPairer[Path] = StampPairer(
            pair_tolerance_ns, self.defects, f'{mav0}/cam0+cam1'
        )
        self._frames: list[tuple[int, Path, Path]] = []
        events = sorted([(s, 0, p) for s, p in left] + [(s, 1, p) for s, p in right])
        for stamp, side, image in events:
            self._frames.extend(pairer.push(side, stamp, image))
        pairer.finish()
        if not self._frames:
            msg = f'{mav0}: no stereo pairs (cam0 and cam1 stamps do not match)'
            raise DataError(msg)
        gt_csv = mav0 / 'state_groundtruth_estimate0' / 'data.csv'
        self._groundtruth = (
            read_euroc_state_csv(gt_csv, self.defects)
            if groundtruth and gt_csv.is_file()
            else None
        )
        self._opened()

    @property
    def counts(self) -> Counts:
        """Valid IMU rows and stereo pairs with both image files present."""
        return Counts(imu=len(self._imu_stamps), stereo=len(self._frames))

    @property
    def duration_s(self) -> float:
        """From the first to the last IMU or frame stamp [s]."""
        first = min(int(self._imu_stamps[0]), self._frames[0][0])
        last = max(int(self._imu_stamps[-1]), self._frames[-1][0])
        return (last - first) * 1e-9

    @property
    def groundtruth(self) -> Trajectory | None:
        """``state_groundtruth_estimate0/data.csv``, or None when absent."""
        return self._groundtruth

    @staticmethod
    def _decode(path: Path) -> NDArray[np.uint8] | str:
        """The mono8 image, or what is wrong with the file (no side effects: any thread)."""
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            return f'{path}: cannot decode image; frame skipped'
        try:
            return to_mono8(image, str(path))
        except ValueError as err:
            return f'{err}; frame skipped'

    def _decode_pair(self, left: Path, right: Path) -> tuple[NDArray[np.uint8] | str, ...]:
        return self._decode(left), self._decode(right)

    def _decode_ahead(
        self,
        entry: tuple[int, Path, Path],
        prepare: Callable[[StereoFrame], StereoFrame] | None = None,
    ) -> tuple[tuple[NDArray[np.uint8] | str, ...], StereoFrame | None]:
        """In the reading thread: the decoded pair, and ``prepare`` of it (None without one,
        when an image is bad, or when it raises DataError; :meth:`_frame` then checks the
        pair and counts its defects in the stream's thread, in order)."""
        stamp, left, right = entry
        pair = self._decode_pair(left, right)
        img_l, img_r = pair
        if prepare is None or isinstance(img_l, str) or isinstance(img_r, str):
            return pair, None
        if img_l.shape != img_r.shape:  # _frame skips and counts it
            return pair, None
        try:
            return pair, prepare(StereoFrame(stamp_ns=stamp, left=img_l, right=img_r))
        except DataError:
            return pair, None

    def _frame(
        self,
        stamp: int,
        left: Path,
        right: Path,
        decoded: tuple[NDArray[np.uint8] | str, ...] | None = None,
    ) -> StereoFrame | None:
        img_l, img_r = self._decode_pair(left, right) if decoded is None else decoded
        bad = [m for m in (img_l, img_r) if isinstance(m, str)]
        for message in bad:
            self.defects.add('unreadable_image', message)
        if bad or isinstance(img_l, str) or isinstance(img_r, str):
            return None
        if img_l.shape != img_r.shape:
            self.defects.add(
                'image_size_mismatch',
                f'{left}: size {img_l.shape} differs from {right} {img_r.shape}; frame skipped',
            )
            return None
        return StereoFrame(stamp_ns=stamp, left=img_l, right=img_r)

    def _items(self) -> Iterator[Item]:
        return self._prepared_items(None)

    def _prepared_items(
        self, prepare: Callable[[StereoFrame], StereoFrame] | None
    ) -> Iterator[Item]:
        stamps, values = self._imu_stamps, self._imu_values
        i, n = 0, len(stamps)
        # the PNGs of the next frames are decoded (and prepared, with prepare) in a thread
        # (OpenCV releases the GIL) while the caller works; the defects are counted here, in order
        decode = functools.partial(self._decode_ahead, prepare=prepare)
        decoded = map_ahead(decode, self._frames, PREFETCH_FRAMES, name='adf_vio_png')
        try:
            for (stamp, left, right), (pair, prepared) in zip(self._frames, decoded, strict=True):
                while i < n and stamps[i] <= stamp:
                    yield ImuSample(int(stamps[i]), values[i, :3].copy(), values[i, 3:].copy())
                    i += 1
                frame = self._frame(stamp, left, right, pair)
                if frame is not None:
                    yield frame if prepared is None else prepared
        finally:
            decoded.close()
        while i < n:
            yield ImuSample(int(stamps[i]), values[i, :3].copy(), values[i, 3:].copy())
            i += 1


class AslWriter:
    """Stream a sequence into an EuRoC ASL folder ``root/mav0`` (a context manager).

    Example::

        with AslWriter(out, calibration) as w:
            w.write_imu(sample)          # appends to imu0/data.csv
            w.write_stereo(frame)        # cam0/data/<ns>.png, cam1/data/<ns>.png + CSV rows
            w.write_groundtruth(traj)    # state_groundtruth_estimate0/data.csv

    Values are written losslessly (``repr`` floats, PNG), so reading back gives the same
    stream. The sensor.yaml files are written on open.
    """

    def __init__(
        self,
        root: str | Path,
        calibration: Calibration,
        *,
        overwrite: bool = False,
        png_compression: int = 1,
    ) -> None:
        """Prepare the writer (the folders are created by :meth:`open` / ``with``).

        Args:
            root: The dataset folder; ``root/mav0`` is created.
            calibration: Written as EuRoC sensor.yaml files.
            overwrite: Replace an existing ``root/mav0`` (otherwise that is an error).
            png_compression: cv2 PNG compression level 0-9 (1: fast, larger files).
        """
        self.root = Path(root)
        self.mav0 = self.root / 'mav0'
        self.calibration = calibration
        self.overwrite = overwrite
        self.png_params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]
        self._imu: TextIO | None = None
        self._cams: list[TextIO] = []
        self._last_imu: int | None = None
        self._last_frame: int | None = None
        self.imu_count = 0
        self.stereo_count = 0

    def open(self) -> None:
        """Create the folders, the CSV headers and the sensor.yaml files.

        Raises:
            DataError: ``root/mav0`` exists and ``overwrite`` is False, or it cannot be made.
        """
        if self.mav0.exists():
            if not self.overwrite:
                msg = f'{self.mav0}: already exists (pass overwrite=True to replace it)'
                raise DataError(msg)
            shutil.rmtree(self.mav0)
        try:
            for sub in ('cam0/data', 'cam1/data', 'imu0'):
                (self.mav0 / sub).mkdir(parents=True, exist_ok=True)
            save_sensor_yamls(self.mav0, self.calibration)
            (self.mav0 / 'body.yaml').write_text('%YAML:1.0\ncomment: adf_vio body (IMU)\n')
            self._imu = (self.mav0 / 'imu0' / 'data.csv').open('w', encoding='utf-8')
            self._imu.write(_IMU_HEADER + '\n')
            for cam in ('cam0', 'cam1'):
                f = (self.mav0 / cam / 'data.csv').open('w', encoding='utf-8')
                f.write(_CAM_HEADER + '\n')
                self._cams.append(f)
        except OSError as err:
            self.close()
            msg = f'{self.mav0}: cannot create ASL folder ({err})'
            raise DataError(msg) from None

    def _check_open(self) -> TextIO:
        if self._imu is None:
            msg = f'{self.mav0}: AslWriter is not open (use it as a context manager)'
            raise DataError(msg)
        return self._imu

    def write_imu(self, sample: ImuSample) -> None:
        """Append one IMU row (stamps must increase).

        Raises:
            DataError: The writer is closed or the stamp does not increase.
        """
        f = self._check_open()
        if self._last_imu is not None and sample.stamp_ns <= self._last_imu:
            msg = f'{self.mav0}/imu0: stamp {sample.stamp_ns} not after {self._last_imu}'
            raise DataError(msg)
        self._last_imu = sample.stamp_ns
        vals = [*np.asarray(sample.gyro, dtype=np.float64), *np.asarray(sample.accel)]
        f.write(f'{int(sample.stamp_ns)},' + ','.join(repr(float(v)) for v in vals) + '\n')
        self.imu_count += 1

    def write_stereo(self, frame: StereoFrame) -> None:
        """Write both images as ``<stamp>.png`` and append the cam0/cam1 CSV rows.

        Raises:
            DataError: The writer is closed, the stamp does not increase, or a PNG fails.
        """
        self._check_open()
        if self._last_frame is not None and frame.stamp_ns <= self._last_frame:
            msg = f'{self.mav0}/cam0: stamp {frame.stamp_ns} not after {self._last_frame}'
            raise DataError(msg)
        self._last_frame = frame.stamp_ns
        name = f'{int(frame.stamp_ns)}.png'
        images = (frame.left, frame.right)
        for cam, image, f in zip(('cam0', 'cam1'), images, self._cams, strict=True):
            path = self.mav0 / cam / 'data' / name
            if not cv2.imwrite(str(path), np.ascontiguousarray(image), self.png_params):
                msg = f'{path}: cv2.imwrite failed'
                raise DataError(msg)
            f.write(f'{int(frame.stamp_ns)},{name}\n')
        self.stereo_count += 1

    def write_groundtruth(self, trajectory: Trajectory) -> None:
        """Write ``state_groundtruth_estimate0/data.csv`` (EuRoC state layout)."""
        self._check_open()
        folder = self.mav0 / 'state_groundtruth_estimate0'
        write_euroc_state_csv(folder / 'data.csv', trajectory)
        (folder / 'sensor.yaml').write_text(
            '%YAML:1.0\nsensor_type: visual-inertial\ncomment: adf_vio ground truth\n'
        )

    def close(self) -> None:
        """Flush and close the CSV files."""
        for f in [self._imu, *self._cams]:
            if f is not None:
                f.close()
        self._imu = None
        self._cams = []

    def __enter__(self) -> AslWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
