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
Start-up: gravity from the mean of the first ``gravity_samples`` accelerometer samples
(from rest or in motion: a start is 'at rest' when the accel std and gyro norm are small,
which tightens the initial velocity and sets the gyro bias to the mean rate).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from adf_vio.geometry.quaternion import quat_between, quat_right, rotate
from adf_vio.io.types import Calibration, ImuSample, StereoFrame
from adf_vio.threads import apply_thread_options
from adf_vio.vio.imu import ImuStep, noise_covariance
from adf_vio.vio.options import Options, format_options
from adf_vio.vio.predict import ekf_predict, ukf_predict
from adf_vio.vio.state import BA_, BW_, CA_, D_IMU, P_, Q_, TA_, V_, FilterState
from adf_vio.vio.update import (
    Rig,
    SequentialEkf,
    Track,
    drift_noise,
    ekf_update_linear,
    gate_threshold,
    linearize_track,
    linearize_tracks,
    ukf_update,
)

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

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
    stamp_ns: int
    gyro: Array
    accel: Array


@dataclass
class _Init:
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
        self.sigma = options.visual.pixel_sigma / self.rig.focal
        self.drift = options.visual.track_drift / self.rig.focal
        self.reset_count = 0
        self.reset_reason = ''
        self._pending_status = ''
        self.frames_seen = 0
        #: Set by :func:`adf_vio.run.pipeline.tracked_stream` while its worker thread owns
        #: the front end: a reset then sets ``frontend_reset_pending`` instead of resetting it.
        self.frontend_reset_deferred = False
        self.frontend_reset_pending = False
        log.debug('effective configuration:\n%s', format_options(options))
        self._clear()

    # -- lifecycle ------------------------------------------------------------------------
    def _clear(self) -> None:
        self.state: FilterState | None = None
        self._init = _Init()
        self._last: _Imu | None = None
        self._last_imu_ns: int | None = None  # the last accepted sample (not moved by frames)
        self._tracks: dict[int, Track] = {}
        self._prev_px: tuple[npt.NDArray[np.int64], Array] = (
            np.zeros(0, np.int64),
            np.zeros((0, 2)),
        )
        self._frame = 0
        self._lost_since: int | None = None
        self._predict_s = 0.0
        self._gyro_acc = 0.0
        self._gyro_n = 0
        self._updates_done = 0
        self._rest_gyro: Array | None = None
        self.start_static = False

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
        o = self.options.init
        acc = np.array(self._init.accel)
        gyr = np.array(self._init.gyro)
        a_mean = acc.mean(axis=0)
        static = bool(
            acc.std(axis=0).max() < o.static_accel_std
            and gyr.std(axis=0).max() < o.static_gyro_std
            and float(np.linalg.norm(gyr.mean(axis=0))) < o.static_gyro_norm
        )
        st = FilterState(self.options.trail.size, self.options.trail.recent)
        q = quat_between(a_mean, np.array([0.0, 0.0, 1.0]))
        st.x[Q_] = q
        st.x[V_] = rotate(q, np.asarray(o.velocity_body, dtype=np.float64))
        P = np.zeros((D_IMU, D_IMU))
        P[P_, P_] = 1e-8 * np.eye(3)
        P[V_, V_] = o.velocity_std**2 * np.eye(3)
        G = 0.5 * quat_right(q)[:, 1:]  # dq / dtheta (world frame)
        qvar = o.orientation_var if static else o.orientation_var_moving
        rp = 4.0 * qvar  # quaternion-component variance -> angle variance
        Ptheta = np.diag([rp, rp, 4.0 * o.yaw_var])
        P[Q_, Q_] = G @ Ptheta @ G.T
        P[TA_, TA_] = o.accel_scale_std**2 * np.eye(3)
        P[BA_, BA_] = o.accel_bias_std**2 * np.eye(3)
        P[BW_, BW_] = o.gyro_bias_std**2 * np.eye(3)
        P[CA_, CA_] = self.options.noise.accel_markov_std**2 * np.eye(3)
        # the rest window's mean rate is used as a gyro-bias measurement once the images
        # confirm the rest (the IMU alone cannot tell rest from a slow, steady turn)
        self._rest_gyro = gyr.mean(axis=0) if static and o.gyro_bias_from_rest else None
        st.P[:D_IMU, :D_IMU] = P
        # unused slots hold copies of the current pose (a valid, consistent state)
        for j in range(st.n_slots):
            idx = st.slot_index(j)
            st.x[idx] = st.x[np.r_[0:3, 6:10]]
            pose = np.r_[0:3, 6:10]
            st.P[np.ix_(idx, idx)] = P[np.ix_(pose, pose)]
            st.P[idx, :D_IMU] = P[pose, :]
            st.P[:D_IMU, idx] = P[:, pose]
            for k in range(j):
                idk = st.slot_index(k)
                st.P[np.ix_(idx, idk)] = P[np.ix_(pose, pose)]
                st.P[np.ix_(idk, idx)] = P[np.ix_(pose, pose)]
        self.state = st
        self.start_static = False
        self.gravity_body = a_mean / np.linalg.norm(a_mean)
        log.info(
            'initialised at %.3f s from %d accelerometer samples (%s, gravity in body %s)',
            stamp_ns * 1e-9,
            acc.shape[0],
            'at rest' if static else 'in motion',
            np.array2string(self.gravity_body, precision=4),
        )

    # -- IMU ----------------------------------------------------------------------------------
    def _step(self, dt: float, gyro: Array, accel: Array) -> None:
        assert self.state is not None
        decay = math.exp(-dt / self.options.noise.accel_markov_time)
        u = ImuStep(gyro, accel, dt, self.options.gravity, decay)
        Qd = self._Q1 * dt
        if self.options.prediction == 'ukf':
            ukf_predict(self.state, u, Qd)
        else:
            ekf_predict(self.state, u, Qd)

    def _advance(self, stamp_ns: int, new: _Imu | None = None) -> None:
        """Propagate from the last sample's stamp to ``stamp_ns``.

        With the next sample ``new`` (``imu_integration: midpoint``) the interval uses the
        mean of the two samples (second order); otherwise the last sample is held (the
        partial interval up to a frame, and ``imu_integration: forward``).
        """
        last = self._last
        if last is None or self.state is None:
            return
        dt = (stamp_ns - last.stamp_ns) * 1e-9
        if dt <= 0.0:
            return
        t0 = time.perf_counter()
        if new is not None and self.options.imu_integration == 'midpoint':
            self._step(dt, 0.5 * (last.gyro + new.gyro), 0.5 * (last.accel + new.accel))
        else:
            self._step(dt, last.gyro, last.accel)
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
            self._init.gyro.append(gyro)
            self._init.accel.append(accel)
            self._last = _Imu(sample.stamp_ns, gyro, accel)
            if len(self._init.accel) >= self.options.init.gravity_samples:
                self._initialise(sample.stamp_ns)
            return None
        new = _Imu(sample.stamp_ns, gyro, accel)
        self._advance(sample.stamp_ns, new)
        self._last = new
        self._gyro_acc += float(np.linalg.norm(gyro - self.state.x[BW_]))
        self._gyro_n += 1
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
        self._advance(stamp_ns)
        st = self.state
        t_up = time.perf_counter()
        opts = self.options
        self._frame += 1
        frame = self._frame
        st.augment(frame, stamp_ns)
        ids = np.asarray(feats.ids, dtype=np.int64)
        left = np.asarray(feats.left_norm, dtype=np.float64)
        right = np.asarray(feats.right_norm, dtype=np.float64)
        ok = np.all(np.isfinite(left), axis=1)
        px = left * self.rig.focal
        good = np.flatnonzero(ok)
        tracks = self._tracks
        good_ids: list[int] = ids[good].tolist()
        present = set(good_ids)
        for tid, obs_l, obs_r in zip(good_ids, list(left[good]), list(right[good]), strict=True):
            tr = tracks.get(tid)
            if tr is None:
                tr = tracks[tid] = Track([], [], [])
            tr.frames.append(frame)
            tr.left.append(obs_l)
            tr.right.append(obs_r)
        prev_ids, prev_px = self._prev_px
        _, i_now, i_prev = np.intersect1d(ids[good], prev_ids, return_indices=True)
        motion = np.linalg.norm(px[good][i_now] - prev_px[i_prev], axis=1)
        self._prev_px = (ids[good], px[good])
        still = bool(motion.size >= 5 and float(np.median(motion)) < opts.zupt.pixel_threshold)
        if self._rest_gyro is not None and motion.size >= 5:
            if still:
                # rest confirmed by the images: the rest window's mean rate measures b_w
                cols = np.arange(16, 19, dtype=np.intp)
                r = self._rest_gyro - st.x[BW_]
                sig = opts.init.gyro_bias_std_rest
                ekf_update_linear(st, r, np.eye(3), cols, sig, prob=None)
                self.start_static = True
                log.info('start at rest confirmed by the images: gyro bias measured')
            self._rest_gyro = None
        # candidates: ended tracks and tracks at the maximum length (shorter while starting:
        # the first updates come after a few frames instead of max_track_length)
        max_len = min(
            opts.visual.max_track_length, max(opts.visual.min_observations, frame // 2 + 1)
        )
        # (a long track left over by the per-frame cap stays and comes first next frame)
        cand_ids: list[int] = []
        for tid in list(self._tracks):
            tr = self._tracks[tid]
            ended = tid not in present
            if ended or len(tr.frames) >= max_len:
                if len(tr.frames) >= opts.visual.min_observations:
                    cand_ids.append(tid)
                elif ended:
                    del self._tracks[tid]
        cand_ids.sort(key=lambda t: -len(self._tracks[t].frames))
        cands = [self._tracks[t] for t in cand_ids]
        use_ukf = opts.update == 'ukf' or (opts.update == 'hybrid' and frame <= opts.hybrid_frames)
        n_up = n_rej = 0
        vo = opts.visual
        if frame <= vo.startup_frames:
            # while starting (in motion, the velocity is still unknown) the trail poses can be
            # off by centimetres per frame: no reprojection check, the chi-square gate remains
            vo = dataclasses.replace(vo, max_reprojection_px=float('inf'))
        if vo.batch_linearize:
            # all candidates linearised at the frame's prior state in one batch; the later
            # updates correct the innovation to first order, r0 - H0 (x - x_prior)
            cands = cands[: vo.max_updates + vo.spare_candidates]
            x_prior = st.x.copy()
            lin = linearize_tracks(cands, st, self.rig, vo)
        # the batched EKF updates write the covariance once, after the last one
        seq = SequentialEkf(st) if vo.batch_linearize and not use_ukf else None
        n_tried = 0
        for k, tr in enumerate(cands):
            if n_up >= vo.max_updates:
                break
            n_tried = k + 1
            meas = lin[k] if vo.batch_linearize else linearize_track(tr, st, self.rig, vo)
            if isinstance(meas, str):
                continue
            noise = None
            if vo.track_drift > 0.0:
                noise = drift_noise(meas, st.slot_frame, self.sigma, self.drift)
            if use_ukf:
                nis = ukf_update(st, meas, self.rig, vo, self.sigma, noise=noise)
            elif seq is not None:
                r0 = meas.r0 - meas.H0 @ (st.x[meas.cols] - x_prior[meas.cols])
                nis = seq.update(
                    r0, meas.H0, meas.cols, self.sigma, prob=vo.chi2_prob, noise=noise
                )
            else:
                nis = ekf_update_linear(
                    st, meas.r0, meas.H0, meas.cols, self.sigma, prob=vo.chi2_prob, noise=noise
                )
            if np.isfinite(nis) and nis <= gate_threshold(meas.r0.shape[0], vo.chi2_prob):
                n_up += 1
            else:
                n_rej += 1
        for k, tid in enumerate(cand_ids):
            if k < n_tried or tid not in present:
                del self._tracks[tid]
        # zero-velocity update
        zupt = False
        gyro_mean = self._gyro_acc / max(self._gyro_n, 1)
        if opts.zupt.enabled and still and gyro_mean < opts.zupt.gyro_threshold:
            H = np.eye(3)
            cols = np.arange(3, 6, dtype=np.intp)
            sig = opts.zupt.velocity_sigma
            if seq is not None:
                seq.update(-st.x[V_], H, cols, sig, prob=None)
            else:
                ekf_update_linear(st, -st.x[V_], H, cols, sig, prob=None)
            zupt = True
        if seq is not None:
            seq.finish()
        self._gyro_acc = 0.0
        self._gyro_n = 0
        t_end = time.perf_counter()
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
        return Output(
            stamp_ns=stamp_ns,
            position=x[P_].copy(),
            orientation_wxyz=x[Q_].copy(),
            velocity=x[V_].copy(),
            pose_covariance=st2.pose_covariance(),
            gyro_bias=x[BW_].copy(),
            accel_bias=x[BA_].copy(),
            accel_slow_error=x[CA_].copy(),
            accel_scale=x[TA_].copy(),
            status=status,
            n_tracks=len(present),
            n_updates=n_up,
            n_rejected=n_rej,
            timings_ms=timings,
            reset_count=self.reset_count,
            reset_reason=self.reset_reason,
            zupt=zupt,
        )

    def _health(self, stamp_ns: int, n_tracks: int) -> str:
        """Health checks; resets (reported) on a bad state. Returns the frame status."""
        st = self.state
        assert st is not None
        h = self.options.health
        reason = ''
        diag = np.diag(st.P)
        if not (np.all(np.isfinite(st.x)) and np.all(np.isfinite(diag))):
            reason = 'non-finite state or covariance'
        elif diag.min() < -1e-9 or np.any(np.diag(st.P[:D_IMU, :D_IMU])[[0, 1, 2, 3, 4, 5]] <= 0):
            reason = 'covariance not positive definite'
        elif np.sqrt(diag[P_].max()) > h.max_position_std:
            reason = f'position std above {h.max_position_std} m'
        if n_tracks < h.min_tracks:
            if self._lost_since is None:
                self._lost_since = stamp_ns
            elif (stamp_ns - self._lost_since) * 1e-9 > h.max_lost_s and not reason:
                reason = f'fewer than {h.min_tracks} tracks for {h.max_lost_s} s'
        else:
            self._lost_since = None
        if reason:
            self.reset(reason)
            return 'reset'
        if self._pending_status:
            self._pending_status = ''
            return 'reset'
        return 'lost' if self._lost_since is not None else 'tracking'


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
