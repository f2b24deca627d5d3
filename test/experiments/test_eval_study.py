"""The stress study: its input stresses, resume, and Dask giving joblib's results row for row."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from adf_vio.errors import ConfigError
from adf_vio.experiments import study
from adf_vio.experiments.corrupt import decimate_imu, drop_frames, tilted_gravity, tilted_start
from adf_vio.io.types import ImuSample
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.frontend import FrameFeatures
from adf_vio.vio.options import Options, options_from_flat


class _Frame:
    def __init__(self, stamp_ns: int) -> None:
        self.stamp_ns = stamp_ns


def _stream(n_imu: int = 40, imu_dt: int = 5, frame_dt: int = 50) -> list[object]:
    """IMU every imu_dt ms (gyro = k), frames every frame_dt ms, frames after equal stamps."""
    items: list[object] = []
    for k in range(n_imu):
        t = k * imu_dt * 1_000_000
        items.append(ImuSample(t, np.full(3, float(k)), np.array([0.0, 0.0, 9.81])))
        if t % (frame_dt * 1_000_000) == 0:
            items.append(_Frame(t))
    return items


def test_decimation_averages_blocks_keeps_stamp_order_and_frames() -> None:
    items = list(decimate_imu(_stream(), 4))
    imu = [i for i in items if isinstance(i, ImuSample)]
    assert len(imu) == 10
    assert imu[0].stamp_ns == 7_500_000  # mean of 0, 5, 10, 15 ms
    np.testing.assert_allclose(imu[0].gyro, 1.5)  # mean of 0..3
    stamps = [i.stamp_ns for i in items]
    assert stamps == sorted(stamps)
    assert sum(isinstance(i, _Frame) for i in items) == 4
    same = [i.stamp_ns for i in decimate_imu(_stream(), 1)]
    assert same == [i.stamp_ns for i in _stream()]
    with pytest.raises(ConfigError, match='decimation'):
        list(decimate_imu(_stream(), 0))


def test_outage_drops_only_the_frames_of_its_window() -> None:
    items = list(drop_frames(_stream(), 50_000_000, 150_000_000))
    frames = [i.stamp_ns for i in items if isinstance(i, _Frame)]
    assert frames == [0, 150_000_000]
    assert sum(isinstance(i, ImuSample) for i in items) == 40


def test_tilted_start_gives_the_estimator_exactly_that_tilt_and_the_given_velocity() -> None:
    from adf_vio.geometry.quaternion import quat_to_rot
    from adf_vio.io.calibration import default_calibration

    up = np.array([0.3, -0.2, 0.9])
    up /= np.linalg.norm(up)
    tilted = tilted_gravity(up, math.radians(7.0), np.random.default_rng(3))
    assert math.degrees(math.acos(float(np.dot(tilted, up)))) == pytest.approx(7.0, abs=1e-9)
    assert np.linalg.norm(tilted) == pytest.approx(1.0)
    opts = options_from_flat({'init.velocity_body': (1.0, -0.5, 0.25)}, Options())
    items = tilted_start(
        [ImuSample(k * 5_000_000, np.zeros(3), np.ones(3)) for k in range(30)],
        opts.init.gravity_samples,
        tilted,
        9.81,
    )
    est = Estimator(opts, default_calibration())
    for it in items:
        est.feed_imu(it)
        if est.state is not None:
            break
    assert est.state is not None
    R = quat_to_rot(est.state.x[6:10])
    # the estimator's 'up' in the body frame is the tilted one, 7 deg from the true one
    np.testing.assert_allclose(R.T @ np.array([0.0, 0.0, 1.0]), tilted, atol=1e-12)
    np.testing.assert_allclose(R.T @ est.state.x[3:6], [1.0, -0.5, 0.25], atol=1e-12)


def test_velocity_body_must_be_three_numbers() -> None:
    with pytest.raises(ConfigError, match='velocity_body'):
        options_from_flat({'init.velocity_body': (1.0, 2.0)}, Options())


def test_shared_levels_run_once_and_count_for_every_axis() -> None:
    tasks = study.make_tasks(
        [('procedural', 0.0)],
        axes=['outage', 'imu_rate', 'attitude', 'velocity'],
        levels={'outage': [0, 1], 'imu_rate': [200, 50], 'attitude': [0], 'velocity': [0, 1]},
        configs=['ekf-ekf'],
        seeds=2,
    )
    runs = sorted({(t.axis, t.level) for t in tasks})
    assert runs == [
        ('attitude', 0.0),
        ('imu_rate', 50.0),
        ('outage', 0.0),
        ('outage', 1.0),
        ('velocity', 1.0),
    ]
    assert len(tasks) == 10
    rows = [
        {
            'mode': 'projections',
            'axis': t.axis,
            'level': f'{t.level:g}',
            'config': t.config.name,
            'window': 'procedural',
            'seed': str(t.seed),
            'status': 'ok',
            'ate_rmse_m': f'{0.01 * (1 + t.seed):.6f}',
            'nees_position': '3.0',
            'cpu_s': '1.0',
            'wall_s': '1.0',
        }
        for t in tasks
    ]
    stats = study.summarise(rows)
    got = [(s.axis, s.level, s.runs) for s in stats]
    assert got == [
        ('attitude', 0.0, 2),
        ('velocity', 0.0, 2),
        ('velocity', 1.0, 2),
        ('outage', 0.0, 2),
        ('outage', 1.0, 2),
        ('imu_rate', 200.0, 2),
        ('imu_rate', 50.0, 2),
    ]
    assert stats[0].ate_mean_m == pytest.approx(0.015)
    assert stats[0].ate_std_m == pytest.approx(0.005)


def test_unknown_axes_and_levels_are_errors() -> None:
    with pytest.raises(ConfigError, match='unknown axis'):
        study.make_tasks([('procedural', 0.0)], axes=['tilt'])
    task = study.make_tasks(
        [('procedural', 0.0)], axes=['imu_rate'], levels={'imu_rate': [30]}, seeds=1, duration=1.0
    )[0]
    row = study.run_study_task(task)
    assert row['status'] == 'failed'
    assert 'whole number' in row['diverged']


def _small_sweep() -> list[study.StudyTask]:
    # 2.5 s of the procedural flight: no shared data needed; two stresses, two configurations
    return study.make_tasks(
        [('procedural', 0.0)],
        axes=['outage', 'attitude'],
        levels={'outage': [0, 0.5], 'attitude': [10]},
        configs=['ekf-ekf', 'ukf-ekf'],
        seeds=1,
        duration=2.5,
    )


def _rows(path: Path) -> dict[str, dict[str, str]]:
    rows = study.read_results(path)
    keys = [r['key'] for r in rows]
    assert len(keys) == len(set(keys))
    return {r['key']: {k: v for k, v in r.items() if k not in study.TIMING_COLUMNS} for r in rows}


@pytest.mark.slow
def test_dask_local_cluster_gives_joblibs_results_row_for_row_and_resume_skips(
    tmp_path: Path,
) -> None:
    pytest.importorskip('dask.distributed')
    tasks = _small_sweep()
    assert len(tasks) == 6
    # joblib, interrupted after 2 runs, then resumed
    part = tmp_path / 'joblib' / 'results.csv'
    c = study.run_study(tasks[:2], part, jobs=2, progress=False)
    assert (c.done, c.skipped) == (2, 0)
    with pytest.raises(ConfigError, match='--resume'):
        study.run_study(tasks, part, jobs=2)
    c = study.run_study(tasks, part, jobs=2, resume=True, progress=False)
    assert (c.done, c.skipped, c.lost) == (4, 2, 0)
    joblib_rows = _rows(part)
    assert set(joblib_rows) == {t.key for t in tasks}
    assert all(r['status'] == 'ok' for r in joblib_rows.values()), joblib_rows
    # Dask: a LocalCluster of 2 worker processes
    out = tmp_path / 'dask' / 'results.csv'
    c = study.run_study(tasks, out, jobs=2, scheduler='local', progress=False)
    assert (c.done, c.lost) == (6, 0)
    assert _rows(out) == joblib_rows
    # the stresses change the result (each configuration: a different ATE per level)
    for cfg in ('ekf-ekf', 'ukf-ekf'):
        ate = [float(r['ate_rmse_m']) for r in joblib_rows.values() if r['config'] == cfg]
        assert len(set(ate)) == len(ate) == 3
    stats = study.summarise(list(study.read_results(out)))
    assert {(s.axis, s.level) for s in stats} >= {('outage', 0.5), ('attitude', 10.0)}


def test_a_missing_scheduler_is_a_one_line_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip('dask.distributed')
    monkeypatch.setattr(study, 'DASK_CONNECT_TIMEOUT', '1s')
    with pytest.raises(ConfigError, match='cannot reach the Dask scheduler'):
        study.run_study(
            _small_sweep()[:1],
            tmp_path / 'results.csv',
            scheduler='tcp://127.0.0.1:9',
            progress=False,
        )


def test_frame_features_pass_through_the_projection_front_end() -> None:
    f = FrameFeatures(0, np.zeros(0, np.int64), *(np.zeros((0, 2)),) * 4)
    assert study._Passthrough().process(f) is f


def test_the_real_imu_axis_runs_once_on_its_own_recorded_flight(tmp_path: Path) -> None:
    imu, gt = tmp_path / 'imu0' / 'data.csv', tmp_path / 'groundtruth.txt'
    imu.parent.mkdir()
    imu.write_text('')
    gt.write_text('')
    tasks = study.make_tasks(
        [('a.csv', 0.0), ('b.csv', 5.0)],
        axes=['outage', 'real_imu'],
        levels={'outage': [1]},
        configs=['ekf-ekf'],
        seeds=2,
        real_imu=(str(imu), str(gt)),
    )
    real = [t for t in tasks if t.axis == 'real_imu']
    assert len(tasks) - len(real) == 4  # outage 1 on two windows x 2 seeds
    assert [(t.level, t.imu, t.start) for t in real] == [
        (0.0, None, study.REAL_IMU_START),
        (1.0, str(imu), study.REAL_IMU_START),
    ] * 2
    assert {t.window_name for t in real} == {tmp_path.name}
    with pytest.raises(ConfigError, match='real_imu'):
        study.make_tasks([('a.csv', 0.0)], axes=['real_imu'])
