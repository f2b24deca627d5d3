"""The ``vio_node`` executable: an rclpy node around the ROS-free estimator.

It converts messages to :mod:`adf_vio.io.types`, orders them (:mod:`adf_vio.ros.pairing`) and
forwards them to the same :class:`~adf_vio.vio.estimator.Estimator` that ``adf-vio run``
uses; it adds no estimation logic. Callbacks only convert and queue; one worker thread feeds
the estimator and publishes, so a slow estimator shows up as counted drops of the bounded
queue, never as unbounded memory or silent DDS loss.

Topics (relative names, remap with ``--ros-args -r``):
    in:  ``imu_topic`` (sensor_msgs/Imu), ``left_topic`` / ``right_topic`` (sensor_msgs/Image,
         or sensor_msgs/CompressedImage for ``.../compressed`` names and when only
         ``<topic>/compressed`` has publishers)
    out: ``vio/odometry`` (nav_msgs/Odometry, per stereo frame), ``vio/path`` (nav_msgs/Path),
         ``vio/status`` (std_msgs/String, JSON, per frame; ``state: imu_only`` every
         ``imu_only_status_s`` while no frame came for ``camera_timeout_s`` of stream time),
         ``vio/odometry_imu`` (optional,
         IMU rate), ``vio/debug_image`` (optional), ``/tf`` and ``/tf_static`` (when tf2_msgs
         is importable)
    service: ``vio/reset`` (std_srvs/Trigger)
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, Imu
from std_msgs.msg import String
from std_srvs.srv import Trigger

from adf_vio.errors import AdfVioError, ConfigError
from adf_vio.io.types import Calibration, ImuSample, Item, StereoFrame
from adf_vio.ros import convert
from adf_vio.ros import parameters as params
from adf_vio.ros.pairing import Sequencer, StereoPairer
from adf_vio.ros.parameters import CALIB, LIVE, NODE, PARAMETERS
from adf_vio.ros.qos import (
    describe_qos,
    ensure_dds_profile,
    latched_qos,
    publishers_description,
    sensor_qos,
)
from adf_vio.run.order import ImuClockOrder
from adf_vio.vio.state import BW_

#: The node's timers run on the steady clock: with use_sim_time and no /clock yet, ROS time
#: stands still and timers on it would never fire (the node said nothing for as long).
WALL_CLOCK = Clock(clock_type=ClockType.STEADY_TIME)


def same_value(value: Any, default: Any) -> bool:
    """Whether a parameter value equals its default; sequences compare by their items.

    rclpy gives list (and array) parameters as lists, the defaults are tuples:
    ``[0.6, 1.2, 6.0]`` equals ``(0.6, 1.2, 6.0)``.
    """
    if isinstance(value, (str, bytes)) or isinstance(default, (str, bytes)):
        return bool(value == default)
    if hasattr(value, '__len__') and hasattr(default, '__len__'):
        return len(value) == len(default) and all(
            same_value(a, b) for a, b in zip(value, default, strict=True)
        )
    return bool(value == default)


def image_type(topic: str) -> Any:
    """sensor_msgs/CompressedImage for ``.../compressed`` topics, else sensor_msgs/Image."""
    return CompressedImage if topic.endswith('/compressed') else Image


def _topic_type(msg_type: Any) -> str:
    mod = msg_type.__module__.split('.')[0]
    return f'{mod}/msg/{msg_type.__name__}'


class _FeatureTap:
    """The estimator's own front end, remembering the last two frames' features (debug image)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.last: Any = None
        self.previous: Any = None

    def process(self, frame: StereoFrame) -> Any:
        features = self.inner.process(frame)
        self.previous, self.last = self.last, features
        return features

    def reset(self) -> None:
        self.last = self.previous = None
        if hasattr(self.inner, 'reset'):
            self.inner.reset()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class VioNode(Node):
    """Subscribes to IMU + stereo, feeds the estimator in stamp order, publishes its outputs."""

    def __init__(self, argv: Sequence[str] = (), **kwargs: Any) -> None:
        """``argv``: the command line given to ``rclpy.init`` (its ``-p`` values and params
        files are checked, see :func:`~adf_vio.ros.parameters.command_line_values`)."""
        super().__init__('vio_node', **kwargs)
        self._argv = list(argv)
        self._command_line = params.command_line_values(self._argv)
        self._parameter_lines: list[tuple[str, Any, Any]] = []  # name, value, default
        self.p: dict[str, Any] = {}
        for name, spec in NODE.items():
            self.p[name] = self._declare(name, spec.default, spec.text, spec.allowed, spec.live)
        self.options = self._declare_options()
        self._unset_cameras: set[str] = set()  # camera_info use: calib.* without intrinsics
        self.calibration = self._load_calibration()
        self._log_parameters()
        self._given = {'left': self.calibration.cam0, 'right': self.calibration.cam1}
        self.estimator = self._make_estimator()
        self._setup_queues()
        self._setup_outputs()
        self._setup_inputs()
        self.create_service(Trigger, 'vio/reset', self._on_reset)
        self._setup_timers()
        self._warn_unknown_parameters()
        self._warn_unmatched_params_files()
        self.add_on_set_parameters_callback(self._check_set)
        self.add_post_set_parameters_callback(self._apply_set)
        self._running = True
        self.worker = threading.Thread(target=self._work, name='vio_worker', daemon=True)
        self.worker.start()
        outputs = ', '.join(self.resolve_topic_name(t) for t in ('vio/odometry', 'vio/path'))
        status = self.resolve_topic_name('vio/status')
        self.get_logger().info(
            f'waiting for {self.names["imu"]}, {self.names["left"]} and '
            f'{self.names["right"]}; publishing {outputs}, {status}'
        )

    # ----------------------------------------------------------------------------- setup
    def _declare(
        self, name: str, default: Any, text: str, allowed: Any, live: bool = False
    ) -> Any:
        """Declare one parameter with a descriptor of its own; its value (the override, an
        integer given for a double made a double) is checked first: a ConfigError names the
        parameter, the value and the allowed values, before rclpy sees it."""
        from rclpy.parameter import Parameter

        override = self._parameter_overrides.get(name)
        if name in self._command_line:  # rcl may have dropped it (see command_line_values)
            override = Parameter(name, value=self._command_line[name])
        value = default if override is None else params.coerce(override.value, default)
        why = params.problem(name, value, default, allowed)
        if why is not None:
            raise ConfigError(why)
        if override is not None:
            self._parameter_overrides[name] = Parameter(name, value=value)
        desc = params.descriptor(name, default, text, allowed, read_only=not live)
        self.declare_parameter(name, default, desc)
        self._parameter_lines.append((name, value, default))
        return tuple(value) if isinstance(default, tuple) else value

    def _log_parameters(self) -> None:
        """Each parameter at DEBUG, and one INFO line with those that differ from the default
        (the estimator's defaults are those of options_file when one is given)."""
        log = self.get_logger()
        changed = []
        for name, value, default in self._parameter_lines:
            if same_value(value, default):
                log.debug(f'parameter {name} = {value!r}')
            else:
                log.debug(f'parameter {name} = {value!r} (override; default {default!r})')
                changed.append(f'{name} = {value!r} (default {default!r})')
        n = len(self._parameter_lines)
        if changed:
            log.info(
                f'parameters: {len(changed)} of {n} differ from the defaults: '
                + '; '.join(changed)
            )
        else:
            log.info(f'parameters: the defaults ({n} parameters; --log-level debug lists them)')

    def _setup_queues(self) -> None:
        """Counters, the lock and the ordering of the inputs (pairer, sequencer)."""
        self.counts: Counter[str] = Counter()
        self.drops: Counter[str] = Counter()
        self.lock = threading.Condition()
        tol_ns = int(float(self.p['stereo_sync_tolerance_s']) * 1e9)
        jump_ns = int(float(self.p['time_jump_back_s']) * 1e9)
        self.pairer = StereoPairer(tolerance_ns=tol_ns, jump_back_ns=jump_ns, counts=self.drops)
        try:
            self.sequencer = Sequencer(
                imu_timeout_s=float(self.p['imu_timeout_s']),
                image_delay_s=float(self.p['image_delay_s']),
                imu_release_fraction=float(self.p['imu_release_fraction']),
                imu_reorder_s=float(self.p['imu_reorder_s']),
                max_frames=int(self.p['max_pending_frames']),
                max_imu=int(self.p['max_pending_imu']),
                jump_back_s=float(self.p['time_jump_back_s']),
                counts=self.drops,
            )
        except ValueError as exc:  # the Sequencer checks its bounds
            raise ConfigError(f'parameter {exc}') from None
        # with the time offset estimated, the frames go in the IMU clock's order
        self._order: ImuClockOrder[Item] = ImuClockOrder(lambda: self.estimator.frame_ready_ns())  # noqa: PLW0108 (re-created)
        self._ordered: deque[Item] = deque()
        self._reset_requested: str | None = None
        self._warned: set[str] = set()
        self._last_rx: dict[str, float] = {}
        self._stopped: set[str] = set()  # streams reported stopped (quiet until they return)
        self._started = time.monotonic()
        self._worker_cpu_s = float('nan')  # the worker thread's CPU time, set when it ends
        self._arrival: dict[int, float] = {}
        self._latency_ms: deque[float] = deque(maxlen=100)  # arrival to published, per frame
        self._last_gyro: np.ndarray | None = None
        self._last_frame_ns: int | None = None  # stream position of the last processed frame
        #: (stream time, values) of the last online-calibration log line
        self._calib_logged: tuple[int | None, list[float] | None] = (None, None)
        self._imu_only_ns: int | None = None  # stamp of the last 'imu_only' status
        self._last_state = 'waiting'

    def _setup_outputs(self) -> None:
        """Publishers; vio/odometry_imu and vio/debug_image once turned on."""
        self.odom_pub = self.create_publisher(Odometry, 'vio/odometry', 100)
        self.path_pub = self.create_publisher(Path, 'vio/path', 10)
        self.status_pub = self.create_publisher(String, 'vio/status', 100)
        self.imu_odom_pub: Any = None
        self.debug_pub: Any = None
        self._update_optional_publishers()
        # The path's last poses: stamps, positions, orientations (w x y z); the newest last.
        self._path_len = 0
        self._resize_path(int(self.p['path_max_length']))
        self.tf_pub = None
        self._tf_static = None
        self._setup_tf()
        from diagnostic_msgs.msg import DiagnosticArray

        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def _update_optional_publishers(self) -> None:
        if self.p['publish_imu_odometry'] and self.imu_odom_pub is None:
            self.imu_odom_pub = self.create_publisher(Odometry, 'vio/odometry_imu', 100)
        if self.p['publish_debug_image'] and self.debug_pub is None:
            self.debug_pub = self.create_publisher(Image, 'vio/debug_image', 5)

    def _resize_path(self, cap: int) -> None:
        """Keep the newest ``cap`` poses of vio/path."""
        with self.lock:
            n = min(self._path_len, cap)
            old = getattr(self, '_path', None)
            new = (np.zeros(cap, np.int64), np.zeros((cap, 3)), np.zeros((cap, 4)))
            if old is not None and n:
                for a, b in zip(new, old, strict=True):
                    a[:n] = b[self._path_len - n : self._path_len]
            self._path, self._path_len = new, n

    def _setup_inputs(self) -> None:
        """The IMU and image subscriptions (in auto mode re-created best effort) and CameraInfo."""
        for key in (*params.TOPICS, *params.FRAMES):
            value = str(self.p[key])
            try:
                if not value:
                    raise ValueError('empty')
                if key in params.TOPICS:
                    self.resolve_topic_name(value)
            except Exception as exc:
                why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ConfigError(
                    f'parameter {key} = {value!r} is not a valid name ({why})'
                ) from None
        mode = str(self.p['qos_reliability'])
        self.topics = {
            'imu': (str(self.p['imu_topic']), Imu),
            'left': (str(self.p['left_topic']), image_type(str(self.p['left_topic']))),
            'right': (str(self.p['right_topic']), image_type(str(self.p['right_topic']))),
        }
        self.names: dict[str, str] = {}  # key -> the topic's resolved (remapped) name
        self.subs: dict[str, Any] = {}
        self.reliable: dict[str, bool] = {}
        # Set when a subscription was re-created: the EventsExecutor then needs the node
        # re-added before it delivers the new subscription's messages (measured: otherwise
        # a camera re-subscribed best effort stays silent); spin() does it.
        self.entities_changed = False
        self._switch: set[str] = set()
        for key in self.topics:
            self._subscribe(key, reliable=mode != 'best_effort')
        self._setup_camera_info()

    def _setup_timers(self) -> None:
        """Housekeeping (5 Hz), stream checks (every wait_warning_s) and /diagnostics (1 Hz),
        on the steady clock (see :data:`WALL_CLOCK`)."""
        self._trim = heap_trimmer()
        self._ppid = os.getppid()
        self.stop_requested = False  # spin() returns once set
        self._housekeeping_ticks = 0
        self.create_timer(0.2, self._housekeeping, clock=WALL_CLOCK)
        self._diagnose_ticks = 0
        self._clock_seen = not self._sim_time()
        self.create_timer(float(self.p['wait_warning_s']), self._diagnose, clock=WALL_CLOCK)
        from adf_vio.ros.diagnostics import Diagnostics

        self.diagnostics = Diagnostics(self)
        self.create_timer(1.0, self._publish_diagnostics, clock=WALL_CLOCK)

    def _sim_time(self) -> bool:
        return bool(self.get_parameter('use_sim_time').value)

    def _check_set(self, parameters: list[Any]) -> SetParametersResult:
        """``ros2 param set``: the live parameters' values checked (the read-only ones rclpy
        refuses before this, with 'Trying to set a read-only parameter')."""
        for p in parameters:
            if p.name in LIVE:
                spec = NODE[p.name]
                why = params.problem(p.name, p.value, spec.default, spec.allowed)
                if why is not None:
                    return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _apply_set(self, parameters: list[Any]) -> None:
        """Apply the live parameters that were set."""
        for p in parameters:
            if p.name not in LIVE:
                continue
            self.p[p.name] = p.value
            self.get_logger().info(f'parameter {p.name} = {p.value!r} (set while running)')
            if p.name == 'path_max_length':
                self._resize_path(int(p.value))
        self._update_optional_publishers()
        if self.p['publish_tf'] and self.tf_pub is None:
            self._setup_tf()

    def _warn_unknown_parameters(self) -> None:
        """Warn once per parameter given on the command line or in a file that the node lacks.

        rclpy keeps such overrides and never applies them, so a misspelt or renamed key (e.g.
        ``noise.random_walk_scale``, split into the gyro's and the accelerometer's on 18 Dec)
        would otherwise change nothing without a word.
        """
        overrides = getattr(self, '_parameter_overrides', {})  # rclpy's, after --ros-args
        for name in sorted(n for n in overrides if not self.has_parameter(n)):
            self.get_logger().warning(
                f'parameter {name} is not a parameter of vio_node: ignored '
                '(config/ros.yaml lists every parameter)'
            )

    def _warn_unmatched_params_files(self) -> None:
        """Warn for each ``--params-file`` whose node keys do not match this node's name (under
        a namespace, a file keyed ``vio_node:`` sets nothing: key it ``/**:``)."""
        full = self.get_fully_qualified_name()
        for path, keys in params.unmatched_files(params.params_files(self._argv), full):
            self.get_logger().warning(
                f'parameter file {path}: no key matches this node ({full}; its keys: '
                f'{", ".join(keys)}): none of its parameters apply; key it /**: (any node '
                f'name) or {full}:'
            )

    def _declare_options(self) -> Any:
        from adf_vio.vio.options import (
            Options,
            load_options,
            option_descriptions,
            option_ranges,
            options_from_flat,
            options_to_flat,
        )

        path = str(self.p['options_file'])
        base = load_options(path) if path else Options()
        flat = options_to_flat(base)
        clash = sorted(set(flat) & set(PARAMETERS))
        if clash:  # pragma: no cover - a programming error
            msg = f'estimator options clash with node parameters: {clash}'
            raise ConfigError(msg)
        ranges, texts = option_ranges(), option_descriptions()
        values = {
            key: self._declare(key, default, f'estimator option: {texts[key]}', ranges.get(key))
            for key, default in flat.items()
        }
        return options_from_flat(values, base)

    def _load_calibration(self) -> Calibration:
        if self.p['camera_info'] not in ('compare', 'use', 'ignore'):
            got = self.p['camera_info']
            msg = f'parameter camera_info must be compare, use or ignore, got {got!r}'
            raise ConfigError(msg)
        from adf_vio.io.calibration import (
            default_calibration,
            default_calibration_path,
            load_calibration,
            load_sensor_yaml,
        )
        from adf_vio.io.types import CameraCalibration, ImuCalibration

        log = self.get_logger()
        path = str(self.p['calibration'])
        files = [str(self.p[k]) for k in ('cam0_yaml', 'cam1_yaml', 'imu_yaml')]
        inline = {}
        for name, kind in CALIB.items():
            value = self._declare_calib(name, kind)
            if value is not None:
                inline[name] = value
        if inline:
            if path or any(files):
                msg = 'give the calibration either as calib.* parameters or as files, not both'
                raise ConfigError(msg)
            self._calibration_source = 'the calib.* parameters'
            return self._inline_calibration(inline)
        if path:
            log.info(f'calibration from {path}')
            self._calibration_source = path
            return load_calibration(path)
        if any(files):
            if not all(files):
                msg = 'parameters cam0_yaml, cam1_yaml and imu_yaml must be given together'
                raise ConfigError(msg)
            cam0, cam1, imu = (load_sensor_yaml(f) for f in files)
            if not (
                isinstance(cam0, CameraCalibration)
                and isinstance(cam1, CameraCalibration)
                and isinstance(imu, ImuCalibration)
            ):
                msg = f'{files}: expected two camera sensor.yaml files and one IMU sensor.yaml'
                raise ConfigError(msg)
            log.info(f'calibration from {", ".join(files)}')
            self._calibration_source = ', '.join(files)
            return Calibration(cam0=cam0, cam1=cam1, imu=imu)
        log.warning(
            f'no calibration parameter given: using the packaged EuRoC calibration '
            f'{default_calibration_path()}'
        )
        self._calibration_source = 'the packaged EuRoC calibration'
        return default_calibration()

    def _declare_calib(self, name: str, kind: type) -> Any:
        """Declare a calibration parameter (typed, unset unless given); its value or None."""
        from rclpy.parameter import Parameter

        override = self._parameter_overrides.get(name)
        value = None
        if override is not None:
            value = override.value
            why = params.calib_problem(name, value)
            if why is not None:
                raise ConfigError(why)
            value = [float(v) for v in value] if kind is list else kind(value)
            self._parameter_overrides[name] = Parameter(name, value=value)
        types = {int: Parameter.Type.INTEGER, float: Parameter.Type.DOUBLE}
        text = 'calibration given as a parameter (the calibration YAML layout; T_BS row major)'
        desc = params.descriptor(name, None, text, None, read_only=True)
        self.declare_parameter(name, types.get(kind, Parameter.Type.DOUBLE_ARRAY), desc)
        return value

    def _inline_calibration(self, values: dict[str, Any]) -> Calibration:
        """A calibration from ``calib.*`` parameters, checked by the calibration YAML loader."""
        import tempfile
        from pathlib import Path as FilePath

        import yaml

        from adf_vio.errors import DataError
        from adf_vio.io.calibration import load_calibration_yaml

        data: dict[str, dict[str, Any]] = {}  # 'calib.cam0.width' -> data['cam0']['width']
        for name, value in values.items():
            section, key = name.removeprefix('calib.').split('.')
            data.setdefault(section, {})[key] = value
        for section in data.values():
            for key, value in section.items():
                if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
                    seq = [float(v) for v in value]
                    section[key] = (
                        [seq[i : i + 4] for i in range(0, 16, 4)]
                        if key == 'T_BS' and len(seq) == 16
                        else seq
                    )
        if self.p['camera_info'] == 'use':
            self._fill_from_default(data)
        with tempfile.TemporaryDirectory() as tmp:
            f = FilePath(tmp) / 'calibration.yaml'
            f.write_text(yaml.safe_dump(data))
            try:
                calib = load_calibration_yaml(f)
            except DataError as exc:
                text = str(exc).replace(f'{f}: ', '').replace(str(f), 'calib')
                msg = f'ROS parameters calib.*: {text}'
                raise ConfigError(msg) from None
        self.get_logger().info(f'calibration from the ROS parameters {", ".join(sorted(values))}')
        return calib

    def _fill_from_default(self, data: dict[str, dict[str, Any]]) -> None:
        """camera_info: use: calib.* keys not given come from the packaged calibration."""
        from adf_vio.io.calibration import calibration_to_dict, default_calibration

        from_info = ('width', 'height', 'intrinsics', 'distortion')
        missing = []
        for section, values in calibration_to_dict(default_calibration()).items():
            for key, value in values.items():
                if key not in data.setdefault(section, {}):
                    data[section][key] = value
                    if key not in from_info:
                        missing.append(f'calib.{section}.{key}')
                    elif section != 'imu':  # nothing to compare CameraInfo with
                        self._unset_cameras.add('left' if section == 'cam0' else 'right')
        if missing:
            self.get_logger().warning(
                f'not given: {", ".join(missing)}; taken from the packaged EuRoC calibration '
                "(the cameras' size, intrinsics and distortion come from CameraInfo)"
            )

    def _setup_camera_info(self) -> None:
        from adf_vio.ros.camera_info import info_topic

        self._info: dict[str, Any] = {}  # key -> CameraCalibration from CameraInfo
        self._info_topics: dict[str, str] = {}
        self._recalibrate = False
        mode = str(self.p['camera_info'])
        self._info_ready = mode != 'use'
        if mode == 'ignore':
            return
        for key in ('left', 'right'):
            topic = info_topic(self.resolve_topic_name(str(self.p[f'{key}_topic'])))
            self._info_topics[key] = topic
            # Best effort matches reliable and best-effort publishers; CameraInfo repeats.
            self.create_subscription(
                CameraInfo,
                topic,
                lambda m, k=key: self._on_camera_info(k, m),
                sensor_qos(False, 5),
            )
            self.get_logger().info(
                f'subscribed to {topic} (sensor_msgs/msg/CameraInfo, camera_info: {mode})'
            )

    def _on_camera_info(self, key: str, msg: CameraInfo) -> None:
        try:
            self._take_camera_info(key, msg)
        except Exception as exc:
            self._bad_message(f'info:{key}', exc, self._info_topics.get(key))

    def _take_camera_info(self, key: str, msg: CameraInfo) -> None:
        from adf_vio.errors import DataError
        from adf_vio.ros.camera_info import camera_from_info, describe, differences

        use = self.p['camera_info'] == 'use'
        topic = self._info_topics[key]
        self.counts['camera_info_in'] += 1
        try:
            cam = camera_from_info(msg, self._given[key])
        except DataError as exc:
            then = 'frames wait for a usable one' if use else 'not compared'
            self._drop('camera_info_bad', f'info:{key}', f'{topic}: {exc}; {then}', error=use)
            return
        self.counts['camera_info_ok'] += 1
        if key in self._info:
            if differences(cam, self._info[key]):
                self._warn_once(
                    f'info_changed:{key}', f'{topic}: CameraInfo changed; keeping the first one'
                )
            return
        self._info[key] = cam
        diff = differences(cam, self._given[key])
        default = self._calibration_source == 'the packaged EuRoC calibration'
        if diff and not (use and (default or key in self._unset_cameras)):
            then = 'using CameraInfo (camera_info: use)' if use else 'using the calibration'
            self._warn_once(
                f'info_mismatch:{key}',
                f'{topic}: CameraInfo differs from {self._calibration_source}: '
                f'{"; ".join(diff)}; {then}',
            )
        if use and not self._info_ready and len(self._info) == 2:
            calib = dataclasses.replace(
                self.calibration, cam0=self._info['left'], cam1=self._info['right']
            )
            with self.lock:
                self.calibration = calib
                self._recalibrate = True
                self._info_ready = True
                self.lock.notify()
            self.get_logger().info(
                f'cameras from CameraInfo: cam0 {describe(calib.cam0)}, cam1 '
                f'{describe(calib.cam1)}; T_BS and IMU from {self._calibration_source}'
            )

    def _make_estimator(self) -> Any:
        from adf_vio.vio.estimator import Estimator
        from adf_vio.vio.frontend import FrontEnd

        # The front end in a tap (always: publish_debug_image can be turned on while running).
        self.tap = _FeatureTap(FrontEnd(self.calibration, self.options.frontend))
        return Estimator(self.options, self.calibration, frontend=self.tap)

    def _setup_tf(self) -> None:
        if not self.p['publish_tf']:
            return
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.get_logger().warning(
                'tf2_msgs is not importable (it has no PyPI wheel): not publishing /tf and '
                '/tf_static; vio/odometry carries the same pose (scripts/build-ros-interfaces '
                "builds tf2_msgs into a source checkout's .venv)"
            )
            return
        self._tf_type = TFMessage
        self.tf_pub = self.create_publisher(TFMessage, '/tf', 100)
        static = self.create_publisher(TFMessage, '/tf_static', latched_qos())
        base = str(self.p['base_frame'])
        stamp = self.get_clock().now().nanoseconds  # the node's clock at start (sim time too)
        transforms = []
        for cam, frame in (
            (self.calibration.cam0, 'cam0_frame'),
            (self.calibration.cam1, 'cam1_frame'),
        ):
            T = np.asarray(cam.T_BS)
            q = convert.rotation_to_quat_wxyz(T[:3, :3])
            transforms.append(
                convert.transform_stamped(stamp, base, str(self.p[frame]), T[:3, 3], q)
            )
        static.publish(TFMessage(transforms=transforms))
        self._tf_static = static

    def _subscribe(self, key: str, reliable: bool) -> None:
        topic, msg_type = self.topics[key]
        if key in self.subs:
            self.destroy_subscription(self.subs.pop(key))
            self.entities_changed = True
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda _e, k=key: self._on_incompatible(k),
            message_lost=lambda e, k=key: self._on_lost(k, e),
        )
        depth = int(self.p['qos_depth']) * (10 if key == 'imu' else 1)  # IMU: 10x the rate
        qos = sensor_qos(reliable, depth)
        cb = self._on_imu if key == 'imu' else (lambda m, k=key: self._on_image(k, m))
        self.subs[key] = self.create_subscription(msg_type, topic, cb, qos, event_callbacks=events)
        self.reliable[key] = reliable
        self.names[key] = self.subs[key].topic_name  # after remapping (-r /imu0:=/imu/data)
        self.get_logger().info(
            f'subscribed to {self.names[key]} ({_topic_type(msg_type)}, {describe_qos(qos)})'
        )

    # ---------------------------------------------------------------------- callbacks
    def _on_incompatible(self, key: str) -> None:
        if str(self.p['qos_reliability']) == 'auto' and self.reliable.get(key):
            self._switch.add(key)
        else:
            self._warn_once(
                f'incompatible:{key}',
                f'{self.names[key]}: a publisher has incompatible QoS '
                f'({publishers_description(self, self.names[key])})',
            )

    def _on_lost(self, key: str, event: Any) -> None:
        n = int(getattr(event, 'total_count_change', 1))
        with self.lock:
            self.drops[f'dds_lost_{key}'] += n

    def _drop(self, cause: str, warn_key: str, text: str, error: bool = False) -> None:
        """Count a dropped message by its cause; say it once (per ``warn_key``)."""
        with self.lock:
            self.drops[cause] += 1
        self._warn_once(warn_key, text, error=error)

    def _bad_message(self, key: str, exc: Exception, topic: str | None = None) -> None:
        """A message a callback could not handle: counted (``bad_message``), never raised (an
        exception out of a callback stops the executor)."""
        topic = topic or self.names.get(key, key)
        self._drop(
            'bad_message',
            f'bad:{key}',
            f'{topic}: unusable message ({type(exc).__name__}: {exc}); skipped (counted)',
            error=True,
        )

    def _on_imu(self, msg: Imu) -> None:
        try:
            self._take_imu(msg)
        except Exception as exc:
            self._bad_message('imu', exc)

    def _take_imu(self, msg: Imu) -> None:
        self._received('imu', time.monotonic())
        self.counts['imu_in'] += 1
        try:
            sample = convert.imu_to_sample(msg)
        except convert.NonFiniteError as exc:
            text = f'{self.names["imu"]}: {exc}; skipped (counted)'
            self._drop('imu_nonfinite', 'imu_nonfinite', text)
            return
        self.counts['imu_ok'] += 1
        with self.lock:
            self.sequencer.push_imu(sample)
            self.lock.notify()

    def _on_image(self, key: str, msg: Image | CompressedImage) -> None:
        try:
            self._take_image(key, msg)
        except Exception as exc:
            self._bad_message(key, exc)

    def _to_mono8(self, key: str, msg: Image | CompressedImage) -> np.ndarray | None:
        """The message's grey image, or None (dropped: counted by cause, said once)."""
        topic = self.names[key]
        try:
            if isinstance(msg, CompressedImage):
                return convert.compressed_to_mono8(msg)
            return convert.image_to_mono8(msg)
        except convert.TruncatedError as exc:
            text = f'{topic}: {exc}; frames dropped (counted)'
            self._drop('image_truncated', f'trunc:{key}', text, error=True)
        except convert.EncodingError as exc:
            kind = msg.format if isinstance(msg, CompressedImage) else msg.encoding
            text = f'{topic}: {exc}; frames dropped (counted)'
            self._drop('bad_encoding', f'enc:{key}:{kind}', text, error=True)
        return None

    def _take_image(self, key: str, msg: Image | CompressedImage) -> None:
        now = time.monotonic()
        self._received(key, now)
        self.counts[f'{key}_in'] += 1
        topic = self.names[key]
        img = self._to_mono8(key, msg)
        if img is None:
            return
        if not self._info_ready:
            with self.lock:
                self.drops['no_camera_info'] += 1
            self._warn_once(
                'no_camera_info',
                f'{topic}: waiting for CameraInfo on {" and ".join(self._info_topics.values())} '
                '(camera_info: use); frames dropped until then (counted)',
            )
            return
        cam = self.calibration.cam0 if key == 'left' else self.calibration.cam1
        if img.shape != (cam.height, cam.width):
            with self.lock:
                self.drops['bad_size'] += 1
            self._warn_once(
                f'size:{key}',
                f'{topic}: image size {img.shape[1]}x{img.shape[0]} differs from the calibration '
                f'{cam.width}x{cam.height}; frames dropped (counted)',
                error=True,
            )
            return
        stamp = convert.stamp_to_ns(msg.header.stamp)
        self.counts[f'{key}_ok'] += 1
        with self.lock:
            frame = self.pairer.add(key, stamp, img)
            if frame is not None:
                self.counts['frames_in'] += 1
                self._arrival[frame.stamp_ns] = now
                if len(self._arrival) > 64:
                    self._arrival.pop(next(iter(self._arrival)))
                self.sequencer.push_frame(frame)
                self.lock.notify()

    def _on_reset(self, request: Any, response: Any) -> Any:
        with self.lock:
            self._reset_requested = 'reset service'
            self.lock.notify()
        response.success = True
        response.message = 'reset requested'
        self.get_logger().info('reset requested through vio/reset')
        return response

    # ---------------------------------------------------------------------- worker
    def _work(self) -> None:
        try:
            self._work_loop()
        finally:
            self._worker_cpu_s = time.thread_time()

    def _work_loop(self) -> None:
        while self._running:
            with self.lock:
                if self._reset_requested is not None:
                    # The queued items stay: they are in order and feed the new start-up.
                    reason, self._reset_requested = self._reset_requested, None
                    item: Any = ('reset', reason)
                elif self._recalibrate:
                    self._recalibrate = False
                    item = ('recalibrate', 'cameras from CameraInfo')
                else:
                    item = self._next_in_order()
                if item is None:
                    self.lock.wait(timeout=0.01)
                    continue
            try:
                self._process(item)
            except AdfVioError as exc:
                self.get_logger().error(f'estimator: {exc}; resetting')
                self._safe_reset(str(exc))
            except Exception as exc:  # keep the node alive, say what happened
                self.get_logger().error(
                    f'estimator failed: {type(exc).__name__}: {exc}; resetting'
                )
                self._safe_reset(f'{type(exc).__name__}')

    def _next_in_order(self) -> Any:
        """The next item for the estimator (with the lock held), or None: the sequencer's
        stamp order, with the time offset estimated the IMU clock's (:class:`ImuClockOrder`),
        and the reset after a time jump once the old pass is out."""
        while True:
            if self._ordered:
                return self._ordered.popleft()
            if self.sequencer.jumped_back:
                if any(self._order.pending):
                    self._ordered.extend(self._order.flush())
                    continue
                self.sequencer.jumped_back = False
                self._order.clear()  # the new pass's samples are older than the last one out
                return ('reset', 'time jumped back (bag loop?)')
            item = self.sequencer.pop()
            if item is None or not self.estimator.options.online_calibration.estimate_time_offset:
                return item
            self._ordered.extend(self._order.push(item))

    def pending(self) -> tuple[int, int]:
        """(IMU samples, frames) waiting (the lock held): in the sequencer, in the IMU
        clock's order and taken out of it but not yet processed."""
        imu, frames = self.sequencer.pending
        held_imu, held_frames = self._order.pending
        ready = sum(1 for it in self._ordered if isinstance(it, StereoFrame))
        return (
            imu + held_imu + len(self._ordered) - ready,
            frames + held_frames + ready,
        )

    def _safe_reset(self, reason: str) -> None:
        self.counts['resets_node'] += 1
        try:
            self.estimator.reset(reason)
        except Exception as exc:  # pragma: no cover - last resort
            self.get_logger().error(f'reset failed ({exc}); re-creating the estimator')
            self.estimator = self._make_estimator()

    def _process(self, item: Any) -> None:
        if isinstance(item, tuple) and item[0] == 'recalibrate':
            self.estimator = self._make_estimator()
            return
        if isinstance(item, tuple):
            self.get_logger().warning(f'resetting the estimator: {item[1]}')
            self._safe_reset(item[1])
            self._last_frame_ns = self._imu_only_ns = None
            return
        if isinstance(item, ImuSample):
            self.counts['imu_processed'] += 1
            self._last_gyro = item.gyro
            out = self.estimator.feed_imu(item)
            if out is not None and self.p['publish_imu_odometry'] and self.imu_odom_pub:
                # the filter's covariance and gyro bias at this sample (ImuOutput carries
                # neither; no flush: the filter's arithmetic must not depend on this output);
                # at 200 Hz the message is serialised by hand (convert.odometry_cdr)
                state = self.estimator.state
                values = self._odometry_values(
                    out,
                    None if state is None else state.pose_covariance(flush=False),
                    None if state is None else state.x[BW_],
                )
                if values is not None:
                    frames = str(self.p['odom_frame']), str(self.p['base_frame'])
                    cdr = convert.odometry_cdr(int(out.stamp_ns), *frames, values)
                    self.imu_odom_pub.publish(cdr)
            self._imu_only_status(item.stamp_ns, out)
            return
        frame: StereoFrame = item
        self._last_frame_ns = frame.stamp_ns
        self._imu_only_ns = None
        t0 = time.perf_counter()
        self._cpu0 = time.thread_time()
        out = self.estimator.feed_stereo(frame)
        self.counts['frames_processed'] += 1
        odom = self._odometry(out) if out is not None else None
        if odom is not None:
            self.odom_pub.publish(odom)
            self._publish_path(odom)
            self._publish_tf(out)
        if self.p['publish_debug_image'] and self.debug_pub is not None:
            self._publish_debug(frame)
        arrival = self._arrival.pop(frame.stamp_ns, None)
        if arrival is not None:
            self._latency_ms.append((time.monotonic() - arrival) * 1e3)
        self._last_state = 'no output' if out is None else str(getattr(out, 'status', ''))
        self._publish_status(frame.stamp_ns, out, odom is not None, t0, arrival)

    def _imu_only_status(self, stamp_ns: int, out: Any) -> None:
        """Say on vio/status that the filter propagates on IMU alone (no frame for a while)."""
        if self._last_frame_ns is None or out is None:
            return  # not started: the status waits for the first frames
        silent_s = (stamp_ns - self._last_frame_ns) * 1e-9
        if silent_s < float(self.p['camera_timeout_s']):
            return
        every_ns = int(float(self.p['imu_only_status_s']) * 1e9)
        if self._imu_only_ns is not None and stamp_ns - self._imu_only_ns < every_ns:
            return
        if self._imu_only_ns is None:
            self.get_logger().warning(
                f'no stereo frame for {silent_s:.1f} s of stream time: propagating on IMU only'
            )
        self._imu_only_ns = stamp_ns
        self.counts['imu_only_status'] += 1
        self._publish_status(stamp_ns, None, False, None, None, state='imu_only')

    def _odometry(self, out: Any) -> Odometry | None:
        """The Odometry message of a frame's output (None when it is not finite)."""
        values = self._odometry_values(out)
        if values is None:
            return None
        frames = str(self.p['odom_frame']), str(self.p['base_frame'])
        return convert.odometry_from_values(int(out.stamp_ns), *frames, values)

    def _odometry_values(
        self,
        out: Any,
        pose_covariance: np.ndarray | None = None,
        gyro_bias: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """:func:`~adf_vio.ros.convert.odometry_values` of an output (or of the covariance and
        gyro bias given, for outputs that carry none); None when they are not finite (counted,
        warned, and the estimator reset)."""
        position = np.asarray(out.position, dtype=np.float64)
        q = np.asarray(out.orientation_wxyz, dtype=np.float64)
        velocity = getattr(out, 'velocity', None)
        cov = (
            pose_covariance
            if pose_covariance is not None
            else getattr(out, 'pose_covariance', None)
        )
        vcov = getattr(out, 'velocity_covariance', None)
        if vcov is None:
            vcov = self._velocity_covariance()
        if gyro_bias is None:
            gyro_bias = getattr(out, 'gyro_bias', None)
        omega = None
        if self._last_gyro is not None:
            omega = self._last_gyro - (np.asarray(gyro_bias) if gyro_bias is not None else 0.0)
        imu = self.calibration.imu
        omega_cov = np.eye(3) * (imu.gyro_noise_density**2 * imu.rate_hz)
        values = None
        if np.linalg.norm(q) >= 1e-9:
            values = convert.odometry_values(
                position,
                q,
                velocity_world=None if velocity is None else np.asarray(velocity, np.float64),
                pose_covariance=None if cov is None else np.asarray(cov, dtype=np.float64),
                velocity_covariance_world=None if vcov is None else np.asarray(vcov, np.float64),
                angular_velocity_body=omega,
                angular_velocity_covariance=omega_cov,
            )
        if values is None or not np.all(np.isfinite(values)):
            with self.lock:
                self.drops['nonfinite_output'] += 1
            self._warn_once(
                'nonfinite_output', 'estimator output is not finite: not published, resetting'
            )
            self._safe_reset('non-finite output')
            return None
        return values

    def _velocity_covariance(self) -> np.ndarray | None:
        """The filter's 3x3 covariance of v_BinW (the Output carries only the pose block)."""
        state = getattr(self.estimator, 'state', None)
        if state is None:
            return None
        from adf_vio.vio.state import V_

        return np.array(state.P[V_, V_], dtype=np.float64)

    def _publish_path(self, odom: Odometry) -> None:
        # Serialised by hand: rclpy takes ~100 ms for a Path of 2000 poses, this ~2 ms.
        stamp, position, q = convert.odometry_to_arrays(odom)
        with self.lock:  # path_max_length can change (_resize_path)
            n = self._path_len
            if n == len(self._path[0]):  # full: drop the oldest
                for a in self._path:
                    a[:-1] = a[1:]
                n -= 1
            for a, v in zip(self._path, (stamp, position, q), strict=True):
                a[n] = v
            self._path_len = n = n + 1
            stamps, positions, orientations = (a[:n].copy() for a in self._path)
        frame = str(self.p['odom_frame'])
        self.path_pub.publish(convert.path_cdr(stamp, frame, stamps, positions, orientations))

    def _publish_tf(self, out: Any) -> None:
        if self.tf_pub is None or not self.p['publish_tf']:
            return
        tf = convert.transform_stamped(
            int(out.stamp_ns),
            str(self.p['odom_frame']),
            str(self.p['base_frame']),
            np.asarray(out.position, dtype=np.float64),
            np.asarray(out.orientation_wxyz, dtype=np.float64),
        )
        self.tf_pub.publish(self._tf_type(transforms=[tf]))

    def _publish_debug(self, frame: StereoFrame) -> None:
        from adf_vio.vio.frontend import draw_tracks

        if self.tap is None or self.tap.last is None:
            return
        img = draw_tracks(frame, self.tap.last, self.tap.previous)
        msg = convert.mono8_to_image(img, frame.stamp_ns, str(self.p['cam0_frame']), 'bgr8')
        self.debug_pub.publish(msg)

    def _online_calibration(self, stamp_ns: int) -> dict[str, Any]:
        """The online calibration's estimates (empty when off); logged every 10 s of stream
        time while they move (td by 0.1 ms, the extrinsics by 0.02 deg or 1 mm or more)."""
        est = self.estimator.calibration_estimates()
        if not est:
            return est
        from adf_vio.vio.calib import format_calibration

        keys = ('time_offset_s', 'rotation_correction_deg', 'translation_correction_m')
        now = [float(est.get(k, 0.0)) for k in keys]
        last_ns, last = self._calib_logged
        if last_ns is None or stamp_ns - last_ns >= 10_000_000_000:
            moved = last is None or any(
                abs(a - b) >= tol for a, b, tol in zip(now, last, (1e-4, 0.02, 1e-3), strict=True)
            )
            if moved:
                self.get_logger().info(format_calibration(est))
            self._calib_logged = (stamp_ns, now if moved else last)
        return est

    def _publish_status(
        self,
        stamp_ns: int,
        out: Any,
        published: bool,
        t0: float | None,
        arrival: float | None,
        *,
        state: str | None = None,
    ) -> None:
        now = time.monotonic()
        with self.lock:
            drops = dict(self.drops)
            pending_imu, pending_frames = self.pending()
        if state is None:
            state = str(getattr(out, 'status', 'no output')) if out is not None else 'no output'
        status = {
            'stamp_ns': int(stamp_ns),
            'published': published,
            'state': state,
            'n_tracks': int(getattr(out, 'n_tracks', 0) or 0) if out is not None else 0,
            'timings_ms': {
                k: round(float(v), 3) for k, v in (getattr(out, 'timings_ms', None) or {}).items()
            },
            'resets': int(getattr(self.estimator, 'reset_count', 0)),
            'reset_reason': str(getattr(self.estimator, 'reset_reason', '')),
            'process_ms': None if t0 is None else round((time.perf_counter() - t0) * 1e3, 3),
            'process_cpu_ms': (
                None if t0 is None else round((time.thread_time() - self._cpu0) * 1e3, 3)
            ),
            'queue_ms': None if arrival is None else round((now - arrival) * 1e3, 3),
            'counts': dict(self.counts),
            'drops': drops,
            'dropped_total': int(sum(drops.values())),
            'pending': {'imu': pending_imu, 'frames': pending_frames},
            'streams': self._streams(),
        }
        if state == 'imu_only' and self._last_frame_ns is not None:
            status['since_frame_s'] = round((stamp_ns - self._last_frame_ns) * 1e-9, 3)
        calibration = self._online_calibration(stamp_ns) if out is not None else {}
        if calibration:
            status['online_calibration'] = calibration
        noise = self.estimator.noise_estimates(trace=False) if out is not None else {}
        if noise:  # adaptive_noise on: the learned densities
            status['imu_noise'] = noise
        self.status_pub.publish(String(data=json.dumps(status)))
        if self.p['log_frame_status']:
            self.get_logger().info(
                f'frame {stamp_ns}: {state}, {status["n_tracks"]} tracks, process '
                f'{status["process_ms"]} ms, queue {status["queue_ms"]} ms, '
                f'dropped {status["dropped_total"]}'
            )

    def _streams(self) -> dict[str, str]:
        """Topic -> ``waiting`` (nothing yet), ``receiving`` or ``stopped``."""
        return {
            self.names[key]: 'stopped'
            if key in self._stopped
            else ('receiving' if key in self._last_rx else 'waiting')
            for key in self.topics
        }

    def _publish_streams_event(self, event: str, keys: list[str]) -> None:
        """A vio/status message for a stream that stopped or came back (``stamp_ns`` null)."""
        with self.lock:
            counts, drops = dict(self.counts), dict(self.drops)
        status = {
            'stamp_ns': None,
            'event': event,
            'topics': [self.names[k] for k in keys],
            'streams': self._streams(),
            'counts': counts,
            'drops': drops,
            'dropped_total': int(sum(drops.values())),
        }
        self.status_pub.publish(String(data=json.dumps(status)))

    def _received(self, key: str, now: float) -> None:
        """Note a message on a stream; a stream reported stopped is announced back once."""
        if key in self._stopped:
            gap = now - self._last_rx.get(key, now)
            self._stopped.discard(key)
            self.get_logger().info(f'{self.names[key]}: messages again after {gap:.1f} s')
            self._publish_streams_event('streams_resumed', [key])
        self._last_rx[key] = now

    # -------------------------------------------------------------------- diagnostics
    def _warn_once(self, key: str, text: str, error: bool = False) -> None:
        if key in self._warned:
            return
        self._warned.add(key)
        # one call site per severity: rclpy refuses a call site whose severity changes
        if error:
            self.get_logger().error(text)
        else:
            self.get_logger().warning(text)

    def _publish_diagnostics(self) -> None:
        try:
            self.diag_pub.publish(self.diagnostics.message())
        except Exception as exc:  # a timer's exception would stop the executor
            self._warn_once('diagnostics', f'/diagnostics not published: {exc!r}', error=True)

    def _housekeeping(self) -> None:
        self._housekeeping_ticks += 1
        if os.getppid() != self._ppid and not self.stop_requested:
            # The parent (ros2 launch, ros2 run) is gone, killed or crashed: do not stay on as
            # an orphan that keeps publishing /tf.
            self.get_logger().warning(f'parent process {self._ppid} exited: stopping')
            self.stop_requested = True
        if not self._clock_seen and self.get_clock().now().nanoseconds:
            # The stream checks count from here: the time before the clock came is not theirs.
            self._clock_seen = True
            self._started = time.monotonic()
            self._diagnose_ticks = 0
            self.get_logger().info('/clock came: ROS time runs (use_sim_time)')
        if self._trim is not None and self._housekeeping_ticks % 5 == 0:
            self._trim(0)  # once a second: freed image buffers go back to the OS
        self._find_compressed()
        for key in sorted(self._switch):
            self._switch.discard(key)
            topic = self.names[key]
            self.get_logger().warning(
                f'{topic}: a best-effort publisher appeared; re-subscribing best effort '
                f'({publishers_description(self, topic)})'
            )
            self._subscribe(key, reliable=False)

    def _find_compressed(self) -> None:
        """Subscribe to ``<image topic>/compressed`` when only that one has publishers."""
        for key in ('left', 'right'):
            topic, msg_type = self.topics[key]
            if key in self._last_rx or msg_type is not Image:
                continue
            try:  # the name after remapping (-r /cam0/image_raw:=/left/image_raw)
                full = self.resolve_topic_name(topic)
            except Exception:  # pragma: no cover - an invalid name fails at subscribe already
                continue
            alt = full + '/compressed'
            if self.count_publishers(full) or not self.count_publishers(alt):
                continue
            types = {i.topic_type for i in self.get_publishers_info_by_topic(alt)}
            if types != {'sensor_msgs/msg/CompressedImage'}:
                continue
            self.get_logger().info(
                f'no publisher on {full}, but {alt} (sensor_msgs/msg/CompressedImage) has '
                f'{publishers_description(self, alt)}: subscribing to {alt} instead'
            )
            self.topics[key] = (alt, CompressedImage)
            self._subscribe(key, reliable=self.reliable[key])

    def _diagnose(self) -> None:
        if not self._clock_seen:
            clock = self.resolve_topic_name('/clock')
            self.get_logger().warning(
                f'waiting for {clock} (use_sim_time is true and nothing was published on it '
                f'yet: ROS time stands at 0); the stream checks start when it comes'
            )
            return
        now = time.monotonic()
        wait = float(self.p['wait_warning_s'])
        log = self.get_logger()
        # not before a whole period since the start (or since /clock came, with sim time)
        early = now - self._started < 0.9 * wait
        waiting = [] if early else [k for k in self.topics if k not in self._last_rx]
        # Said at 1, 2, 4, 8 ... times the period (then every 64): a topic that never comes
        # should not fill the log.
        self._diagnose_ticks += 0 if early else 1
        ticks = self._diagnose_ticks
        if waiting and (ticks & (ticks - 1) == 0 or ticks % 64 == 0):
            for key in waiting:
                topic, msg_type = self.names[key], self.topics[key][1]
                qos = 'reliable' if self.reliable[key] else 'best effort'
                log.warning(
                    f'nothing received on {topic} ({_topic_type(msg_type)}, subscribed {qos}) '
                    f'after {now - self._started:.0f} s; {publishers_description(self, topic)}'
                )
        stopped = [
            k for k, t in self._last_rx.items() if now - t > wait and k not in self._stopped
        ]
        if stopped:
            # Said once; quiet until the stream returns (vio/status keeps the state).
            self._stopped.update(stopped)
            gap = min(now - self._last_rx[k] for k in stopped)
            topics = ', '.join(self.names[k] for k in stopped)
            imu_only = 'imu' not in self._stopped and any(k != 'imu' for k in stopped)
            extra = ' (propagating on IMU only)' if imu_only else ''
            log.warning(
                f'no message on {topics} for {gap:.1f} s{extra}: stream(s) stopped; '
                'quiet until they return (vio/status "streams" has the state)'
            )
            self._publish_streams_event('streams_stopped', stopped)
        with self.lock:
            drops = {k: v for k, v in self.drops.items() if v}
        if drops and drops != getattr(self, '_last_drops', None):
            self._last_drops = drops
            log.warning(f'dropped so far: {json.dumps(drops)}')

    def shutdown(self) -> None:
        """Stop the worker and log a summary."""
        self._running = False
        with self.lock:
            self.lock.notify_all()
        self.worker.join(timeout=5.0)
        cpu = {
            'wall_s': round(time.monotonic() - self._started, 1),
            'process_s': round(time.process_time(), 1),
            'worker_s': round(self._worker_cpu_s, 1),
        }
        text = (
            f'summary: counts {json.dumps(dict(self.counts))}, '
            f'drops {json.dumps(dict(self.drops))}, cpu {json.dumps(cpu)}'
        )
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after SIGINT the context is gone and rosout with it
            print(f'[INFO] [vio_node]: {text}', file=sys.stderr, flush=True)


def make_executor(kind: str) -> Any:
    """The executor named by the ``executor`` parameter (``events`` or ``single``)."""
    if kind == 'single':
        return rclpy.executors.SingleThreadedExecutor()
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # an rclpy older than Jazzy 7.1
            rclpy.logging.get_logger('vio_node').warning(
                'executor events: rclpy.experimental.EventsExecutor is not in this rclpy; '
                'using the SingleThreadedExecutor'
            )
            return rclpy.executors.SingleThreadedExecutor()
        return EventsExecutor()
    msg = f'parameter executor must be events or single, got {kind!r}'
    raise ConfigError(msg)


def spin(node: VioNode, kind: str, stop: threading.Event | None = None) -> None:
    """Run ``node``'s callbacks until ``stop`` is set (SIGINT, SIGTERM) or the context ends.

    In short ``spin_once`` steps: ``EventsExecutor.spin()`` keeps the GIL while it waits and
    would starve the estimator's worker thread; ``spin_once`` releases it (measured). After
    a subscription was re-created (``node.entities_changed``) the node is re-added. The node
    leaves the executor before this returns, also on an error: an ``EventsExecutor``
    destroyed with the node's callbacks still in it aborts the process.
    """
    executor = make_executor(kind)
    try:
        executor.add_node(node)
        while node.context.ok() and not node.stop_requested:
            if stop is not None and stop.is_set():
                break
            executor.spin_once(timeout_sec=0.1)
            if node.entities_changed:
                node.entities_changed = False
                executor.remove_node(node)
                executor.add_node(node)
    finally:
        executor.remove_node(node)


def heap_trimmer() -> Any:
    """glibc's ``malloc_trim`` (gives the heap's free pages back to the OS), or None elsewhere.

    glibc keeps freed blocks for reuse, so a queue of images that filled once would keep its
    pages: in a 10 min soak the node's RSS stepped up 188 -> 208 MB (+11 %) after stretches of
    frames queued. The node trims once a second (``_housekeeping``), so its RSS follows what
    is in use. A fixed ``M_MMAP_THRESHOLD`` below one image did the same, but then each of
    OpenCV's large temporary buffers was a fresh ``mmap``: 2600 page faults and about 6 ms of
    CPU per frame more (measured: the four LK calls and two CLAHE of a frame, 10.8 -> 17.2 ms
    CPU), which the node paid in latency.
    """
    import ctypes

    try:  # the process's own symbols: libc is among them (no ldconfig run to find it)
        trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


def main(argv: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT; returns 0 on a clean shutdown, 1 on a configuration error.

    SIGINT and SIGTERM only set a flag that the spin loop reads (rclpy's own handler is not
    installed): rclpy's handler shut the context down under the starting node or the
    spinning executor, and a Ctrl-C at the wrong moment then ended in an RCLError or in an
    abort ("Destroying callback manager with callbacks remaining"). The node now stops in
    order: leave the executor, stop the worker, destroy the node, shut rclpy down.
    """
    import signal

    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    profile = ensure_dds_profile()
    args = list(argv) if argv is not None else sys.argv
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl's argument parser: a bad --ros-args or params file
        text = ' '.join(str(exc).split())
        print(f'[ERROR] [vio_node]: bad ROS arguments: {text}', file=sys.stderr, flush=True)
        return 1
    if profile:
        rclpy.logging.get_logger('vio_node').info(
            f'Fast DDS profile {profile} (16 MB SHM segment)'
        )
    node = None
    code = 0
    try:
        node = VioNode(args)
        spin(node, str(node.p['executor']), stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except AdfVioError as exc:
        rclpy.logging.get_logger('vio_node').error(str(exc))
        code = 1
    except (ParameterException, NameValidationException) as exc:  # rclpy's (use_sim_time)
        rclpy.logging.get_logger('vio_node').error(' '.join(str(exc).split()))
        code = 1
    except ModuleNotFoundError as exc:  # a dependency loaded late (cv2 by the estimator)
        from adf_vio.ros.deps import missing_module_text

        rclpy.logging.get_logger('vio_node').error(missing_module_text(exc.name or str(exc)))
        code = 1
    except Exception:
        # The context was shut down under the node being built (RCLError 'context is not
        # valid'), by an external shutdown: an interruption, not a crash.
        if rclpy.ok():
            raise
        print('[INFO] [vio_node]: interrupted while starting', file=sys.stderr, flush=True)
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
