"""``adf-vio slam2d``: the paper's 2D EKF-SLAM vs moment-matching SLAM study."""

from __future__ import annotations

import argparse

HELP = "the paper's 2D EKF-SLAM vs moment-matching SLAM study"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 3."""
    import logging

    logging.getLogger(__name__).error('adf-vio slam2d is not built yet (issue 3)')
    return 2
