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
    first = runs[0]
    assert first['frames'] >= 15  # a 1 s bag at 20 Hz, less the skipped frames
    assert first['poses'] >= 10
    none_s = max(r['run_s'] for r in runs if r['mode'] == 'none')
    for r in runs:
        assert r['frames'] == first['frames']
        assert 0.0 < r['wall_p50_ms'] <= r['wall_p95_ms']
        assert 0.0 < r['cpu_p50_ms'] <= r['cpu_p95_ms']
        # the work is the same whatever the pacing: the same output poses, bit for bit
        assert (r['poses'], r['poses_sha256']) == (first['poses'], first['poses_sha256'])
        if r['mode'] == 'none':
            assert r['waited_s'] < 0.1  # no waiting beyond the timer calls
        else:
            # a paced run lasts the data's span at 0.5x (the bag holds 1 s), not much longer,
            # and it waited for the stamps (the frames take well under 2 s)
            assert 1.99 <= r['run_s'] <= 2.5 + none_s
            assert r['waited_s'] > 0.2
    # the busy wait spends the thread's CPU while it waits, the sleep does not
    cpu = {r['mode']: r['run_cpu_s'] for r in runs if r['round'] == 1}
    assert cpu['spin'] > cpu['sleep'] + 0.3


@pytest.mark.parametrize(
    ('case', 'says'),
    [
        ('missing source', 'no such file or folder'),
        ('too short', 'need more than 500'),
        ('missing config', 'cannot read the config file'),
    ],
)
def test_bad_input_fails_with_one_line_naming_the_file(
    case: str, says: str, sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source, named, extra = sim_bag, sim_bag, []
    if case == 'missing source':
        source = named = tmp_path / 'nope'
    elif case == 'too short':
        extra = ['--skip-frames', '500']
    else:
        named = tmp_path / 'nope.yaml'
        extra = ['--config', str(named)]
    assert main([str(source), *extra]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f'error: {named}: ')
    assert says in err
    assert len(err.strip().splitlines()) == 1


def test_a_json_path_in_a_missing_folder_fails_before_any_run(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / 'no' / 'runs.json'
    with pytest.raises(SystemExit) as exc:
        main([str(sim_bag), '--json', str(target)])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert 'round ' not in captured.out  # nothing ran
    assert f'--json {target}: no folder' in captured.err
