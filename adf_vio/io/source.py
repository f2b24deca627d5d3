"""Opening a dataset by its path: an EuRoC ASL folder, a ROS 2 bag or a ROS 1 ``.bag``.

The one place that knows every reader; :mod:`adf_vio.io.dataset` holds the interface they
share (so the readers import it, and it imports none of them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from adf_vio.errors import DataError
from adf_vio.io.asl import AslDataset, find_mav0
from adf_vio.io.bag import BagDataset
from adf_vio.io.dataset import (
    DEFAULT_GROUNDTRUTH_TOPIC,
    DEFAULT_IMU_TOPIC,
    DEFAULT_LEFT_TOPIC,
    DEFAULT_PAIR_TOLERANCE_NS,
    DEFAULT_RIGHT_TOPIC,
    Dataset,
)
from adf_vio.io.types import Calibration


def _describe_folder(path: Path) -> str:
    names = sorted(p.name + ('/' if p.is_dir() else '') for p in path.iterdir())
    return ', '.join(names[:8]) + (', ...' if len(names) > 8 else '')


def open_dataset(
    path: str | Path,
    *,
    imu_topic: str = DEFAULT_IMU_TOPIC,
    left_topic: str = DEFAULT_LEFT_TOPIC,
    right_topic: str = DEFAULT_RIGHT_TOPIC,
    groundtruth_topic: str = DEFAULT_GROUNDTRUTH_TOPIC,
    calibration: Calibration | str | Path | None = None,
    pair_tolerance_ns: int = DEFAULT_PAIR_TOLERANCE_NS,
    groundtruth: bool = True,
) -> Dataset:
    """Open an ASL folder, a ROS 2 bag folder (sqlite3 or mcap) or a ROS 1 ``.bag``.

    Args:
        path: The dataset: a folder holding ``mav0/`` (or ``mav0`` itself), a ROS 2 bag
            folder (with ``metadata.yaml``), or a ROS 1 ``.bag`` file.
        imu_topic: Bags: the sensor_msgs/Imu topic.
        left_topic: Bags: the cam0 sensor_msgs/Image topic.
        right_topic: Bags: the cam1 sensor_msgs/Image topic.
        groundtruth_topic: Bags: the optional nav_msgs/Odometry ground-truth topic.
        calibration: A :class:`Calibration` or a calibration YAML / sensor.yaml folder. When
            None: ASL reads its own sensor.yaml files; a bag looks for ``calibration.yaml``
            or sensor.yaml folders in the bag folder and next to it, else uses the packaged
            EuRoC calibration (with a warning).
        pair_tolerance_ns: Largest left/right stamp difference of a stereo pair [ns].
        groundtruth: Read the ground truth (False: ``groundtruth`` is None; the tracking
            process of ``adf-vio run --track-process`` needs none).

    Returns:
        The opened :class:`Dataset` (its index read and checked, no image decoded yet).

    Raises:
        DataError: The path is missing, empty or not a dataset, a bag is corrupt or lacks the
            topics, or a required file is missing or invalid.
    """
    kwargs: dict[str, Any] = {
        'imu_topic': imu_topic,
        'left_topic': left_topic,
        'right_topic': right_topic,
        'groundtruth_topic': groundtruth_topic,
        'calibration': calibration,
        'pair_tolerance_ns': pair_tolerance_ns,
    }
    dataset = _open(Path(path), groundtruth=groundtruth, **kwargs)
    dataset.open_args = ((str(path),), kwargs)  # what a second process opens it with
    return dataset


def _open(
    p: Path,
    *,
    imu_topic: str,
    left_topic: str,
    right_topic: str,
    groundtruth_topic: str,
    calibration: Calibration | str | Path | None,
    pair_tolerance_ns: int,
    groundtruth: bool,
) -> Dataset:
    if not p.exists():
        msg = f'{p}: no such file or folder'
        raise DataError(msg)
    if pair_tolerance_ns < 0:
        msg = f'{p}: pair_tolerance_ns must be >= 0, got {pair_tolerance_ns}'
        raise DataError(msg)
    topics = {'imu_topic': imu_topic, 'left_topic': left_topic, 'right_topic': right_topic}
    gt_topic = groundtruth_topic if groundtruth else None
    if p.is_file():
        if p.suffix in ('.db3', '.mcap') and (p.parent / 'metadata.yaml').is_file():
            p = p.parent
        elif p.suffix == '.bag':
            return BagDataset(
                p,
                **topics,
                groundtruth_topic=gt_topic,
                calibration=calibration,
                pair_tolerance_ns=pair_tolerance_ns,
            )
        else:
            msg = (
                f'{p}: not a dataset (expected an ASL folder, a ROS 2 bag folder or a ROS 1 '
                '.bag file)'
            )
            raise DataError(msg)
    if not any(p.iterdir()):
        msg = f'{p}: empty folder (expected an ASL folder with mav0/ or a ROS 2 bag)'
        raise DataError(msg)
    mav0 = find_mav0(p)
    if mav0 is not None:
        return AslDataset(
            mav0,
            calibration=calibration,
            pair_tolerance_ns=pair_tolerance_ns,
            groundtruth=groundtruth,
        )
    if (p / 'metadata.yaml').is_file():
        return BagDataset(
            p,
            **topics,
            groundtruth_topic=gt_topic,
            calibration=calibration,
            pair_tolerance_ns=pair_tolerance_ns,
        )
    if any(x.suffix in ('.db3', '.mcap') for x in p.iterdir()):
        msg = f'{p}: ROS 2 bag folder without metadata.yaml (truncated or incomplete recording)'
        raise DataError(msg)
    msg = (
        f'{p}: not an ASL folder (no mav0/) nor a ROS 2 bag (no metadata.yaml); '
        f'it holds: {_describe_folder(p)}'
    )
    raise DataError(msg)
