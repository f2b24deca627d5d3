"""Timestamp association of a ground-truth and an estimated trajectory.

The method is **nearest neighbour within a tolerance**, not interpolation: each pose of the
trajectory with fewer poses is paired with the pose of the other trajectory closest in time,
if that one is at most ``max_diff_ns`` away; poses without a partner are dropped. This is
evo's default (``evo.core.sync.associate_trajectories`` with ``SyncMethod.nearest_time`` and
``max_diff=0.01`` s), replicated here pose for pose (same tie-breaking) so that our ATE agrees
with ``evo_ape`` to round-off. Interpolation would compare the estimator's output against
poses that nobody measured and blur the ground truth's own noise; with 200 Hz ground truth
and 20 Hz estimates the nearest pose is at most 2.5 ms away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from adf_vio.eval.errors import AssociationError
from adf_vio.io.types import Trajectory

#: Default association tolerance [ns] (evo's ``max_diff`` of 0.01 s).
DEFAULT_MAX_DIFF_NS = 10_000_000

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Association:
    """Index pairs of associated poses.

    Attributes:
        ref_indices: Indices into the reference trajectory, shape (M,).
        est_indices: Indices into the estimated trajectory, shape (M,).
        max_diff_ns: The tolerance used [ns].
    """

    ref_indices: IntArray
    est_indices: IntArray
    max_diff_ns: int

    def __len__(self) -> int:
        return int(self.ref_indices.shape[0])


def matching_indices(
    stamps_1: IntArray, stamps_2: IntArray, max_diff_ns: int = DEFAULT_MAX_DIFF_NS
) -> tuple[IntArray, IntArray]:
    """Pair each stamp of ``stamps_1`` with the nearest stamp of sorted ``stamps_2``.

    Replicates ``evo.core.sync.matching_time_indices`` on integer stamps: a pair is kept when
    the time difference is at most ``max_diff_ns``; on a tie the earlier stamp wins.

    Args:
        stamps_1: Stamps [ns], shape (N,).
        stamps_2: Sorted stamps [ns], shape (K,).
        max_diff_ns: Tolerance [ns].

    Returns:
        Index arrays into ``stamps_1`` and ``stamps_2``, each shape (M,), M <= N.
    """
    s1 = np.asarray(stamps_1, dtype=np.int64)
    s2 = np.asarray(stamps_2, dtype=np.int64)
    if s1.size == 0 or s2.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy()
    upper = np.minimum(np.searchsorted(s2, s1, side='right'), s2.size - 1)
    diff_ub = s2[upper] - s1
    lower = np.maximum(upper - 1, 0)
    diff_lb = np.where(upper > 0, s1 - s2[lower], np.iinfo(np.int64).max)
    in_range = (s1 >= s2[0] - max_diff_ns) & (s1 <= s2[-1] + max_diff_ns)
    take_ub = (diff_ub <= max_diff_ns) & (diff_ub < diff_lb)
    take_lb = ~take_ub & (diff_lb <= max_diff_ns) & (diff_lb <= diff_ub)
    keep = in_range & (take_ub | take_lb)
    idx_2 = np.where(take_ub, upper, lower)
    return np.flatnonzero(keep).astype(np.int64), idx_2[keep].astype(np.int64)


def associate(
    ref: Trajectory, est: Trajectory, max_diff_ns: int = DEFAULT_MAX_DIFF_NS
) -> Association:
    """Associate two trajectories by nearest time stamp within a tolerance.

    Starts from the trajectory with fewer poses (the estimate when both are as long), as
    evo does, so that none of its poses are lost to a denser partner.

    Args:
        ref: Reference (ground-truth) trajectory.
        est: Estimated trajectory.
        max_diff_ns: Tolerance [ns], default 10 ms.

    Returns:
        The index pairs, in increasing time of the shorter trajectory.

    Raises:
        AssociationError: No pose pair lies within the tolerance.
    """
    if max_diff_ns < 0:
        msg = f'association tolerance must be >= 0 ns, got {max_diff_ns}'
        raise AssociationError(msg)
    if len(ref) > len(est):
        est_idx, ref_idx = matching_indices(est.stamps_ns, ref.stamps_ns, max_diff_ns)
    else:
        ref_idx, est_idx = matching_indices(ref.stamps_ns, est.stamps_ns, max_diff_ns)
    if ref_idx.size == 0:
        msg = (
            f'no matching time stamps between ground truth ({len(ref)} poses) and estimate '
            f'({len(est)} poses) within {max_diff_ns * 1e-6:g} ms'
        )
        raise AssociationError(msg)
    return Association(ref_idx, est_idx, int(max_diff_ns))


def select(traj: Trajectory, indices: IntArray) -> Trajectory:
    """The sub-trajectory at ``indices`` (shape (M,))."""
    vel = None if traj.velocities is None else traj.velocities[indices]
    return Trajectory(
        stamps_ns=traj.stamps_ns[indices],
        positions=traj.positions[indices],
        orientations_wxyz=traj.orientations_wxyz[indices],
        velocities=vel,
    )


def associate_trajectories(
    ref: Trajectory, est: Trajectory, max_diff_ns: int = DEFAULT_MAX_DIFF_NS
) -> tuple[Trajectory, Trajectory, Association]:
    """Associate (:func:`associate`) and return both trajectories cut to the pairs.

    Returns:
        ``(ref_sync, est_sync, association)``; both trajectories have M poses.
    """
    assoc = associate(ref, est, max_diff_ns)
    return select(ref, assoc.ref_indices), select(est, assoc.est_indices), assoc
