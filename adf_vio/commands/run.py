"""``adf-vio run``: run the estimator offline on an ASL folder or a bag."""

from __future__ import annotations

import argparse

HELP = 'run the estimator offline on an ASL folder or a bag'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 5."""
    import logging

    logging.getLogger(__name__).error('adf-vio run is not built yet (issue 5)')
    return 2
