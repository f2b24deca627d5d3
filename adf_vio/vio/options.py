"""Typed estimator options: frozen dataclasses, loaded from one YAML (config/euroc.yaml).

Every field has a documented default; the YAML mirrors the nesting. Unknown keys raise
:class:`~adf_vio.errors.ConfigError` listing the valid ones. :func:`options_to_flat` and
:func:`options_from_flat` map the options to dotted keys (``visual.pixel_sigma``) of plain
scalars, for ROS parameters.
"""

from __future__ import annotations

import dataclasses
import logging
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adf_vio.errors import ConfigError
from adf_vio.vio.frontend import FrontEndOptions

log = logging.getLogger(__name__)

Scalar = bool | int | float | str | tuple[float, ...]


@dataclass(frozen=True)
class NoiseOptions:
    """IMU noise model: the calibration's densities (or these overrides) times the scales.

    T_a (the diagonal accelerometer correction) is a constant with an initial uncertainty.

    Attributes:
        gyro_noise_density: Gyroscope white noise [rad/s/sqrt(Hz)]; <= 0 takes the calibration.
        accel_noise_density: Accelerometer white noise [m/s^2/sqrt(Hz)]; <= 0: calibration.
        gyro_random_walk: Gyro bias random walk [rad/s^2/sqrt(Hz)]; <= 0: calibration.
        accel_random_walk: Accel bias random walk [m/s^3/sqrt(Hz)]; <= 0: calibration.
        noise_scale: Factor on the two white-noise densities [-].
        gyro_random_walk_scale: Factor on the gyro random walk [-]. 20: the real V1_01_easy
            gyro bias wanders (y 0.017-0.025 rad/s between 20 s windows), and 2 left its
            orientation over-confident (semi-real projections, 30 s from 0 s / 60 s:
            orientation NEES 7.5 / 5.6 at 10, 2.3 / 3.9 at 20).
        accel_random_walk_scale: Factor on the accelerometer random walk [-]. 1: the slow
            accelerometer error of the real V1_01_easy stream is bounded, and
            ``accel_markov_std`` models it; a random walk loose enough for it (x20) let the
            bias of the synthetic flights wander (V1_02_medium RMS ATE 0.0317 m, median of 5
            perturbed runs; 0.0238 m with x1 and the Gauss-Markov term).
        gyro_vibration: Rotor vibration as a white gyro noise [rad/s/sqrt(Hz)], added in
            quadrature to the scaled density (0: none). 2e-3: the real V1_01_easy gyro
            residual is not white: averaged over T its std times sqrt(T) (the density of a
            white noise with that average) is 0.9-1.2e-3 at T = 50 ms but 1.8-2.0e-3 (worst
            axis, y) at 0.5-2 s, the time over which tracks and trail constrain the attitude
            (12x the datasheet's 1.7e-4). The former 1.1e-3 (its 50 ms value) left the
            vibrating V1_02_medium over-confident (position NEES 7.7, RMS ATE 0.042 m; 2e-3:
            5.0, 0.036 m).
        accel_vibration: The same for the accelerometer [m/s^2/sqrt(Hz)]. 0.02: V1_01_easy's
            0.09 m/s^2 over 50 ms times sqrt(0.05 s); 10x the datasheet's 0.002.
        accel_markov_std: Std of a slow, bounded accelerometer error ``c_a`` beside the bias
            (a first-order Gauss-Markov process, three more states) [m/s^2] (0: none).
            0.05 with a time constant of 5 s: the real V1_01_easy residual against its ground
            truth, averaged over 2 / 5 / 20 s, exceeds the simulated IMU error (vibration and
            datasheet random walks) by 0.020 / 0.014 / 0.005 (x), 0.056 / 0.051 / 0.034 (y)
            and 0.043 / 0.036 / 0.007 m/s^2 (z), about ``g dtheta`` of a 0.3 deg attitude
            wander of the ground truth; this process gives 0.047 / 0.043 / 0.031 m/s^2.
            With real images on a real flight (no ground-truth error in the images) a lower
            value may fit better; 0 leaves the random walk alone.
        accel_markov_time: Its time constant [s] (``Q dt`` is first order in dt / tau: keep it
            well above the IMU interval).
    """

    gyro_noise_density: float = -1.0
    accel_noise_density: float = -1.0
    gyro_random_walk: float = -1.0
    accel_random_walk: float = -1.0
    noise_scale: float = 2.0
    gyro_random_walk_scale: float = 20.0
    accel_random_walk_scale: float = 1.0
    gyro_vibration: float = 2e-3
    accel_vibration: float = 0.02
    accel_markov_std: float = 0.05
    accel_markov_time: float = 5.0


