"""``adf-vio demo``: simulate a short EuRoC-like sequence, run the estimator, print its ATE."""

from __future__ import annotations

import argparse

HELP = 'simulate a short EuRoC-like sequence, run the estimator, print its ATE'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 5."""
    import logging

    logging.getLogger(__name__).error('adf-vio demo is not built yet (issue 5)')
    return 2
