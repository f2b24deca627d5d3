"""``adf-vio echo``: print messages on a ROS 2 topic, like ros2 topic echo."""

from __future__ import annotations

import argparse

HELP = 'print messages on a ROS 2 topic, like ros2 topic echo'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument('topic', help='topic name, e.g. /vio/odometry (type found from the graph)')
    parser.add_argument('--once', action='store_true', help='print one message and exit')
    parser.add_argument('--count', type=int, default=None, help='print this many and exit')
    parser.add_argument('--no-arr', action='store_true', help='do not print array contents')
    parser.add_argument('--field', default=None, help='print only this field, e.g. pose.pose')
    parser.add_argument(
        '--timeout', type=float, default=10.0, help='wait this long for the topic [s]'
    )


def run(args: argparse.Namespace) -> int:
    """Echo until Ctrl-C (or --once / --count); returns 0."""
    from adf_vio.ros.tools.echo import echo

    code: int = echo(
        args.topic,
        once=args.once,
        no_arr=args.no_arr,
        field=args.field,
        count=args.count,
        timeout_s=args.timeout,
    )
    return code
