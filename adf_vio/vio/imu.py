"""IMU mechanization of the HybVIO model (METHOD.md §3) and its Jacobians.

One gyro + accelerometer sample ``(omega, a)`` over ``dt`` maps the IMU block
``x_i = (p, v, q, T_a, b_a, b_w, c_a)`` and the noise ``eps = (e_v, e_th, e_ba, e_bw, e_ca)``,
``eps ~ N(0, Q dt)`` with ``Q = diag(s_a^2, s_w^2, s_ba^2, s_bw^2, 2 s_c^2 / tau)``
(continuous densities [unit/sqrt(Hz)]), to::

    a~  = T_a a - b_a - c_a,  w~ = omega - b_w
    p'  = p + v dt
    v'  = v + (R(q) a~ - g) dt + R(q) e_v
    q'  = Omega(exp(w~ dt + e_th)) q          (= q * exp(w~ dt + e_th))
    T_a' = T_a,  b_a' = b_a + e_ba,  b_w' = b_w + e_bw,  c_a' = exp(-dt / tau) c_a + e_ca

``c_a`` is a slow accelerometer error that stays bounded: a first-order Gauss-Markov process
of std ``s_c`` and time constant ``tau`` (exponentially correlated noise), beside the bias
``b_a``, a random walk that may drift without bound. With ``s_c = 0`` it stays 0.

with ``g = (0, 0, 9.81)`` and ``R(q)`` the rotation of ``q / |q|`` (the sigma points of the
moment-matching prediction lie slightly off the unit sphere; normalising inside ``R`` gives
the correct shrinkage ``E[R] ~ (1 - sigma_theta^2) I`` of an uncertain rotation, which the
plain quadratic form ``R(q)`` would underestimate four-fold). The noise enters as
increments: ``e_v`` [m/s] is the integrated
accelerometer noise (variance ``s_a^2 dt``) and ``e_th`` [rad] the integrated gyro noise, so
the stated ``N(0, Q dt)`` is the correct discretisation of white noise. ``Omega`` is
orthogonal, so a unit ``q`` stays unit in every sample.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from adf_vio.geometry.quaternion import SMALL_ANGLE, quat_exp_with_jacobian
from adf_vio.vio.state import D_IMU

Array = npt.NDArray[np.float64]

#: Noise dimension s: e_v, e_th, e_ba, e_bw, e_ca (3 each).
D_NOISE = 15


def noise_covariance(
    accel_noise: float,
    gyro_noise: float,
    accel_rw: float,
    gyro_rw: float,
    dt: float,
    *,
    markov_std: float = 0.0,
    markov_time: float = 1.0,
) -> Array:
    """Diagonal ``Q dt`` of the noise increments, shape (15, 15).

    Args:
        accel_noise: Accelerometer white-noise density [m/s^2/sqrt(Hz)].
        gyro_noise: Gyroscope white-noise density [rad/s/sqrt(Hz)].
        accel_rw: Accelerometer bias random walk [m/s^3/sqrt(Hz)].
        gyro_rw: Gyroscope bias random walk [rad/s^2/sqrt(Hz)].
        dt: Sample interval [s].
        markov_std: Std of the slow accelerometer error ``c_a`` [m/s^2] (0: none).
        markov_time: Its time constant ``tau`` [s] (its driving density is
            ``s_c sqrt(2 / tau)``, which keeps the std at ``s_c``).
    """
    markov = 2.0 * markov_std**2 / markov_time
    d = np.repeat([accel_noise**2, gyro_noise**2, accel_rw**2, gyro_rw**2, markov], 3) * dt
    return np.diag(d)


class ImuStep(NamedTuple):
    """One mechanization input.

    Attributes:
        gyro: Angular rate, shape (3,) [rad/s].
        accel: Specific force, shape (3,) [m/s^2].
        dt: Interval [s].
        g: Gravity magnitude [m/s^2].
        decay: ``exp(-dt / tau)`` of the slow accelerometer error ``c_a`` [-].
    """

    gyro: Array
    accel: Array
    dt: float
    g: float
    decay: float = 1.0


def propagate(X: Array, E: Array, u: ImuStep) -> Array:
    """The mechanization, vectorised over rows.

    Args:
        X: IMU blocks, shape (N, 22).
        E: Noise increments, shape (N, 15).
        u: The sample (rates, specific force, interval, gravity, decay of c_a).

    Returns:
        Propagated IMU blocks, shape (N, 22).
    """
    return propagate_columns(X.T, E.T, u).T


def propagate_columns(XT: Array, ET: Array, u: ImuStep) -> Array:
    """:func:`propagate` on blocks stored as columns: ``XT`` (22, N), ``ET`` (15, N).

    The moment-matching prediction's 75 sigma points per IMU sample are small arrays, where
    each numpy call's overhead counts more than its arithmetic: stored as columns, every
    component is one contiguous row, and the rotation and the quaternion product are
    products with constant maps (``R(q) |q|^2 d`` is linear in ``q q^T (x) d``, ``q * e`` in
    ``q (x) e``), a few numpy calls in all.

    Returns:
        The propagated blocks, shape (22, N).
    """
    gyro, accel, dt, g, decay = u
    N = XT.shape[1]
    out = XT.copy()
    q = XT[6:10]
    # the rotation increment theta = (omega - b_w) dt + e_th: q' = q * exp(theta), and the
    # specific force is rotated at the interval's middle, q_m = q * exp(theta / 2)
    th = np.reshape(gyro, (3, 1)) - XT[16:19]
    th *= dt
    th += ET[3:6]
    e, e_half = _exp_columns(th)
    qm = _LEFT_QE @ (q[:, None, :] * e_half[None, :, :]).reshape(16, N)
    # velocity increment (T_a a - b_a - c_a) dt + e_v in the body, rotated by R(q_m / |q_m|)
    d = XT[10:13] * np.reshape(accel, (3, 1))
    d -= XT[13:16]
    d -= XT[19:22]
    d *= dt
    d += ET[0:3]
    qq = (qm[:, None, :] * qm[None, :, :]).reshape(16, N)
    n2 = qq[0] + qq[5] + qq[10] + qq[15]
    dv = (_ROT_QQD @ (qq[:, None, :] * d[None, :, :]).reshape(48, N)) / n2
    dv[2] -= g * dt
    out[0:3] += (XT[3:6] + 0.5 * dv) * dt
    out[3:6] += dv
    out[6:10] = _LEFT_QE @ (q[:, None, :] * e[None, :, :]).reshape(16, N)
    out[13:19] += ET[6:12]
    out[19:22] = decay * XT[19:22] + ET[12:15]
    return out


def _exp_columns(th: Array) -> tuple[Array, Array]:
    """``(exp(theta), exp(theta / 2))`` of rotation vectors stored as columns (3, N)."""
    N = th.shape[1]
    a2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
    a = np.sqrt(a2)
    e = np.empty((4, N))
    e_half = np.empty((4, N))
    small = a < SMALL_ANGLE
    if small.any():
        safe = np.where(small, 1.0, a)
        e[0] = np.where(small, 1.0 - a2 / 8.0, np.cos(0.5 * safe))
        e[1:] = np.where(small, 0.5 - a2 / 48.0, np.sin(0.5 * safe) / safe) * th
        e_half[0] = np.where(small, 1.0 - a2 / 32.0, np.cos(0.25 * safe))
        e_half[1:] = np.where(small, 0.25 - a2 / 384.0, np.sin(0.25 * safe) / safe) * th
    else:
        np.cos(0.5 * a, out=e[0])
        np.multiply(np.sin(0.5 * a) / a, th, out=e[1:])
        np.cos(0.25 * a, out=e_half[0])
        np.multiply(np.sin(0.25 * a) / a, th, out=e_half[1:])
    return e, e_half


def propagate_mean(x: Array, u: ImuStep) -> Array:
    """:func:`propagate` of one IMU block with zero noise, shape (22,) (scalar code)."""
    gyro, accel, dt, g, decay = u
    v0, v1, v2 = (float(c) for c in x[3:6])
    w, ux, uy, uz = (float(c) for c in x[6:10])
    t0, t1, t2, a0, a1, a2, g0, g1, g2 = (float(c) for c in x[10:19])
    c0, c1, c2 = (float(c) for c in x[19:22])
    th0 = (float(gyro[0]) - g0) * dt
    th1 = (float(gyro[1]) - g1) * dt
    th2 = (float(gyro[2]) - g2) * dt
    a = math.sqrt(th0 * th0 + th1 * th1 + th2 * th2)
    if a < SMALL_ANGLE:
        sa, ca = 0.5 - a * a / 48.0, 1.0 - a * a / 8.0
        sh, ch = 0.25 - a * a / 384.0, 1.0 - a * a / 32.0
    else:
        sa, ca = math.sin(0.5 * a) / a, math.cos(0.5 * a)
        sh, ch = math.sin(0.25 * a) / a, math.cos(0.25 * a)
    # q_m = q * exp(theta / 2), the attitude at the interval's middle
    hx, hy, hz = sh * th0, sh * th1, sh * th2
    mw = w * ch - ux * hx - uy * hy - uz * hz
    mx = w * hx + ux * ch + uy * hz - uz * hy
    my = w * hy - ux * hz + uy * ch + uz * hx
    mz = w * hz + ux * hy - uy * hx + uz * ch
    dx = (t0 * float(accel[0]) - a0 - c0) * dt
    dy = (t1 * float(accel[1]) - a1 - c1) * dt
    dz = (t2 * float(accel[2]) - a2 - c2) * dt
    n2 = mw * mw + mx * mx + my * my + mz * mz
    cx, cy, cz = my * dz - mz * dy, mz * dx - mx * dz, mx * dy - my * dx
    ud = mx * dx + my * dy + mz * dz
    s0 = mw * mw - (mx * mx + my * my + mz * mz)
    e0 = (s0 * dx + 2.0 * (ud * mx + mw * cx)) / n2
    e1 = (s0 * dy + 2.0 * (ud * my + mw * cy)) / n2
    e2 = (s0 * dz + 2.0 * (ud * mz + mw * cz)) / n2 - g * dt
    bx, by, bz = sa * th0, sa * th1, sa * th2
    out = x.copy()
    out[:10] = (
        x[0] + (v0 + 0.5 * e0) * dt,
        x[1] + (v1 + 0.5 * e1) * dt,
        x[2] + (v2 + 0.5 * e2) * dt,
        v0 + e0,
        v1 + e1,
        v2 + e2,
        w * ca - ux * bx - uy * by - uz * bz,
        w * bx + ux * ca + uy * bz - uz * by,
        w * by - ux * bz + uy * ca + uz * bx,
        w * bz + ux * by - uy * bx + uz * ca,
    )
    if decay != 1.0:
        out[19:22] = decay * x[19:22]
    return out


def _rot1(q: Array) -> Array:
    """R(q / |q|) of one quaternion (scalar code: ~10x faster than the batched helper)."""
    w, x, y, z = (float(c) for c in q)
    n2 = w * w + x * x + y * y + z * z
    return (
        np.array(
            [
                [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
            ]
        )
        / n2
    )


def _omega1(p: Array) -> Array:
    """quat_right(p) of one quaternion."""
    w, x, y, z = (float(c) for c in p)
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def _left1(q: Array) -> Array:
    """quat_left(q) of one quaternion."""
    w, x, y, z = (float(c) for c in q)
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _d_rotate_dq1(q: Array, v: Array) -> Array:
    """d(R(q) v)/dq of one quaternion (quadratic form), shape (3, 4)."""
    w, ux, uy, uz = (float(c) for c in q)
    vx, vy, vz = (float(c) for c in v)
    uv = ux * vx + uy * vy + uz * vz
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    return 2.0 * np.array(
        [
            [w * vx + cx, uv, ux * vy - vx * uy + w * vz, ux * vz - vx * uz - w * vy],
            [w * vy + cy, uy * vx - vy * ux - w * vz, uv, uy * vz - vy * uz + w * vx],
            [w * vz + cz, uz * vx - vz * ux + w * vy, uz * vy - vz * uy - w * vx, uv],
        ]
    )


def _jacobian_templates() -> tuple[Array, Array]:
    """The constant parts of :func:`jacobians`' ``F`` (the identity) and ``G`` (the identity
    blocks of the bias and ``c_a`` noises), read-only: :func:`jacobians` fills copies."""
    F = np.eye(D_IMU)
    G = np.zeros((D_IMU, D_NOISE))
    G[13:22, 6:15] = np.eye(9)
    F.setflags(write=False)
    G.setflags(write=False)
    return F, G


_F0, _G0 = _jacobian_templates()
#: Flat indices in F of the diagonals of its blocks dp/dv and dc_a/dc_a.
_F_DT = np.array([0 * D_IMU + 3, 1 * D_IMU + 4, 2 * D_IMU + 5])
_F_DECAY = np.array([19 * D_IMU + 19, 20 * D_IMU + 20, 21 * D_IMU + 21])


def jacobians(x: Array, u: ImuStep) -> tuple[Array, Array]:
    """Jacobians of :func:`propagate` at ``(x, eps = 0)``.

    Returns:
        ``(F, G)``: ``df/dx`` shape (22, 22) and ``df/deps`` shape (22, 15).
    """
    gyro, accel, dt, _, decay = u
    q = x[6:10]
    at = x[10:13] * accel - x[13:16] - x[19:22]
    dq, dexp = quat_exp_with_jacobian((gyro - x[16:19]) * dt)
    half, dhalf = quat_exp_with_jacobian((gyro - x[16:19]) * (0.5 * dt))
    Lq = _left1(q)
    qm = Lq @ half  # the attitude at the interval's middle
    R = _rot1(qm)
    n2 = float(qm @ qm)
    Ra = R @ at
    Rdt = R * dt
    D = _d_rotate_dq1(qm, at) / n2 - 2.0 * np.outer(Ra, qm) / n2  # d(R(q_m) a~) / d q_m
    Dth = (D @ Lq @ dhalf) * (0.5 * dt)  # d(dv) / d theta through q_m
    F = _F0.copy()
    F.flat[_F_DT] = dt
    F[3:6, 6:10] = (D @ _omega1(half)) * dt
    F[3:6, 10:13] = R * (accel * dt)
    F[3:6, 13:16] = -Rdt
    F[3:6, 16:19] = -Dth * dt
    F[3:6, 19:22] = -Rdt
    F.flat[_F_DECAY] = decay
    F[6:10, 6:10] = _omega1(dq)
    Jq = Lq @ dexp  # d(q * exp(theta)) / d theta, (4, 3)
    F[6:10, 16:19] = -Jq * dt
    F[0:3, 6:22] = (0.5 * dt) * F[3:6, 6:22]  # p' = p + (v + dv / 2) dt
    G = _G0.copy()
    G[3:6, 0:3] = R
    G[3:6, 3:6] = Dth
    G[6:10, 3:6] = Jq
    G[0:3, 0:6] = (0.5 * dt) * G[3:6, 0:6]
    return F, G


def _constant_maps() -> tuple[Array, Array]:
    """``(M (3, 48), B (4, 16))`` with ``R(q) |q|^2 d = M vec(q q^T (x) d)`` and
    ``q * e = L(q) e = B vec(q (x) e)`` (row-major ``vec``, as :func:`propagate_columns`
    forms them).

    From the scalar helpers by polarisation of the quadratic form (exact: small integers).
    """
    eye = np.eye(4)

    def rq(v: Array) -> Array:
        return _rot1(v) * float(v @ v)

    M = np.zeros((4, 4, 3, 3))  # [a, b, k, i]: the coefficient of q_a q_b d_k in output i
    for a in range(4):
        M[a, a] = rq(eye[a]).T
        for b in range(a + 1, 4):
            h = 0.5 * (rq(eye[a] + eye[b]) - rq(eye[a]) - rq(eye[b]))
            M[a, b] = M[b, a] = h.T
    B = np.stack([_left1(eye[a]).T for a in range(4)])  # [a, c, i]: q_a e_c in output i
    return M.reshape(48, 3).T.copy(), B.reshape(16, 4).T.copy()


_ROT_QQD, _LEFT_QE = _constant_maps()
