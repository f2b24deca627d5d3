"""``adf-vio run`` end to end on the real snippet, and its error path."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adf_vio import cli
from adf_vio.io import read_tum


@pytest.mark.slow
def test_run_writes_the_trajectory_and_stats_and_prints_ate_and_speed(
    euroc_micro: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, stats = tmp_path / 'traj.tum', tmp_path / 'stats.json'
    code = cli.main(
        [
            '-q',
            'run',
            str(euroc_micro),
            '--prediction',
            'ekf',
            '--out',
            str(out),
            '--stats',
            str(stats),
            '--no-progress',
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert 'RMS ATE (SE(3)):' in printed
    assert 'real-time factor:' in printed
    traj = read_tum(out)
    assert len(traj) >= 90
    summary = json.loads(stats.read_text())
    assert summary['prediction'] == 'ekf'
    assert summary['ate_rmse_m'] < 0.02
    assert summary['resets'] == []
    assert set(summary['stage_ms']) >= {'frontend', 'predict', 'update', 'total'}


def test_run_on_a_missing_source_is_one_error_line_and_exit_code_one(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    code = cli.main(['run', str(tmp_path / 'nope'), '--out', str(tmp_path / 't.tum')])
    assert code == 1
    assert 'nope' in caplog.text
    assert not (tmp_path / 't.tum').exists()


def test_run_with_a_bad_config_is_one_error_line_and_exit_code_one(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cfg = tmp_path / 'c.yaml'
    cfg.write_text('trail:\n  sise: 3\n')
    code = cli.main(['run', str(tmp_path), '--config', str(cfg), '--out', str(tmp_path / 't')])
    assert code == 1
    assert 'unknown key(s) sise' in caplog.text


@pytest.mark.slow
def test_run_prints_and_writes_the_online_calibration(
    euroc_micro: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / 'calib.yaml'
    cfg.write_text(
        'online_calibration:\n  estimate_time_offset: true\n  estimate_extrinsics: true\n'
    )
    stats = tmp_path / 'stats.json'
    argv = ['-q', 'run', str(euroc_micro), '--config', str(cfg), '--out',
            str(tmp_path / 't.tum'), '--stats', str(stats), '--no-progress']  # fmt: skip
    assert cli.main(argv) == 0
    assert 'online calibration: time offset' in capsys.readouterr().out
    cal = json.loads(stats.read_text())['online_calibration']
    assert set(cal) >= {
        'time_offset_s',
        'time_offset_std_s',
        'T_BS_cam0',
        'rotation_correction_deg',
        'translation_correction_m',
    }
    assert len(cal['T_BS_cam0']) == 16
    # the snippet's 4.75 s sit on the ground (image motion 1-9 px/s): td is not observable
    # there and keeps its prior (it drifted to 27 ms +- 5 when the rate's bias error at the
    # start passed for motion); EuRoC's stamps are good
    assert cal['time_offset_std_s'] == pytest.approx(0.02)
    assert abs(cal['time_offset_s']) < 0.005
    assert cal['rotation_std_deg'] < 2.0  # the extrinsics are estimated
