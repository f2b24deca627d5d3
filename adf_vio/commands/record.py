"""``adf-vio record``: record ROS 2 topics into a bag with rosbags."""

from __future__ import annotations

import argparse

HELP = 'record ROS 2 topics into a bag with rosbags'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument('topics', nargs='+', help='topics to record, e.g. /vio/odometry')
    parser.add_argument('--out', required=True, help='ROS 2 bag folder to create')
    parser.add_argument('--storage', choices=('sqlite3', 'mcap'), default='sqlite3')
    parser.add_argument('--duration', type=float, default=None, help='stop after this long [s]')
    parser.add_argument('--count', type=int, default=None, help='stop after this many messages')
    parser.add_argument('--wait', type=float, default=10.0, help='wait for the topics [s]')


def run(args: argparse.Namespace) -> int:
    """Record until Ctrl-C (or --duration / --count); returns 0."""
    from adf_vio.ros.tools.record import record

    record(
        args.topics,
        args.out,
        storage=args.storage,
        duration_s=args.duration,
        count=args.count,
        wait_s=args.wait,
    )
    return 0
