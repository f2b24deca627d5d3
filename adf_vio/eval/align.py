"""Umeyama alignment of an estimated trajectory to the ground truth: SE(3), Sim(3) or none.

VIO observes neither the absolute position nor the yaw, so the estimate is compared after the
rigid (SE(3)) transform that best fits its positions to the ground truth's, in the least-squares
sense (Umeyama 1991, as in the paper and ``evo_ape -a``); a monocular system would also fit the
scale (Sim(3), ``evo_ape -as``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from adf_vio.errors import ConfigError
from adf_vio.eval.errors import AlignmentError
from adf_vio.geometry.quaternion import quat_to_rot
from adf_vio.io.types import Trajectory

FloatArray = NDArray[np.float64]

#: The alignment modes: rigid, rigid with scale, identity.
AlignMode = Literal['se3', 'sim3', 'none']
ALIGN_MODES: tuple[str, ...] = get_args(AlignMode)


@dataclass(frozen=True)
class Alignment:
    """A similarity transform ``x -> scale * R x + t``: estimate's world to reference's.

    Attributes:
        rotation: R, shape (3, 3).
        translation: t, shape (3,) [m].
        scale: Scale factor (1 for SE(3) and none).
        mode: How it was found.
    """

    rotation: FloatArray
    translation: FloatArray
    scale: float
    mode: AlignMode

    @classmethod
    def identity(cls) -> Alignment:
        """The identity transform (mode ``'none'``)."""
        return cls(np.eye(3), np.zeros(3), 1.0, 'none')

    @property
    def matrix(self) -> FloatArray:
        """The 4x4 Sim(3) matrix ``[[s R, t], [0, 1]]``."""
        out = np.eye(4)
        out[:3, :3] = self.scale * self.rotation
        out[:3, 3] = self.translation
        return out

    def apply_positions(self, positions: FloatArray) -> FloatArray:
        """Transform positions, shape (N, 3) [m] -> (N, 3) [m]."""
        return np.asarray(self.scale * positions @ self.rotation.T + self.translation)

    def apply_orientations(self, orientations_wxyz: FloatArray) -> FloatArray:
        """Rotate body-to-world quaternions, shape (N, 4) wxyz -> (N, 4) wxyz (w >= 0)."""
        q = (
            Rotation.from_matrix(self.rotation)
            * Rotation.from_quat(orientations_wxyz, scalar_first=True)
        ).as_quat(scalar_first=True, canonical=True)
        return np.asarray(q, dtype=np.float64)

    def apply(self, traj: Trajectory) -> Trajectory:
        """The trajectory expressed in the reference world (velocities rotated and scaled)."""
        vel = None if traj.velocities is None else self.scale * traj.velocities @ self.rotation.T
        return Trajectory(
            stamps_ns=traj.stamps_ns,
            positions=self.apply_positions(traj.positions),
            orientations_wxyz=self.apply_orientations(traj.orientations_wxyz),
            velocities=vel,
        )


def umeyama(source: FloatArray, target: FloatArray, with_scale: bool = False) -> Alignment:
    """Least-squares similarity transform mapping ``source`` points onto ``target`` points.

    Minimises ``sum_i ||y_i - (c R x_i + t)||^2`` (Umeyama, "Least-squares estimation of
    transformation parameters between two point patterns", IEEE PAMI 1991, eqs. 34-43):
    ``Sigma_xy = 1/n sum (y_i - mu_y)(x_i - mu_x)^T = U D V^T``, ``S = diag(1, 1, det(U V))``,
    ``R = U S V^T``, ``c = tr(D S) / sigma_x^2`` (1 without scale), ``t = mu_y - c R mu_x``.
    The same computation as ``evo.core.geometry.umeyama_alignment``.

    Args:
        source: Points x_i, shape (N, 3).
        target: Points y_i, shape (N, 3).
        with_scale: Fit the scale c too (Sim(3)); otherwise c = 1 (SE(3)).

    Returns:
        The transform, mode ``'sim3'`` or ``'se3'``.

    Raises:
        AlignmentError: Shapes differ, fewer than 3 points, or the points are degenerate
            (collinear), so that the rotation is not determined.
    """
    x = np.asarray(source, dtype=np.float64)
    y = np.asarray(target, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        msg = f'alignment needs two (N, 3) position arrays, got {x.shape} and {y.shape}'
        raise AlignmentError(msg)
    n, m = x.shape
    if n < 3:
        msg = f'alignment needs at least 3 associated positions, got {n}'
        raise AlignmentError(msg)
    mean_x = x.mean(axis=0)
    mean_y = y.mean(axis=0)
    xc = x - mean_x
    yc = y - mean_y
    sigma_x = float(np.sum(xc**2)) / n
    cov_xy = yc.T @ xc / n
    u, d, vt = np.linalg.svd(cov_xy)
    if np.count_nonzero(d > np.finfo(d.dtype).eps) < m - 1:
        msg = f'degenerate positions (rank < 2 over {n} points): the alignment is not determined'
        raise AlignmentError(msg)
    s = np.eye(m)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        s[m - 1, m - 1] = -1.0
    r = u @ s @ vt
    c = float(np.trace(np.diag(d) @ s)) / sigma_x if with_scale else 1.0
    t = mean_y - c * r @ mean_x
    return Alignment(r, t, c, 'sim3' if with_scale else 'se3')


def align(
    est_positions: FloatArray,
    ref_positions: FloatArray,
    mode: str = 'se3',
    n_first: int | None = None,
) -> Alignment:
    """The alignment of associated estimated positions to reference positions.

    Args:
        est_positions: Estimated positions, shape (N, 3) [m].
        ref_positions: Associated reference positions, shape (N, 3) [m].
        mode: ``'se3'`` (rigid, the default), ``'sim3'`` (rigid + scale) or ``'none'``.
        n_first: Fit on the first ``n_first`` pairs only (all when None).

    Returns:
        The transform to apply to the estimate.

    Raises:
        ConfigError: Unknown mode.
        AlignmentError: See :func:`umeyama`.
    """
    if mode not in ALIGN_MODES:
        msg = f'unknown alignment {mode!r}; valid: {", ".join(ALIGN_MODES)}'
        raise ConfigError(msg)
    if mode == 'none':
        return Alignment.identity()
    k = None if n_first is None else int(n_first)
    return umeyama(est_positions[:k], ref_positions[:k], with_scale=mode == 'sim3')


def first_pose_alignment(
    est: FloatArray, ref: FloatArray, est_q: FloatArray, ref_q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Yaw and translation that put the first estimated pose on the first reference pose.

    The filter's own gauge: it starts with the first pose known (position exactly, yaw
    arbitrary), so its covariance describes the errors relative to that pose; this is the
    alignment for the NEES.

    Args:
        est: Estimated positions, shape (N, 3). ref: Reference positions, shape (N, 3).
        est_q: Estimated orientations (wxyz), shape (N, 4). ref_q: Reference ones, (N, 4).

    Returns:
        ``(R (3, 3), t (3,))`` with ``ref ~ R est + t`` (``R`` a rotation about z).
    """
    D = quat_to_rot(ref_q[0]) @ quat_to_rot(est_q[0]).T
    yaw = float(np.arctan2(D[1, 0] - D[0, 1], D[0, 0] + D[1, 1]))
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R, ref[0] - R @ est[0]
