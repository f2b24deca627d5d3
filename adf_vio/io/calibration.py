"""Calibration files: EuRoC ``sensor.yaml`` (cameras and IMU) and the project's own YAML.

EuRoC ``sensor.yaml`` files start with OpenCV's ``%YAML:1.0`` directive, which is not valid
YAML 1.1; the directive line is dropped before parsing. The project's own calibration YAML
holds the two cameras and the IMU in one file (see ``adf_vio/data/euroc_calibration.yaml``)::

    cam0: {width, height, intrinsics: [fu, fv, cu, cv], distortion: [k1, k2, p1, p2],
           T_BS: 4x4 nested list, rate_hz}
    cam1: {...}
    imu: {gyro_noise_density, gyro_random_walk, accel_noise_density, accel_random_walk,
          rate_hz, T_BS}
"""

from __future__ import annotations

import logging
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from adf_vio.errors import DataError
from adf_vio.io.types import Calibration, CameraCalibration, FloatArray, ImuCalibration

_log = logging.getLogger(__name__)

_IMU_KEYS = {
    'gyroscope_noise_density': 'gyro_noise_density',
    'gyroscope_random_walk': 'gyro_random_walk',
    'accelerometer_noise_density': 'accel_noise_density',
    'accelerometer_random_walk': 'accel_random_walk',
}
_CAMERA_KEYS = ('T_BS', 'resolution', 'intrinsics', 'distortion_coefficients')
_OWN_CAMERA_KEYS = ('width', 'height', 'intrinsics', 'distortion', 'T_BS')
_OWN_IMU_KEYS = tuple(_IMU_KEYS.values())


def _read_yaml(path: Path) -> dict[str, Any]:
    """Parse a YAML file (dropping OpenCV ``%YAML:1.0`` directives) into a mapping."""
    try:
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        msg = f'{path}: file not found'
        raise DataError(msg) from None
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read ({err})'
        raise DataError(msg) from None
    lines = [ln for ln in text.splitlines() if not ln.lstrip().startswith('%YAML')]
    try:
        data = yaml.safe_load('\n'.join(lines))
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        msg = f'{path}: not valid YAML ({first})'
        raise DataError(msg) from None
    if not isinstance(data, dict):
        msg = f'{path}: expected a YAML mapping, got {type(data).__name__}'
        raise DataError(msg)
    return data


def _require(data: dict[str, Any], keys: tuple[str, ...], path: Path, what: str) -> None:
    missing = [k for k in keys if k not in data]
    if missing:
        msg = f'{path}: {what} is missing key(s) {", ".join(missing)}'
        raise DataError(msg)


