"""``adf-vio bench``: run EKF and moment-matching configurations; write the ATE table."""

from __future__ import annotations

import argparse

HELP = 'run EKF and moment-matching configurations on sequences; write the ATE table'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 7."""
    import logging

    logging.getLogger(__name__).error('adf-vio bench is not built yet (issue 7)')
    return 2
