"""Evaluation: trajectory alignment and metrics (ATE, RPE, NEES), the benchmark and its plots.

Public API (pure functions returning frozen result dataclasses):

- :func:`ate` -> :class:`AteResult`, :func:`rpe` / :func:`rpe_synced` -> :class:`RpeResult`,
  :func:`nees` / :func:`pose_nees` -> :class:`NeesResult`, :class:`ErrorStats`;
- :func:`align` / :func:`umeyama` -> :class:`Alignment` (``'se3'``, ``'sim3'``, ``'none'``);
- :func:`associate` / :func:`associate_trajectories` (nearest stamp within a tolerance);
- :func:`divergence_reason` with :class:`DivergenceCriteria` (the one definition);
- :func:`load_trajectory` (TUM, EuRoC CSV, ASL folder, bag pose topic);
- :func:`make_table`, :func:`format_markdown`, :func:`format_csv` (the paper's Table I).

The bench (``adf_vio.eval.bench``: :func:`~adf_vio.eval.bench.run_tasks`,
:func:`~adf_vio.eval.bench.write_report`), the robustness study (``adf_vio.eval.robustness``,
``adf_vio.eval.corrupt``), the synthetic sequences (``adf_vio.eval.sequences``), the plots
(``adf_vio.eval.plots``), the filter benchmark on simulator projections
(``adf_vio.eval.simrun``), the front-end benchmark (``adf_vio.eval.frontend_bench``) and the
pacing benchmark (``adf_vio.eval.pacing``) are imported from their modules.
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
