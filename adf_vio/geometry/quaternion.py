"""Batched quaternion and rotation helpers (Hamilton convention, stored w, x, y, z).

Every function takes arrays with any leading batch shape: a quaternion is ``(..., 4)``, a
vector ``(..., 3)``, a rotation matrix ``(..., 3, 3)``. ``q`` represents the rotation
``R(q)`` with ``v_world = R(q) v_body`` when ``q = q_BtoW``; the product is Hamilton's,
``R(a * b) = R(a) R(b)``.

``R(q) = (w^2 - u.u) I + 2 u u^T + 2 w [u]_x`` (Sola 2017, "Quaternion kinematics for the
error-state Kalman filter", eq. 115) is used as written, a quadratic form in ``q``: for a
non-unit ``q`` it returns ``|q|^2`` times a rotation (callers divide by ``|q|^2`` where the
input may be off the unit sphere).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

#: Below this rotation angle [rad] the exponential map uses its Taylor series.
SMALL_ANGLE = 1e-6


def skew(v: Array) -> Array:
    """Cross-product matrix ``[v]_x`` with ``[v]_x w = v x w``.

    Args:
        v: Vectors, shape (..., 3).

    Returns:
        Matrices, shape (..., 3, 3).
    """
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product ``a * b``.

    Args:
        a: Quaternions, shape (..., 4), wxyz.
        b: Quaternions, shape (..., 4), wxyz (broadcast against ``a``).

    Returns:
        The products, shape (..., 4).
    """
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_conj(q: Array) -> Array:
    """Conjugate ``(w, -u)`` (the inverse of a unit quaternion), shape (..., 4)."""
    out: Array = np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])
    return out


