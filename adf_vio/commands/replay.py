"""``adf-vio replay``: publish a bag's IMU and image messages (same as bag_replay)."""

from __future__ import annotations

import argparse

HELP = "publish a bag's IMU and images with their recorded stamps (same as bag_replay)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument('args', nargs=argparse.REMAINDER, help='bag_replay arguments')


def run(args: argparse.Namespace) -> int:
    """Run the replay; returns its exit code."""
    from adf_vio.ros.replay import main

    code: int = main(['bag_replay', *args.args])
    return code
