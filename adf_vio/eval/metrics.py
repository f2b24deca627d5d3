"""Trajectory error metrics: absolute trajectory error, relative pose error and NEES.

Pure functions returning frozen result dataclasses (in the style of evo's
``main_ape.ape(...) -> Result``). Definitions follow evo so that the numbers agree with
``evo_ape`` / ``evo_rpe`` on the same files:

- ATE (APE on the translation part): ``e_i = ||p_ref,i - (s R p_est,i + t)||`` after the
  Umeyama alignment of all associated positions; statistics rmse, mean, median, std
  (population), min, max, sse.
- RPE over a delta of ``d`` frames (consecutive pairs ``(0, d), (d, 2d), ...`` of the
  associated poses): ``E_i = (Q_i^-1 Q_{i+d})^-1 (P_i^-1 P_{i+d})`` (Sturm et al., TUM RGB-D
  benchmark, IROS 2012); its translation norm [m] and rotation angle [deg].
- NEES: ``e_i^T P_i^-1 e_i`` per pose, with a chi-square band for its mean (Bar-Shalom,
  Li and Kirubarajan 2001, Sec. 5.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from scipy.special import chdtri  # chi2.ppf(p, k) = chdtri(k, 1 - p), without scipy.stats

from adf_vio.errors import ConfigError, DataError
from adf_vio.eval.align import Alignment, align, first_pose_alignment
from adf_vio.eval.associate import DEFAULT_MAX_DIFF_NS, Association, associate_trajectories
from adf_vio.io.types import Trajectory

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ErrorStats:
    """Summary statistics of a non-empty error vector (evo's ``get_all_statistics``).

    Attributes:
        rmse: Root mean square.
        mean: Mean.
        median: Median.
        std: Population standard deviation.
        min: Minimum.
        max: Maximum.
        sse: Sum of squares.
        count: Number of errors.
    """

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    sse: float
    count: int

    @classmethod
    def of(cls, errors: FloatArray) -> ErrorStats:
        """Statistics of ``errors``, shape (N,), N >= 1.

        Raises:
            DataError: ``errors`` is empty.
        """
        e = np.asarray(errors, dtype=np.float64)
        if e.size == 0:
            msg = 'no errors to summarise (empty trajectory pairing)'
            raise DataError(msg)
        sq = e**2
        return cls(
            rmse=math.sqrt(float(np.mean(sq))),
            mean=float(np.mean(e)),
            median=float(np.median(e)),
            std=float(np.std(e)),
            min=float(np.min(e)),
            max=float(np.max(e)),
            sse=float(np.sum(sq)),
            count=int(e.size),
        )

    def as_dict(self) -> dict[str, float]:
        """The statistics by name (count as a float)."""
        return {
            'rmse': self.rmse,
            'mean': self.mean,
            'median': self.median,
            'std': self.std,
            'min': self.min,
            'max': self.max,
            'sse': self.sse,
            'count': float(self.count),
        }


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error of the positions.

    Attributes:
        stats: Statistics of ``errors`` [m].
        errors: Position error norms at the associated stamps, shape (M,) [m].
        stamps_ns: The estimate's associated stamps, shape (M,) [ns].
        alignment: The transform applied to the estimate.
        ref: The reference cut to the associated poses (M poses).
        est_aligned: The estimate cut to the associated poses and aligned (M poses).
        association: The index pairs into the input trajectories.
    """

    stats: ErrorStats
    errors: FloatArray
    stamps_ns: NDArray[np.int64]
    alignment: Alignment
    ref: Trajectory
    est_aligned: Trajectory
    association: Association


@dataclass(frozen=True)
class RpeResult:
    """Relative pose error over a fixed number of frames.

    Attributes:
        delta_frames: The frame delta ``d``.
        translation: Statistics of ``translation_errors`` [m].
        rotation_deg: Statistics of ``rotation_errors_deg`` [deg].
        translation_errors: Norms of the relative translation errors, shape (K,) [m].
        rotation_errors_deg: Angles of the relative rotation errors, shape (K,) [deg].
        pairs: Index pairs ``(i, i + d)`` into the associated poses, shape (K, 2).
    """

    delta_frames: int
    translation: ErrorStats
    rotation_deg: ErrorStats
    translation_errors: FloatArray
    rotation_errors_deg: FloatArray
    pairs: NDArray[np.int64]


@dataclass(frozen=True)
class NeesResult:
    """Normalised estimation error squared of a ``dof``-dimensional error.

    Attributes:
        values: Per-pose NEES, shape (N,).
        mean: Average NEES (``dof`` for a consistent estimator).
        dof: Dimension of the error.
        band: Two-sided 95 % chi-square band of the mean NEES of N independent samples,
            ``chi2.ppf([0.025, 0.975], N dof) / N``.
        fraction_in_95: Fraction of single-pose values below ``chi2.ppf(0.95, dof)``.
    """

    values: FloatArray
    mean: float
    dof: int
    band: tuple[float, float]
    fraction_in_95: float

    @property
    def consistent(self) -> bool:
        """Whether the mean NEES lies in its 95 % band."""
        return self.band[0] <= self.mean <= self.band[1]


def ate(
    ref: Trajectory,
    est: Trajectory,
    align_mode: str = 'se3',
    max_diff_ns: int = DEFAULT_MAX_DIFF_NS,
    n_to_align: int | None = None,
) -> AteResult:
    """Absolute trajectory error (RMS ATE) of the positions after alignment.

    Equals ``evo_ape tum REF EST -a`` (``se3``), ``-as`` (``sim3``) or no flag (``none``).

    Args:
        ref: Ground-truth trajectory.
        est: Estimated trajectory.
        align_mode: ``'se3'``, ``'sim3'`` or ``'none'``.
        max_diff_ns: Association tolerance [ns] (nearest stamp; see
            :mod:`adf_vio.eval.associate`).
        n_to_align: Fit the alignment on the first ``n_to_align`` pairs only (all when None).

    Returns:
        The errors, their statistics, the alignment and the associated trajectories.

    Raises:
        AssociationError: No common stamps.
        AlignmentError: Degenerate positions.
        ConfigError: Unknown alignment mode.
    """
    ref_s, est_s, assoc = associate_trajectories(ref, est, max_diff_ns)
    tf = align(est_s.positions, ref_s.positions, align_mode, n_to_align)
    est_a = tf.apply(est_s)
    errors = np.linalg.norm(est_a.positions - ref_s.positions, axis=1)
    return AteResult(
        stats=ErrorStats.of(errors),
        errors=errors,
        stamps_ns=est_s.stamps_ns,
        alignment=tf,
        ref=ref_s,
        est_aligned=est_a,
        association=assoc,
    )


def _poses(traj: Trajectory) -> FloatArray:
    """4x4 body-to-world matrices, shape (N, 4, 4)."""
    out = np.tile(np.eye(4), (len(traj), 1, 1))
    out[:, :3, :3] = Rotation.from_quat(traj.orientations_wxyz, scalar_first=True).as_matrix()
    out[:, :3, 3] = traj.positions
    return out


def _inverse(T: FloatArray) -> FloatArray:
    """Inverse of rigid transforms, shape (..., 4, 4)."""
    out = np.zeros_like(T)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = R_t
    out[..., :3, 3] = -np.einsum('...ij,...j->...i', R_t, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rpe_synced(ref: Trajectory, est: Trajectory, delta_frames: int = 1) -> RpeResult:
    """Relative pose error of two already associated trajectories (same length).

    Args:
        ref: Reference poses, M of them.
        est: Estimated poses at the same stamps, M of them.
        delta_frames: Frame delta ``d`` >= 1; pairs are ``(0, d), (d, 2d), ...`` (evo's
            consecutive pairs, ``evo_rpe --delta d --delta_unit f``).

    Returns:
        Translation [m] and rotation [deg] errors with their statistics.

    Raises:
        ConfigError: ``delta_frames`` < 1.
        DataError: The trajectories differ in length or are too short for one pair.
    """
    if delta_frames < 1:
        msg = f'RPE delta must be >= 1 frame, got {delta_frames}'
        raise ConfigError(msg)
    if len(ref) != len(est):
        msg = f'RPE needs associated trajectories of equal length, got {len(ref)} and {len(est)}'
        raise DataError(msg)
    ids = np.arange(0, len(ref), delta_frames, dtype=np.int64)
    pairs = np.stack([ids[:-1], ids[1:]], axis=1)
    if pairs.shape[0] == 0:
        msg = f'trajectories of {len(ref)} poses are too short for an RPE over {delta_frames}'
        raise DataError(msg)
    Q = _poses(ref)
    P = _poses(est)
    Q_rel = _inverse(Q[pairs[:, 0]]) @ Q[pairs[:, 1]]
    P_rel = _inverse(P[pairs[:, 0]]) @ P[pairs[:, 1]]
    E = _inverse(Q_rel) @ P_rel
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = np.rad2deg(Rotation.from_matrix(E[:, :3, :3]).magnitude())
    return RpeResult(
        delta_frames=int(delta_frames),
        translation=ErrorStats.of(trans),
        rotation_deg=ErrorStats.of(rot),
        translation_errors=trans,
        rotation_errors_deg=rot,
        pairs=pairs,
    )


def rpe(
    ref: Trajectory,
    est: Trajectory,
    delta_frames: int = 1,
    align_mode: str = 'se3',
    max_diff_ns: int = DEFAULT_MAX_DIFF_NS,
) -> RpeResult:
    """Relative pose error: associate, align (as for the ATE), then :func:`rpe_synced`.

    A rigid alignment does not change the RPE; a Sim(3) one scales its translations.
    """
    result = ate(ref, est, align_mode, max_diff_ns)
    return rpe_synced(result.ref, result.est_aligned, delta_frames)


def nees(errors: FloatArray, covariances: FloatArray) -> NeesResult:
    """NEES ``e_i^T P_i^-1 e_i`` of errors under their covariances (Cholesky solves).

    Args:
        errors: Errors (truth minus estimate), shape (N, d).
        covariances: Symmetric positive-definite covariances, shape (N, d, d).

    Returns:
        Per-pose values, their mean and its chi-square band.

    Raises:
        DataError: Shapes do not match, there are no errors, or a covariance is not
            positive definite or not finite.
    """
    e = np.asarray(errors, dtype=np.float64)
    P = np.asarray(covariances, dtype=np.float64)
    if e.ndim != 2 or P.shape != (*e.shape, e.shape[1]) or e.shape[0] == 0:
        msg = f'NEES needs errors (N, d) and covariances (N, d, d), got {e.shape} and {P.shape}'
        raise DataError(msg)
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(e))):
        msg = 'NEES got non-finite errors or covariances'
        raise DataError(msg)
    try:
        L = np.linalg.cholesky(0.5 * (P + np.swapaxes(P, 1, 2)))
    except np.linalg.LinAlgError:
        msg = 'NEES got a covariance that is not positive definite'
        raise DataError(msg) from None
    z = np.linalg.solve(L, e[..., None])[..., 0]
    values = np.sum(z**2, axis=1)
    n, d = e.shape
    lo, hi = chdtri(n * d, 1.0 - np.array([0.025, 0.975])) / n
    return NeesResult(
        values=values,
        mean=float(np.mean(values)),
        dof=int(d),
        band=(float(lo), float(hi)),
        fraction_in_95=float(np.mean(values <= chdtri(d, 0.05))),
    )