@dataclass(frozen=True)
class InitOptions:
    """Start-up.

    Attributes:
        gravity_samples: Accelerometer samples averaged for the gravity direction [-].
        static_accel_std: Below this accel std over the window the start counts as at rest
            [m/s^2].
        static_gyro_std: ... and below this gyro std per axis [rad/s] ...
        static_gyro_norm: ... and the mean rate below this [rad/s] (it includes the gyro bias:
            EuRoC's is 0.08 rad/s). The IMU cannot tell rest from constant velocity, so 'at
            rest' only sets the gyro bias and the attitude prior; the velocity starts broad and
            is pinned by the image-based zero-velocity updates when the images are still.
        velocity_std: Initial velocity std [m/s] (the paper: var 1e-6 from a known rest).
        velocity_body: Initial velocity in the body frame at the start [m/s] (3 numbers; zero
            by default: set it, with ``velocity_std``, when the start velocity is known).
        orientation_var: Initial roll/pitch variance of each quaternion component at rest [-]
            (angle variance = 4x this). Gravity from a static window is good to ~0.5 deg.
        orientation_var_moving: The same for a start in motion [-] (the paper: 1e-3).
        yaw_var: Extra variance of the yaw-rotating quaternion direction [-].
        gyro_bias_std: Initial gyro bias std [rad/s].
        accel_bias_std: Initial accel bias std [m/s^2]. 0.4: the real V1_01_easy ADIS16448
            reads (-0.02, 0.37, 0.07) m/s^2 above its ground truth's specific force over the
            whole flight (a bias, or an accelerometer misalignment of 2 deg); 0.1 made it a
            3.7-sigma value and the tilt at start-up over-confident.
        accel_scale_std: Initial std of the diagonal T_a [-].
        gyro_bias_from_rest: When the start is at rest (IMU window quiet, confirmed by still
            images at the second frame), measure the gyro bias with the window's mean rate.
        gyro_bias_std_rest: The std of that measurement [rad/s].
    """

    gravity_samples: int = 20
    static_accel_std: float = 0.3
    static_gyro_std: float = 0.02
    static_gyro_norm: float = 0.15
    velocity_std: float = 1.0
    velocity_body: tuple[float, ...] = (0.0, 0.0, 0.0)
    orientation_var: float = 2.5e-5
    orientation_var_moving: float = 1e-3
    yaw_var: float = 1e-6
    gyro_bias_std: float = 0.03
    accel_bias_std: float = 0.4
    accel_scale_std: float = 0.005
    gyro_bias_from_rest: bool = True
    gyro_bias_std_rest: float = 0.002


@dataclass(frozen=True)
class TrailOptions:
    """Pose trail (HybVIO-like slots).

    Attributes:
        size: Number of past poses in the state [-] (HybVIO: 20).
        recent: How many of them are the most recent frames; the others keep older poses at
            growing spacing for a longer baseline [-].
    """

    size: int = 20
    recent: int = 14


