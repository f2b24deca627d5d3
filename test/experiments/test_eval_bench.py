"""The bench plumbing: scoring and divergence, the report files, parallel runs through joblib."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adf_vio.cli import main
from adf_vio.errors import ConfigError
from adf_vio.eval.divergence import DivergenceCriteria, divergence_reason
from adf_vio.experiments.bench import (
    BenchConfig,
    FirstSeconds,
    RunRecord,
    groundtruth_file,
    run_tasks,
    score_run,
    tasks_for,
    write_report,
)
from adf_vio.io.types import Trajectory


def _gt(n: int = 600) -> Trajectory:
    t = np.arange(n) * 0.05
    pos = np.stack([2 * np.cos(0.2 * t), 2 * np.sin(0.2 * t), 1 + 0.2 * np.sin(t)], 1)
    q = Rotation.from_euler('z', 0.2 * t[:, None]).as_quat(scalar_first=True)
    return Trajectory((10**18 + t * 1e9).astype(np.int64), pos, q)


def _est(gt: Trajectory, noise: float, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    err = rng.normal(scale=noise, size=gt.positions.shape)
    err[0] = 0.0  # the filter's gauge: the first pose is known
    pos = gt.positions + 3.0 + err
    return Trajectory(gt.stamps_ns, pos, gt.orientations_wxyz)


def _record(seq: str, cfg: str, noise: float, resets: int = 0) -> RunRecord:
    gt = _gt()
    return score_run(
        sequence=seq,
        config=cfg,
        source=f'/data/{seq}',
        groundtruth=gt,
        estimate=_est(gt, noise, seed=len(seq) + len(cfg)),
        position_covariances=np.tile(np.eye(3) * noise**2, (len(gt), 1, 1)),
        n_resets=resets,
        duration_s=30.0,
        wall_s=15.0,
        timings_ms={'predict': 1.5, 'update': 4.0},
    )


def test_a_scored_run_has_its_ate_rpe_nees_and_realtime_factor() -> None:
    rec = _record('A', 'ukf-ekf', 0.05)
    assert rec.diverged is None
    assert rec.ate_rmse_m == pytest.approx(0.05 * np.sqrt(3), rel=0.1)
    assert rec.nees_position == pytest.approx(3.0, rel=0.15)
    assert rec.realtime_factor == pytest.approx(2.0)
    assert rec.rpe_trans_m > 0
    assert rec.errors_m.shape == rec.times_s.shape == (600,)


def test_divergence_covers_failure_non_finite_reset_std_and_ate() -> None:
    p = np.zeros((10, 3))
    assert divergence_reason(positions=None, error='boom') == 'failed: boom'
    assert divergence_reason(positions=p[:2], ate_rmse_m=0.1) == '2 poses < 3'
    bad = p.copy()
    bad[3, 1] = np.nan
    assert divergence_reason(positions=bad, ate_rmse_m=0.1) == 'non-finite state'
    assert divergence_reason(positions=p, ate_rmse_m=0.1, n_resets=2) == '2 reset(s)'
    crit = DivergenceCriteria(resets_diverge=False)
    assert divergence_reason(positions=p, ate_rmse_m=0.1, n_resets=2, criteria=crit) is None
    cov = np.tile(np.eye(3), (10, 1, 1))
    cov[-1] *= 36.0
    assert divergence_reason(positions=p, ate_rmse_m=0.1, position_covariances=cov) == (
        'position std 6 m > 5 m'
    )
    assert divergence_reason(positions=p, ate_rmse_m=1.5) == 'ATE 1.5 m > 1 m'
    assert divergence_reason(positions=p, ate_rmse_m=0.5) is None


def test_a_reset_run_is_dashed_in_the_written_table_and_counted(tmp_path: Path) -> None:
    records = [
        _record('A', 'ekf-ekf', 0.05),
        _record('B', 'ekf-ekf', 0.05, resets=1),
        _record('A', 'ukf-ekf', 0.04),
        _record('B', 'ukf-ekf', 0.06),
    ]
    table = write_report(records, tmp_path, ['ekf-ekf', 'ukf-ekf'])
    md = (tmp_path / 'table.md').read_text().splitlines()
    assert md[2].startswith('| ekf-ekf | 0.0')
    assert '| --- |' in md[2]
    assert md[2].endswith('| 0.000 | 1 |')  # std of one value; one diverged
    assert md[3].endswith('| 0 |')
    assert table.rows[0].mean == pytest.approx(records[0].ate_rmse_m)
    rows = list(csv.DictReader((tmp_path / 'runs.csv').open()))
    assert [r['diverged'] for r in rows] == ['', '1 reset(s)', '', '']
    assert rows[0]['realtime_factor'] == '2.000'
    assert rows[0]['t_update_ms'] == '4.000'
    for name in ('bench_top_view.png', 'bench_position_error.png', 'bench_ekf_vs_ukf.png'):
        assert (tmp_path / name).stat().st_size > 5000


def test_runs_that_learned_their_imu_noise_get_its_plot_over_time(tmp_path: Path) -> None:
    import dataclasses

    trace = {'t_s': [0.0, 1.0, 2.0], 'gyro': [[2e-3] * 3, [1e-3] * 3, [4e-4] * 3]}
    trace['accel'] = [[2e-2] * 3, [1e-2] * 3, [4e-3] * 3]
    noise = {'trace': trace, 'gyro_configured': [2e-3] * 3, 'accel_configured': [2e-2] * 3}
    learned = dataclasses.replace(_record('A', 'ukf-ekf', 0.04), imu_noise=noise)
    write_report([_record('A', 'ekf-ekf', 0.05), learned], tmp_path / 'with')
    assert (tmp_path / 'with' / 'bench_imu_noise.png').stat().st_size > 5000
    write_report([_record('A', 'ekf-ekf', 0.05)], tmp_path / 'without')
    assert not (tmp_path / 'without' / 'bench_imu_noise.png').exists()


def test_runs_go_through_joblib_processes_and_failures_become_diverged_records(
    tmp_path: Path,
) -> None:
    missing = [str(tmp_path / 'nope1'), str(tmp_path / 'nope2')]
    tasks = tasks_for(missing, [BenchConfig.parse('ekf-ekf'), BenchConfig.parse('ukf-ekf')])
    records = run_tasks(tasks, n_jobs=2, backend='loky', progress=False)
    assert [(r.sequence, r.config) for r in records] == [
        ('nope1', 'ekf-ekf'),
        ('nope1', 'ukf-ekf'),
        ('nope2', 'ekf-ekf'),
        ('nope2', 'ukf-ekf'),
    ]
    assert all(r.diverged and 'no such file' in r.diverged for r in records)


def test_bad_configurations_backends_and_job_counts_are_errors() -> None:
    with pytest.raises(ConfigError, match='PREDICTION-UPDATE'):
        BenchConfig.parse('ukf')
    with pytest.raises(ConfigError, match='PREDICTION-UPDATE'):
        BenchConfig.parse('pf-ekf')
    with pytest.raises(ConfigError, match='unknown backend'):
        run_tasks([], backend='slurm')
    with pytest.raises(ConfigError, match='--jobs must be >= 1'):
        run_tasks([], n_jobs=0)


@pytest.mark.parametrize(('backend', 'module'), [('dask', 'dask'), ('ray', 'ray')])
def test_a_cluster_backend_without_its_package_names_the_install(
    backend: str, module: str
) -> None:
    import importlib.util

    if importlib.util.find_spec(module) is not None:
        pytest.skip(f'{module} is installed')
    with pytest.raises(ConfigError, match=f"backend '{backend}' needs .*pip install"):
        run_tasks([], backend=backend)


def test_an_address_is_only_for_cluster_backends() -> None:
    with pytest.raises(ConfigError, match='only for the dask and ray backends'):
        run_tasks([], backend='loky', address='tcp://x:8786')


def test_a_run_window_must_be_positive() -> None:
    with pytest.raises(ConfigError, match='must be positive, got 0 s'):
        FirstSeconds(object(), 0.0)


def test_ground_truth_files_are_found_by_sequence_name(tmp_path: Path) -> None:
    (tmp_path / 'MH_01_easy.csv').write_text('x')
    assert groundtruth_file(tmp_path, '/bags/MH_01_easy') == tmp_path / 'MH_01_easy.csv'
    assert groundtruth_file(tmp_path, '/x/MH_01_easy/mav0') == tmp_path / 'MH_01_easy.csv'
    with pytest.raises(ConfigError, match=r'no ground truth for .*V1_01_easy.bag'):
        groundtruth_file(tmp_path, '/bags/V1_01_easy.bag')


def test_the_bench_command_rejects_missing_sources_in_one_line(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    assert main(['bench', str(tmp_path / 'missing'), '--out', str(tmp_path / 'o')]) == 1
    assert 'no such sequence' in caplog.text
    assert main(['bench', '--out', str(tmp_path / 'o')]) == 1
    assert 'no sequences' in caplog.text
    argv = ['bench', '--simulate', '--sim-trajectories', str(tmp_path), '--out', str(tmp_path)]
    assert main(argv) == 1
    assert 'MH_01_easy.txt: trajectory to simulate not found' in caplog.text
    (tmp_path / 'R.md').write_text('no markers')
    argv = [
        'bench',
        str(tmp_path),
        '--out',
        str(tmp_path / 'o'),
        '--readme',
        str(tmp_path / 'R.md'),
    ]
    assert main(argv) == 1
    assert 'no <!-- bench-table:start --> ... <!-- bench-table:end --> block' in caplog.text


@pytest.mark.slow
def test_the_bench_runs_the_estimator_on_a_real_snippet_and_writes_the_table(
    euroc_micro: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'bench'
    readme = tmp_path / 'README.md'
    readme.write_text('# x\n<!-- bench-table:start -->\nold\n<!-- bench-table:end -->\nafter\n')
    argv = ['bench', str(euroc_micro), '--out', str(out), '--configs', 'ekf-ekf', 'ukf-ekf']
    assert main([*argv, '--duration', '1.0', '--jobs', '1', '--readme', str(readme)]) == 0
    text = readme.read_text()
    assert 'old' not in text
    assert text.endswith('<!-- bench-table:end -->\nafter\n')
    assert '| Configuration | V1_01_easy_micro | Mean |' in text
    assert 'real-time factor' in text
    md = (out / 'table.md').read_text().splitlines()
    assert [line.split(' | ')[0] for line in md[2:]] == ['| ekf-ekf', '| ukf-ekf']
    rows = list(csv.DictReader((out / 'runs.csv').open()))
    assert len(rows) == 2
    for row in rows:
        assert row['diverged'] == ''
        assert float(row['ate_rmse_m']) < 0.05  # the snippet is the pre-take-off rest
        assert 0.9 < float(row['duration_s']) < 1.1
        assert float(row['realtime_factor']) > 0
        assert float(row['t_total_ms']) > 0
    assert (out / 'V1_01_easy_micro' / 'ukf-ekf.tum').is_file()


@pytest.mark.skipif(
    not os.environ.get('ADF_VIO_LONG_TESTS'), reason='long bench run: set ADF_VIO_LONG_TESTS=1'
)
def test_every_default_configuration_runs_the_whole_snippet_in_two_processes(
    euroc_micro: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'bench'
    assert main(['bench', str(euroc_micro), '--out', str(out), '--jobs', '2']) == 0
    rows = list(csv.DictReader((out / 'runs.csv').open()))
    assert [r['config'] for r in rows] == [
        'ekf-ekf',
        'ukf-ekf',
        'ekf-ukf',
        'ukf-ukf',
        'ukf-hybrid',
    ]
    assert all(r['diverged'] == '' and float(r['ate_rmse_m']) < 0.05 for r in rows)
