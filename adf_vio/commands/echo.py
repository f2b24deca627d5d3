"""``adf-vio echo``: print messages on a ROS 2 topic, like ros2 topic echo."""

from __future__ import annotations

import argparse

HELP = 'print messages on a ROS 2 topic, like ros2 topic echo'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""


def run(args: argparse.Namespace) -> int:
    """Not built yet: see issue 6."""
    import logging

    logging.getLogger(__name__).error('adf-vio echo is not built yet (issue 6)')
    return 2
