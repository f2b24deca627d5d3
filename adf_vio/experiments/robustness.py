"""The robustness study on the VIO, in the manner of the paper's Sec. IV-A (Figs. 3-4).

Two sweeps per sequence, each over ``seeds`` seeded repetitions and each configuration (by
default the EKF and the moment-matching (UKF) prediction, both with the EKF visual update):

- **track swaps**: a proportion (default 0-15 %, the paper's range) of the feature
  associations of each frame swapped between nearby features (IMU unchanged);
- **IMU noise**: the IMU noise density inflated by a factor (no swaps).

Each run's RMS ATE is scored as in the bench (a diverged run is counted, and left out of the
mean and std); :func:`summarise` gives mean and std per level and configuration, and
:func:`plot_study` draws ATE against corruption (``bench_robustness_*.png``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adf_vio.eval.divergence import DivergenceCriteria
from adf_vio.experiments.bench import BenchConfig, BenchTask, RunRecord

#: The sweeps' default levels.
SWAP_LEVELS: tuple[float, ...] = (0.0, 0.05, 0.10, 0.15)
IMU_LEVELS: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
#: The study's default configurations: EKF vs UKF prediction, EKF visual update.
STUDY_CONFIGS: tuple[str, ...] = ('ekf-ekf', 'ukf-ekf')


def study_tasks(
    sources: Sequence[str],
    configs: Sequence[BenchConfig],
    *,
    swap_levels: Sequence[float] = SWAP_LEVELS,
    imu_levels: Sequence[float] = IMU_LEVELS,
    seeds: int = 3,
    options_path: str | None = None,
    criteria: DivergenceCriteria | None = None,
    max_duration_s: float | None = None,
) -> list[BenchTask]:
    """The tasks of both sweeps (the uncorrupted level is shared by both).

    Returns:
        One task per source, configuration, sweep level and seed.
    """
    crit = criteria or DivergenceCriteria()
    levels: list[tuple[tuple[str, float], ...]] = []
    for p in swap_levels:
        levels.append((('track_swap', float(p)), ('imu_noise', 1.0)))
    for f in imu_levels:
        lv = (('track_swap', 0.0), ('imu_noise', float(f)))
        if lv not in levels:
            levels.append(lv)
    return [
        BenchTask(
            s, c, options_path, crit, seed=seed, corruption=lv, max_duration_s=max_duration_s
        )
        for s in sources
        for lv in levels
        for c in configs
        for seed in range(seeds)
    ]


@dataclass(frozen=True)
class StudyPoint:
    """Mean and std of the RMS ATE of the non-diverged runs at one level.

    Attributes:
        sweep: ``'track_swap'`` or ``'imu_noise'``.
        level: The corruption level.
        config: Configuration name.
        mean_ate_m: Mean RMS ATE [m] (NaN when all diverged).
        std_ate_m: Standard deviation [m] (NaN when all diverged).
        runs: Number of runs.
        diverged: Number of diverged runs.
    """

    sweep: str
    level: float
    config: str
    mean_ate_m: float
    std_ate_m: float
    runs: int
    diverged: int


def summarise(records: Sequence[RunRecord]) -> list[StudyPoint]:
    """Group runs by sweep, level and configuration (over seeds and sequences)."""
    groups: dict[tuple[str, float, str], list[RunRecord]] = {}
    for r in records:
        c = dict(r.corruption)
        swap, imu = c.get('track_swap', 0.0), c.get('imu_noise', 1.0)
        keys = []
        if imu == 1.0:
            keys.append(('track_swap', swap))
        if swap == 0.0:
            keys.append(('imu_noise', imu))
        for sweep, level in keys:
            groups.setdefault((sweep, level, r.config), []).append(r)
    points = []
    for (sweep, level, cfg), recs in sorted(groups.items()):
        ok = np.array([r.ate_rmse_m for r in recs if r.table_value is not None], dtype=float)
        nan = float('nan')
        points.append(
            StudyPoint(
                sweep=sweep,
                level=level,
                config=cfg,
                mean_ate_m=float(ok.mean()) if ok.size else nan,
                std_ate_m=float(ok.std()) if ok.size else nan,
                runs=len(recs),
                diverged=sum(r.table_value is None for r in recs),
            )
        )
    return points


def format_study(points: Sequence[StudyPoint]) -> str:
    """Markdown: one row per sweep level, one ``mean ± std (diverged/runs)`` cell per config."""
    cfgs = list(dict.fromkeys(p.config for p in points))
    lines = [
        '| Sweep | Level | ' + ' | '.join(cfgs) + ' |',
        '|:---|---:|' + '---:|' * len(cfgs),
    ]
    by_key: dict[tuple[str, float], dict[str, StudyPoint]] = {}
    for p in points:
        by_key.setdefault((p.sweep, p.level), {})[p.config] = p
    for (sweep, level), row in by_key.items():
        cells = []
        for c in cfgs:
            q = row.get(c)
            if q is None:
                cells.append('')
                continue
            ate = '---' if math.isnan(q.mean_ate_m) else f'{q.mean_ate_m:.4f} ± {q.std_ate_m:.4f}'
            cells.append(f'{ate} ({q.diverged}/{q.runs} div.)')
        lines.append(f'| {sweep} | {level:g} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def plot_study(points: Sequence[StudyPoint], folder: Path) -> list[Path]:
    """``bench_robustness_track_swap.png`` and ``bench_robustness_imu_noise.png``."""
    from adf_vio.eval.plots import plot_robustness

    written = []
    labels = {
        'track_swap': ('proportion of swapped feature associations', 'ATE against track swaps'),
        'imu_noise': ('IMU noise density factor', 'ATE against IMU noise inflation'),
    }
    for sweep, (xlabel, title) in labels.items():
        pts = [p for p in points if p.sweep == sweep]
        if not pts:
            continue
        levels = sorted({p.level for p in pts})
        curves = {}
        for cfg in dict.fromkeys(p.config for p in pts):
            by_level = {p.level: p for p in pts if p.config == cfg}
            nan = float('nan')
            mean = [by_level[x].mean_ate_m if x in by_level else nan for x in levels]
            std = [by_level[x].std_ate_m if x in by_level else nan for x in levels]
            curves[cfg] = (mean, std)
        path = folder / f'bench_robustness_{sweep}.png'
        plot_robustness(levels, curves, path, xlabel=xlabel, title=title)
        written.append(path)
    return written
