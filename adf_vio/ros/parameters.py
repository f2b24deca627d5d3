"""vio_node's parameters: the table of node parameters, their checks and descriptors.

Each node parameter has a default, a description, the values it accepts (a
:class:`~adf_vio.vio.options.Range`, as each estimator option has beside its definition in
:mod:`adf_vio.vio.options`) and whether it can change while the node runs (``live``); every
other parameter is read-only. The checks here give one line naming the parameter, the value and
the allowed values, before rclpy sees the value (a negative ``qos_depth`` reached the RMW as an
RCL traceback).

A parameter file applies to a node only under a key that matches the node's full name
(``/**`` matches every node, ``vio_node`` only ``/vio_node``): :func:`unmatched_files` finds
the files given to the node that set nothing for it.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from adf_vio.ros.pairing import MAX_PENDING_FRAMES
from adf_vio.vio.options import Range, above, at_least, between, one_of


@dataclass(frozen=True)
class Spec:
    """One node parameter: its default, what it means, the values it accepts, live or not."""

    default: object
    text: str
    allowed: Range | None = None
    live: bool = False


_TIME = above(0)

#: Node parameter name -> :class:`Spec` (the estimator options come from adf_vio.vio.options).
NODE: dict[str, Spec] = {
    'imu_topic': Spec('/imu0', 'sensor_msgs/Imu input topic'),
    'left_topic': Spec('/cam0/image_raw', 'left (cam0) sensor_msgs/Image input topic'),
    'right_topic': Spec('/cam1/image_raw', 'right (cam1) sensor_msgs/Image input topic'),
    'odom_frame': Spec('odom', 'frame of vio/odometry, vio/path and /tf'),
    'base_frame': Spec('base_link', 'body (IMU) frame: child frame of the odometry'),
    'cam0_frame': Spec('cam0', 'frame of cam0 in /tf_static'),
    'cam1_frame': Spec('cam1', 'frame of cam1 in /tf_static'),
    'calibration': Spec('', 'calibration YAML or sensor.yaml folder (empty: packaged EuRoC)'),
    'cam0_yaml': Spec('', 'cam0 sensor.yaml (with cam1_yaml and imu_yaml)'),
    'cam1_yaml': Spec('', 'cam1 sensor.yaml (with cam0_yaml and imu_yaml)'),
    'imu_yaml': Spec('', 'IMU sensor.yaml (with cam0_yaml and cam1_yaml)'),
    'camera_info': Spec(
        'compare',
        'CameraInfo beside each image topic: compare (log once if it differs from the '
        'calibration), use (size, intrinsics, distortion from it) or ignore',
        one_of('compare', 'use', 'ignore'),
    ),
    'options_file': Spec('', 'estimator options file (config/euroc.yaml layout)'),
    'publish_tf': Spec(True, 'publish odom -> base_link on /tf', live=True),
    'publish_imu_odometry': Spec(False, 'publish vio/odometry_imu at the IMU rate', live=True),
    'publish_debug_image': Spec(False, 'publish vio/debug_image (tracks drawn)', live=True),
    'path_max_length': Spec(2000, 'poses kept in vio/path', between(1, 1_000_000), live=True),
    'log_frame_status': Spec(
        False, "log each frame's state, tracks and latency (INFO)", live=True
    ),
    'qos_reliability': Spec(
        'auto',
        'subscriptions: auto (reliable, best effort once a best-effort publisher is seen), '
        'reliable or best_effort',
        one_of('auto', 'reliable', 'best_effort'),
    ),
    'qos_depth': Spec(100, 'image subscription depth (the IMU: 10x)', between(1, 100_000)),
    'stereo_sync_tolerance_s': Spec(
        0.005, 'left and right stamps this close make a pair [s]', between(0, 1)
    ),
    'imu_timeout_s': Spec(0.5, 'a frame waits this long for IMU past its stamp [s]', _TIME),
    'image_delay_s': Spec(0.1, 'IMU waits this long for a late frame [s]', at_least(0)),
    'imu_release_fraction': Spec(
        0.8,
        "IMU within this fraction of the camera's frame interval after the last frame is "
        'propagated once IMU imu_reorder_s newer is in (0: off)',
        between(0, 1),
    ),
    'imu_reorder_s': Spec(0.01, 'IMU reorder window [s]', at_least(0)),
    'max_pending_frames': Spec(
        MAX_PENDING_FRAMES, 'stereo frames queued at most', between(1, 100_000)
    ),
    'max_pending_imu': Spec(4000, 'IMU samples queued at most', between(1, 10_000_000)),
    'wait_warning_s': Spec(5.0, 'warn of a missing or stopped stream after this [s]', _TIME),
    'time_jump_back_s': Spec(0.5, 'a stamp this much older is a jump back: reset [s]', _TIME),
    'camera_timeout_s': Spec(
        1.0, "stream time without a frame after which vio/status says 'imu_only' [s]", _TIME
    ),
    'imu_only_status_s': Spec(0.2, "'imu_only' status at most this often [s]", _TIME),
    'executor': Spec(
        'events',
        'callback executor: events (C++ EventsExecutor) or single',
        one_of('events', 'single'),
    ),
}

#: Node parameter name -> default (config/ros.yaml's first part).
PARAMETERS: dict[str, object] = {name: spec.default for name, spec in NODE.items()}

#: Parameters that can change while the node runs (``ros2 param set``).
LIVE = frozenset(name for name, spec in NODE.items() if spec.live)

#: Node parameters that are topic names, and that are frame names (checked at start).
TOPICS = ('imu_topic', 'left_topic', 'right_topic')
FRAMES = ('odom_frame', 'base_frame', 'cam0_frame', 'cam1_frame')

#: Calibration given as ROS parameters (unset unless given): key -> Python type of its value;
#: ``list`` is a list of numbers (T_BS: 16, row major). The calibration YAML's layout.
_CAMERA_KEYS = {
    'width': int,
    'height': int,
    'intrinsics': list,
    'distortion': list,
    'T_BS': list,
    'rate_hz': float,
}
_IMU_KEYS = {
    'gyro_noise_density': float,
    'gyro_random_walk': float,
    'accel_noise_density': float,
    'accel_random_walk': float,
    'rate_hz': float,
    'T_BS': list,
}
CALIB: dict[str, type] = {
    **{f'calib.{cam}.{k}': t for cam in ('cam0', 'cam1') for k, t in _CAMERA_KEYS.items()},
    **{f'calib.imu.{k}': t for k, t in _IMU_KEYS.items()},
}
CALIB_PARAMETERS: tuple[str, ...] = tuple(CALIB)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def coerce(value: Any, default: Any) -> Any:
    """An integer given for a double (``-p imu_timeout_s:=1``, ``[0, 0, 0]`` for a list of
    doubles) becomes a double; anything else is returned as it is."""
    if isinstance(default, float) and _number(value):
        return float(value)
    sequence = hasattr(value, '__len__') and not isinstance(value, (str, bytes))
    if isinstance(default, (tuple, list)) and sequence and all(_number(v) for v in value):
        return [float(v) for v in value]
    return value


def type_name(default: Any) -> str:
    """The parameter type of a default, in the words of the checks' messages."""
    if isinstance(default, (tuple, list)):
        return 'list of float'
    return type(default).__name__