def _vector(value: Any, n: int, path: Path, key: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        msg = f'{path}: {key} must be a list of {n} numbers, got {value!r}'
        raise DataError(msg) from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        msg = f'{path}: {key} must be a list of {n} finite numbers, got {value!r}'
        raise DataError(msg)
    return arr


def _transform(value: Any, path: Path, key: str = 'T_BS') -> FloatArray:
    """A 4x4 transform from ``{rows, cols, data}`` (EuRoC) or a nested/flat list of 16."""
    data = value.get('data') if isinstance(value, dict) else value
    T = _vector(data, 16, path, key).reshape(4, 4)
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        msg = f'{path}: {key} last row must be [0, 0, 0, 1], got {T[3].tolist()}'
        raise DataError(msg)
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0.0:
        msg = f'{path}: {key} rotation block is not a rotation matrix'
        raise DataError(msg)
    return T


def _positive(value: Any, path: Path, key: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        msg = f'{path}: {key} must be a number, got {value!r}'
        raise DataError(msg) from None
    if not np.isfinite(x) or x <= 0.0:
        msg = f'{path}: {key} must be positive, got {value!r}'
        raise DataError(msg)
    return x


def _positive_int(value: Any, path: Path, key: str) -> int:
    x = _positive(value, path, key)
    if x != int(x):
        msg = f'{path}: {key} must be a positive integer, got {value!r}'
        raise DataError(msg)
    return int(x)


def _camera(
    data: dict[str, Any], path: Path, *, width: Any, height: Any, distortion: Any
) -> CameraCalibration:
    intrinsics = _vector(data['intrinsics'], 4, path, 'intrinsics')
    if np.any(intrinsics[:2] <= 0.0):
        msg = f'{path}: intrinsics focal lengths fu, fv must be positive, got {intrinsics[:2]}'
        raise DataError(msg)
    return CameraCalibration(
        width=_positive_int(width, path, 'width'),
        height=_positive_int(height, path, 'height'),
        intrinsics=intrinsics,
        distortion=_vector(distortion, 4, path, 'distortion'),
        T_BS=_transform(data['T_BS'], path),
        rate_hz=_positive(data.get('rate_hz', 20.0), path, 'rate_hz'),
    )


def _imu(data: dict[str, Any], path: Path, names: dict[str, str]) -> ImuCalibration:
    values = {field: _positive(data[key], path, key) for key, field in names.items()}
    T_BS = _transform(data['T_BS'], path) if 'T_BS' in data else np.eye(4)
    return ImuCalibration(
        gyro_noise_density=values['gyro_noise_density'],
        gyro_random_walk=values['gyro_random_walk'],
        accel_noise_density=values['accel_noise_density'],
        accel_random_walk=values['accel_random_walk'],
        rate_hz=_positive(data.get('rate_hz', 200.0), path, 'rate_hz'),
        T_BS=T_BS,
    )


def load_sensor_yaml(path: str | Path) -> CameraCalibration | ImuCalibration:
    """Load one EuRoC ``sensor.yaml`` (camera or IMU, by its ``sensor_type``).

    Args:
        path: The ``cam0/sensor.yaml``, ``cam1/sensor.yaml`` or ``imu0/sensor.yaml`` file.

    Returns:
        A :class:`CameraCalibration` (pinhole, radial-tangential) or an
        :class:`ImuCalibration` (continuous-time noise densities and random walks).

    Raises:
        DataError: The file is missing, not YAML, lacks a key, has a non-positive noise value,
            or is a sensor type or camera/distortion model that is not supported.
    """
    path = Path(path)
    data = _read_yaml(path)
    sensor_type = data.get('sensor_type')
    if sensor_type is None:
        sensor_type = 'imu' if 'gyroscope_noise_density' in data else 'camera'
    if sensor_type == 'imu':
        _require(data, tuple(_IMU_KEYS), path, 'IMU sensor.yaml')
        return _imu(data, path, _IMU_KEYS)
    if sensor_type != 'camera':
        msg = f'{path}: sensor_type {sensor_type!r} is not supported (expected camera or imu)'
        raise DataError(msg)
    _require(data, _CAMERA_KEYS, path, 'camera sensor.yaml')
    model = data.get('camera_model', 'pinhole')
    dist_model = data.get('distortion_model', 'radial-tangential')
    if model != 'pinhole' or dist_model not in ('radial-tangential', 'radtan'):
        msg = (
            f'{path}: camera_model {model!r} / distortion_model {dist_model!r} not supported '
            '(expected pinhole / radial-tangential)'
        )
        raise DataError(msg)
    resolution = data['resolution']
    if not isinstance(resolution, list) or len(resolution) != 2:
        msg = f'{path}: resolution must be [width, height], got {resolution!r}'
        raise DataError(msg)
    return _camera(
        data,
        path,
        width=resolution[0],
        height=resolution[1],
        distortion=data['distortion_coefficients'],
    )


def load_calibration_dir(mav0: str | Path) -> Calibration:
    """Load the stereo + IMU calibration from an ASL ``mav0`` folder's sensor.yaml files.

    Args:
        mav0: The ``mav0`` folder (holding ``cam0/``, ``cam1/``, ``imu0/``), or a folder
            holding ``mav0/``, or any folder with ``cam0/sensor.yaml``, ``cam1/sensor.yaml``
            and ``imu0/sensor.yaml``.

    Returns:
        The :class:`Calibration`.

    Raises:
        DataError: A sensor.yaml is missing or invalid.
    """
    root = Path(mav0)
    if (root / 'mav0').is_dir():
        root = root / 'mav0'
    cams = []
    for name in ('cam0', 'cam1'):
        cam = load_sensor_yaml(root / name / 'sensor.yaml')
        if not isinstance(cam, CameraCalibration):
            msg = f'{root / name / "sensor.yaml"}: expected a camera sensor.yaml'
            raise DataError(msg)
        cams.append(cam)
    imu = load_sensor_yaml(root / 'imu0' / 'sensor.yaml')
    if not isinstance(imu, ImuCalibration):
        msg = f'{root / "imu0" / "sensor.yaml"}: expected an IMU sensor.yaml'
        raise DataError(msg)
    return Calibration(cam0=cams[0], cam1=cams[1], imu=imu)


def load_calibration_yaml(path: str | Path) -> Calibration:
    """Load the project's own calibration YAML (``cam0``, ``cam1``, ``imu`` sections).

    Args:
        path: The YAML file (see the module docstring for the layout).

    Returns:
        The :class:`Calibration`.

    Raises:
        DataError: The file is missing, lacks a section or key, or has invalid values.
    """
    path = Path(path)
    data = _read_yaml(path)
    _require(data, ('cam0', 'cam1', 'imu'), path, 'calibration')
    cams = []
    for name in ('cam0', 'cam1'):
        section = data[name]
        if not isinstance(section, dict):
            msg = f'{path}: {name} must be a mapping'
            raise DataError(msg)
        _require(section, _OWN_CAMERA_KEYS, path, name)
        cams.append(
            _camera(
                section,
                path,
                width=section['width'],
                height=section['height'],
                distortion=section['distortion'],
            )
        )
    imu = data['imu']
    if not isinstance(imu, dict):
        msg = f'{path}: imu must be a mapping'
        raise DataError(msg)
    _require(imu, _OWN_IMU_KEYS, path, 'imu')
    return Calibration(
        cam0=cams[0], cam1=cams[1], imu=_imu(imu, path, {k: k for k in _OWN_IMU_KEYS})
    )


def calibration_to_dict(calibration: Calibration) -> dict[str, Any]:
    """The project's calibration YAML layout as plain Python values (lists and floats)."""

    def camera(cam: CameraCalibration) -> dict[str, Any]:
        return {
            'width': int(cam.width),
            'height': int(cam.height),
            'intrinsics': [float(v) for v in cam.intrinsics],
            'distortion': [float(v) for v in cam.distortion],
            'T_BS': [[float(v) for v in row] for row in np.asarray(cam.T_BS)],
            'rate_hz': float(cam.rate_hz),
        }

    imu = calibration.imu
    return {
        'cam0': camera(calibration.cam0),
        'cam1': camera(calibration.cam1),
        'imu': {
            'gyro_noise_density': float(imu.gyro_noise_density),
            'gyro_random_walk': float(imu.gyro_random_walk),
            'accel_noise_density': float(imu.accel_noise_density),
            'accel_random_walk': float(imu.accel_random_walk),
            'rate_hz': float(imu.rate_hz),
            'T_BS': [[float(v) for v in row] for row in np.asarray(imu.T_BS)],
        },
    }


def save_calibration_yaml(path: str | Path, calibration: Calibration, header: str = '') -> None:
    """Write ``calibration`` in the project's calibration YAML layout (lossless float repr).

    Args:
        path: Destination file; parent folders are created.
        calibration: The calibration to write.
        header: Extra comment lines for the top of the file (without ``#``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(
        calibration_to_dict(calibration), sort_keys=False, width=99, default_flow_style=None
    )
    comments = ['adf_vio calibration (cameras: pinhole + radial-tangential, T_BS sensor->body)']
    comments += [ln for ln in header.splitlines() if ln.strip()]
    path.write_text(''.join(f'# {ln}\n' for ln in comments) + text)


def _format_row(values: list[float]) -> str:
    return ', '.join(repr(float(v)) for v in values)


def save_sensor_yamls(mav0: str | Path, calibration: Calibration) -> None:
    """Write EuRoC-style ``cam0/``, ``cam1/`` and ``imu0/sensor.yaml`` files under ``mav0``.

    The files carry the ``%YAML:1.0`` header and the layout of the EuRoC originals, so that
    other EuRoC tools (and :func:`load_calibration_dir`) read them.

    Args:
        mav0: The ``mav0`` folder; sensor folders are created.
        calibration: The calibration to write.
    """
    root = Path(mav0)
    for name, cam in (('cam0', calibration.cam0), ('cam1', calibration.cam1)):
        T = np.asarray(cam.T_BS, dtype=np.float64)
        rows = ',\n         '.join(_format_row(list(T[i])) for i in range(4))
        text = (
            '%YAML:1.0\n'
            'sensor_type: camera\n'
            f'comment: adf_vio {name}\n'
            'T_BS:\n  cols: 4\n  rows: 4\n'
            f'  data: [{rows}]\n'
            f'rate_hz: {float(cam.rate_hz)!r}\n'
            f'resolution: [{int(cam.width)}, {int(cam.height)}]\n'
            'camera_model: pinhole\n'
            f'intrinsics: [{_format_row(list(cam.intrinsics))}] #fu, fv, cu, cv\n'
            'distortion_model: radial-tangential\n'
            f'distortion_coefficients: [{_format_row(list(cam.distortion))}]\n'
        )
        (root / name).mkdir(parents=True, exist_ok=True)
        (root / name / 'sensor.yaml').write_text(text)
    imu = calibration.imu
    T = np.asarray(imu.T_BS, dtype=np.float64)
    rows = ',\n         '.join(_format_row(list(T[i])) for i in range(4))
    text = (
        '%YAML:1.0\n'
        'sensor_type: imu\n'
        'comment: adf_vio imu0\n'
        'T_BS:\n  cols: 4\n  rows: 4\n'
        f'  data: [{rows}]\n'
        f'rate_hz: {float(imu.rate_hz)!r}\n'
        f'gyroscope_noise_density: {float(imu.gyro_noise_density)!r}\n'
        f'gyroscope_random_walk: {float(imu.gyro_random_walk)!r}\n'
        f'accelerometer_noise_density: {float(imu.accel_noise_density)!r}\n'
        f'accelerometer_random_walk: {float(imu.accel_random_walk)!r}\n'
    )
    (root / 'imu0').mkdir(parents=True, exist_ok=True)
    (root / 'imu0' / 'sensor.yaml').write_text(text)


def default_calibration_path() -> Path:
    """Path of the packaged EuRoC calibration (``adf_vio/data/euroc_calibration.yaml``)."""
    return Path(str(resources.files('adf_vio') / 'data' / 'euroc_calibration.yaml'))


def default_calibration() -> Calibration:
    """The packaged EuRoC (V1/V2/MH VI-sensor) stereo + IMU calibration."""
    return load_calibration_yaml(default_calibration_path())


def load_calibration(path: str | Path) -> Calibration:
    """Load a calibration from any supported source.

    Args:
        path: The project's calibration YAML file, a folder holding ``calibration.yaml``
            (as :class:`~adf_vio.io.BagWriter` leaves in a bag folder), or a folder with EuRoC
            sensor.yaml files (``mav0``, its parent, or one with ``cam0/``, ``cam1/``,
            ``imu0/``).

    Returns:
        The :class:`Calibration`.

    Raises:
        DataError: The path is missing or its files are invalid.
    """
    p = Path(path)
    if p.is_dir():
        if (p / 'calibration.yaml').is_file():
            return load_calibration_yaml(p / 'calibration.yaml')
        return load_calibration_dir(p)
    if not p.exists():
        msg = f'{p}: calibration file or folder not found'
        raise DataError(msg)
    return load_calibration_yaml(p)
