"""The reduced 2D SLAM study reproduces the paper's findings, and the adf-vio slam2d command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adf_vio import cli
from adf_vio.sim.slam2d import INIT_NOISE_LEVELS, SWAP_LEVELS, Slam2dConfig, run_study

RUNS = 6  # the first 6 of the full study's 20 fixed-seed runs


def _mean_path(rows: list, method: str, level: float) -> float:  # type: ignore[type-arg]
    sel = [r.rmse_path for r in rows if r.method == method and r.level == level]
    assert len(sel) == RUNS
    return float(np.mean(sel))


@pytest.mark.slow
def test_moment_matching_is_robust_to_feature_prior_corruption_and_close_when_it_is_small() -> (
    None
):
    rows = run_study('init-noise', RUNS, Slam2dConfig(), levels=[0, 9])
    lo, hi = INIT_NOISE_LEVELS[0], INIT_NOISE_LEVELS[9]
    assert (lo, hi) == (0.0001, 4.0)
    # The largest corruption: the EKF's mean path RMSE is far above moment matching's.
    assert _mean_path(rows, 'ukf', hi) < 0.6 * _mean_path(rows, 'ekf', hi)
    # The smallest: the two are close (the EKF slightly better, as in the paper).
    ratio = _mean_path(rows, 'ukf', lo) / _mean_path(rows, 'ekf', lo)
    assert 0.8 < ratio < 1.3


@pytest.mark.slow
def test_moment_matching_degrades_less_under_swapped_observations() -> None:
    rows = run_study('swap', RUNS, Slam2dConfig(), levels=[0, 15])
    lo, hi = SWAP_LEVELS[0], SWAP_LEVELS[15]
    assert (lo, hi) == (0.0, 0.15)
    worse_ukf = _mean_path(rows, 'ukf', hi) - _mean_path(rows, 'ukf', lo)
    worse_ekf = _mean_path(rows, 'ekf', hi) - _mean_path(rows, 'ekf', lo)
    assert worse_ekf > 0
    assert worse_ukf < 0.6 * worse_ekf


@pytest.mark.slow
def test_the_command_writes_the_csv_the_figures_and_the_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'study'
    argv = ['-q', 'slam2d', '--study', 'swap', '--runs', '1', '--jobs', '1', '--levels', '0.15']
    code = cli.main([*argv, '--out', str(out)])
    assert code == 0
    lines = (out / 'results.csv').read_text().splitlines()
    assert lines[0] == 'study,method,level,run,rmse_path,rmse_map'
    assert [line.split(',')[:4] for line in lines[1:]] == [
        ['swap', 'ekf', '0.15', '0'],
        ['swap', 'ukf', '0.15', '0'],
    ]
    assert all(float(line.split(',')[4]) > 0 for line in lines[1:])
    for name in ('slam2d_swap.png', 'slam2d_swap_frames.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    stdout = capsys.readouterr().out
    assert 'path_mean' in stdout
    assert '0.15    ekf    1   0' in stdout


def test_an_unknown_level_is_one_error_line_listing_the_valid_ones(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    argv = ['slam2d', '--study', 'init-noise', '--levels', '0.5', '--out', str(tmp_path)]
    assert cli.main(argv) == 1
    assert 'level 0.5 is not one of the init-noise levels (0.0001 0.0025' in caplog.text


def test_an_output_directory_that_cannot_be_made_is_one_error_line(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('')
    argv = ['slam2d', '--study', 'swap', '--out', str(blocker / 'sub')]
    assert cli.main(argv) == 1
    assert f'cannot create the output directory {blocker / "sub"}' in caplog.text
