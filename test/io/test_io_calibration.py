"""EuRoC sensor.yaml and the project's calibration YAML: parsing, round trips and errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adf_vio.errors import DataError
from adf_vio.io import (
    CameraCalibration,
    ImuCalibration,
    default_calibration,
    load_calibration,
    load_calibration_dir,
    load_calibration_yaml,
    load_sensor_yaml,
    save_calibration_yaml,
    save_sensor_yamls,
)

CAMERA_YAML = """%YAML:1.0
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
"""

IMU_YAML = """%YAML:1.0
sensor_type: imu
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
rate_hz: 200
gyroscope_noise_density: 1.6968e-04     # [ rad / s / sqrt(Hz) ]
gyroscope_random_walk: 1.9393e-05       # [ rad / s^2 / sqrt(Hz) ]
accelerometer_noise_density: 2.0000e-3  # [ m / s^2 / sqrt(Hz) ]
accelerometer_random_walk: 3.0000e-3    # [ m / s^3 / sqrt(Hz) ]
"""


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_a_euroc_camera_sensor_yaml_with_the_opencv_header_parses(tmp_path: Path) -> None:
    cam = load_sensor_yaml(write(tmp_path / 'sensor.yaml', CAMERA_YAML))
    assert isinstance(cam, CameraCalibration)
    assert (cam.width, cam.height) == (752, 480)
    np.testing.assert_array_equal(cam.intrinsics, [458.654, 457.296, 367.215, 248.375])
    assert cam.T_BS[1, 0] == 0.999557249008
    assert cam.K[0, 2] == 367.215


def test_a_euroc_imu_sensor_yaml_parses(tmp_path: Path) -> None:
    imu = load_sensor_yaml(write(tmp_path / 'sensor.yaml', IMU_YAML))
    assert isinstance(imu, ImuCalibration)
    assert imu.gyro_noise_density == 1.6968e-04
    assert imu.accel_noise_density == 2.0e-3
    assert imu.rate_hz == 200.0
    np.testing.assert_array_equal(imu.T_BS, np.eye(4))


@pytest.mark.parametrize(
    ('text', 'match'),
    [
        (
            IMU_YAML.replace('gyroscope_random_walk', 'gyro_rw'),
            'missing key.*gyroscope_random_walk',
        ),
        (IMU_YAML.replace('2.0000e-3', '0.0'), 'accelerometer_noise_density must be positive'),
        (IMU_YAML.replace('2.0000e-3', '-1e-3'), 'accelerometer_noise_density must be positive'),
        (IMU_YAML.replace('1.9393e-05', 'abc'), 'gyroscope_random_walk must be a number'),
        (CAMERA_YAML.replace('intrinsics:', 'intrinsic:'), 'missing key.*intrinsics'),
        (CAMERA_YAML.replace('[752, 480]', '[752]'), r'resolution must be \[width, height\]'),
        (CAMERA_YAML.replace('458.654, ', ''), 'intrinsics must be a list of 4'),
        (
            CAMERA_YAML.replace('0.0, 0.0, 0.0, 1.0]', '0.0, 0.0, 0.0]'),
            'T_BS must be a list of 16',
        ),
        (CAMERA_YAML.replace('0.0, 0.0, 0.0, 1.0]', '0.0, 0.0, 1.0, 1.0]'), 'last row'),
        (CAMERA_YAML.replace('0.999557249008', '0.5'), 'not a rotation matrix'),
        (CAMERA_YAML.replace('pinhole', 'omni'), 'not supported'),
        (CAMERA_YAML.replace('458.654', '-458.654'), 'focal lengths'),
        (CAMERA_YAML.replace('sensor_type: camera', 'sensor_type: lidar'), 'not supported'),
        ('%YAML:1.0\n[1, 2]\n', 'expected a YAML mapping'),
        ('%YAML:1.0\nkey: [unclosed\n', 'not valid YAML'),
    ],
)
def test_an_invalid_sensor_yaml_is_one_error_naming_the_file(
    tmp_path: Path, text: str, match: str
) -> None:
    path = write(tmp_path / 'imu0' / 'sensor.yaml', text)
    with pytest.raises(DataError, match=match) as info:
        load_sensor_yaml(path)
    assert str(path) in str(info.value)
    assert '\n' not in str(info.value)


def test_a_missing_sensor_yaml_is_an_error_naming_it(tmp_path: Path) -> None:
    write(tmp_path / 'mav0' / 'cam0' / 'sensor.yaml', CAMERA_YAML)
    write(tmp_path / 'mav0' / 'cam1' / 'sensor.yaml', CAMERA_YAML)
    with pytest.raises(DataError, match=r'imu0/sensor.yaml: file not found'):
        load_calibration_dir(tmp_path)


def test_an_imu_yaml_where_a_camera_is_expected_is_an_error(tmp_path: Path) -> None:
    write(tmp_path / 'cam0' / 'sensor.yaml', IMU_YAML)
    write(tmp_path / 'cam1' / 'sensor.yaml', CAMERA_YAML)
    write(tmp_path / 'imu0' / 'sensor.yaml', IMU_YAML)
    with pytest.raises(DataError, match=r'cam0/sensor\.yaml: expected a camera'):
        load_calibration_dir(tmp_path)


def test_the_project_calibration_yaml_round_trips_exactly(tmp_path: Path) -> None:
    cal = default_calibration()
    save_calibration_yaml(tmp_path / 'cal.yaml', cal)
    back = load_calibration_yaml(tmp_path / 'cal.yaml')
    for a, b in ((cal.cam0, back.cam0), (cal.cam1, back.cam1)):
        np.testing.assert_array_equal(a.intrinsics, b.intrinsics)
        np.testing.assert_array_equal(a.distortion, b.distortion)
        np.testing.assert_array_equal(a.T_BS, b.T_BS)
        assert (a.width, a.height, a.rate_hz) == (b.width, b.height, b.rate_hz)
    for name in ('gyro_noise_density', 'gyro_random_walk', 'accel_noise_density', 'rate_hz'):
        assert getattr(back.imu, name) == getattr(cal.imu, name)
    np.testing.assert_array_equal(back.imu.T_BS, cal.imu.T_BS)
    assert load_calibration(tmp_path / 'cal.yaml').imu.accel_random_walk == 3e-3


def test_sensor_yamls_written_for_a_calibration_read_back_the_same(tmp_path: Path) -> None:
    cal = default_calibration()
    save_sensor_yamls(tmp_path / 'mav0', cal)
    assert (tmp_path / 'mav0' / 'cam0' / 'sensor.yaml').read_text().startswith('%YAML:1.0')
    back = load_calibration(tmp_path)
    np.testing.assert_array_equal(back.cam1.T_BS, cal.cam1.T_BS)
    np.testing.assert_array_equal(back.cam0.distortion, cal.cam0.distortion)
    assert back.imu.gyro_random_walk == cal.imu.gyro_random_walk


def test_the_packaged_default_is_the_euroc_vi_sensor() -> None:
    cal = default_calibration()
    np.testing.assert_array_equal(cal.cam0.intrinsics, [458.654, 457.296, 367.215, 248.375])
    assert cal.imu.gyro_noise_density == 1.6968e-04
    baseline = np.linalg.norm(cal.cam0.T_BS[:3, 3] - cal.cam1.T_BS[:3, 3])
    assert baseline == pytest.approx(0.110, abs=0.002)


@pytest.mark.parametrize(
    ('edit', 'match'),
    [
        (lambda d: d.pop('imu'), 'missing key.*imu'),
        (lambda d: d['cam1'].pop('distortion'), 'cam1 is missing key.*distortion'),
        (lambda d: d['imu'].update(gyro_noise_density=0), 'gyro_noise_density must be positive'),
        (lambda d: d['cam0'].update(width=-3), 'width must be positive'),
        (lambda d: d['cam0'].update(height=1.5), 'height must be a positive integer'),
        (lambda d: d.update(cam0=[1, 2]), 'cam0 must be a mapping'),
    ],
)
def test_an_invalid_project_calibration_yaml_is_one_error(tmp_path: Path, edit, match) -> None:
    import yaml

    from adf_vio.io.calibration import calibration_to_dict

    data = calibration_to_dict(default_calibration())
    edit(data)
    path = write(tmp_path / 'cal.yaml', yaml.safe_dump(data))
    with pytest.raises(DataError, match=match):
        load_calibration_yaml(path)


def test_a_missing_calibration_path_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(DataError, match='calibration file or folder not found'):
        load_calibration(tmp_path / 'nope.yaml')
