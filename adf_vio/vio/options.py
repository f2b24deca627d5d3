"""Typed estimator options: frozen dataclasses, loaded from one YAML (config/euroc.yaml).

Every field has a documented default; the YAML mirrors the nesting. Unknown keys raise
:class:`~adf_vio.errors.ConfigError` listing the valid ones. :func:`options_to_flat` and
:func:`options_from_flat` map the options to dotted keys (``visual.pixel_sigma``) of plain
scalars, for ROS parameters.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from adf_vio.errors import ConfigError

log = logging.getLogger(__name__)

Scalar = bool | int | float | str | tuple[float, ...]

#: ``sqrt(3)``: the default sigma-point distance of the moment-matching rules (``ukf_spread``).
SQRT3 = 1.7320508075688772

#: The moment-matching prediction's rules (``Options.ukf_rule``).
UKF_RULES = ('augmented', 'imu', 'tangent')


_EQUALIZE = ('none', 'hist', 'clahe')
#: The narrowest local mean of the shading removal [px]: about half the LK windows (15-21 px);
#: a narrower one takes the tracked texture with it.
_SHADING_MIN_SIGMA = 8.0


@dataclass(frozen=True)
class Range:
    """The values an option accepts: checked by the options and by vio_node's parameters.

    Numbers must be finite and within ``low`` / ``high`` (excluded when ``*_open``); ``odd``
    asks for an odd integer, ``zero`` also accepts 0 (off) outside the bounds; strings must be
    one of ``choices``; a sequence is checked item by item; ``inf`` also accepts +inf (off).
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    odd: bool = False
    zero: bool = False
    inf: bool = False

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` (a number, a string or a sequence of numbers) is in range."""
        if isinstance(value, (tuple, list)):
            return all(self.accepts(v) for v in value)
        if isinstance(value, str) or self.choices:
            return not self.choices or value in self.choices
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return True
        if (self.zero and value == 0) or (self.inf and value == math.inf):
            return True
        if not math.isfinite(value):
            return False
        lo, hi = self.low, self.high
        if lo is not None and (value < lo or (self.low_open and value == lo)):
            return False
        if hi is not None and (value > hi or (self.high_open and value == hi)):
            return False
        return not self.odd or value % 2 == 1

    def text(self) -> str:
        """The allowed values in words: ``> 0``, ``in [0, 1]``, ``one of a, b``, ``odd, >= 3``."""
        if self.choices:
            return f'one of {", ".join(self.choices)}'
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            left, right = '(' if self.low_open else '[', ')' if self.high_open else ']'
            bounds = f'in {left}{_number_text(lo)}, {_number_text(hi)}{right}'
        elif lo is not None:
            bounds = f'{">" if self.low_open else ">="} {_number_text(lo)}'
        elif hi is not None:
            bounds = f'{"<" if self.high_open else "<="} {_number_text(hi)}'
        else:
            bounds = 'finite'
        if self.odd:
            bounds = f'odd, {bounds}'
        if self.inf:
            bounds += ' (inf: off)'
        return f'0 (off) or {bounds}' if self.zero else bounds


def _number_text(x: float) -> str:
    """1000000 for 1e6 (an integer-valued bound), else the shortest form (0.005, 1e-06)."""
    return str(int(x)) if float(x).is_integer() else f'{x:g}'


def at_least(low: float) -> Range:
    """``>= low``."""
    return Range(low=low)


def above(low: float) -> Range:
    """``> low``."""
    return Range(low=low, low_open=True)


def between(low: float, high: float, *, low_open: bool = False, high_open: bool = False) -> Range:
    """``low <= x <= high`` (``<`` where open)."""
    return Range(low=low, high=high, low_open=low_open, high_open=high_open)


def one_of(*choices: str) -> Range:
    """One of the strings ``choices``."""
    return Range(choices=choices)


FINITE = Range()


def check_ranges(opts: Any, where: str) -> None:
    """Check each field of ``opts`` against its class's ``RANGES`` (``where``: the message's
    prefix, e.g. ``options: visual.``).

    Raises:
        ConfigError: ``options: visual.pixel_sigma must be > 0, got -1.0``.
    """
    for name, allowed in type(opts).RANGES.items():
        value = getattr(opts, name)
        if not allowed.accepts(value):
            msg = f'{where}{name} must be {allowed.text()}, got {value!r}'
            raise ConfigError(msg)


@dataclass(frozen=True)
class FrontEndOptions:
    """Options of the visual front end (defaults tuned on EuRoC 752x480 at 20 Hz).

    Attributes:
        max_features: Target number of live tracks [-].
        min_distance_px: Minimum distance between a new corner and any other track [px].
        quality_level: Shi-Tomasi quality relative to the best corner of the image [-].
        min_corner_eigenvalue: Absolute floor on the Shi-Tomasi score of a new corner, as
            ``cv2.cornerMinEigenVal`` computes it on the detection image (8-bit input; 2e-4
            keeps the carpet texture of EuRoC and rejects flat, black or blurred areas) [-].
        block_size: Shi-Tomasi block size [px].
        detect_level: Pyramid level the corners are detected on (0: full resolution, 1: half,
            about 4x faster; the corners are then tracked at full resolution) [-].
        grid_cols: Columns of the detection grid (bucketing) [-].
        grid_rows: Rows of the detection grid (bucketing) [-].
        detect_threshold: Detect new corners when fewer than this fraction of
            ``max_features`` tracks are live [-] (1.0: every frame).
        border_px: Tracks closer than this to the image border are dropped [px].
        lk_window_px: Lucas-Kanade window side of the temporal tracking [px] (odd; 15 drifts
            less than 21 on the synthetic flight, 0.94 vs 1.14 px at the 90th percentile after
            3 frames, and costs ~20 % less).
        lk_levels: Pyramid levels above the full image [-] (4: a 33 px image motion keeps 95 %
            of the tracks without a rotation prior, 3 keeps 56 %).
        lk_max_iterations: LK iterations per level [-].
        lk_epsilon: LK convergence threshold on the update [px].
        lk_min_eigenvalue: LK minimum eigenvalue of the spatial gradient matrix (OpenCV
            ``minEigThreshold``, normalised by the window area) [-].
        fb_threshold_px: Forward-backward error above which a temporal track is dropped [px].
        fb_lk_levels: Pyramid levels of the backward LK pass, which starts at the track's
            previous position (as VINS-Fusion's reverse check) [-].
        ransac: Run the temporal 5-point RANSAC.
        ransac_threshold_px: RANSAC inlier threshold (distance to the epipolar line, in
            undistorted pixels) [px].
        ransac_confidence: RANSAC confidence [-].
        ransac_min_parallax_px: Skip RANSAC when the median track flow is smaller [px].
        ransac_two_point: With a rotation prior, use the 2-point RANSAC on the translation
            (HybVIO; robust when the motion is mostly rotation, where the 5-point solver is
            degenerate); the 5-point solver remains the fallback.
        ransac_two_point_hypotheses: Random pairs tried by the 2-point RANSAC [-].
        stereo: Match tracks into cam1.
        stereo_lk_levels: Pyramid levels of the stereo LK of tracks without a stereo depth,
            run from each depth hypothesis in turn (a 1D search along the epipolar line; on
            EuRoC 0 levels and several hypotheses match ~30% more points than 2-3 levels from
            one seed, which get lost on the repeated texture) [-].
        stereo_lk_levels_seeded: Pyramid levels of the stereo LK for tracks matched before,
            whose seed is the projection at their last stereo depth [-].
        stereo_lk_window_px: Window side of the stereo LK [px] (odd).
        stereo_lk_max_iterations: Iterations per level of the stereo LK (its seed is close, and
            the points that do not converge are occluded or out of view: capping the
            iterations bounds their cost) [-].
        stereo_depth_guess_m: Depth used to seed the stereo LK when nothing better is known [m].
        stereo_depth_hypotheses_m: Further depths tried, in order, for a track without a
            stereo depth that the median-depth seed did not match [m].
        stereo_retry_interval: A track whose stereo matching failed in 2 or more consecutive
            frames is only retried every this many frames (saves time on points occluded in or
            out of cam1's view) [frames].
        stereo_epipolar_threshold_px: Maximum distance of a cam1 match to the epipolar line of
            its cam0 point, in undistorted cam1 pixels [px].
        stereo_lr_threshold_px: Maximum left->right->left error [px].
        stereo_min_depth_m: Matches triangulated closer than this are rejected [m].
        equalize: Image equalisation before tracking, one of 'none', 'hist' (global), 'clahe'
            (contrast-limited adaptive, 8x8 tiles, as VINS-Fusion's EuRoC configuration).
            'clahe': Lucas-Kanade assumes constant brightness, and an auto-exposure step (or a
            gain that differs between the cameras) shifts every track by pixels; on the bench's
            hard V1_02_medium (15 % exposure steps) the tracks around a step were off by 5-47 px
            RMS against the true poses and the run drifted (RMS ATE 0.079 m); CLAHE gives
            0.7 px there, as on the plain images (0.044 m). It costs ~3 ms CPU per stereo frame.
            'hist' equalises each image on its own histogram, which changes with the view, and
            did worse (0.104 m).
        clahe_clip_limit: CLAHE clip limit [-].
        shading_sigma_px: Smooth shading removed before the equalisation: each image is divided
            by its local mean brightness (a Gaussian of this std [px]; the gain at most 4) and
            scaled to 128 (0: off). Vignetting and lens fall-off are fixed in the image while
            the scene moves through them, so a tracked patch brightens or darkens from frame to
            frame, and Lucas-Kanade (no gain in its model) slides; CLAHE's 8x8 tiles leave most
            of it. On the bench's hard V1_02_medium (30 % extra corner darkening) dividing by
            the simulator's known vignetting took the RMS ATE from 0.034 to 0.022 m (median of
            5 IMU draws); this estimate of it from the image itself gives 0.028 m, and 0.027 ->
            0.022 m on the plain images (30 px: larger than a tracked patch, smaller than the
            shading; 20 px: 0.027 / 0.027 m hard / plain). At least 8 px (a narrower mean
            takes the tracked texture with it). Computed at 1/7 of the
            resolution at 30 px and interpolated: ~1.5 ms CPU per 752x480 image (the CLAHE
            2.2 ms). It rescales the image, so with ``equalize='none'`` the absolute corner
            and LK eigenvalue thresholds meet other values than on the raw image.
        low_texture_std: Image intensity standard deviation below which a frame is flagged
            ``low_texture`` (black, blank or blurred to nothing) [gray levels].
        drop_frozen: A left image identical to the previous one (a frozen or duplicated
            stream) gives no features and the tracks continue under new ids; False: it is
            tracked like any other frame (zero flow), e.g. for noise-free renders at rest.
        equalize_ahead: Stereo frames whose images are checked and equalised ahead, in one
            more thread, where a stream is read (:func:`prepare_ahead`: ``adf-vio run`` and
            its tracking process; not vio_node, whose frames arrive as messages); 0: in the
            tracking thread. The results are the same: CLAHE releases the GIL (60 s bags, idle
            machine: 1.08x the speed in one process and with ``--track-process``). ASL folders
            tracked in the calling process do it in their PNG-decoding thread instead
            (:func:`reader_stream`), as far ahead as that thread decodes; any value above 0
            turns it on there.
    """

    max_features: int = 180
    min_distance_px: float = 20.0
    quality_level: float = 0.001
    min_corner_eigenvalue: float = 2e-4
    block_size: int = 3
    detect_level: int = 1
    grid_cols: int = 8
    grid_rows: int = 5
    detect_threshold: float = 0.95
    border_px: int = 5
    lk_window_px: int = 15
    lk_levels: int = 4
    lk_max_iterations: int = 20
    lk_epsilon: float = 0.03
    lk_min_eigenvalue: float = 1e-4
    fb_threshold_px: float = 0.5
    fb_lk_levels: int = 1
    ransac: bool = True
    ransac_threshold_px: float = 1.0
    ransac_confidence: float = 0.99
    ransac_min_parallax_px: float = 1.0
    ransac_two_point: bool = True
    ransac_two_point_hypotheses: int = 64
    stereo: bool = True
    stereo_lk_levels: int = 0
    stereo_lk_levels_seeded: int = 0
    stereo_lk_window_px: int = 21
    stereo_lk_max_iterations: int = 10
    stereo_depth_guess_m: float = 3.0
    stereo_depth_hypotheses_m: tuple[float, ...] = (0.6, 1.2, 6.0)
    stereo_retry_interval: int = 4
    stereo_epipolar_threshold_px: float = 1.5
    stereo_lr_threshold_px: float = 1.0
    stereo_min_depth_m: float = 0.1
    equalize: str = 'clahe'
    clahe_clip_limit: float = 2.0
    shading_sigma_px: float = 30.0
    low_texture_std: float = 3.0
    drop_frozen: bool = True
    equalize_ahead: int = 2

    #: The allowed values of each option (:class:`Range`), checked when the options are made.
    RANGES: ClassVar[dict[str, Range]] = {
        'max_features': at_least(1),
        'min_distance_px': at_least(0),
        'quality_level': between(0, 1, low_open=True, high_open=True),
        'min_corner_eigenvalue': at_least(0),
        'block_size': at_least(1),
        'detect_level': between(0, 3),
        'grid_cols': at_least(1),
        'grid_rows': at_least(1),
        'detect_threshold': between(0, 1, low_open=True),
        'border_px': at_least(0),
        'lk_window_px': Range(low=3, odd=True),
        'lk_levels': between(0, 8),
        'lk_max_iterations': at_least(1),
        'lk_epsilon': above(0),
        'lk_min_eigenvalue': at_least(0),
        'fb_threshold_px': above(0),
        'fb_lk_levels': between(0, 8),
        'ransac_threshold_px': above(0),
        'ransac_confidence': between(0, 1, low_open=True, high_open=True),
        'ransac_min_parallax_px': at_least(0),
        'ransac_two_point_hypotheses': at_least(1),
        'stereo_lk_levels': between(0, 8),
        'stereo_lk_levels_seeded': between(0, 8),
        'stereo_lk_window_px': Range(low=3, odd=True),
        'stereo_lk_max_iterations': at_least(1),
        'stereo_depth_guess_m': above(0),
        'stereo_depth_hypotheses_m': above(0),
        'stereo_retry_interval': at_least(1),
        'stereo_epipolar_threshold_px': above(0),
        'stereo_lr_threshold_px': above(0),
        'stereo_min_depth_m': at_least(0),
        'equalize': one_of(*_EQUALIZE),
        'clahe_clip_limit': above(0),
        'shading_sigma_px': Range(low=_SHADING_MIN_SIGMA, zero=True),
        'low_texture_std': at_least(0),
        'equalize_ahead': at_least(0),
    }

    def __post_init__(self) -> None:
        """Validate the options against :attr:`RANGES`.

        Raises:
            ConfigError: On a value out of range, naming the option and the allowed values.
        """
        for name, allowed in self.RANGES.items():
            value = getattr(self, name)
            if not allowed.accepts(value):
                msg = f'front end option {name}={value!r} is out of range ({allowed.text()})'
                raise ConfigError(msg)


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

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'gyro_noise_density': FINITE,
        'accel_noise_density': FINITE,
        'gyro_random_walk': FINITE,
        'accel_random_walk': FINITE,
        'noise_scale': above(0),
        'gyro_random_walk_scale': above(0),
        'accel_random_walk_scale': above(0),
        'gyro_vibration': at_least(0),
        'accel_vibration': at_least(0),
        'accel_markov_std': at_least(0),
        'accel_markov_time': above(0),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: noise.')


@dataclass(frozen=True)
class AdaptiveNoiseOptions:
    """Online IMU noise estimation (:mod:`adf_vio.vio.adaptive`, docs/METHOD.md §6).

    Attributes:
        enabled: Learn the gyro's and the accelerometer's white-plus-vibration densities per
            body axis from the IMU's own residual (the second difference of its samples) while
            the filter runs, as a factor on the ``noise`` group's densities. On: on the three
            flights with a datasheet-white IMU the median RMS ATE of five perturbed runs came
            within 5 % of the clean-IMU preset's (0.0072 / 0.0199 / 0.0064 m against 0.0069 /
            0.0214 / 0.0061), and on a vibrating IMU it keeps the vibrating-MAV values
            (docs/REAL_SENSORS.md).
        time_constant_s: Time constant of the learned densities [s].
        warmup_s: Over this long after the start the factor's logarithm is ramped from 0 (the
            configured noise) to the learned value [s] (0: at once).
        min_scale: Lower bound of the factor on the configured densities [-]. 0.1 takes the
            vibrating-MAV values (2e-3, 0.02) to about the datasheet's times ``noise_scale``.
        max_scale: Upper bound of the factor [-]. 1: the configured (vibrating-MAV) densities
            are the ceiling, the learning lowers them where the IMU shows it is cleaner.
        startup_prior: When the start-up window is at rest, start from its samples' spread
            (``std * sqrt(dt)`` per axis: the white noise plus any vibration) instead of the
            configured densities.
        scale_slow_terms: The gyro random walk and the accelerometer's Gauss-Markov std take
            the same factor per axis (the vibrating-MAV defaults pair the vibration with a
            looser bias model, which costs on a clean IMU).
    """

    enabled: bool = True
    time_constant_s: float = 2.0
    warmup_s: float = 3.0
    min_scale: float = 0.1
    max_scale: float = 1.0
    startup_prior: bool = True
    scale_slow_terms: bool = True

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'time_constant_s': above(0),
        'warmup_s': at_least(0),
        'min_scale': between(0, 1, low_open=True),
        'max_scale': between(1, 100),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: adaptive_noise.')


@dataclass(frozen=True)
class InitOptions:
    """Start-up.

    Attributes:
        gravity_samples: Accelerometer samples averaged for the gravity direction [-].
        gravity_window: The start-up window also ends once its samples span this long [s]
            (at least two samples): at a 25 Hz IMU, 20 samples would span 0.8 s of a moving
            start, whose mean specific force is not the gravity of the last sample's attitude
            (measured: position NEES 11 at 25 Hz, 1.1 with a 0.1 s window).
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
        stereo_velocity: Before the first track updates, measure the displacement between the
            first frame and frame ``visual.min_observations`` from the tracks seen in stereo
            at both, and apply it to the trail (it corrects the start velocity; ungated:
            :mod:`adf_vio.vio.stereo_start`).
    """

    gravity_samples: int = 20
    gravity_window: float = 0.1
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
    stereo_velocity: bool = True

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'gravity_samples': at_least(1),
        'gravity_window': above(0),
        'static_accel_std': at_least(0),
        'static_gyro_std': at_least(0),
        'static_gyro_norm': at_least(0),
        'velocity_std': above(0),
        'velocity_body': FINITE,
        'orientation_var': above(0),
        'orientation_var_moving': above(0),
        'yaw_var': at_least(0),
        'gyro_bias_std': above(0),
        'accel_bias_std': above(0),
        'accel_scale_std': above(0),
        'gyro_bias_std_rest': above(0),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: init.')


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

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'size': at_least(3),
        'recent': at_least(1),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: trail.')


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
            (the chi-square gate stays) and each track is linearised at the state the updates
            before it left (no batch): starting in motion, the trail poses are off by
            centimetres per frame or more until the velocity is known, and a batch
            linearised at a prior that far off makes the first updates over-confident [-].
        use_right: Use right-camera observations (stereo) [-].
        batch_linearize: Linearise all of a frame's candidate tracks at once, at the frame's
            prior state (vectorised; the sequential updates correct each innovation to first
            order); False relinearises each track after the previous update [-].
        spare_candidates: With batch_linearize, how many candidates beyond max_updates are
            linearised (replacements for rejected tracks) [-].
        ukf_retriangulate: In the moment-matching update, re-triangulate the point at every
            sigma point (PIVO's X(x)) instead of keeping the mean's triangulation [-].
        ukf_anchor: In the moment-matching update, keep the mean's triangulated point fixed in
            the body frame of the track's first observing slot (it moves with that slot's
            sigma points) instead of fixed in the world: a common motion of all slots, which
            the images cannot see, then leaves the predicted measurement unchanged, as it
            does in the EKF's null-space measurement to first order [-].
        ukf_tangent: In the moment-matching update, place the slots' sigma points in their
            tangent space (attitudes as rotation vectors composed with the mean) instead of
            additive offsets on the four quaternion numbers [-].
        ukf_spread: The moment-matching update's sigma-point distance from the mean in
            standard deviations (0: the cubature rule's ``sqrt(n)``, ``n`` the involved
            slots' dimension, up to 11-12 with 20 slots; the same choice as the prediction's
            ``ukf_spread``; with a negative centre weight the covariances are taken about
            the centre point) [-].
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
    ukf_anchor: bool = True
    ukf_tangent: bool = False
    ukf_spread: float = SQRT3
    track_drift: float = 0.0

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'pixel_sigma': above(0),
        'chi2_prob': between(0, 1, low_open=True, high_open=True),
        'max_updates': at_least(0),
        'min_observations': at_least(2),
        'max_track_length': at_least(2),
        'max_frames_per_track': at_least(0),
        'min_depth': at_least(0),
        'max_depth': above(0),
        'min_parallax': at_least(0),
        'triangulation_iterations': at_least(1),
        'max_reprojection_px': Range(low=0, low_open=True, inf=True),  # inf: startup_frames
        'startup_frames': at_least(0),
        'spare_candidates': at_least(0),
        'ukf_spread': at_least(0),
        'track_drift': at_least(0),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: visual.')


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

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'pixel_threshold': at_least(0),
        'gyro_threshold': at_least(0),
        'velocity_sigma': above(0),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: zupt.')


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

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'min_tracks': at_least(0),
        'max_lost_s': above(0),
        'max_position_std': above(0),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: health.')


@dataclass(frozen=True)
class OnlineCalibrationOptions:
    """Online estimation of the camera-IMU time offset and extrinsics (docs/REAL_SENSORS.md).

    Attributes:
        estimate_time_offset: Estimate the time offset ``td`` (camera stamp + ``td`` = the
            IMU clock's time of the image) as a constant state; each trail pose is the IMU
            pose moved to ``stamp + td`` (first order in ``td`` through the velocity and the
            angular rate), and the outputs are stamped at the IMU clock's time of the frame.
            On by default: on a correct calibration it costs -2 to +3 % of the RMS ATE (five
            perturbed runs of the three bench flights), a 15 ms offset is found within
            0.3 ms; each frame waits for the IMU to pass ``stamp + td + 25 ms``, which is
            that much latency in the node (off: a synchronised rig's lowest latency).
        estimate_extrinsics: Estimate a correction of the camera rig's pose in the body
            (``T_BS`` of both cameras, the stereo baseline kept from the calibration): a
            body-frame rotation vector and translation, constant states.
        time_offset_s: The initial ``td`` [s] (the prior's mean; unused when
            ``estimate_time_offset`` is off).
        time_offset_std_s: Prior std of ``td`` [s].
        rotation_std_deg: Prior std of each axis of the extrinsic rotation correction [deg].
        translation_std_m: Prior std of each axis of the extrinsic translation correction [m].
    """

    estimate_time_offset: bool = True
    estimate_extrinsics: bool = False
    time_offset_s: float = 0.0
    time_offset_std_s: float = 0.02
    rotation_std_deg: float = 2.0
    translation_std_m: float = 0.02

    #: The allowed values of each option (:class:`Range`).
    RANGES: ClassVar[dict[str, Range]] = {
        'time_offset_s': between(-0.5, 0.5),
        'time_offset_std_s': above(0),
        'rotation_std_deg': between(0, 30, low_open=True),
        'translation_std_m': between(0, 1, low_open=True),
    }

    def __post_init__(self) -> None:
        check_ranges(self, 'options: online_calibration.')


@dataclass(frozen=True)
class Options:
    """All estimator options.

    Attributes:
        prediction: 'ekf' (linearisation) or 'ukf' (moment matching, cubature rule).
        update: 'ekf', 'ukf' (moment matching of the visual measurement) or 'hybrid'
            (ukf until ``hybrid_frames`` frames have passed, ekf after).
        hybrid_frames: Frames of moment-matching update in hybrid mode [-].
        ukf_rule: The moment-matching prediction's cubature rule: 'augmented' (the paper's
            rule over the whole state and the noise, ``n = d_imu + d_trail + s``: the points
            at ``sqrt(177)`` standard deviations with a full trail, the trail's weight on the
            centre), 'imu' (the same rule over the IMU block and the noise only, ``n = 37``:
            points at ``sqrt(37)``), or 'tangent' (as 'imu', with the attitude's points as
            rotation vectors composed with the mean by the exponential map, ``n = 36``;
            docs/METHOD.md §6).
        ukf_spread: The prediction rule's sigma-point distance from the mean in standard
            deviations (0: the cubature rule's ``sqrt(n)``, 6 for the tangent rule). The
            rule is exact to third order at any distance; what changes is how far out it
            samples the rotation: at a 20 deg attitude std, points at 6 std are 120 deg
            rotations, where a rotation's effect on the velocity grows at 40 % of its rate at
            the mean. ``sqrt(3)``
            matches a Gaussian's fourth moment along each axis (Julier's ``n + kappa = 3``);
            below 6 the centre point's weight is negative and the covariance is taken about
            it (positive semi-definite). Every rule takes it; the paper's rule is
            'augmented' at 0.
        imu_integration: 'midpoint' (rates and specific forces linear in time between
            samples, each interval integrated at its middle value: the mean of consecutive
            samples, and up to a frame between samples the line through the last two, second
            order) or 'forward' (each sample held until the next one).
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
        online_calibration: Online time offset and extrinsics
            (:class:`OnlineCalibrationOptions`).
        adaptive_noise: Online IMU noise estimation (:class:`AdaptiveNoiseOptions`).
        frontend: The front end's options (:class:`FrontEndOptions`).
    """

    prediction: str = 'ukf'
    update: str = 'ekf'
    hybrid_frames: int = 40
    ukf_rule: str = 'tangent'
    ukf_spread: float = SQRT3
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
    online_calibration: OnlineCalibrationOptions = field(default_factory=OnlineCalibrationOptions)
    adaptive_noise: AdaptiveNoiseOptions = field(default_factory=AdaptiveNoiseOptions)
    frontend: FrontEndOptions = field(default_factory=FrontEndOptions)

    #: The allowed values of each option (:class:`Range`; the sub-options have their own).
    RANGES: ClassVar[dict[str, Range]] = {
        'prediction': one_of('ekf', 'ukf'),
        'update': one_of('ekf', 'ukf', 'hybrid'),
        'hybrid_frames': at_least(0),
        'ukf_rule': one_of(*UKF_RULES),
        'ukf_spread': at_least(0),
        'imu_integration': one_of('midpoint', 'forward'),
        'blas_threads': at_least(0),
        'opencv_threads': at_least(0),
        'gravity': above(0),
    }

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
        check_ranges(self, 'options: ')


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def option_ranges(cls: type | None = None, prefix: str = '') -> dict[str, Range]:
    """Dotted option name -> its :class:`Range`, for every option that has one."""
    cls = Options if cls is None else cls
    out: dict[str, Range] = {}
    hints = _hints(cls)
    ranges: dict[str, Range] = getattr(cls, 'RANGES', {})
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out.update(option_ranges(hints[f.name], f'{prefix}{f.name}.'))
        elif f.name in ranges:
            out[f'{prefix}{f.name}'] = ranges[f.name]
    return out


def _attribute_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` section of a class's docstring: name -> its text, on one line."""
    docs: dict[str, str] = {}
    lines = (cls.__doc__ or '').splitlines()
    if not any(line.strip() == 'Attributes:' for line in lines):
        return docs
    name = None
    for line in lines[[ln.strip() for ln in lines].index('Attributes:') + 1 :]:
        text = line.strip()
        head, sep, rest = text.partition(': ')
        if sep and len(line) - len(line.lstrip()) == 8 and head.replace('_', '').isalnum():
            name = head
            docs[name] = rest
        elif name is not None and text:
            docs[name] += ' ' + text
    return docs


def option_descriptions(cls: type | None = None, prefix: str = '') -> dict[str, str]:
    """Dotted option name -> its documentation (from the option classes' docstrings)."""
    cls = Options if cls is None else cls
    out: dict[str, str] = {}
    hints = _hints(cls)
    docs = _attribute_docs(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out.update(option_descriptions(hints[f.name], f'{prefix}{f.name}.'))
        else:
            out[f'{prefix}{f.name}'] = docs.get(f.name, '')
    return out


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