def problem(name: str, value: Any, default: Any, allowed: Range | None) -> str | None:
    """Why ``value`` (already :func:`coerce`\\ d) is not a value of parameter ``name``, or None.

    >>> problem('qos_depth', -5, 100, NODE['qos_depth'].allowed)
    'parameter qos_depth = -5 is out of range: must be in [1, 100000]'
    """
    if isinstance(default, (tuple, list)):
        ok = isinstance(value, (list, tuple)) and all(isinstance(v, float) for v in value)
    else:
        ok = type(value) is type(default)
    if not ok:
        return f'parameter {name} must be of type {type_name(default)}, got {value!r}'
    if allowed is not None and not allowed.accepts(value):
        return f'parameter {name} = {value!r} is out of range: must be {allowed.text()}'
    return None


def calib_problem(name: str, value: Any) -> str | None:
    """Why ``value`` is not a value of the calibration parameter ``name``, or None."""
    kind = CALIB[name]
    if kind is list:
        ok = hasattr(value, '__len__') and not isinstance(value, (str, bytes))
        ok = ok and all(_number(v) for v in value)
    elif kind is float:
        ok = _number(value)
    else:
        ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok:
        want = {list: 'a list of numbers', float: 'a number', int: 'an integer'}[kind]
        return f'parameter {name} must be {want}, got {value!r}'
    return None


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments of the ``--ros-args`` sections of a command line."""
    files: list[str] = []
    in_ros = False
    args = list(argv)
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(args):
            files.append(args[i + 1])
    return files


def _parse(text: str) -> Any:
    """A ``-p`` value as rcl reads it: an integer, a double, else YAML (bools, lists, strings)."""
    import yaml

    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def command_line_values(argv: Sequence[str]) -> dict[str, Any]:
    """The ``-p name:=value`` of the ``--ros-args`` sections given after the last
    ``--params-file``.

    rcl drops such a value without a word when a file keyed ``/**`` (as config/ros.yaml) set
    the same parameter with another type: ``-p imu_timeout_s:=1`` (an integer) after the file's
    0.5 left 0.5, ``-p path_max_length:=long`` left 2000 (measured, Jazzy). The node takes these
    values from here instead, so that the command line wins as it does for other keys.
    """
    values: dict[str, Any] = {}
    in_ros = False
    args = list(argv)
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file':
            values.clear()
        elif in_ros and arg in ('-p', '--param') and i + 1 < len(args):
            name, sep, text = args[i + 1].partition(':=')
            if sep:
                values[name] = _parse(text)
    return values


def name_matches(key: str, full_name: str) -> bool:
    """Whether a parameter file's node key (``/**``, ``vio_node``, ``/*/vio_node``) applies to
    the node ``full_name`` (``/robot1/vio_node``), as rcl reads it: a key without a leading
    slash is absolute, ``*`` is one name token, ``**`` any number of them."""
    parts = key.strip('/').split('/')
    pattern = ''
    for part in parts:
        if part == '**':
            pattern += '(/[^/]+)*'
        else:
            pattern += '/' + '[^/]+'.join(re.escape(p) for p in part.split('*'))
    return re.fullmatch(pattern, full_name) is not None


def unmatched_files(files: Sequence[str], full_name: str) -> list[tuple[str, list[str]]]:
    """The files (and their node keys) that set no parameter of the node ``full_name``.

    Files that cannot be read or parsed are left out: rcl read them already and said so.
    """
    import yaml

    out = []
    for path in files:
        try:
            with open(path) as f:
                data = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue
        if not isinstance(data, dict):
            continue
        keys = [str(k) for k in data]
        if not any(name_matches(k, full_name) for k in keys):
            out.append((path, keys))
    return out


def descriptor(
    name: str, default: Any, text: str, allowed: Range | None, *, read_only: bool
) -> Any:
    """A ParameterDescriptor of its own for one parameter (rclpy fills in the name and type of
    the object it is given: one shared between parameters described them all as the last)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    extra = f'allowed: {allowed.text()}' if allowed is not None else ''
    if read_only:
        text += ' (read-only: restart the node to change it)'
    d = ParameterDescriptor(
        name=name, description=text, additional_constraints=extra, read_only=read_only
    )
    if allowed is not None and allowed.low is not None and allowed.high is not None:
        if isinstance(default, int) and not isinstance(default, bool):
            d.integer_range = [
                IntegerRange(from_value=int(allowed.low), to_value=int(allowed.high), step=0)
            ]
        elif isinstance(default, float) and not (allowed.low_open or allowed.high_open):
            d.floating_point_range = [
                FloatingPointRange(
                    from_value=float(allowed.low), to_value=float(allowed.high), step=0.0
                )
            ]
    return d