@dataclass(frozen=True)
class VisualOptions:
    """Visual update.

    Attributes:
        pixel_sigma: Feature position noise std [px]. The front end's errors are not
            independent per observation: against ground-truth poses a KLT track's residuals
            have a lag-1 correlation of 0.88 (EuRoC-like bags MH_01, V1_02), smallest mid-track
            and largest at its ends (a drift), so 1.0 px (their RMS, 0.7-1.0 px per axis)
            made the filter over-confident (V1_02 position NEES 12.8); 1.5 px with 4 frames
            per track gives 3.2 / 6.4 / 1.6 on MH_01 / V1_02 / V2_01 at the same ATE.
        chi2_prob: Chi-square innovation gate probability [-] (HybVIO: 0.95).
        max_updates: Successful track updates per frame at most [-] (HybVIO EuRoC: 20).
        min_observations: Frames a track needs before it is used [-].
        max_track_length: A track this long is used (and restarted) even if still tracked.
        max_frames_per_track: Frames of a track used in its update at most, evenly spaced
            with the first and the last (0: all) [-]; bounds the update cost, and limits the
            over-counting of a track's correlated errors (see ``pixel_sigma``).
        min_depth: Triangulated depth in every observing camera at least [m].
        max_depth: ... at most [m].
        min_parallax: Angle between the extreme observation rays at least [rad].
        triangulation_iterations: Gauss-Newton iterations of the triangulation [-].
        max_reprojection_px: Triangulated point rejected above this RMS reprojection [px].
        startup_frames: For this many frames after start-up the reprojection check is off
            (the chi-square gate stays): starting in motion, the trail poses are off by
            centimetres per frame until the velocity is known [-].
        use_right: Use right-camera observations (stereo) [-].
        batch_linearize: Linearise all of a frame's candidate tracks at once, at the frame's
            prior state (vectorised; the sequential updates correct each innovation to first
            order); False relinearises each track after the previous update [-].
        spare_candidates: With batch_linearize, how many candidates beyond max_updates are
            linearised (replacements for rejected tracks) [-].
        ukf_retriangulate: In the moment-matching update, re-triangulate the point at every
            sigma point (PIVO's X(x)) instead of keeping the mean's triangulation [-].
        track_drift: Random-walk std per frame of a track's pixel position, common to both
            cameras (KLT drift: the tracked point slides over the texture and the stereo
            match follows it), added to ``pixel_sigma`` in each track's measurement
            covariance [px] (0: white errors only).
    """

    pixel_sigma: float = 1.5
    chi2_prob: float = 0.95
    max_updates: int = 20
    min_observations: int = 3
    max_track_length: int = 12
    max_frames_per_track: int = 4
    min_depth: float = 0.2
    max_depth: float = 60.0
    min_parallax: float = 0.005
    triangulation_iterations: int = 3
    max_reprojection_px: float = 4.0
    startup_frames: int = 10
    use_right: bool = True
    batch_linearize: bool = True
    spare_candidates: int = 10
    ukf_retriangulate: bool = False
    track_drift: float = 0.0


@dataclass(frozen=True)
class ZuptOptions:
    """Zero-velocity detection and updates.

    Attributes:
        enabled: Apply zero-velocity pseudo-measurements when stationary.
        pixel_threshold: Median feature motion between frames below this is still [px].
        gyro_threshold: ... and the mean gyro norm over the frame interval below [rad/s].
        velocity_sigma: Std of the zero-velocity pseudo-measurement [m/s].
    """

    enabled: bool = True
    pixel_threshold: float = 0.3
    gyro_threshold: float = 0.05
    velocity_sigma: float = 0.01


@dataclass(frozen=True)
class HealthOptions:
    """Health checks that reset the filter.

    Attributes:
        min_tracks: Fewer tracked features than this counts as 'lost' [-].
        max_lost_s: Reset after being lost this long [s].
        max_position_std: Reset when the position std exceeds this [m].
    """

    min_tracks: int = 8
    max_lost_s: float = 2.0
    max_position_std: float = 50.0


