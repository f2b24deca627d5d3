"""Smooth body motion for the simulator: splines fitted to a trajectory, or a procedural flight.

The motion is a pair of splines over the window time ``t`` [s] (0 at the window's start):
- position ``p_BinW(t)``: a least-squares quintic B-spline (uniform knots), so velocity and
  acceleration are its analytic derivatives;
- orientation ``R_BtoW(t)``: scipy's :class:`~scipy.spatial.transform.RotationSpline` (cubic in
  the rotation vector, continuous angular rate and acceleration) through key rotations that are
  local means of the trajectory's orientations; its first derivative is the body-frame angular
  rate ``omega_B``.

The IMU sees ``omega_B`` and the specific force ``f_B = R_BtoW^T (a_W + g_up)`` with
``g_up = (0, 0, 9.81)`` (world z up): at rest the accelerometer reads +9.81 on the body axis
that points up.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BSpline, make_lsq_spline
from scipy.spatial.transform import Rotation, RotationSpline

from adf_vio.errors import DataError
from adf_vio.io.types import FloatArray, Trajectory

logger = logging.getLogger(__name__)

GRAVITY = 9.81
"""Gravity magnitude [m/s^2]."""
G_UP: FloatArray = np.array([0.0, 0.0, GRAVITY])
"""Reaction to gravity in the world frame (z up) [m/s^2]: what an accelerometer at rest sees."""


@dataclass(frozen=True)
class SplineMotion:
    """A smooth, twice differentiable body trajectory over ``[0, duration]`` seconds.

    Attributes:
        position_spline: ``p_BinW(t)``, a vector-valued BSpline of degree 5 [m].
        rotation_spline: ``R_BtoW(t)``, a RotationSpline.
        t0_ns: Absolute time stamp of ``t = 0`` [ns].
        duration: Length of the usable window [s].
    """

    position_spline: BSpline
    rotation_spline: RotationSpline
    t0_ns: int
    duration: float

    @staticmethod
    def _t(t: FloatArray | float) -> FloatArray:
        return np.atleast_1d(np.asarray(t, dtype=np.float64))

    def position(self, t: FloatArray | float) -> FloatArray:
        """``p_BinW`` at times ``t`` [s], shape (N, 3) [m]."""
        return np.asarray(self.position_spline(self._t(t)), dtype=np.float64)

    def velocity(self, t: FloatArray | float) -> FloatArray:
        """``v_BinW`` at times ``t`` [s], shape (N, 3) [m/s]."""
        return np.asarray(self.position_spline(self._t(t), 1), dtype=np.float64)

    def acceleration(self, t: FloatArray | float) -> FloatArray:
        """``a_BinW`` at times ``t`` [s], shape (N, 3) [m/s^2]."""
        return np.asarray(self.position_spline(self._t(t), 2), dtype=np.float64)

    def rotation(self, t: FloatArray | float) -> Rotation:
        """``R_BtoW`` at times ``t`` [s] (a stack of N rotations)."""
        return self.rotation_spline(self._t(t))

    def rotation_matrix(self, t: FloatArray | float) -> FloatArray:
        """``R_BtoW`` at times ``t`` [s], shape (N, 3, 3)."""
        return np.asarray(self.rotation(t).as_matrix(), dtype=np.float64).reshape(-1, 3, 3)

    def angular_velocity(self, t: FloatArray | float) -> FloatArray:
        """Body-frame angular rate ``omega_B`` at times ``t`` [s], shape (N, 3) [rad/s]."""
        return np.asarray(self.rotation_spline(self._t(t), 1), dtype=np.float64).reshape(-1, 3)

    def specific_force(self, t: FloatArray | float) -> FloatArray:
        """Body-frame specific force ``f_B = R_BtoW^T (a_W + g_up)``, shape (N, 3) [m/s^2]."""
        R = self.rotation_matrix(t)
        return np.asarray(np.einsum('nji,nj->ni', R, self.acceleration(t) + G_UP), np.float64)

    def pose_matrix(self, t: FloatArray | float) -> FloatArray:
        """``T_WB`` (body to world) at times ``t`` [s], shape (N, 4, 4)."""
        tt = self._t(t)
        T = np.tile(np.eye(4), (tt.shape[0], 1, 1))
        T[:, :3, :3] = self.rotation_matrix(tt)
        T[:, :3, 3] = self.position(tt)
        return T

    def trajectory(self, t: FloatArray) -> Trajectory:
        """Sample the motion as a :class:`Trajectory` (stamps ``t0_ns + round(t * 1e9)``)."""
        tt = self._t(t)
        quat_xyzw = self.rotation(tt).as_quat()
        return Trajectory(
            stamps_ns=self.t0_ns + np.round(tt * 1e9).astype(np.int64),  # int: exact ns
            positions=self.position(tt),
            orientations_wxyz=np.asarray(quat_xyzw[:, [3, 0, 1, 2]], dtype=np.float64),
            velocities=self.velocity(tt),
        )

    @classmethod
    def from_trajectory(
        cls,
        trajectory: Trajectory,
        start: float = 0.0,
        duration: float | None = None,
        *,
        knot_spacing: float = 0.1,
        margin: float = 1.0,
        source: str = 'trajectory',
    ) -> SplineMotion:
        """Fit smooth splines to a sampled trajectory, over a window of it.

        Args:
            trajectory: Body poses in the world frame (at least a few seconds, e.g. 200 Hz).
            start: Window start, seconds after the trajectory's first stamp [s].
            duration: Window length [s]; None runs to the trajectory's end.
            knot_spacing: Spline knot spacing [s] (the smoothing: shorter keeps more detail).
            margin: Extra data fitted on both sides of the window when available [s].
            source: Name of the trajectory (a file) for error messages.

        Returns:
            The fitted motion; ``t = 0`` is the window start.

        Raises:
            DataError: the window is outside the trajectory, or the data are too sparse.
        """
        stamps = np.asarray(trajectory.stamps_ns, dtype=np.int64)
        if stamps.shape[0] < 10:
            msg = f'{source}: only {stamps.shape[0]} poses, need at least 10 to fit a spline'
            raise DataError(msg)
        if np.any(np.diff(stamps) <= 0):
            msg = f'{source}: time stamps are not strictly increasing'
            raise DataError(msg)
        total = (stamps[-1] - stamps[0]) * 1e-9
        if duration is None:
            duration = total - start
        if start < 0.0 or duration <= 0.0 or start + duration > total + 1e-6:
            msg = (
                f'{source}: window start={start:g} s duration={duration:g} s is outside the '
                f'trajectory (0 to {total:.3f} s)'
            )
            raise DataError(msg)
        t0_ns = int(stamps[0]) + round(start * 1e9)
        t_all = (stamps - t0_ns) * 1e-9
        keep = (t_all >= -margin) & (t_all <= duration + margin)
        t = np.asarray(t_all[keep], dtype=np.float64)
        a, b = float(t[0]), float(t[-1])
        n_int = max(int(np.floor((b - a) / knot_spacing)), 1)
        interior = np.linspace(a, b, n_int + 1)[1:-1]
        k = 5
        knots = np.r_[[a] * (k + 1), interior, [b] * (k + 1)]
        try:
            pos = make_lsq_spline(t, trajectory.positions[keep], knots, k=k)
        except (ValueError, np.linalg.LinAlgError) as exc:
            msg = f'{source}: cannot fit a position spline ({exc}); is the trajectory gappy?'
            raise DataError(msg) from None
        rot = _fit_rotation_spline(t, trajectory.orientations_wxyz[keep], knot_spacing, a, b)
        fit_err = np.linalg.norm(pos(t) - trajectory.positions[keep], axis=1)
        logger.info(
            '%s: spline fit over %.1f s, position residual rms %.2f mm, max %.2f mm',
            source,
            duration,
            1e3 * float(np.sqrt(np.mean(fit_err**2))),
            1e3 * float(fit_err.max()),
        )
        return cls(pos, rot, t0_ns, float(duration))

    @classmethod
    def procedural(
        cls, duration: float = 60.0, seed: int = 0, *, hover: float = 1.0, t0_ns: int = 0
    ) -> SplineMotion:
        """A built-in drone-like flight inside :func:`procedural_room_bounds`.

        Sums of sinusoids (seeded phases) around (0, 0, 1.4) m with speeds around 0.5-1 m/s,
        height changes of about +-0.5 m, a slowly turning heading and a thrust-aligned
        attitude (body x along ``a_W + g_up``, camera axis body z towards the heading), as on
        EuRoC's MAV. It starts from rest: the motion ramps in over ``hover`` seconds.

        Args:
            duration: Length [s].
            seed: Seed of the phases.
            hover: Seconds at rest (a smooth ramp-in) at the start [s].
            t0_ns: Absolute stamp of ``t = 0`` [ns].

        Returns:
            The motion.
        """
        rng = np.random.default_rng(seed)
        margin = 1.0
        rate = 200.0
        t = np.arange(-margin, duration + margin + 1e-9, 1.0 / rate)
        ramp_len = max(hover, 1e-3) + 3.0
        s = np.clip((t - hover) / (ramp_len - hover), 0.0, 1.0)
        s = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)  # smootherstep: C2 at both ends
        phase = rng.uniform(0.0, 2.0 * np.pi, size=8)
        tau = np.clip(t - hover, 0.0, None)
        # Periods (s) and amplitudes (m): x and y loops of ~18-25 s, z of ~13 s.
        x = 2.0 * np.sin(2 * np.pi * tau / 19.0 + phase[0]) + 0.5 * np.sin(
            2 * np.pi * tau / 7.3 + phase[1]
        )
        y = 1.5 * np.sin(2 * np.pi * tau / 23.0 + phase[2]) + 0.4 * np.sin(
            2 * np.pi * tau / 6.1 + phase[3]
        )
        z = 0.45 * np.sin(2 * np.pi * tau / 13.0 + phase[4]) + 0.15 * np.sin(
            2 * np.pi * tau / 4.7 + phase[5]
        )
        x0 = np.array([2.0 * np.sin(phase[0]) + 0.5 * np.sin(phase[1]),
                       1.5 * np.sin(phase[2]) + 0.4 * np.sin(phase[3]),
                       0.45 * np.sin(phase[4]) + 0.15 * np.sin(phase[5])])  # fmt: skip
        p = np.array([0.0, 0.0, 1.4]) + x0 + s[:, None] * (np.stack([x, y, z], axis=1) - x0)
        yaw = phase[6] + s * (0.9 * np.sin(2 * np.pi * tau / 17.0 + phase[7]) + 0.12 * tau)
        acc = np.gradient(np.gradient(p, t, axis=0), t, axis=0)
        up = acc + G_UP
        bx = up / np.linalg.norm(up, axis=1, keepdims=True)
        heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
        bz = heading - np.sum(heading * bx, axis=1, keepdims=True) * bx
        bz /= np.linalg.norm(bz, axis=1, keepdims=True)
        by = np.cross(bz, bx)
        R = np.stack([bx, by, bz], axis=2)
        q_xyzw = Rotation.from_matrix(R).as_quat()
        traj = Trajectory(
            stamps_ns=np.round((t + margin) * 1e9).astype(np.int64),
            positions=p,
            orientations_wxyz=q_xyzw[:, [3, 0, 1, 2]],
        )
        motion = cls.from_trajectory(
            traj, start=margin, duration=duration, knot_spacing=0.1, source='procedural flight'
        )
        return cls(motion.position_spline, motion.rotation_spline, t0_ns, motion.duration)


def procedural_room_bounds() -> tuple[FloatArray, FloatArray]:
    """The room of the procedural flight: lower and upper corners, shape (3,) each [m]."""
    return np.array([-4.5, -3.8, 0.0]), np.array([4.5, 3.8, 3.2])


def _fit_rotation_spline(
    t: FloatArray, q_wxyz: FloatArray, spacing: float, a: float, b: float
) -> RotationSpline:
    """A RotationSpline through local means of the orientations, one key per ``spacing`` s."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    norms = np.linalg.norm(q, axis=1)
    if np.any(norms < 0.5):
        msg = 'orientations contain non-unit quaternions'
        raise DataError(msg)
    rots = Rotation.from_quat(q[:, [1, 2, 3, 0]] / norms[:, None])
    n_key = max(int(np.floor((b - a) / spacing)), 1)
    keys = np.linspace(a, b, n_key + 1)
    half = 0.5 * (keys[1] - keys[0])
    lo = np.searchsorted(t, keys - half, side='left')
    hi = np.searchsorted(t, keys + half, side='right')
    key_t: list[float] = []
    key_q: list[NDArray[np.float64]] = []
    for tk, i0, i1 in zip(keys, lo, hi, strict=True):
        if i1 <= i0:
            continue
        key_t.append(float(tk))
        key_q.append(np.asarray(rots[int(i0) : int(i1)].mean().as_quat(), dtype=np.float64))
    return RotationSpline(np.array(key_t), Rotation.from_quat(np.array(key_q)))
