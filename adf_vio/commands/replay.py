"""``adf-vio replay``: publish a bag's IMU and image messages (same as bag_replay)."""

from __future__ import annotations

import argparse

HELP = "publish a bag's IMU and images with their recorded stamps (same as bag_replay)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments (those of bag_replay, plus --ros-args)."""
    from adf_vio.ros.tools.replay import add_arguments as replay_arguments  # no rclpy import

    replay_arguments(parser)
    parser.add_argument(
        '--ros-args',
        dest='ros_args',
        nargs=argparse.REMAINDER,
        default=None,
        help='arguments for rclpy (last)',
    )


def run(args: argparse.Namespace) -> int:
    """Run the replay; returns its exit code."""
    from adf_vio.ros.tools.replay import run as replay

    ros_args = [] if args.ros_args is None else ['--ros-args', *args.ros_args]
    code: int = replay(args, ros_args)
    return code