def pose_errors(ref: Trajectory, est: Trajectory) -> tuple[FloatArray, FloatArray]:
    """Position and orientation errors of associated poses in the world frame.

    The orientation error is the rotation vector ``log(R_ref R_est^T)`` (the world-frame
    perturbation ``R_ref = exp([dtheta]x) R_est``), matching a 6x6 pose covariance ordered
    (position, world-frame rotation vector).

    Returns:
        ``(dp, dtheta)``: truth minus estimate, each shape (N, 3) [m], [rad].
    """
    dp = ref.positions - est.positions
    r_ref = Rotation.from_quat(ref.orientations_wxyz, scalar_first=True)
    r_est = Rotation.from_quat(est.orientations_wxyz, scalar_first=True)
    dtheta = (r_ref * r_est.inv()).as_rotvec()
    return np.asarray(dp), np.asarray(dtheta)


def pose_nees(
    ref: Trajectory, est: Trajectory, covariances: FloatArray, alignment: Alignment | None = None
) -> tuple[NeesResult, NeesResult]:
    """Position and orientation NEES of associated poses with 6x6 pose covariances.

    Args:
        ref: Reference poses, N of them.
        est: Estimated poses at the same stamps (not yet aligned), N of them.
        covariances: Pose covariances, shape (N, 6, 6), ordered (position [m], world-frame
            rotation vector [rad]), in the estimate's world frame.
        alignment: Rigid alignment to apply to the estimate first (its rotation also rotates
            the covariances, ``R P R^T``); None for none.

    Returns:
        ``(position_nees, orientation_nees)``, 3 degrees of freedom each.

    Raises:
        DataError: Shapes do not match; see :func:`nees`.
    """
    C = np.asarray(covariances, dtype=np.float64)
    if C.shape != (len(est), 6, 6) or len(ref) != len(est):
        msg = f'pose NEES needs {len(est)} 6x6 covariances and {len(est)} ground-truth poses'
        raise DataError(msg)
    if alignment is not None:
        est = alignment.apply(est)
        R = np.zeros((6, 6))
        R[:3, :3] = alignment.rotation
        R[3:, 3:] = alignment.rotation
        C = R @ C @ R.T
    dp, dtheta = pose_errors(ref, est)
    return nees(dp, C[:, :3, :3]), nees(dtheta, C[:, 3:, 3:])


