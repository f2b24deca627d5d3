"""``adf-vio simulate``: generate a synthetic EuRoC-like sequence (ASL folder + bag)."""

from __future__ import annotations

import argparse

HELP = 'generate a synthetic EuRoC-like stereo-inertial sequence (ASL folder + bag)'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 4."""
    import logging

    logging.getLogger(__name__).error('adf-vio simulate is not built yet (issue 4)')
    return 2
