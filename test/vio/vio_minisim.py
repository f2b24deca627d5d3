"""A tiny simulation for the filter tests: analytic trajectory, exact discrete IMU, landmarks.

Not a test module (no ``test_`` prefix): shared helpers of test_vio_*.py. The IMU is generated
consistently with the filter's discretisation (``q' = q exp(w dt)``, ``v' = v + (R(q_m) a - g)
dt`` with ``q_m = q exp(w dt / 2)``, ``p' = p + (v + v') dt / 2``), so noiseless dead reckoning
reproduces the trajectory to rounding, and the filter's errors come from the estimation alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from adf_vio.geometry.quaternion import quat_conj, quat_exp, quat_log, quat_mul, quat_to_rot
from adf_vio.io.types import Calibration, CameraCalibration, ImuCalibration, ImuSample

Array = npt.NDArray[np.float64]
G = 9.81


def calibration() -> Calibration:
    """EuRoC-like stereo calibration: 458 px focal, 0.11 m baseline, cameras looking forward."""
    R_BC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T0 = np.eye(4)
    T0[:3, :3] = R_BC
    T0[:3, 3] = [0.05, 0.0, 0.0]
    T1 = T0.copy()
    T1[:3, 3] = T0[:3, 3] + R_BC @ np.array([0.11, 0.0, 0.0])
    intr = np.array([458.0, 457.0, 376.0, 240.0])
    cam0 = CameraCalibration(752, 480, intr, np.zeros(4), T0)
    cam1 = CameraCalibration(752, 480, intr, np.zeros(4), T1)
    imu = ImuCalibration(1.7e-4, 1.9e-5, 2.0e-3, 3.0e-3)
    return Calibration(cam0, cam1, imu)


@dataclass
class MiniSequence:
    """Samples at 200 Hz of an analytic motion, and its ground truth."""

    stamps_ns: npt.NDArray[np.int64]
    p: Array  # (N, 3)
    v: Array  # (N, 3)
    q: Array  # (N, 4)
    gyro: Array  # (N, 3)
    accel: Array  # (N, 3)
    dt: float

    def imu(self, k: int) -> ImuSample:
        return ImuSample(int(self.stamps_ns[k]), self.gyro[k].copy(), self.accel[k].copy())


def trajectory(
    duration: float, rate: float = 200.0, static: float = 0.0, scale: float = 1.0
) -> MiniSequence:
    """A smooth 3D figure with rotation in all axes; optionally static for ``static`` s."""
    dt = 1.0 / rate
    n = round(duration * rate) + 2
    t = np.arange(n) * dt

    def position(t: Array) -> Array:
        # unclipped without a static start, so that the central difference at t = 0 holds
        tm = np.clip(t - static, 0.0, None) if static > 0 else t
        ramp = np.clip(tm / 2.0, 0.0, 1.0) ** 2 if static > 0 else np.ones_like(tm)
        xyz = [
            1.5 * np.sin(0.5 * tm),
            1.0 * np.sin(0.35 * tm) + 0.5 * np.cos(0.2 * tm),
            0.3 * np.sin(0.7 * tm),
        ]
        return scale * np.stack(xyz, 1) * ramp[:, None]

    tm = np.clip(t - static, 0.0, None)
    ramp = np.clip(tm / 2.0, 0.0, 1.0) ** 2 if static > 0 else np.ones_like(tm)
    ang = (
        np.stack(
            [0.15 * np.sin(0.9 * tm), 0.1 * np.sin(0.6 * tm + 1.0), 0.6 * np.sin(0.3 * tm)], 1
        )
        * ramp[:, None]
    )
    q = quat_exp(ang)
    # the velocity of the analytic path; the position its trapezoid sum (the discrete model)
    h = 1e-5
    v = (position(t + h) - position(t - h)) / (2.0 * h)
    p = position(t[:1]) + np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)]
    )
    a_w = np.zeros_like(p)
    a_w[:-1] = (v[1:] - v[:-1]) / dt
    gyro = np.zeros_like(p)
    gyro[:-1] = quat_log(quat_mul(quat_conj(q[:-1]), q[1:])) / dt
    R = quat_to_rot(quat_mul(q, quat_exp(0.5 * gyro * dt)))  # the interval's middle
    accel = np.einsum('nji,nj->ni', R, a_w + np.array([0.0, 0.0, G]))
    m = n - 2
    stamps = (np.arange(m) * round(dt * 1e9)).astype(np.int64)
    return MiniSequence(stamps, p[:m], v[:m], q[:m], gyro[:m], accel[:m], dt)


def add_imu_noise(
    seq: MiniSequence,
    rng: np.random.Generator,
    calib: Calibration,
    gyro_bias: Array,
    accel_bias: Array,
) -> MiniSequence:
    """White noise at the calibration densities plus constant biases."""
    imu = calib.imu
    sd = 1.0 / np.sqrt(seq.dt)
    gyro = seq.gyro + gyro_bias + imu.gyro_noise_density * sd * rng.standard_normal(seq.gyro.shape)
    accel = (
        seq.accel
        + accel_bias
        + imu.accel_noise_density * sd * rng.standard_normal(seq.accel.shape)
    )
    return MiniSequence(seq.stamps_ns, seq.p, seq.v, seq.q, gyro, accel, seq.dt)


@dataclass
class Features:
    """The FrameFeatures fields the estimator reads."""

    ids: npt.NDArray[np.int64]
    left_norm: Array
    right_norm: Array
    left_px: Array = field(default_factory=lambda: np.zeros((0, 2)))


class LandmarkTracker:
    """Projects random landmarks into the stereo pair, with finite KLT-like track lives."""

    def __init__(
        self,
        calib: Calibration,
        *,
        rng: np.random.Generator,
        n_landmarks: int = 1500,
        max_tracks: int = 100,
        pixel_sigma: float = 0.5,
        drop_prob: float = 0.05,
    ) -> None:
        self.calib = calib
        self.rng = rng
        self.L = rng.uniform([-8, -8, -3], [8, 8, 4], size=(n_landmarks, 3))
        # keep landmarks away from the flown volume
        near = np.linalg.norm(self.L[:, :2], axis=1) < 3.0
        self.L[near, :2] *= 3.0 / np.linalg.norm(self.L[near, :2], axis=1, keepdims=True)
        self.max_tracks = max_tracks
        self.sigma = pixel_sigma / calib.cam0.intrinsics[0]
        self.drop = drop_prob
        self.track_of: dict[int, int] = {}  # landmark -> track id
        self.next_id = 0

    def _project(self, p: Array, q: Array, T: Array) -> tuple[Array, Array]:
        R = quat_to_rot(q)
        Rc = R @ T[:3, :3]
        pc = p + R @ T[:3, 3]
        Xc = (self.L - pc) @ Rc
        ok = Xc[:, 2] > 0.3
        uv = Xc[:, :2] / np.where(ok, Xc[:, 2], 1.0)[:, None]
        ok &= (np.abs(uv[:, 0]) < 0.75) & (np.abs(uv[:, 1]) < 0.48) & (Xc[:, 2] < 25.0)
        return uv, ok

    def frame(self, p: Array, q: Array) -> Features:
        uv0, ok0 = self._project(p, q, self.calib.cam0.T_BS)
        uv1, ok1 = self._project(p, q, self.calib.cam1.T_BS)
        for lm in list(self.track_of):
            if not ok0[lm] or self.rng.random() < self.drop:
                del self.track_of[lm]
        cand = np.flatnonzero(ok0)
        self.rng.shuffle(cand)
        for lm in cand:
            if len(self.track_of) >= self.max_tracks:
                break
            if int(lm) not in self.track_of:
                self.track_of[int(lm)] = self.next_id
                self.next_id += 1
        lms = np.array(sorted(self.track_of), dtype=np.int64)
        ids = np.array([self.track_of[int(m)] for m in lms], dtype=np.int64)
        left = uv0[lms] + self.sigma * self.rng.standard_normal((lms.size, 2))
        right = uv1[lms] + self.sigma * self.rng.standard_normal((lms.size, 2))
        right[~ok1[lms]] = np.nan
        return Features(ids, left, right)


@dataclass
class MiniRun:
    """A filter run on the mini simulation."""

    outputs: list[Any]
    estimator: Any
    ate_rmse: float
    nees_position: float
    nees_orientation: float


def run_minisim(
    options: Any,
    duration: float,
    *,
    static: float = 0.0,
    seed: int = 1,
    max_tracks: int = 100,
    pixel_sigma: float = 0.5,
) -> MiniRun:
    """Run the estimator on projected landmarks (feed_features) and evaluate it."""
    from adf_vio.eval.metrics import ate, gauge_nees
    from adf_vio.io.types import Trajectory
    from adf_vio.vio.estimator import Estimator

    rng = np.random.default_rng(seed)
    calib = calibration()
    seq = add_imu_noise(
        trajectory(duration, static=static),
        rng,
        calib,
        np.array([0.003, -0.002, 0.001]),
        np.array([0.05, -0.03, 0.04]),
    )
    est = Estimator(options, calib, frontend=object())
    trk = LandmarkTracker(calib, rng=rng, max_tracks=max_tracks, pixel_sigma=pixel_sigma)
    outs, gt = [], []
    for k in range(len(seq.stamps_ns)):
        est.feed_imu(seq.imu(k))
        if k % 10 == 0:
            o = est.feed_features(int(seq.stamps_ns[k]), trk.frame(seq.p[k], seq.q[k]))
            if o is not None:
                outs.append(o)
                gt.append(k)
    est_t = Trajectory(
        np.array([o.stamp_ns for o in outs]),
        np.array([o.position for o in outs]),
        np.array([o.orientation_wxyz for o in outs]),
    )
    ref_t = Trajectory(seq.stamps_ns[gt], seq.p[gt], seq.q[gt])
    r = ate(ref_t, est_t)
    C = np.array([o.pose_covariance for o in outs])
    n_p, n_o = gauge_nees(r, est_t, C)  # in the filter's gauge, as run and bench score it
    assert n_o is not None
    return MiniRun(outs, est, r.stats.rmse, n_p.mean, n_o.mean)


def run_sim_projections(
    trajectory_file: Any, start: float, duration: float, options: Any, *, seed: int = 1
) -> Any:
    """:func:`adf_vio.experiments.simrun.run_projections` (kept here for the tests' imports)."""
    from adf_vio.experiments.simrun import run_projections

    return run_projections(trajectory_file, start, duration, options, seed=seed)