def gauge_nees(
    result: AteResult, estimate: Trajectory, covariances: FloatArray
) -> tuple[NeesResult, NeesResult | None]:
    """Position and orientation NEES in the filter's own gauge, at the poses of an ATE.

    The filter starts with its first pose known (position exactly, yaw arbitrary), so its
    covariances describe the errors relative to that pose: the estimate is aligned at the first
    associated pose (yaw and position, :func:`~adf_vio.eval.align.first_pose_alignment`), not
    by the Umeyama fit of the ATE, which would absorb part of the error.

    Args:
        result: The ATE of ``estimate`` (its association picks the poses).
        estimate: The estimated trajectory, N poses (not aligned).
        covariances: Per pose of ``estimate``: pose covariances (N, 6, 6) ordered (position
            [m], world-frame rotation vector [rad]), or position covariances (N, 3, 3).

    Returns:
        ``(position_nees, orientation_nees)``, 3 degrees of freedom each; the orientation's
        None with position covariances only.

    Raises:
        DataError: Shapes do not match; see :func:`nees`.
    """
    idx = result.association.est_indices
    sub = Trajectory(
        estimate.stamps_ns[idx], estimate.positions[idx], estimate.orientations_wxyz[idx]
    )
    R, t = first_pose_alignment(
        sub.positions, result.ref.positions, sub.orientations_wxyz, result.ref.orientations_wxyz
    )
    C = np.asarray(covariances, dtype=np.float64)[idx]
    if C.shape[1:] == (6, 6):
        return pose_nees(result.ref, sub, C, Alignment(R, t, 1.0, 'se3'))
    dp = result.ref.positions - (sub.positions @ R.T + t)
    return nees(dp, R @ C @ R.T), None
