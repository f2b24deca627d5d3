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
