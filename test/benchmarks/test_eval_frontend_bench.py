"""Tests of the front end benchmark module (its output, not its speed)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adf_vio.benchmarks.frontend_bench import main


def test_bench_on_the_real_snippet_prints_timing_and_track_counts(
    euroc_micro: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [str(euroc_micro), '--max-frames', '6', '--repeat', '1', '--threads', '1', '--json']
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['frames'] == 6
    assert summary['size'] == '752x480'
    assert summary['cv2_threads'] == 1
    assert 0 < summary['wall_ms_median'] <= summary['wall_ms_max']
    assert summary['tracks_mean'] > 150
    assert summary['stereo_mean'] > 50
    assert summary['frames_below_100_tracks'] == []


def test_bench_on_a_missing_folder_fails_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([str(tmp_path / 'nope')]) == 1
    err = capsys.readouterr().err
    assert err.startswith('error: ')
    assert 'nope' in err
    assert len(err.strip().splitlines()) == 1
