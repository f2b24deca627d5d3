"""``adf-vio node``: run the ROS 2 VIO node (same as ``ros2 run adf_vio vio_node``)."""

from __future__ import annotations

import argparse

HELP = 'run the ROS 2 VIO node (same as ros2 run adf_vio vio_node)'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument(
        'ros_args', nargs=argparse.REMAINDER, help='arguments for rclpy, e.g. --ros-args -p x:=1'
    )


def run(args: argparse.Namespace) -> int:
    """Start the node; returns its exit code."""
    from adf_vio.ros.node import main

    code: int = main(['vio_node', *args.ros_args])
    return code
