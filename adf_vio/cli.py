"""The ``adf-vio`` command line: one entry point, one subcommand per module in ``commands``.

Known errors (:class:`adf_vio.errors.AdfVioError`) become one log line and exit code 1;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from adf_vio import __version__
from adf_vio.errors import AdfVioError
from adf_vio.threads import quiet_opencv_pool

log = logging.getLogger('adf_vio')

#: Subcommand name -> module under ``adf_vio.commands``.
COMMANDS: dict[str, str] = {
    'demo': 'demo',
    'simulate': 'simulate',
    'run': 'run',
    'eval': 'evaluate',
    'bench': 'bench',
    'slam2d': 'slam2d',
    'study': 'study',
    'node': 'node',
    'replay': 'replay',
    'echo': 'echo',
    'record': 'record',
}


def _logging_options(*, default: object) -> argparse.ArgumentParser:
    """The logging flags, shared by the top level and every subcommand.

    The subcommands' copies default to ``SUPPRESS`` so that ``adf-vio -q run ...`` and
    ``adf-vio run -q ...`` both work (a subparser default would override the top-level flag).
    """
    common = argparse.ArgumentParser(add_help=False)
    group = common.add_argument_group('logging')
    verbosity = group.add_mutually_exclusive_group()
    verbosity.add_argument(
        '-v', '--verbose', action='store_true', default=default, help='log at DEBUG'
    )
    verbosity.add_argument(
        '-q', '--quiet', action='store_true', default=default, help='log warnings and errors'
    )
    group.add_argument(
        '--debug',
        action='store_true',
        default=default,
        help='log at DEBUG and show tracebacks on errors',
    )
    return common


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Build the parser: every subcommand's name and help, and the arguments of all or one.

    Args:
        only: Register the arguments of this subcommand alone (``''``: of none; the others
            keep their name and help): some subcommands' arguments import heavy modules
            (``study``'s import ``adf_vio.experiments.study``, about 0.5 s), which a run of another
            one does not need. :func:`main` finds it as the first word that is not a flag,
            which holds while no top-level option takes a value and no subcommand has aliases.
    """
    common = _logging_options(default=False)
    sub_common = _logging_options(default=argparse.SUPPRESS)
    parser = argparse.ArgumentParser(
        prog='adf-vio',
        description='Stereo VIO with moment-matching (ADF / cubature) or EKF inference.',
        parents=[common],
    )
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f'adf_vio.commands.{module_name}')
        cmd = sub.add_parser(name, help=module.HELP, description=module.HELP, parents=[sub_common])
        if only is None or only == name:
            module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def _setup_logging(args: argparse.Namespace) -> None:
    level = logging.INFO
    if args.debug:
        level = logging.DEBUG
    elif args.quiet:
        level = logging.WARNING
    elif args.verbose:
        level = logging.DEBUG
    logging.basicConfig(level=level, format='%(levelname)s %(name)s: %(message)s')


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``adf-vio``; returns the process exit code.

    OpenCV's idle pool threads are told to sleep (:func:`~adf_vio.threads.
    quiet_opencv_pool`) before a subcommand loads OpenCV: less CPU for ``adf-vio run`` at the
    same or a better speed (docs/SPEED.md), the same results.
    """
    quiet_opencv_pool()
    words = list(sys.argv[1:] if argv is None else argv)
    # the subcommand is the first word that is not a top-level flag (none of them takes a value)
    command = next((w for w in words if not w.startswith('-')), None)
    parser = build_parser(command if command in COMMANDS else '')  # '': only names and help
    args = parser.parse_args(words)
    _setup_logging(args)
    try:
        code: int = args._run(args)
    except AdfVioError as exc:
        if args.debug:
            raise
        log.error('%s', exc)
        return 1
    except KeyboardInterrupt:
        log.warning('interrupted')
        return 130
    return code


if __name__ == '__main__':
    sys.exit(main())
