"""The adf-vio entry point: subcommands, help, error mapping."""

from __future__ import annotations

import argparse
import subprocess
import sys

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
    # `study`'s arguments import adf_vio.eval.study (about 0.5 s); `run` does not need them
    code = (
        'import sys\n'
        'from adf_vio import cli\n'
        'try:\n'
        "    cli.main(['-q', 'run', '--help'])\n"
        'except SystemExit:\n'
        '    pass\n'
        "print('adf_vio.eval.study' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=120
    )
    assert done.stdout.splitlines()[-1] == 'False'
    assert '--track-process' in done.stdout  # run's own help was printed
    # every subcommand still parses its own arguments, and the full parser has them all
    assert cli.build_parser('study').parse_args(['study', '--out', 'x']).out == 'x'
    assert cli.build_parser().parse_args(['study', '--out', 'x']).out == 'x'
