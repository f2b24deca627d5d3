"""``adf-vio record``: record ROS 2 topics into a bag with rosbags."""

from __future__ import annotations

import argparse

HELP = 'record ROS 2 topics into a bag with rosbags'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 6."""
    import logging

    logging.getLogger(__name__).error('adf-vio record is not built yet (issue 6)')
    return 2