@dataclass(frozen=True)
class Options:
    """All estimator options.

    Attributes:
        prediction: 'ekf' (linearisation) or 'ukf' (moment matching, cubature rule).
        update: 'ekf', 'ukf' (moment matching of the visual measurement) or 'hybrid'
            (ukf until ``hybrid_frames`` frames have passed, ekf after).
        hybrid_frames: Frames of moment-matching update in hybrid mode [-].
        imu_integration: 'midpoint' (the mean of consecutive samples over their interval,
            second order) or 'forward' (each sample held until the next one).
        blas_threads: BLAS threads of the process, set when an Estimator is built (0: leave
            as is). The filter's matrices are small; multithreaded OpenBLAS made the test
            suite 15x slower on the 2-core machine (7 min 52 s vs 30 s).
        opencv_threads: OpenCV threads of the process, set when an Estimator is built (0: leave
            as is, OpenCV's own pool). Measured on the idle 2-core machine, results equal: the
            pool ran `adf-vio run` 15 % faster (wall) for 17 % more CPU, and in vio_node it
            halved the latency p95 (65 -> 33 ms) at the same CPU; 1 is the frugal choice on
            a machine with no core to spare.
        gravity: Gravity magnitude [m/s^2].
        noise, init, trail, visual, zupt, health: Sub-options.
        frontend: The front end's options (:class:`adf_vio.vio.frontend.FrontEndOptions`).
    """

    prediction: str = 'ukf'
    update: str = 'ekf'
    hybrid_frames: int = 40
    imu_integration: str = 'midpoint'
    blas_threads: int = 1
    opencv_threads: int = 0
    gravity: float = 9.81
    noise: NoiseOptions = field(default_factory=NoiseOptions)
    init: InitOptions = field(default_factory=InitOptions)
    trail: TrailOptions = field(default_factory=TrailOptions)
    visual: VisualOptions = field(default_factory=VisualOptions)
    zupt: ZuptOptions = field(default_factory=ZuptOptions)
    health: HealthOptions = field(default_factory=HealthOptions)
    frontend: FrontEndOptions = field(default_factory=FrontEndOptions)

    def __post_init__(self) -> None:
        if self.prediction not in ('ekf', 'ukf'):
            msg = f"options: prediction must be 'ekf' or 'ukf', got {self.prediction!r}"
            raise ConfigError(msg)
        if self.update not in ('ekf', 'ukf', 'hybrid'):
            msg = f"options: update must be 'ekf', 'ukf' or 'hybrid', got {self.update!r}"
            raise ConfigError(msg)
        if self.imu_integration not in ('midpoint', 'forward'):
            msg = (
                "options: imu_integration must be 'midpoint' or 'forward', "
                f'got {self.imu_integration!r}'
            )
            raise ConfigError(msg)
        if self.trail.size < 3 or not 1 <= self.trail.recent <= self.trail.size:
            msg = (
                f'options: trail.size must be >= 3 and 1 <= trail.recent <= trail.size, '
                f'got {self.trail.size} and {self.trail.recent}'
            )
            raise ConfigError(msg)
        if len(self.init.velocity_body) != 3:
            vb = self.init.velocity_body
            msg = f'options: init.velocity_body must be 3 numbers [m/s], got {vb}'
            raise ConfigError(msg)
        if not (self.noise.accel_markov_std >= 0 and self.noise.accel_markov_time > 0):
            no = self.noise
            msg = (
                'options: noise.accel_markov_std must be >= 0 and noise.accel_markov_time > 0, '
                f'got {no.accel_markov_std} and {no.accel_markov_time}'
            )
            raise ConfigError(msg)
        if self.visual.min_observations < 2:
            got = self.visual.min_observations
            msg = f'options: visual.min_observations must be >= 2, got {got}'
            raise ConfigError(msg)


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


#: Keys that were renamed, with what replaces them (named in the unknown-key error).
_RENAMED = {
    'random_walk_scale': (
        'split on 18 Dec into gyro_random_walk_scale and accel_random_walk_scale; the '
        "accelerometer's slow error is now accel_markov_std"
    ),
}


