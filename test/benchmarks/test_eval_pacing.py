"""Tests of the pacing benchmark (its output and its pacing, not the machine's speed)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adf_vio.benchmarks.pacing import main


@pytest.mark.slow
def test_the_paced_runs_wait_for_the_stamps_and_give_the_same_trajectory(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'runs.json'
    argv = [str(sim_bag), '--rounds', '2', '--rate', '0.25', '--skip-frames', '2']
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
            # no waiting beyond the timer calls (a paced run waits about 3 s); a loaded machine
            # that preempts the thread between two of them adds a time slice (0.105 s seen)
            assert r['waited_s'] < 0.5
        else:
            # a paced run lasts the data's span at 0.25x (the bag's 1 s: 4 s), not much longer,
            # and it waited for the stamps (its 20 frames take well under 4 s, even at load 12)
            assert r['data_s'] / 0.25 - 0.01 <= r['run_s'] <= r['data_s'] / 0.25 + 0.5 + none_s
            assert r['waited_s'] > 0.5
        # the busy wait spends the thread's CPU while it waits (a share of a core, less on
        # a busy machine), the sleep next to none
        if r['mode'] == 'spin':
            assert r['wait_cpu_s'] > 0.1
        else:
            assert r['wait_cpu_s'] < 0.05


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


@pytest.mark.parametrize(
    ('args', 'says'),
    [
        (['--json', '{tmp}/no/runs.json'], '--json {tmp}/no/runs.json: no folder {tmp}/no'),
        (['--json', '{tmp}'], '--json {tmp}: is a folder'),
        (['--rate', '1e-9'], '--rate must be at least 0.01'),
        (['--rate', 'nan'], '--rate must be at least 0.01'),
    ],
)
def test_bad_arguments_fail_before_any_run(
    args: list[str], says: str, sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main([str(sim_bag), *(a.format(tmp=tmp_path) for a in args)])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert 'round ' not in captured.out  # nothing ran
    assert says.format(tmp=tmp_path) in captured.err
