"""The study's verdicts that the defaults rest on, on short projection runs of real flights.

Each test runs a few 12 s study runs (simulator projections along a shared EuRoC ground truth,
no front end) and fails if the ordering the defaults were chosen by turns back
(docs/EXPERIMENTS.md, the moment-matching study of #31).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adf_vio.experiments import study


def _runs(
    groundtruth_dir: Path, flight: str, axis: str, level: float, configs: list[str]
) -> dict[str, list[dict[str, str]]]:
    tasks = study.make_tasks(
        [(str(groundtruth_dir / f'{flight}.csv'), 10.0)],
        axes=[axis],
        levels={axis: [level]},
        configs=configs,
        seeds=3,
        duration=12.0,
    )
    rows: dict[str, list[dict[str, str]]] = {c: [] for c in configs}
    for task in tasks:
        row = study.run_study_task(task)
        assert row['status'] == 'ok', row['diverged']
        rows[row['config']].append(row)
    return rows


def _mean(rows: list[dict[str, str]], column: str) -> float:
    return float(np.mean([float(r[column]) for r in rows]))


@pytest.mark.slow
def test_at_a_20_deg_start_the_default_prediction_beats_the_ekf_and_the_papers_rule(
    groundtruth_dir: Path,
) -> None:
    # V2_01_easy, 3 seeds: measured (m) ekf-ekf 0.0082, ukf-ekf (tangent) 0.0070,
    # ukf/augmented-ekf (the paper's rule) 0.0100
    rows = _runs(
        groundtruth_dir,
        'V2_01_easy',
        'attitude',
        20.0,
        ['ekf-ekf', 'ukf-ekf', 'ukf/augmented-ekf'],
    )
    default = _mean(rows['ukf-ekf'], 'ate_rmse_m')
    assert default < 0.95 * _mean(rows['ekf-ekf'], 'ate_rmse_m')
    assert default < 0.85 * _mean(rows['ukf/augmented-ekf'], 'ate_rmse_m')
    assert _mean(rows['ukf-ekf'], 'nees_position') < 6.0


@pytest.mark.slow
def test_a_25_hz_imu_keeps_the_position_nees_below_six(groundtruth_dir: Path) -> None:
    # V1_02_medium, 3 seeds: before the second-order IMU model and the start-up window by
    # duration, 11.4 (ekf-ekf); measured after, 0.83
    rows = _runs(groundtruth_dir, 'V1_02_medium', 'imu_rate', 25.0, ['ekf-ekf', 'ukf-ekf'])
    for config, runs in rows.items():
        assert _mean(runs, 'nees_position') < 6.0, config
