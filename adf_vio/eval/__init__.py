"""Evaluation: trajectory alignment and metrics (ATE, RPE, NEES) and their plots.

Public API (pure functions returning frozen result dataclasses):

- :func:`ate` -> :class:`AteResult`, :func:`rpe` / :func:`rpe_synced` -> :class:`RpeResult`,
  :func:`nees` / :func:`pose_nees` -> :class:`NeesResult`, :class:`ErrorStats`;
- :func:`align` / :func:`umeyama` -> :class:`Alignment` (``'se3'``, ``'sim3'``, ``'none'``);
- :func:`associate` / :func:`associate_trajectories` (nearest stamp within a tolerance);
- :func:`divergence_reason` with :class:`DivergenceCriteria` (the one definition);
- :func:`load_trajectory` (TUM, EuRoC CSV, ASL folder, bag pose topic);
- :func:`make_table`, :func:`format_markdown`, :func:`format_csv` (the paper's Table I).

The bench, the studies and the synthetic sequences are in :mod:`adf_vio.experiments`, the
speed benchmarks in :mod:`adf_vio.benchmarks`; the plots of a trajectory and of the bench
(``adf_vio.eval.plots``) are imported from their module.
"""

from adf_vio.eval.align import Alignment, align, umeyama
from adf_vio.eval.associate import Association, associate, associate_trajectories
from adf_vio.eval.divergence import DivergenceCriteria, divergence_reason
from adf_vio.eval.errors import AlignmentError, AssociationError
from adf_vio.eval.load import load_trajectory
from adf_vio.eval.metrics import (
    AteResult,
    ErrorStats,
    NeesResult,
    RpeResult,
    ate,
    nees,
    pose_nees,
    rpe,
    rpe_synced,
)
from adf_vio.eval.table import BenchTable, format_csv, format_markdown, make_table

__all__ = [
    'Alignment',
    'AlignmentError',
    'Association',
    'AssociationError',
    'AteResult',
    'BenchTable',
    'DivergenceCriteria',
    'ErrorStats',
    'NeesResult',
    'RpeResult',
    'align',
    'associate',
    'associate_trajectories',
    'ate',
    'divergence_reason',
    'format_csv',
    'format_markdown',
    'load_trajectory',
    'make_table',
    'nees',
    'pose_nees',
    'rpe',
    'rpe_synced',
    'umeyama',
]
