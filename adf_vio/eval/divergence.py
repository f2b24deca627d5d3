"""The one definition of a diverged run, used by the bench table and ``adf-vio eval``.

A run counts as **diverged** (shown as ``---`` in the table, left out of its statistics and
counted) when any of these holds, checked in this order:

1. the run failed with an error, or produced fewer than ``min_poses`` poses;
2. a position or orientation of the estimate is not finite;
3. the estimator reset itself (HybVIO resets when its tracking is lost) and
   ``resets_diverge`` is set;
4. the largest position standard deviation the filter reports exceeds ``max_position_std_m``
   (the filter itself no longer knows where it is);
5. the RMS ATE exceeds ``max_ate_m``.

The defaults (ATE 1 m, std 5 m) sit far above what a working VIO reaches on EuRoC-size
rooms (paper, Table I: 0.03-0.3 m) and far below what a lost filter drifts to in a minute.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class DivergenceCriteria:
    """Bounds that make a run diverged.

    Attributes:
        max_ate_m: RMS ATE bound [m].
        max_position_std_m: Bound on the largest reported position standard deviation [m].
        resets_diverge: Whether one estimator reset makes the run diverged.
        min_poses: Fewest estimated poses for a run to be evaluated.
    """

    max_ate_m: float = 1.0
    max_position_std_m: float = 5.0
    resets_diverge: bool = True
    min_poses: int = 3


def divergence_reason(
    *,
    positions: NDArray[np.float64] | None,
    orientations_wxyz: NDArray[np.float64] | None = None,
    ate_rmse_m: float | None = None,
    position_covariances: NDArray[np.float64] | None = None,
    n_resets: int = 0,
    error: str | None = None,
    criteria: DivergenceCriteria | None = None,
) -> str | None:
    """Why a run diverged, or None when it did not (see the module docstring for the rules).

    Args:
        positions: Estimated positions, shape (N, 3) [m], or None when the run failed.
        orientations_wxyz: Estimated orientations, shape (N, 4), or None to skip.
        ate_rmse_m: RMS ATE [m], or None when it could not be computed.
        position_covariances: Position covariances, shape (N, 3, 3) [m^2], or None to skip.
        n_resets: Number of estimator resets.
        error: The error message of a failed run, or None.
        criteria: The bounds (defaults when None).

    Returns:
        A short reason (e.g. ``'ATE 3.2 m > 1 m'``) or None.
    """
    c = criteria or DivergenceCriteria()
    if error is not None:
        return f'failed: {error}'
    if positions is None or len(positions) < c.min_poses:
        n = 0 if positions is None else len(positions)
        return f'{n} poses < {c.min_poses}'
    if not np.all(np.isfinite(positions)) or (
        orientations_wxyz is not None and not np.all(np.isfinite(orientations_wxyz))
    ):
        return 'non-finite state'
    if c.resets_diverge and n_resets > 0:
        return f'{n_resets} reset(s)'
    if position_covariances is not None and len(position_covariances):
        var = np.diagonal(position_covariances, axis1=1, axis2=2)
        if not np.all(np.isfinite(var)):
            return 'non-finite covariance'
        std = math.sqrt(max(float(np.max(var)), 0.0))
        if std > c.max_position_std_m:
            return f'position std {std:.3g} m > {c.max_position_std_m:g} m'
    if ate_rmse_m is None or not math.isfinite(ate_rmse_m):
        return 'ATE not computable'
    if ate_rmse_m > c.max_ate_m:
        return f'ATE {ate_rmse_m:.3g} m > {c.max_ate_m:g} m'
    return None
