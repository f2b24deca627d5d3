"""Triangulation of a track from the trail: Gauss-Newton over all its observations.

Observation ``k`` is a normalised (undistorted) image point ``y_k`` of camera pose
``(R_k, c_k)`` (camera-to-world rotation, camera centre in the world). The point ``X``
minimises ``sum_k |y_k - pi(R_k^T (X - c_k))|^2`` with ``pi(x, y, z) = (x / z, y / z)``,
started from the linear midpoint solution ``sum_k (I - b_k b_k^T)(X - c_k) = 0`` (``b_k`` the
unit bearing in the world). Vectorised over a leading batch axis so that the moment-matching
visual update can triangulate every sigma point at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Triangulation:
    """A triangulated point (batched over B hypotheses).

    Attributes:
        point: World point, shape (B, 3) [m].
        depths: Depth in each observing camera, shape (B, K) [m].
        rms: RMS reprojection error, shape (B,) [normalised image units].
        parallax: Largest angle between two observation rays, shape (B,) [rad].
    """

    point: Array
    depths: Array
    rms: Array
    parallax: Array


def _residuals(X: Array, R: Array, c: Array, y: Array) -> tuple[Array, Array, Array]:
    # X (B, 3); R (B, K, 3, 3); c (B, K, 3); y (K, 2) -> r (B, K, 2), J (B, K, 2, 3), z (B, K)
    Xc = np.einsum('bkji,bkj->bki', R, X[:, None, :] - c)
    z = Xc[..., 2]
    zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
    proj = Xc[..., :2] / zs[..., None]
    r = y[None] - proj
    Jp = np.zeros((*z.shape, 2, 3))
    Jp[..., 0, 0] = 1.0 / zs
    Jp[..., 1, 1] = 1.0 / zs
    Jp[..., :, 2] = -proj / zs[..., None]
    J = np.einsum('bkij,bklj->bkil', Jp, R)  # d proj / dX = Jp R^T
    return r, J, z


def triangulate(R: Array, c: Array, y: Array, iterations: int = 6) -> Triangulation:
    """Gauss-Newton triangulation of one track, batched over camera-pose hypotheses.

    Args:
        R: Camera-to-world rotations, shape (B, K, 3, 3).
        c: Camera centres in the world, shape (B, K, 3) [m].
        y: Normalised image points, shape (K, 2).
        iterations: Gauss-Newton iterations (a Levenberg floor of 1e-9 keeps it defined).

    Returns:
        The :class:`Triangulation`.
    """
    ray = np.concatenate([y, np.ones((y.shape[0], 1))], axis=1)
    b = np.einsum('bkij,kj->bki', R, ray)
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    A = np.eye(3)[None, None] - b[..., :, None] * b[..., None, :]
    lhs = A.sum(axis=1) + 1e-9 * np.eye(3)
    rhs = np.einsum('bkij,bkj->bi', A, c)
    X = np.linalg.solve(lhs, rhs[..., None])[..., 0]
    for _ in range(iterations):
        r, J, _ = _residuals(X, R, c, y)
        H = np.einsum('bkia,bkic->bac', J, J) + 1e-9 * np.eye(3)
        gvec = np.einsum('bkia,bki->ba', J, r)
        X = X + np.linalg.solve(H, gvec[..., None])[..., 0]
    r, _, z = _residuals(X, R, c, y)
    rms = np.sqrt(np.mean(np.sum(r * r, axis=-1), axis=-1))
    cosang = np.einsum('bki,bli->bkl', b, b)
    parallax = np.arccos(np.clip(cosang.min(axis=(1, 2)), -1.0, 1.0))
    return Triangulation(X, z, rms, parallax)


def _solve3(A: Array, b: Array) -> Array:
    """Solve a 3x3 system by Cramer's rule in scalar code (a LAPACK call costs ~20 us)."""
    (a, b_, c), (d, e, f), (g, h, i) = A.tolist()
    x, y, z = b.tolist()
    co0, co1, co2 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co0 + b_ * co1 + c * co2
    if det == 0.0:
        return np.full(3, np.nan)
    inv = 1.0 / det
    return np.array(
        [
            (co0 * x + (c * h - b_ * i) * y + (b_ * f - c * e) * z) * inv,
            (co1 * x + (a * i - c * g) * y + (c * d - a * f) * z) * inv,
            (co2 * x + (b_ * g - a * h) * y + (a * e - b_ * d) * z) * inv,
        ]
    )


def triangulate_one(
    R: Array, c: Array, y: Array, iterations: int = 3
) -> tuple[Array, Array, float, float]:
    """:func:`triangulate` for one hypothesis, unbatched (the EKF path; ~3x less overhead).

    Args:
        R: Camera-to-world rotations, shape (K, 3, 3).
        c: Camera centres, shape (K, 3) [m].
        y: Normalised image points, shape (K, 2).
        iterations: Gauss-Newton iterations.

    Returns:
        ``(point (3,), depths (K,), rms, parallax [rad])``.
    """
    ray = np.empty((y.shape[0], 3))
    ray[:, :2] = y
    ray[:, 2] = 1.0
    b = np.einsum('kij,kj->ki', R, ray)
    b /= np.sqrt(np.einsum('ki,ki->k', b, b))[:, None]
    bc = np.einsum('ki,ki->k', b, c)
    lhs = y.shape[0] * np.eye(3) - b.T @ b + 1e-9 * np.eye(3)
    rhs = c.sum(axis=0) - b.T @ bc
    X = _solve3(lhs, rhs)
    Rt = np.ascontiguousarray(np.swapaxes(R, 1, 2))
    for _ in range(iterations):
        Xc = Rt @ (X - c)[:, :, None]
        z = Xc[:, 2, 0]
        zi = 1.0 / np.where(np.abs(z) < 1e-9, 1e-9, z)
        u = Xc[:, :2, 0] * zi[:, None]
        r = y - u
        # J_k = [[zi, 0, -u0 zi], [0, zi, -u1 zi]] R_k^T
        J = (Rt[:, :2, :] - u[:, :, None] * Rt[:, 2:3, :]) * zi[:, None, None]
        Jf = J.reshape(-1, 3)
        H = Jf.T @ Jf + 1e-9 * np.eye(3)
        X = X + _solve3(H, Jf.T @ r.reshape(-1))
    Xc = (Rt @ (X - c)[:, :, None])[:, :, 0]
    z = Xc[:, 2]
    r = y - Xc[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    rms = float(np.sqrt(np.mean(np.sum(r * r, axis=1))))
    cosang = b @ b.T
    parallax = float(np.arccos(np.clip(cosang.min(), -1.0, 1.0)))
    return X, z, rms, parallax
