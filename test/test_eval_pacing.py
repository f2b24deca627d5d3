"""Tests of the pacing benchmark (its output and its pacing, not the machine's speed)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adf_vio.eval.pacing import main


def test_the_paced_runs_wait_for_the_stamps_and_give_the_same_trajectory(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'runs.json'
    argv = [str(sim_bag), '--rounds', '2', '--rate', '0.5', '--skip-frames', '2']
    assert main([*argv, '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    runs = json.loads(out.read_text())
    # the modes in turn, the order reversed in the second round
    assert [(r['round'], r['mode']) for r in runs] == [
        (1, 'none'), (1, 'sleep'), (1, 'spin'), (2, 'spin'), (2, 'sleep'), (2, 'none'),
    ]  # fmt: skip
    assert printed.count('round ') == 6
    frames = runs[0]['frames']
    assert frames >= 15  # a 1 s bag at 20 Hz, less the skipped ones and the start-up
    for r in runs:
        assert r['frames'] == frames
        assert 0.0 < r['wall_p50_ms'] <= r['wall_p95_ms']
        assert 0.0 < r['cpu_p50_ms'] <= r['cpu_p95_ms']
        # the work is the same whatever the pacing: the same last pose
        assert r['last_position'] == runs[0]['last_position']
        assert r['last_position'] is not None
        if r['mode'] == 'none':
            assert r['waited_s'] < 0.1  # no waiting beyond the timer calls
        else:
            # a paced run lasts at least the data's span at 0.5x (the bag holds 1 s), and it
            # waited for the stamps (the frames take well under 2 s)
            assert r['run_s'] >= 1.99
            assert r['waited_s'] > 0.2


@pytest.mark.parametrize(
    ('source', 'extra', 'says'),
    [
        ('missing', [], 'no such file or folder'),
        ('sim_bag', ['--skip-frames', '500'], 'need more than 500'),
    ],
)
def test_bad_input_fails_with_one_line_naming_the_source(
    source: str,
    extra: list[str],
    says: str,
    *,
    sim_bag: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = sim_bag if source == 'sim_bag' else tmp_path / 'nope'
    assert main([str(path), *extra]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f'error: {path}: ')
    assert says in err
    assert len(err.strip().splitlines()) == 1