def _renamed_hint(keys: list[str]) -> str:
    """`` (old: what replaces it; ...)`` for the renamed ones among unknown (dotted) keys."""
    hints = [f'{k}: {_RENAMED[k.split(".")[-1]]}' for k in keys if k.split('.')[-1] in _RENAMED]
    return f' ({"; ".join(hints)})' if hints else ''


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set the dotted ``key`` (``'visual.pixel_sigma'``) in a nested mapping, in place."""
    node = data
    parts = key.split('.')
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value


def _build(cls: type, data: dict[str, Any], where: str) -> Any:
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        msg = f'{where}: unknown key(s) {", ".join(unknown)}; valid keys: {", ".join(names)}'
        raise ConfigError(msg + _renamed_hint(unknown))
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        tp = hints[name]
        key = f'{where}.{name}'
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, dict):
                msg = f'{key}: expected a mapping, got {value!r}'
                raise ConfigError(msg)
            kwargs[name] = _build(typing.cast(type, tp), value, key)
        else:
            kwargs[name] = _coerce(tp, value, key)
    return cls(**kwargs)


def _coerce(tp: Any, value: Any, key: str) -> Scalar:
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ('true', 'false'):
            return value.lower() == 'true'
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif tp is str and isinstance(value, str):
        return value
    elif (
        typing.get_origin(tp) is tuple
        and isinstance(value, (list, tuple))
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        return tuple(float(v) for v in value)
    msg = f'{key}: expected {getattr(tp, "__name__", str(tp))}, got {value!r}'
    raise ConfigError(msg)


def options_from_dict(data: dict[str, Any], where: str = 'options') -> Options:
    """Build :class:`Options` from a nested mapping (missing keys keep their defaults).

    Raises:
        ConfigError: An unknown key (the message lists the valid ones) or a wrong type.
    """
    opts: Options = _build(Options, data, where)
    return opts


def load_options(path: str | Path) -> Options:
    """Load options from a YAML file (config/euroc.yaml layout).

    Raises:
        ConfigError: The file is missing, not YAML, not a mapping, or has bad keys/values.
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        msg = f'{path}: cannot read the config file ({exc.strerror})'
        raise ConfigError(msg) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        msg = f'{path}: not valid YAML ({str(exc).splitlines()[0]})'
        raise ConfigError(msg) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        msg = f'{path}: expected a mapping at the top level'
        raise ConfigError(msg)
    return options_from_dict(data, str(path))


def options_to_dict(opts: Any) -> dict[str, Any]:
    """Nested plain dict of the options (for printing and JSON)."""
    return dataclasses.asdict(opts)


def options_to_flat(opts: Any, prefix: str = '') -> dict[str, Scalar]:
    """Flatten options to dotted keys of scalars, e.g. ``{'visual.pixel_sigma': 1.0}``."""
    flat: dict[str, Scalar] = {}
    for f in dataclasses.fields(opts):
        value = getattr(opts, f.name)
        key = f'{prefix}{f.name}'
        if dataclasses.is_dataclass(value):
            flat.update(options_to_flat(value, key + '.'))
        else:
            flat[key] = value
    return flat


def options_from_flat(flat: dict[str, Scalar], base: Options | None = None) -> Options:
    """Apply dotted-key overrides to ``base`` (default options).

    Raises:
        ConfigError: An unknown dotted key (the message lists the valid ones) or a bad type.
    """
    base = Options() if base is None else base
    data = options_to_dict(base)
    valid = options_to_flat(base)
    for key, value in flat.items():
        if key not in valid:
            msg = f'options: unknown key {key!r}; valid keys: {", ".join(sorted(valid))}'
            raise ConfigError(msg + _renamed_hint([key]))
        set_dotted(data, key, value)
    return options_from_dict(data)


def format_options(opts: Options) -> str:
    """The effective configuration, one ``key: value`` per line."""
    return '\n'.join(f'{k}: {v}' for k, v in options_to_flat(opts).items())


def format_changed_options(opts: Options) -> str:
    """The options that differ from the built-in defaults, one ``key: value`` per line.

    Each line gives the default in brackets; a header line says how many there are.
    """
    flat = options_to_flat(opts)
    default = options_to_flat(Options())
    changed = [f'  {k}: {v} (default {default[k]})' for k, v in flat.items() if v != default[k]]
    if not changed:
        return f'configuration: the built-in defaults ({len(flat)} options; -v lists them)'
    head = f'configuration: {len(changed)} of {len(flat)} options differ from the defaults'
    return '\n'.join([head + ' (-v lists all):', *changed])
