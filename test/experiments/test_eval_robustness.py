"""The robustness study's sweeps, summary (diverged runs counted, not averaged) and plots."""

from __future__ import annotations

from pathlib import Path

import pytest

from adf_vio.experiments.bench import BenchConfig, RunRecord
from adf_vio.experiments.robustness import format_study, plot_study, study_tasks, summarise


def _rec(cfg: str, swap: float, imu: float, ate: float | None, seed: int = 0) -> RunRecord:
    return RunRecord(
        sequence='S',
        config=cfg,
        source='/S',
        ate_rmse_m=ate,
        diverged=None if ate is not None else 'ATE 9 m > 1 m',
        seed=seed,
        corruption=(('track_swap', swap), ('imu_noise', imu)),
    )


def test_both_sweeps_share_the_clean_level_and_repeat_each_seed() -> None:
    cfgs = [BenchConfig.parse('ekf-ekf'), BenchConfig.parse('ukf-ekf')]
    tasks = study_tasks(['/a'], cfgs, swap_levels=[0.0, 0.1], imu_levels=[1.0, 4.0], seeds=2)
    levels = {t.corruption for t in tasks}
    assert levels == {
        (('track_swap', 0.0), ('imu_noise', 1.0)),
        (('track_swap', 0.1), ('imu_noise', 1.0)),
        (('track_swap', 0.0), ('imu_noise', 4.0)),
    }
    assert len(tasks) == 3 * 2 * 2
    assert {t.seed for t in tasks} == {0, 1}


def test_the_summary_averages_non_diverged_runs_and_counts_the_rest(tmp_path: Path) -> None:
    records = [
        _rec('ekf-ekf', 0.0, 1.0, 0.10, 0),
        _rec('ekf-ekf', 0.0, 1.0, 0.20, 1),
        _rec('ekf-ekf', 0.1, 1.0, None, 0),
        _rec('ekf-ekf', 0.1, 1.0, 0.50, 1),
        _rec('ukf-ekf', 0.0, 4.0, 0.30, 0),
    ]
    points = {(p.sweep, p.level, p.config): p for p in summarise(records)}
    clean = points[('track_swap', 0.0, 'ekf-ekf')]
    assert clean.mean_ate_m == pytest.approx(0.15)
    assert clean.std_ate_m == pytest.approx(0.05)
    assert points[('imu_noise', 1.0, 'ekf-ekf')].mean_ate_m == pytest.approx(0.15)  # shared
    swapped = points[('track_swap', 0.1, 'ekf-ekf')]
    assert (swapped.mean_ate_m, swapped.diverged, swapped.runs) == (0.5, 1, 2)
    assert ('track_swap', 0.0, 'ukf-ekf') not in points  # its only run had inflated IMU noise
    text = format_study(list(points.values()))
    assert '| track_swap | 0.1 | 0.5000 ± 0.0000 (1/2 div.) |' in text
    written = plot_study(list(points.values()), tmp_path)
    assert [p.name for p in written] == [
        'bench_robustness_track_swap.png',
        'bench_robustness_imu_noise.png',
    ]
    assert all(p.stat().st_size > 5000 for p in written)