def quat_left(q: Array) -> Array:
    """Matrix ``L(q)`` with ``q * p = L(q) p``, shape (..., 4, 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([w, -x, -y, -z], -1),
            np.stack([x, w, -z, y], -1),
            np.stack([y, z, w, -x], -1),
            np.stack([z, -y, x, w], -1),
        ],
        -2,
    )


def quat_right(p: Array) -> Array:
    """Matrix ``Omega(p)`` with ``q * p = Omega(p) q``, shape (..., 4, 4).

    With ``p = exp(omega dt)`` this is the quaternion-rate matrix of METHOD.md §3, an
    orthogonal matrix for unit ``p``.
    """
    w, x, y, z = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    return np.stack(
        [
            np.stack([w, -x, -y, -z], -1),
            np.stack([x, w, z, -y], -1),
            np.stack([y, -z, w, x], -1),
            np.stack([z, y, -x, w], -1),
        ],
        -2,
    )


def quat_to_rot(q: Array) -> Array:
    """Rotation matrices ``R(q)`` (quadratic form, see the module docstring).

    Args:
        q: Quaternions, shape (..., 4), wxyz.

    Returns:
        Matrices, shape (..., 3, 3).
    """
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return np.stack(
        [
            np.stack([ww + xx - yy - zz, 2 * (xy - wz), 2 * (xz + wy)], -1),
            np.stack([2 * (xy + wz), ww - xx + yy - zz, 2 * (yz - wx)], -1),
            np.stack([2 * (xz - wy), 2 * (yz + wx), ww - xx - yy + zz], -1),
        ],
        -2,
    )


def rotate(q: Array, v: Array) -> Array:
    """``R(q) v``, batched: q (..., 4), v (..., 3) -> (..., 3)."""
    w = q[..., :1]
    u = q[..., 1:]
    uv = np.sum(u * v, axis=-1, keepdims=True)
    out: Array = (w * w - np.sum(u * u, axis=-1, keepdims=True)) * v + 2.0 * uv * u
    return out + 2.0 * w * np.cross(u, v)


def d_rotate_dq(q: Array, v: Array) -> Array:
    """Jacobian of ``R(q) v`` with respect to the 4 numbers of ``q``.

    ``d/dw = 2 (w v + u x v)``, ``d/du = 2 ((u.v) I + u v^T - v u^T - w [v]_x)``.

    Args:
        q: Quaternion, shape (..., 4).
        v: Vector, shape (..., 3).

    Returns:
        Jacobian, shape (..., 3, 4).
    """
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w, ux, uy, uz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    J = np.empty((*np.broadcast_shapes(q.shape[:-1], v.shape[:-1]), 3, 4))
    uv = ux * vx + uy * vy + uz * vz
    J[..., 0, 0] = w * vx + uy * vz - uz * vy
    J[..., 1, 0] = w * vy + uz * vx - ux * vz
    J[..., 2, 0] = w * vz + ux * vy - uy * vx
    J[..., 0, 1] = uv
    J[..., 0, 2] = ux * vy - vx * uy + w * vz
    J[..., 0, 3] = ux * vz - vx * uz - w * vy
    J[..., 1, 1] = uy * vx - vy * ux - w * vz
    J[..., 1, 2] = uv
    J[..., 1, 3] = uy * vz - vy * uz + w * vx
    J[..., 2, 1] = uz * vx - vz * ux + w * vy
    J[..., 2, 2] = uz * vy - vz * uy - w * vx
    J[..., 2, 3] = uv
    J *= 2.0
    return J


def d_rotate_inv_dq(q: Array, v: Array) -> Array:
    """Jacobian of ``R(q)^T v`` with respect to the 4 numbers of ``q``, shape (..., 3, 4)."""
    J: Array = d_rotate_dq(quat_conj(q), v) * np.array([1.0, -1.0, -1.0, -1.0])
    return J


def quat_exp(theta: Array) -> Array:
    """Exponential map: rotation vector -> unit quaternion ``(cos(a/2), sin(a/2) theta/a)``.

    Args:
        theta: Rotation vectors, shape (..., 3) [rad].

    Returns:
        Unit quaternions, shape (..., 4).
    """
    theta = np.asarray(theta, dtype=np.float64)
    a2 = np.sum(theta * theta, axis=-1)
    a = np.sqrt(a2)
    small = a < SMALL_ANGLE
    safe = np.where(small, 1.0, a)
    s = np.where(small, 0.5 - a2 / 48.0, np.sin(0.5 * safe) / safe)
    c = np.where(small, 1.0 - a2 / 8.0, np.cos(0.5 * safe))
    return np.concatenate([c[..., None], s[..., None] * theta], axis=-1)


def quat_exp_with_jacobian(theta: Array) -> tuple[Array, Array]:
    """:func:`quat_exp` of one rotation vector (3,) and its Jacobian, shapes (4,) and (4, 3).

    Scalar code (one vector: several times faster than the batched functions), with the same
    arithmetic as :func:`quat_exp` for the quaternion.
    """
    t0, t1, t2 = (float(c) for c in theta)
    a2 = t0 * t0 + t1 * t1 + t2 * t2
    a = math.sqrt(a2)
    if a < SMALL_ANGLE:
        s, c = 0.5 - a2 / 48.0, 1.0 - a2 / 8.0
    else:
        s, c = math.sin(0.5 * a) / a, math.cos(0.5 * a)
    if a < 1e-4:  # the series of s and of (d s / d a) / a
        s_j, ds = 0.5 - a2 / 48.0, -1.0 / 24.0 + a2 / 960.0
    else:
        s_j, ds = s, (0.5 * math.cos(0.5 * a) * a - math.sin(0.5 * a)) / (a2 * a)
    h = -0.5 * s_j  # J = [-s theta^T / 2; s I + ds theta theta^T]
    J = np.array(
        [
            [h * t0, h * t1, h * t2],
            [s_j + ds * (t0 * t0), ds * (t0 * t1), ds * (t0 * t2)],
            [ds * (t1 * t0), s_j + ds * (t1 * t1), ds * (t1 * t2)],
            [ds * (t2 * t0), ds * (t2 * t1), s_j + ds * (t2 * t2)],
        ]
    )
    return np.array([c, s * t0, s * t1, s * t2]), J


def d_quat_exp(theta: Array) -> Array:
    """Jacobian of :func:`quat_exp` at ``theta``, shape (4, 3) for one ``theta`` (3,)."""
    return quat_exp_with_jacobian(theta)[1]


def quat_log(q: Array) -> Array:
    """Logarithm map: unit quaternion -> rotation vector in [-pi, pi], shape (..., 3)."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., :1] < 0.0, -q, q)
    u = q[..., 1:]
    n = np.linalg.norm(u, axis=-1)
    w = q[..., 0]
    ang = 2.0 * np.arctan2(n, w)
    small = n < 1e-12
    scale = np.where(small, 2.0 / np.where(w == 0.0, 1.0, w), ang / np.where(small, 1.0, n))
    out: Array = scale[..., None] * u
    return out


def quat_normalize(q: Array) -> Array:
    """``q / |q|``, shape (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    out: Array = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def d_normalize(q: Array) -> Array:
    """Jacobian of ``q / |q|``: ``(I - q_n q_n^T) / |q|``, shape (4, 4) for q (4,)."""
    n = float(np.linalg.norm(q))
    qn = q / n
    return (np.eye(4) - np.outer(qn, qn)) / n


def quat_from_rot(R: Array) -> Array:
    """Unit quaternion (w >= 0) of rotation matrices, (..., 3, 3) -> (..., 4) (scipy)."""
    from scipy.spatial.transform import Rotation  # not at import: 0.27 s and ~6 MB

    R = np.asarray(R, dtype=np.float64)
    xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    q = np.where(q[:, :1] < 0.0, -q, q)
    return q.reshape((*R.shape[:-2], 4))


def quat_between(a: Array, b: Array) -> Array:
    """The smallest rotation taking direction ``a`` to direction ``b`` (both (3,)), wxyz.

    Used at start-up to align the measured specific force with the world's up axis.
    """
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    c = float(a @ b)
    if c < -1.0 + 1e-12:
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.concatenate([[0.0], axis])
    q = np.concatenate([[1.0 + c], np.cross(a, b)])
    return quat_normalize(q)


def rotation_angle(qa: Array, qb: Array) -> Array:
    """Angle [rad] of the relative rotation between unit quaternions, shape (...)."""
    d = np.abs(np.sum(quat_normalize(qa) * quat_normalize(qb), axis=-1))
    out: Array = 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
    return out
