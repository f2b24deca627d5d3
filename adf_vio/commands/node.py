"""``adf-vio node``: run the ROS 2 VIO node (same as ``ros2 run adf_vio vio_node``)."""

from __future__ import annotations

import argparse

HELP = 'run the ROS 2 VIO node (same as ros2 run adf_vio vio_node)'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument(
        '--ros-args',
        dest='ros_args',
        nargs=argparse.REMAINDER,
        default=None,
        help='arguments for rclpy, e.g. --ros-args --params-file config/ros.yaml -p update:=ukf',
    )


def run(args: argparse.Namespace) -> int:
    """Start the node; returns its exit code (0 after Ctrl-C)."""
    from adf_vio.ros.node import main  # OpenCV's pool is quiet already (cli.main)

    ros_args = [] if args.ros_args is None else ['--ros-args', *args.ros_args]
    code: int = main(['vio_node', *ros_args])
    return code
