"""``adf-vio eval``: RMS ATE and RPE of an estimated trajectory against ground truth."""

from __future__ import annotations

import argparse

HELP = 'RMS ATE and RPE of an estimated trajectory against ground truth'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 7."""
    import logging

    logging.getLogger(__name__).error('adf-vio eval is not built yet (issue 7)')
    return 2
