"""The online stereo VIO estimator: plain inputs in, plain outputs out (no ROS).

``Estimator(options, calibration)`` is fed time-ordered :class:`~adf_vio.io.types.ImuSample`
(:meth:`Estimator.feed_imu`, returns the IMU-rate propagated pose) and
:class:`~adf_vio.io.types.StereoFrame` (:meth:`Estimator.feed_stereo`, returns the filtered
:class:`Output`); :meth:`Estimator.feed_features` takes an already tracked frame (the
simulator's projections, or a front end run elsewhere). The offline run, the ROS node and
the replay all go through this class (:mod:`adf_vio.run.runner`).

Per frame: propagate to the frame stamp, add the pose to the trail, update the tracks, use the
ended (or long) tracks for visual updates (at most ``max_updates`` successful ones, longest
first), a zero-velocity update when the images and the gyro are still, then health checks.
Start-up: gravity from the mean of the first ``gravity_samples`` accelerometer samples (or of
those within ``gravity_window`` s)
(from rest or in motion: a start is 'at rest' when the accel std and gyro norm are small,
which tightens the initial velocity and sets the gyro bias to the mean rate).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from adf_vio.io.types import Calibration, ImuSample, StereoFrame
from adf_vio.threads import apply_thread_options
from adf_vio.vio.adaptive import NoiseAdapter, rest_densities
from adf_vio.vio.calib import CalibrationLayout, add_calibration_states, calibration_report
from adf_vio.vio.health import HealthMonitor
from adf_vio.vio.imu import ImuStep, noise_covariance
from adf_vio.vio.options import Options, format_options
from adf_vio.vio.predict import ekf_predict, ukf_predict
from adf_vio.vio.startup import anchor_position, initial_state, window_complete
from adf_vio.vio.state import BA_, BW_, CA_, P_, Q_, TA_, V_, FilterState
from adf_vio.vio.stereo_start import stereo_displacement_update
from adf_vio.vio.tracks import TrackStore
from adf_vio.vio.update import Rig
from adf_vio.vio.visual import frame_visual_options, visual_updates
from adf_vio.vio.zupt import (
    MIN_MOTION_TRACKS,
    StillDetector,
    images_still,
    rest_gyro_update,
    zero_velocity_update,
)

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

#: Weight decay per IMU sample of the gyro mean that moves a trail pose where no samples
#: cover the piece (a frame past the last sample: the stream's end).
GYRO_DECAY = 0.7
#: Half width of the window around a frame's IMU-clock time over which the gyro is averaged
#: for the slot's derivative in ``td`` (its regressor: the noise of one sample biases ``td``
#: towards zero; a mean over the past samples only lags) [s]. The frames are fed once the
#: IMU has reached their time + this (:class:`~adf_vio.run.order.ImuClockOrder`'s lead).
RATE_WINDOW_S = 0.025
#: Below this image motion [px/s] (from the rate and the speed at ``TYPICAL_DEPTH_M``) the
#: time offset is left as it is: at rest 4-9 px/s on MH_01 (the gyro's and the velocity's
#: noise), 100-300 px/s in flight; at 20 px/s a 15 ms offset shifts the image by 0.3 px.
TD_MIN_IMAGE_RATE = 20.0
TYPICAL_DEPTH_M = 3.0

STATUSES = ('initialising', 'tracking', 'lost', 'reset')


class Features(Protocol):
    """What the estimator reads of a tracked frame (the front end's FrameFeatures).

    ``ids`` (M,) track ids; ``left_norm`` (M, 2) undistorted normalised left points;
    ``right_norm`` (M, 2) the right ones, NaN where the stereo match is missing.
    """

    @property
    def ids(self) -> npt.NDArray[np.int64]: ...

    @property
    def left_norm(self) -> Array: ...

    @property
    def right_norm(self) -> Array: ...


@dataclass(frozen=True)
class ImuOutput:
    """IMU-rate propagated pose (prediction only, between frames).

    Attributes:
        stamp_ns: [ns]. position: p_BinW (3,) [m]. orientation_wxyz: q_BtoW (4,).
        velocity: v_BinW (3,) [m/s].
    """

    stamp_ns: int
    position: Array
    orientation_wxyz: Array
    velocity: Array


@dataclass(frozen=True)
class Output:
    """The filtered state after a stereo frame.

    Attributes:
        stamp_ns: Frame stamp [ns].
        position: p_BinW, (3,) [m]. orientation_wxyz: q_BtoW, (4,). velocity: v_BinW (3,).
        pose_covariance: (6, 6): position [m^2] and orientation as the world-frame
            rotation-vector error ``q_true = exp(dtheta) * q_est`` [rad^2], from the filter.
        gyro_bias: (3,) [rad/s]. accel_bias: (3,) [m/s^2], the random-walk bias ``b_a``.
        accel_slow_error: (3,) [m/s^2], the slow Gauss-Markov error ``c_a``: the accelerometer
            reads ``T_a^-1 (f + b_a + c_a)`` of the specific force ``f``.
        accel_scale: T_a diagonal (3,).
        status: 'initialising' | 'tracking' | 'lost' | 'reset'.
        n_tracks: Features tracked in this frame. n_updates: Successful track updates.
        n_rejected: Tracks rejected by the chi-square gate.
        timings_ms: Per stage: frontend, predict (IMU since the last frame), update, total.
        reset_count: Resets so far. reset_reason: The last reset's reason ('' if none).
        zupt: A zero-velocity update was applied.
    """

    stamp_ns: int
    position: Array
    orientation_wxyz: Array
    velocity: Array
    pose_covariance: Array
    gyro_bias: Array
    accel_bias: Array
    accel_slow_error: Array
    accel_scale: Array
    status: str
    n_tracks: int
    n_updates: int
    n_rejected: int
    timings_ms: dict[str, float]
    reset_count: int
    reset_reason: str
    zupt: bool = False


@dataclass
class _Imu:
    stamp_ns: int  # propagated up to here
    gyro: Array
    accel: Array
    sample_ns: int  # the sample's own stamp (``stamp_ns`` moves on with steps up to frames)
    slope: tuple[Array, Array] | None = None  # (gyro, accel) change per second since the last


@dataclass
class _Init:
    first_ns: int = -1
    gyro: list[Array] = field(default_factory=list)
    accel: list[Array] = field(default_factory=list)


class Estimator:
    """HybVIO's filter with EKF or moment-matching prediction and update (module docstring).

    Args:
        options: The :class:`~adf_vio.vio.options.Options`.
        calibration: Stereo + IMU calibration.
        frontend: A front end with ``process(StereoFrame) -> FrameFeatures``; by default
            :class:`adf_vio.vio.frontend.FrontEnd` built on first use.
    """

    def __init__(
        self, options: Options, calibration: Calibration, frontend: Any | None = None
    ) -> None:
        self.options = options
        self.calibration = calibration
        apply_thread_options(options)
        self.rig = Rig.from_calibration(calibration)
        self._frontend = frontend
        imu = calibration.imu
        no = options.noise

        def pick(v: float, default: float) -> float:
            return v if v > 0 else default

        self.noise_densities = (
            float(
                np.hypot(
                    pick(no.accel_noise_density, imu.accel_noise_density) * no.noise_scale,
                    no.accel_vibration,
                )
            ),
            float(
                np.hypot(
                    pick(no.gyro_noise_density, imu.gyro_noise_density) * no.noise_scale,
                    no.gyro_vibration,
                )
            ),
            pick(no.accel_random_walk, imu.accel_random_walk) * no.accel_random_walk_scale,
            pick(no.gyro_random_walk, imu.gyro_random_walk) * no.gyro_random_walk_scale,
        )
        self._Q1 = noise_covariance(
            *self.noise_densities,
            dt=1.0,
            markov_std=no.accel_markov_std,
            markov_time=no.accel_markov_time,
        )
        self._Q1_configured = self._Q1.copy()
        #: The online noise estimate (``adaptive_noise``), made at each start; None when off.
        self.noise_adapter: NoiseAdapter | None = None
        self.sigma = options.visual.pixel_sigma / self.rig.focal
        self.drift = options.visual.track_drift / self.rig.focal
        self.reset_count = 0
        self.reset_reason = ''
        self._pending_status = ''
        self.frames_seen = 0
        #: Per frame with online calibration on: (stamp [ns], mean, variances) of the
        #: calibration states (:meth:`~adf_vio.vio.calib.CalibrationLayout.block`).
        self.calibration_history: list[tuple[int, Array, Array]] = []
        #: Set by :func:`adf_vio.run.pipeline.tracked_stream` while its worker thread owns
        #: the front end: a reset then sets ``frontend_reset_pending`` instead of resetting it.
        self.frontend_reset_deferred = False
        self.frontend_reset_pending = False
        log.debug('effective configuration:\n%s', format_options(options))
        self._clear()

    # -- lifecycle ------------------------------------------------------------------------
    def _clear(self) -> None:
        self.state: FilterState | None = None
        self.calib = CalibrationLayout()
        self._init = _Init()
        self._last: _Imu | None = None
        self._last_imu_ns: int | None = None  # the last accepted sample (not moved by frames)
        self._tracks = TrackStore()
        self._still = StillDetector()
        self._frame = 0
        self._health_monitor = HealthMonitor(self.options.health)
        self._predict_s = 0.0
        self._rest_gyro: Array | None = None
        self.start_static = False
        self._gyro_sum = np.zeros(3)  # exponentially weighted sum and count of the gyro samples
        self._gyro_n = 0.0
        # the last (stamp, gyro) samples: 0.25 s at 1 kHz, more than the frame's window needs
        self._recent: deque[tuple[int, Array]] = deque(maxlen=256)
        self._Q1 = self._Q1_configured.copy()
        self.noise_adapter = None
        self._adapt_ns = -1  # the last IMU sample the noise estimate saw

    @property
    def frontend(self) -> Any:
        """The front end (built on first use)."""
        if self._frontend is None:
            from adf_vio.vio.frontend import FrontEnd

            self._frontend = FrontEnd(self.calibration, self.options.frontend)
        return self._frontend

    def reset(self, reason: str) -> None:
        """Drop the state and the tracks; start up again from the next IMU samples."""
        self.reset_count += 1
        self.reset_reason = reason
        self._pending_status = 'reset'
        log.warning('estimator reset #%d: %s', self.reset_count, reason)
        self._clear()
        if self.frontend_reset_deferred:
            self.frontend_reset_pending = True
        elif self._frontend is not None and hasattr(self._frontend, 'reset'):
            self._frontend.reset()

    @property
    def initialised(self) -> bool:
        """True once the state exists."""
        return self.state is not None

    # -- start-up ---------------------------------------------------------------------------
    def _initialise(self, stamp_ns: int) -> None:
        start = initial_state(self.options, np.array(self._init.gyro), np.array(self._init.accel))
        self.state = start.state
        self.calib = add_calibration_states(self.state, self.options.online_calibration)
        self._rest_gyro = start.rest_gyro
        self.start_static = False
        self.gravity_body = start.gravity_body
        if self.options.adaptive_noise.enabled:
            self._start_adapter(start.static, stamp_ns)
        self._adapt_ns = stamp_ns
        log.info(
            'initialised at %.3f s from %d accelerometer samples (%s, gravity in body %s)',
            stamp_ns * 1e-9,
            len(self._init.accel),
            'at rest' if start.static else 'in motion',
            np.array2string(self.gravity_body, precision=4),
        )

    def _start_adapter(self, static: bool, stamp_ns: int) -> None:
        """The online noise estimate, its prior the at-rest window's spread when asked."""
        ao = self.options.adaptive_noise
        accel, gyro = self.noise_densities[:2]
        configured = np.array([np.full(3, gyro), np.full(3, accel)])
        prior = None
        n = len(self._init.accel)
        if static and ao.startup_prior and n >= 3 and stamp_ns > self._init.first_ns:
            dt = (stamp_ns - self._init.first_ns) * 1e-9 / (n - 1)
            prior = np.array(
                [
                    rest_densities(np.array(self._init.gyro), dt),
                    rest_densities(np.array(self._init.accel), dt),
                ]
            )
        self.noise_adapter = NoiseAdapter(ao, configured, self.options.noise.noise_scale, prior)
        self._apply_adapted_noise()

    def _apply_adapted_noise(self) -> None:
        """``Q`` with the noise estimate's factors per body axis: the white densities, and
        with ``scale_slow_terms`` the gyro random walk and the Gauss-Markov std."""
        ad = self.noise_adapter
        assert ad is not None
        f = ad.factor()
        d = np.diag(self._Q1_configured).copy()
        d[0:3] *= f[1] ** 2
        d[3:6] *= f[0] ** 2
        if self.options.adaptive_noise.scale_slow_terms:
            d[9:12] *= f[0] ** 2
            d[12:15] *= f[1] ** 2
        self._Q1 = np.diag(d)

    # -- IMU ----------------------------------------------------------------------------------
    def _step(self, dt: float, gyro: Array, accel: Array) -> None:
        assert self.state is not None
        decay = math.exp(-dt / self.options.noise.accel_markov_time)
        u = ImuStep(gyro, accel, dt, self.options.gravity, decay)
        Qd = self._Q1 * dt
        if self.options.prediction == 'ukf':
            ukf_predict(self.state, u, Qd, self.options.ukf_rule, self.options.ukf_spread)
        else:
            ekf_predict(self.state, u, Qd)

    def _advance(self, stamp_ns: int, new: _Imu | None = None) -> None:
        """Propagate from the last propagated stamp to ``stamp_ns``.

        ``imu_integration: midpoint`` takes the rates and specific forces as linear in time
        between samples (second order) and integrates an interval at their value in its middle:
        with the next sample ``new``, on the line between the two samples (their mean over a
        whole interval); up to a frame that comes before the next sample, on the line through
        the last two samples (extrapolated: holding the last sample instead leaves an error of
        half the rate's change over the interval, which at a 25 Hz IMU made the position NEES
        2.0 instead of 0.8). ``imu_integration: forward`` holds the last sample.
        """
        last = self._last
        if last is None or self.state is None:
            return
        dt = (stamp_ns - last.stamp_ns) * 1e-9
        if dt <= 0.0:
            return
        t0 = time.perf_counter()
        gyro, accel = last.gyro, last.accel
        if self.options.imu_integration == 'midpoint':
            mid_s = (0.5 * (last.stamp_ns + stamp_ns) - last.sample_ns) * 1e-9
            if new is not None:
                f = mid_s / ((new.sample_ns - last.sample_ns) * 1e-9)
                gyro = last.gyro + f * (new.gyro - last.gyro)
                accel = last.accel + f * (new.accel - last.accel)
            elif last.slope is not None:
                gyro = last.gyro + mid_s * last.slope[0]
                accel = last.accel + mid_s * last.slope[1]
        self._step(dt, gyro, accel)
        self._predict_s += time.perf_counter() - t0
        last.stamp_ns = stamp_ns

    def feed_imu(self, sample: ImuSample) -> ImuOutput | None:
        """Propagate with one IMU sample; returns the IMU-rate pose (None while starting).

        Raises nothing on bad samples: a non-increasing stamp is skipped with a warning, a gap
        longer than 0.5 s resets the filter.
        """
        gyro = np.asarray(sample.gyro, dtype=np.float64)
        accel = np.asarray(sample.accel, dtype=np.float64)
        if not (np.isfinite(gyro).all() and np.isfinite(accel).all()):
            log.warning('IMU sample at %d ns is not finite: skipped', sample.stamp_ns)
            return None
        if self._last is not None and sample.stamp_ns <= self._last.stamp_ns:
            log.warning(
                'IMU sample at %d ns is not after the previous one: skipped', sample.stamp_ns
            )
            return None
        last_ns = self._last_imu_ns
        if last_ns is not None and sample.stamp_ns - last_ns > 500_000_000:
            self.reset(f'IMU gap of {(sample.stamp_ns - last_ns) * 1e-9:.2f} s')
        self._last_imu_ns = sample.stamp_ns
        if self.state is None:
            if not self._init.accel:
                self._init.first_ns = sample.stamp_ns
            self._init.gyro.append(gyro)
            self._init.accel.append(accel)
            self._last = _Imu(sample.stamp_ns, gyro, accel, sample.stamp_ns)
            span = sample.stamp_ns - self._init.first_ns
            if window_complete(self.options, len(self._init.accel), span):
                self._initialise(sample.stamp_ns)
            return None
        new = _Imu(sample.stamp_ns, gyro, accel, sample.stamp_ns)
        if self._last is not None:
            gap = (sample.stamp_ns - self._last.sample_ns) * 1e-9
            new.slope = ((gyro - self._last.gyro) / gap, (accel - self._last.accel) / gap)
        self._advance(sample.stamp_ns, new)
        if self.noise_adapter is not None:
            self.noise_adapter.add_imu(gyro, accel, (sample.stamp_ns - self._adapt_ns) * 1e-9)
            self._adapt_ns = sample.stamp_ns
        self._last = new
        self._still.add_gyro(float(np.linalg.norm(gyro - self.state.x[BW_])))
        self._gyro_sum = self._gyro_sum * GYRO_DECAY + gyro
        self._gyro_n = self._gyro_n * GYRO_DECAY + 1.0
        self._recent.append((sample.stamp_ns, gyro))
        x = self.state.x
        return ImuOutput(sample.stamp_ns, x[P_].copy(), x[Q_].copy(), x[V_].copy())

    # -- frames -------------------------------------------------------------------------------
    def feed_stereo(self, frame: StereoFrame) -> Output | None:
        """Track features in a stereo frame and update; None before the filter starts."""
        t0 = time.perf_counter()
        feats = self.frontend.process(frame)
        t_front = (time.perf_counter() - t0) * 1e3
        return self.feed_features(frame.stamp_ns, feats, frontend_ms=t_front)

    def feed_features(
        self, stamp_ns: int, feats: Features, frontend_ms: float = 0.0
    ) -> Output | None:
        """Update with an already tracked frame; None before the filter starts."""
        t_start = time.perf_counter()
        self.frames_seen += 1
        if self.state is None:
            return None
        out_ns, omega, rest_s, rest_rate, moving = self._to_frame_time(stamp_ns)
        state_ns = self._last.stamp_ns if self._last is not None else stamp_ns
        st = self.state
        t_up = time.perf_counter()
        opts = self.options
        self._frame += 1
        frame = self._frame
        if frame == 1:
            anchor_position(st)
        slot = st.augment(frame, stamp_ns, omega, rest_s, rest_rate, td_observable=moving)
        ids = np.asarray(feats.ids, dtype=np.int64)
        left = np.asarray(feats.left_norm, dtype=np.float64)
        right = np.asarray(feats.right_norm, dtype=np.float64)
        good = np.flatnonzero(np.all(np.isfinite(left), axis=1))
        present = self._tracks.add_frame(frame, ids[good].tolist(), left[good], right[good])
        motion = self._still.image_motion(ids[good], (left * self.rig.focal)[good])
        still = images_still(motion, opts.zupt.pixel_threshold)
        if self._rest_gyro is not None and motion.size >= MIN_MOTION_TRACKS:
            if still:
                rest_gyro_update(st, self._rest_gyro, opts.init.gyro_bias_std_rest)
                self.start_static = True
                log.info('start at rest confirmed by the images: gyro bias measured')
            self._rest_gyro = None
        if opts.init.stereo_velocity and frame == opts.visual.min_observations:
            stereo_displacement_update(
                st, self._tracks.tracks, 1, frame, self.rig, sigma=self.sigma
            )
        cand_ids = self._tracks.candidates(frame, present, opts.visual)
        cands = [self._tracks.tracks[t] for t in cand_ids]
        use_ukf = opts.update == 'ukf' or (opts.update == 'hybrid' and frame <= opts.hybrid_frames)
        vo = frame_visual_options(opts.visual, frame)
        vis = visual_updates(
            st,
            cands,
            self.rig,
            vo,
            sigma=self.sigma,
            drift=self.drift,
            use_ukf=use_ukf,
            calib=self.calib if self.calib.size else None,
        )
        self._tracks.drop_tried(cand_ids, vis.n_tried, present)
        zupt = bool(
            opts.zupt.enabled and still and self._still.gyro_mean() < opts.zupt.gyro_threshold
        )
        if zupt:
            zero_velocity_update(st, opts.zupt.velocity_sigma, vis.seq)
        if vis.seq is not None:
            vis.seq.finish()
        if self.noise_adapter is not None:
            self.noise_adapter.end_frame()
            self._apply_adapted_noise()
        self._still.end_frame()
        t_end = time.perf_counter()
        if self.calib.size:  # (stamp, the calibration states' mean and variances)
            self.calibration_history.append((stamp_ns, *self.calib.block(st)))
        status = self._health(stamp_ns, len(present))
        st2 = st  # the same object as self.state unless the health check reset it
        x = st2.x
        timings = {
            'frontend': frontend_ms,
            'predict': self._predict_s * 1e3,
            'update': (t_end - t_up) * 1e3,
            'total': frontend_ms + self._predict_s * 1e3 + (t_end - t_start) * 1e3,
        }
        self._predict_s = 0.0
        stamp_ns, pose, pose_cov = self._frame_pose(st2, state_ns, omega, slot, out_ns)
        return Output(
            stamp_ns=stamp_ns,
            position=pose[:3],
            orientation_wxyz=pose[3:],
            velocity=x[V_].copy(),
            pose_covariance=pose_cov,
            gyro_bias=x[BW_].copy(),
            accel_bias=x[BA_].copy(),
            accel_slow_error=x[CA_].copy(),
            accel_scale=x[TA_].copy(),
            status=status,
            n_tracks=len(present),
            n_updates=vis.n_updates,
            n_rejected=vis.n_rejected,
            timings_ms=timings,
            reset_count=self.reset_count,
            reset_reason=self.reset_reason,
            zupt=zupt,
        )

    def _to_frame_time(self, stamp_ns: int) -> tuple[int, Array | None, float, Array | None, bool]:
        """Where the frame's slot goes: ``(out_ns, omega, rest_s, rest_rate, moving)``.

        Without ``td`` estimated, the filter propagates to the stamp: ``(stamp, None, 0,
        None, False)``. With it, the filter stays at its last IMU sample (the frame comes once the
        IMU is past ``stamp + td``: :meth:`frame_ready_ns`) and the slot is that pose moved by
        ``rest_s`` (to ``out_ns = stamp + td``, usually back) at ``rest_rate``, the gyro's mean
        over that piece; ``omega`` is its derivative's rate, the mean over ``RATE_WINDOW_S``
        on both sides of ``out_ns`` (both bias-corrected). ``moving``: the image moves at
        ``TD_MIN_IMAGE_RATE`` or faster (the rate and the speed at a typical depth), else the
        slot gets no derivative in ``td``: at rest ``td`` is not observable, its derivative is
        noise, and with it ``td`` wandered by 6-9 ms in MH_01's 23 s on the ground."""
        if self.calib.td < 0 or self._last is None or self.state is None:
            self._advance(stamp_ns)
            return stamp_ns, None, 0.0, None, False
        out_ns = stamp_ns + self.frame_offset_ns()
        now_ns = self._last.stamp_ns
        half = round(RATE_WINDOW_S * 1e9)
        bw = self.state.x[BW_]
        omega = self._rate_between(out_ns - half, out_ns + half) - bw
        rest_rate = self._rate_between(out_ns, now_ns) - bw
        # the motion that is surely there: the rate and the speed less 3 stds (of the gyro bias,
        # of the velocity); at the start both are unknown and the rate is the bias's error
        P = self.state.P
        rate = float(np.linalg.norm(omega)) - 3.0 * math.sqrt(float(np.trace(P[BW_, BW_])))
        speed = float(np.linalg.norm(self.state.x[V_])) - 3.0 * math.sqrt(
            float(np.trace(P[V_, V_]))
        )
        image_rate = self.rig.focal * (max(rate, 0.0) + max(speed, 0.0) / TYPICAL_DEPTH_M)
        return out_ns, omega, (out_ns - now_ns) * 1e-9, rest_rate, image_rate >= TD_MIN_IMAGE_RATE

    def frame_ready_ns(self) -> int:
        """How far past its stamp the IMU must reach before a frame is fed [ns]
        (:class:`~adf_vio.run.order.ImuClockOrder`'s offset): with ``td`` estimated, ``td``
        and the gyro window after the frame's time (``RATE_WINDOW_S``); else 0 (the stamp
        order)."""
        if not self.options.online_calibration.estimate_time_offset:
            return 0
        return self.frame_offset_ns() + round(RATE_WINDOW_S * 1e9)

    def frame_offset_ns(self) -> int:
        """The time offset ``td`` the next frame gets [ns] (camera stamp + ``td`` = the IMU
        clock's time of the image): the estimate, the prior's mean before the start, 0 when
        ``td`` is not estimated."""
        oc = self.options.online_calibration
        if not oc.estimate_time_offset:
            return 0
        if self.state is None or self.calib.td < 0:
            return round(oc.time_offset_s * 1e9)
        return round(float(self.state.x[self.calib.td]) * 1e9)

    def _rate_between(self, t0_ns: int, t1_ns: int) -> Array:
        """The mean gyro rate over ``[t0, t1]`` (either order): the integral of the line
        between the samples (as :meth:`_advance` integrates them) over the part of the
        interval the last samples cover, over its length. Where they cover none of it (the
        frame's time past the last sample, a start), the mean of :meth:`_rate_over_offset`."""
        lo, hi = min(t0_ns, t1_ns), max(t0_ns, t1_ns)
        recent = self._recent
        if len(recent) < 2 or hi <= recent[0][0] or lo >= recent[-1][0]:
            return self._rate_over_offset()
        total = np.zeros(3)
        span = 0
        t, g = recent[-1]
        for k in range(len(recent) - 2, -1, -1):  # from the newest back to lo
            prev_t, prev_g = recent[k]
            a, b = max(prev_t, lo), min(t, hi)
            if b > a:  # the line's mean over [a, b]: its value in the middle
                f = (0.5 * (a + b) - prev_t) / (t - prev_t)
                total += (prev_g + f * (g - prev_g)) * (b - a)
                span += b - a
            if prev_t <= lo:
                break
            t, g = prev_t, prev_g
        if span == 0:
            return self._rate_over_offset()
        out: Array = total / span
        return out

    def _rate_over_offset(self) -> Array:
        """The gyro's rate where no samples cover the piece :meth:`_rate_between` is asked
        for: an exponentially weighted mean of the last samples (``GYRO_DECAY``; the last
        sample alone carries the rotor vibration of its instant)."""
        assert self._last is not None
        if self._gyro_n == 0.0:
            return self._last.gyro
        out: Array = self._gyro_sum / self._gyro_n
        return out

    def _frame_pose(
        self, st: FilterState, stamp_ns: int, omega: Array | None, slot: int, out_ns: int
    ) -> tuple[int, Array, Array]:
        """The output's stamp, pose (p, q) and its 6x6 covariance: the IMU pose at
        ``stamp_ns`` (where the filter propagated to for the frame), or with ``td`` estimated
        the frame's slot, its pose at the IMU clock's time of the frame ``out_ns`` (stamp +
        the estimate of ``td`` then; the frame's stamp while ``td`` keeps its prior's mean 0),
        except on the first frame: that output is the position anchor (``anchor_position``,
        the current pose), the gauge an evaluation aligns on; the first slot lies 25-30 ms
        before it, uncertain by that times the start's velocity std (3 cm at 1 m/s), and as
        the first output it had lifted V2_01's position NEES from 4.8 to 11.6.
        """
        if omega is not None and st is self.state and self._frame > 1:
            # the frame's pose at the IMU clock's time of the frame: the slot just added
            return out_ns, st.x[st.slot_index(slot)].copy(), st.slot_pose_covariance(slot)
        return stamp_ns, np.concatenate([st.x[P_], st.x[Q_]]), st.pose_covariance()

    def calibration_estimates(self) -> dict[str, Any]:
        """The online calibration's estimates and stds (:func:`~adf_vio.vio.calib.
        calibration_report`); empty when nothing is estimated or before the start."""
        if self.state is None or not self.calib.size:
            return {}
        return calibration_report(self.state, self.calib, self.calibration.cam0.T_BS)

    def noise_estimates(self, trace: bool = True) -> dict[str, Any]:
        """The online noise estimate's densities (:meth:`~adf_vio.vio.adaptive.NoiseAdapter.
        report`) and, with ``trace``, their history at about 1 s steps; empty when off."""
        ad = self.noise_adapter
        if ad is None:
            return {}
        out: dict[str, Any] = dict(ad.report())
        if trace:
            out['trace'] = ad.trace_every(1.0)
        return out

    def _health(self, stamp_ns: int, n_tracks: int) -> str:
        """Health checks; resets (reported) on a bad state. Returns the frame status."""
        assert self.state is not None
        monitor = self._health_monitor
        reason = monitor.check(self.state, stamp_ns, n_tracks)
        if reason:
            self.reset(reason)
            return 'reset'
        if self._pending_status:
            self._pending_status = ''
            return 'reset'
        return 'lost' if monitor.lost else 'tracking'


def run_items(estimator: Estimator, items: Sequence[ImuSample | StereoFrame]) -> list[Output]:
    """Feed a list of items in order; the frame outputs (for tests and small scripts)."""
    out: list[Output] = []
    for it in items:
        if isinstance(it, ImuSample):
            estimator.feed_imu(it)
        else:
            o = estimator.feed_stereo(it)
            if o is not None:
                out.append(o)
    return out
