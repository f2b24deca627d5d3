"""Datasets in and trajectories out: EuRoC ASL, bags, calibration YAML, TUM, the merged stream.

Public API (no rclpy)::

    ds = open_dataset(path)          # ASL folder, ROS 2 bag (sqlite3/mcap) or ROS 1 .bag
    ds.calibration, ds.groundtruth, ds.counts, ds.duration_s, ds.defects
    for item in ds.stream(): ...     # ImuSample | StereoFrame in stamp order

    with AslWriter(root, calibration) as w: w.write_imu(s); w.write_stereo(f)
    with BagWriter(path, storage='mcap', calibration=cal) as w: ...
"""

from adf_vio.io.asl import AslDataset, AslWriter
from adf_vio.io.bag import (
    BagDataset,
    BagWriter,
    image_msg_to_mono8,
    imu_msg_to_sample,
    odometry_msgs_to_trajectory,
)
from adf_vio.io.calibration import (
    default_calibration,
    default_calibration_path,
    load_calibration,
    load_calibration_dir,
    load_calibration_yaml,
    load_sensor_yaml,
    save_calibration_yaml,
    save_sensor_yamls,
)
from adf_vio.io.dataset import (
    DEFAULT_GROUNDTRUTH_TOPIC,
    DEFAULT_IMU_TOPIC,
    DEFAULT_LEFT_TOPIC,
    DEFAULT_PAIR_TOLERANCE_NS,
    DEFAULT_RIGHT_TOPIC,
    Counts,
    Dataset,
    StampPairer,
)
from adf_vio.io.defects import DefectReport
from adf_vio.io.source import open_dataset
from adf_vio.io.trajectory import (
    read_euroc_state_csv,
    read_trajectory,
    read_tum,
    write_euroc_state_csv,
    write_tum,
)
from adf_vio.io.types import (
    Calibration,
    CameraCalibration,
    ImuCalibration,
    ImuSample,
    StereoFrame,
    Trajectory,
)

__all__ = [
    'DEFAULT_GROUNDTRUTH_TOPIC',
    'DEFAULT_IMU_TOPIC',
    'DEFAULT_LEFT_TOPIC',
    'DEFAULT_PAIR_TOLERANCE_NS',
    'DEFAULT_RIGHT_TOPIC',
    'AslDataset',
    'AslWriter',
    'BagDataset',
    'BagWriter',
    'Calibration',
    'CameraCalibration',
    'Counts',
    'Dataset',
    'DefectReport',
    'ImuCalibration',
    'ImuSample',
    'StampPairer',
    'StereoFrame',
    'Trajectory',
    'default_calibration',
    'default_calibration_path',
    'image_msg_to_mono8',
    'imu_msg_to_sample',
    'load_calibration',
    'load_calibration_dir',
    'load_calibration_yaml',
    'load_sensor_yaml',
    'odometry_msgs_to_trajectory',
    'open_dataset',
    'read_euroc_state_csv',
    'read_trajectory',
    'read_tum',
    'save_calibration_yaml',
    'save_sensor_yamls',
    'write_euroc_state_csv',
    'write_tum',
]
