"""The adf-vio entry point: subcommands, help, error mapping."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from adf_vio import cli


def test_help_lists_every_subcommand() -> None:
    out = subprocess.run(
        [sys.executable, '-m', 'adf_vio.cli', '--help'],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for name in cli.COMMANDS:
        assert name in out


def test_known_errors_become_one_line_and_exit_code_one(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from adf_vio.errors import DataError

    def boom(args: object) -> int:
        msg = 'data/x.csv: row 3 has 2 columns, expected 7'
        raise DataError(msg)

    args = argparse.Namespace(debug=False, quiet=False, verbose=False, _run=boom)

    class Parser:
        def __init__(self, only: str | None = None) -> None:
            pass

        def parse_args(self, argv: object = None) -> argparse.Namespace:
            return args

    monkeypatch.setattr(cli, 'build_parser', Parser)
    assert cli.main([]) == 1
    err = caplog.text
    assert 'data/x.csv: row 3 has 2 columns' in err
    assert 'Traceback' not in err


@pytest.mark.parametrize(
    'argv', [['-q', 'eval', '--gt', 'a', '--est', 'b'], ['eval', '-q', '--gt', 'a', '--est', 'b']]
)
def test_logging_flags_work_before_and_after_the_subcommand(argv: list[str]) -> None:
    args = cli.build_parser().parse_args(argv)
    assert args.quiet is True
    assert args.debug is False


def test_a_subcommand_builds_only_its_own_arguments() -> None:
    # `study`'s arguments import adf_vio.experiments.study (about 0.5 s); `run` does not need them
    code = (
        'import sys\n'
        'from adf_vio import cli\n'
        'try:\n'
        "    cli.main(['-q', 'run', '--help'])\n"
        'except SystemExit:\n'
        '    pass\n'
        "print('adf_vio.experiments.study' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=120
    )
    assert done.stdout.splitlines()[-1] == 'False'
    assert '--track-process' in done.stdout  # run's own help was printed
    # every subcommand still parses its own arguments, and the full parser has them all
    assert cli.build_parser('study').parse_args(['study', '--out', 'x']).out == 'x'
    assert cli.build_parser().parse_args(['study', '--out', 'x']).out == 'x'


# Records the OpenCV pool variables at the moment cv2 is first imported, then runs
# `adf-vio run` through cli.main.
PROBE = """
import json, os, sys
seen = {}
class Probe:
    def find_spec(self, name, path=None, target=None):
        if name == 'cv2' and not seen:
            seen.update({k: os.environ.get(k) for k in %r})
        return None
sys.meta_path.insert(0, Probe())
from adf_vio.cli import main
code = main(sys.argv[1:])
print('PROBE', json.dumps(seen), code)
"""


@pytest.mark.parametrize(
    ('preset', 'expected'),
    [({}, ['0', '0']), ({'OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN': '10000'}, ['0', '10000'])],
)
def test_run_quiets_the_opencv_pool_before_opencv_loads(
    sim_bag: Path, tmp_path: Path, preset: dict[str, str], expected: list[str]
) -> None:
    from adf_vio.threads import OPENCV_POOL_ENV

    names = tuple(OPENCV_POOL_ENV)  # WORKER, MAIN
    env = {k: v for k, v in os.environ.items() if k not in names}
    env.update(preset)
    argv = ['-q', 'run', str(sim_bag), '--out', str(tmp_path / 'traj.tum'), '--no-progress']
    done = subprocess.run(
        [sys.executable, '-c', PROBE % (names,), *argv],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    out = done.stdout + done.stderr
    line = [ln for ln in done.stdout.splitlines() if ln.startswith('PROBE ')]
    assert line, out
    seen, code = line[0].removeprefix('PROBE ').rsplit(' ', 1)
    assert code == '0', out
    assert (tmp_path / 'traj.tum').is_file(), out  # the run ran
    values = json.loads(seen)
    assert [values[n] for n in names] == expected, out
