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


def _runs(  # noqa: PLR0917 (the study's cell: flight, axis, level, configurations, seeds)
    groundtruth_dir: Path, flight: str, axis: str, level: float, configs: list[str], seeds: int = 3
) -> dict[str, list[dict[str, str]]]:
    tasks = study.make_tasks(
        [(str(groundtruth_dir / f'{flight}.csv'), 10.0)],
        axes=[axis],
        levels={axis: [level]},
        configs=configs,
        seeds=seeds,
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


#: The 20 deg cells of the study (5 seeds, RMS ATE in m) with today's defaults, then with the
#: cubature's own spread (``ukf_spread`` 0, before issue 31's second round):
#: V1_02 ekf-ekf 0.0161, ukf-ekf 0.0159 (0.0189), ukf-ukf 0.0146 (0.0253), the paper's 0.0314;
#: V2_01 ekf-ekf 0.0077, ukf-ekf 0.0075 (0.0070), ukf-ukf 0.0075 (0.0076), the paper's 0.0095.
CLAIMS_20_DEG = {'V1_02_medium': 0.97, 'V2_01_easy': 1.03}


@pytest.mark.slow
@pytest.mark.parametrize('flight', sorted(CLAIMS_20_DEG))
def test_at_a_20_deg_start_moment_matching_is_no_worse_than_the_ekf_and_beats_the_papers_rule(
    groundtruth_dir: Path, flight: str
) -> None:
    # the default prediction within 3 % of the EKF (the spread of 6 std was 17 % worse on
    # V1_02), the moment-matching update below the EKF on V1_02 (it was 57 % worse) and
    # within 3 % on V2_01, both far below the paper's augmented rule
    rows = _runs(
        groundtruth_dir,
        flight,
        'attitude',
        20.0,
        ['ekf-ekf', 'ukf-ekf', 'ukf-ukf', 'ukf/augmented-ekf'],
        seeds=5,
    )
    ekf = _mean(rows['ekf-ekf'], 'ate_rmse_m')
    paper = _mean(rows['ukf/augmented-ekf'], 'ate_rmse_m')
    prediction = _mean(rows['ukf-ekf'], 'ate_rmse_m')
    full = _mean(rows['ukf-ukf'], 'ate_rmse_m')
    assert prediction < 1.03 * ekf, (prediction, ekf)
    assert full < CLAIMS_20_DEG[flight] * ekf, (full, ekf)
    assert max(prediction, full) < 0.85 * paper, (prediction, full, paper)
    for config in ('ukf-ekf', 'ukf-ukf'):
        assert _mean(rows[config], 'nees_position') < 6.0, config


@pytest.mark.slow
def test_a_25_hz_imu_keeps_the_position_nees_below_six(groundtruth_dir: Path) -> None:
    # V1_02_medium, 3 seeds: before the second-order IMU model and the start-up window by
    # duration, 11.4 (ekf-ekf); measured after, 0.83
    rows = _runs(groundtruth_dir, 'V1_02_medium', 'imu_rate', 25.0, ['ekf-ekf', 'ukf-ekf'])
    for config, runs in rows.items():
        assert _mean(runs, 'nees_position') < 6.0, config
