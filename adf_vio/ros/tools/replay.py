"""The ``bag_replay`` executable: publish a bag's raw messages with their recorded stamps.

ROS 2 bags (sqlite3, mcap) and ROS 1 bags are read with rosbags. ROS 2 messages are published
as the CDR bytes stored in the bag (no per-message conversion); ROS 1 messages are converted
to CDR once (``typestore.ros1_to_cdr``). ``/clock`` follows the bag's receive times, for
``use_sim_time``.

``--lockstep`` waits, for each stereo frame, until the node has processed it (its
``vio/status`` message with the frame's stamp) before going on; IMU messages up to the first
one at or after the frame's stamp + ``--lockstep-lead`` go out first, so that the node never
has to wait for a timeout (with the time offset ``td`` estimated the node processes a frame
after the IMU at its stamp + ``td``: the lead must exceed ``td`` by about 20 ms). Nothing is
dropped and the run is deterministic at any speed (``--rate 0``).

Usage::

    bag_replay BAG [--rate 1.0] [--start S] [--duration S] [--loop] [--lockstep]
               [--best-effort] [--topics T ...] [--remap FROM:=TO ...] [--ros-args ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import struct
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adf_vio.errors import AdfVioError, DataError

_log = logging.getLogger('bag_replay')

IMU_TYPE = 'sensor_msgs/msg/Imu'
IMAGE_TYPE = 'sensor_msgs/msg/Image'
COMPRESSED_TYPE = 'sensor_msgs/msg/CompressedImage'
IMAGE_TYPES = (IMAGE_TYPE, COMPRESSED_TYPE)


def header_stamp_ns(cdr: bytes) -> int:
    """The header stamp [ns] of a CDR-serialised message that starts with a std_msgs/Header.

    Raises:
        DataError: The buffer is too short.
    """
    if len(cdr) < 12:
        msg = f'CDR message of {len(cdr)} bytes has no header'
        raise DataError(msg)
    fmt = '<iI' if cdr[1] & 1 else '>iI'
    sec, nanosec = struct.unpack_from(fmt, cdr, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


@dataclass
class ReplayOptions:
    """What to replay and how (see the module docstring)."""

    bag: Path
    rate: float = 1.0
    start_s: float = 0.0
    duration_s: float | None = None
    loop: bool = False
    lockstep: bool = False
    reliable: bool = True
    topics: list[str] = field(default_factory=list)
    remap: dict[str, str] = field(default_factory=dict)
    left_topic: str = '/cam0/image_raw'
    right_topic: str = '/cam1/image_raw'
    status_topic: str = '/vio/status'
    clock: bool = True
    wait_s: float = 10.0
    lockstep_timeout_s: float = 10.0
    lockstep_lead_s: float = 0.05
    pair_tolerance_ns: int = 5_000_000


def _open(bag: Path) -> Any:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not bag.exists():
        msg = f'{bag}: no such bag'
        raise DataError(msg)
    try:
        reader = AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as exc:  # rosbags raises several reader errors
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        msg = f'{bag}: cannot read the bag ({first})'
        raise DataError(msg) from None
    return reader


class Replayer:
    """Publishes a bag's messages (built by :func:`main`; used by the latency benchmark)."""

    def __init__(
        self,
        node: Any,
        options: ReplayOptions,
        on_frame: Callable[[int, float], None] | None = None,
        on_imu: Callable[[int, float], None] | None = None,
    ) -> None:
        """Open the bag and create the publishers.

        Args:
            node: The rclpy node to publish from.
            options: What to replay.
            on_frame: Called with (stamp [ns], wall time [s]) when a stereo frame's
                second image has been published.
            on_imu: Called with (stamp [ns], wall time [s]) when an IMU message has been
                published.

        Raises:
            DataError: Unreadable bag, or none of the requested topics in it.
        """
        from rosgraph_msgs.msg import Clock

        from adf_vio.ros.qos import message_class, sensor_qos

        self.node = node
        self.o = options
        self.on_frame = on_frame
        self.on_imu = on_imu
        self.reader = _open(options.bag)
        self.counts: Counter[str] = Counter()
        self.acks: set[int] = set()
        available = {c.topic: c.msgtype for c in self.reader.connections}
        wanted = options.topics or sorted(available)
        missing = [t for t in wanted if t not in available]
        if missing:
            have = ', '.join(f'{t} ({available[t]})' for t in sorted(available))
            msg = f'{options.bag}: no topic(s) {", ".join(missing)}; the bag has: {have}'
            raise DataError(msg)
        self.pubs: dict[str, Any] = {}
        self.types: dict[str, str] = {}
        for topic in wanted:
            try:
                cls = message_class(available[topic])
            except ImportError:
                _log.warning('%s: message type %s not installed; skipped', topic, available[topic])
                continue
            out = options.remap.get(topic, topic)
            depth = 1000 if available[topic] == IMU_TYPE else 100
            qos = sensor_qos(options.reliable, depth)
            self.pubs[topic] = node.create_publisher(cls, out, qos)
            self.types[topic] = available[topic]
            if out != topic:
                _log.info('publishing %s as %s', topic, out)
        if not self.pubs:
            msg = f'{options.bag}: none of the topics can be published'
            raise DataError(msg)
        for side in ('left_topic', 'right_topic'):
            topic = getattr(options, side)
            alt = topic + '/compressed'
            if topic not in self.types and self.types.get(alt) == COMPRESSED_TYPE:
                _log.info(
                    'no %s in the bag; the image topic is %s (%s)', topic, alt, COMPRESSED_TYPE
                )
                self.o = dataclasses.replace(self.o, **{side: alt})
        self.connections = [c for c in self.reader.connections if c.topic in self.pubs]
        # One /clock per message: as deep as the IMU's queue, so a slow reliable subscriber
        # does not lose clock messages that a depth of 10 would overwrite.
        self.clock_pub = node.create_publisher(Clock, '/clock', 1000) if options.clock else None
        self._clock_cls = Clock
        self.is_ros1 = not getattr(self.reader, 'is2', True)
        self.has_imu = IMU_TYPE in self.types.values()
        if options.lockstep:
            from std_msgs.msg import String

            node.create_subscription(
                String, options.status_topic, self._on_status, sensor_qos(True, 1000)
            )

    def _on_status(self, msg: Any) -> None:
        try:
            status = json.loads(msg.data)
            if 'event' in status:  # a stream stopped or came back: not a frame
                return
            self.acks.add(int(status['stamp_ns']))
        except (ValueError, KeyError, TypeError):
            self.counts['bad_status'] += 1

    def _spin(self, timeout_s: float) -> None:
        import rclpy

        rclpy.spin_once(self.node, timeout_sec=timeout_s)

    def wait_for_subscribers(self) -> bool:
        """Wait up to ``wait_s`` until every publisher is matched (and, in lockstep, the node)."""
        deadline = time.monotonic() + self.o.wait_s

        sensors = [t for t, typ in self.types.items() if typ in (IMU_TYPE, *IMAGE_TYPES)]
        needed = sensors or list(self.pubs)  # other topics (ground truth) are optional

        optional = [(t, p) for t, p in self.pubs.items() if t not in needed]
        if self.clock_pub is not None:
            optional.append(('/clock', self.clock_pub))

        def unmatched() -> list[str]:
            out = [t for t in needed if self.pubs[t].get_subscription_count() == 0]
            # a subscriber already seen on an optional topic (ground truth, /clock) is waited
            # for too, so that it does not miss the first messages
            out += [
                t for t, pub in optional
                if self.node.count_subscribers(t) > pub.get_subscription_count()
            ]  # fmt: skip
            if self.o.lockstep and not self.node.get_publishers_info_by_topic(self.o.status_topic):
                out.append(f'{self.o.status_topic} (publisher)')
            return out

        while unmatched():
            if time.monotonic() >= deadline:
                _log.warning('no subscriber after %.1f s on: %s', self.o.wait_s, unmatched())
                return False
            self._spin(0.05)
        return True

    def _messages(self) -> Iterator[tuple[Any, int, bytes]]:
        start = self.reader.start_time + int(self.o.start_s * 1e9)
        stop = None if self.o.duration_s is None else start + int(self.o.duration_s * 1e9)
        yield from self.reader.messages(connections=self.connections, start=start, stop=stop)

    def run(self) -> Counter[str]:
        """Replay (once, or until interrupted with ``loop``); returns the counts."""
        while True:
            self._run_once()
            if not self.o.loop:
                break
            self.counts['loops'] += 1
        if self.o.lockstep:
            _log.info(
                'lockstep: %d frames, %d acknowledged', self.counts['frames'], self.counts['acked']
            )
        return self.counts

    def _run_once(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        ts = get_typestore(Stores.ROS2_JAZZY) if self.is_ros1 else None
        lock = self.o.lockstep
        rate = self.o.rate
        wall0 = time.monotonic()
        t0: int | None = None
        left: set[int] = set()
        right: set[int] = set()
        pending: list[int] = []
        newest_imu: int | None = None
        self.acks.clear()
        for conn, t, raw in self._messages():
            if t0 is None:
                t0 = t
            if rate > 0:
                delay = wall0 + (t - t0) / 1e9 / rate - time.monotonic()
                if delay > 0:
                    if lock:
                        self._spin(delay)
                    else:
                        time.sleep(delay)
            data = bytes(raw) if ts is None else bytes(ts.ros1_to_cdr(raw, conn.msgtype))
            if self.clock_pub is not None:
                clock = self._clock_cls()
                clock.clock.sec, clock.clock.nanosec = divmod(t, 1_000_000_000)
                self.clock_pub.publish(clock)
            self.pubs[conn.topic].publish(data)
            self.counts[conn.topic] += 1
            self.counts['messages'] += 1
            mtype = self.types[conn.topic]
            if mtype == IMU_TYPE:
                newest_imu = header_stamp_ns(data)
                if self.on_imu is not None:
                    self.on_imu(newest_imu, time.time())
            elif mtype in IMAGE_TYPES and conn.topic in (self.o.left_topic, self.o.right_topic):
                stamp = header_stamp_ns(data)
                mine, other = (left, right) if conn.topic == self.o.left_topic else (right, left)
                match = next(
                    (s for s in other if abs(s - stamp) <= self.o.pair_tolerance_ns), None
                )
                if match is None:
                    mine.add(stamp)
                else:
                    other.discard(match)
                    frame_stamp = stamp if conn.topic == self.o.left_topic else match
                    self.counts['frames'] += 1
                    if self.on_frame is not None:
                        self.on_frame(frame_stamp, time.time())
                    pending.append(frame_stamp)
                    for s in [
                        s for s in left | right if s < frame_stamp - self.o.pair_tolerance_ns
                    ]:
                        left.discard(s)
                        right.discard(s)
            if lock and pending:
                lead = round(self.o.lockstep_lead_s * 1e9)
                covered = not self.has_imu or (
                    newest_imu is not None and newest_imu >= min(pending) + lead
                )
                if covered:
                    ready = [s for s in pending if not self.has_imu or newest_imu >= s + lead]  # type: ignore[operator]
                    self._wait_acks(ready)
                    pending = [s for s in pending if s not in ready]
        if lock and pending:
            self._wait_acks(pending)

    def _wait_acks(self, stamps: list[int]) -> None:
        deadline = time.monotonic() + self.o.lockstep_timeout_s
        while not all(s in self.acks for s in stamps):
            if time.monotonic() >= deadline:
                lost = [s for s in stamps if s not in self.acks]
                self.counts['ack_timeouts'] += len(lost)
                _log.warning(
                    'lockstep: no %s for frame(s) %s after %.1f s; going on',
                    self.o.status_topic,
                    lost,
                    self.o.lockstep_timeout_s,
                )
                return
            self._spin(0.01)
        self.counts['acked'] += len(stamps)
        for s in stamps:
            self.acks.discard(s)

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait until every reliable subscriber acknowledged everything published."""
        from rclpy.duration import Duration

        return all(p.wait_for_all_acked(Duration(seconds=timeout_s)) for p in self.pubs.values())

    def close(self) -> None:
        """Close the bag."""
        self.reader.close()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register bag_replay's arguments (shared by ``bag_replay`` and ``adf-vio replay``)."""
    p.add_argument('bag', type=Path, help='ROS 2 bag folder (sqlite3/mcap) or ROS 1 .bag file')
    p.add_argument(
        '--rate', type=float, default=1.0, help='1.0 = real time, 0 = as fast as possible'
    )
    p.add_argument('--start', type=float, default=0.0, help='skip this many seconds [s]')
    p.add_argument('--duration', type=float, default=None, help='replay this long [s]')
    p.add_argument('--loop', action='store_true', help='replay again and again (until Ctrl-C)')
    p.add_argument(
        '--lockstep', action='store_true', help="wait for the node's status for each frame"
    )
    p.add_argument(
        '--best-effort',
        action='store_true',
        help='publish best effort, as camera drivers do (default reliable)',
    )
    p.add_argument('--topics', nargs='+', default=[], help='topics to publish (default all)')
    p.add_argument(
        '--remap', nargs='+', default=[], metavar='FROM:=TO', help='publish FROM under TO'
    )
    p.add_argument('--left', default='/cam0/image_raw', help='left image topic in the bag')
    p.add_argument('--right', default='/cam1/image_raw', help='right image topic in the bag')
    p.add_argument('--status-topic', default='/vio/status', help="the node's status topic")
    p.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    p.add_argument('--wait', type=float, default=10.0, help='wait this long for subscribers [s]')
    p.add_argument(
        '--lockstep-timeout', type=float, default=10.0, help='wait this long per frame [s]'
    )
    p.add_argument(
        '--lockstep-lead',
        type=float,
        default=0.05,
        help="in lockstep, send the IMU this far past a frame's stamp before waiting [s]",
    )


def build_parser() -> argparse.ArgumentParser:
    """The bag_replay argument parser."""
    p = argparse.ArgumentParser(
        prog='bag_replay', description='Publish a ROS 1 / ROS 2 bag with its recorded stamps.'
    )
    add_arguments(p)
    return p


def parse_options(args: argparse.Namespace) -> ReplayOptions:
    """ReplayOptions from parsed arguments.

    Raises:
        DataError: A malformed remapping, a negative rate or lead.
    """
    remap: dict[str, str] = {}
    for item in args.remap:
        if ':=' not in item:
            msg = f'--remap {item!r}: expected FROM:=TO'
            raise DataError(msg)
        src, dst = item.split(':=', 1)
        remap[src] = dst
    if args.rate < 0:
        msg = f'--rate must be >= 0, got {args.rate}'
        raise DataError(msg)
    if args.lockstep_lead < 0:
        msg = f'--lockstep-lead must be >= 0, got {args.lockstep_lead}'
        raise DataError(msg)
    return ReplayOptions(
        bag=args.bag,
        rate=args.rate,
        start_s=args.start,
        duration_s=args.duration,
        loop=args.loop,
        lockstep=args.lockstep,
        reliable=not args.best_effort,
        topics=list(args.topics),
        remap=remap,
        left_topic=args.left,
        right_topic=args.right,
        status_topic=args.status_topic,
        clock=not args.no_clock,
        wait_s=args.wait,
        lockstep_timeout_s=args.lockstep_timeout,
        lockstep_lead_s=args.lockstep_lead,
    )


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` into our own arguments and the ``--ros-args ... [--]`` section(s).

    Our ``--remap FROM:=TO`` must not reach rcl, which would take ``FROM:=TO`` for a
    (deprecated) remapping rule of its own.
    """
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
        elif inside:
            ros.append(arg)
        else:
            own.append(arg)
    return own, ros


def main(argv: Sequence[str] | None = None) -> int:
    """Run bag_replay; returns 0 when done, 1 on a bad bag or argument, 0 on Ctrl-C."""
    argv = list(argv) if argv is not None else sys.argv
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format='[bag_replay] %(levelname)s: %(message)s')
    own, ros_args = split_ros_args(argv[1:])
    return run(build_parser().parse_args(own), ros_args)


def run(args: argparse.Namespace, ros_args: Sequence[str] = ()) -> int:
    """Replay with parsed arguments; returns 0 when done or interrupted, 1 on bad input."""
    import rclpy

    from adf_vio.ros.qos import ensure_dds_profile

    ensure_dds_profile()
    rclpy.init(args=['bag_replay', *ros_args])
    replayer = None
    code = 0
    try:
        options = parse_options(args)
        node = rclpy.create_node('bag_replay')
        replayer = Replayer(node, options)
        replayer.wait_for_subscribers()
        t = time.monotonic()
        counts = replayer.run()
        if not replayer.flush():
            _log.warning('some subscribers did not acknowledge every message within 5 s')
        dt = time.monotonic() - t
        _log.info(
            'published %d messages (%d stereo frames) in %.2f s; %s',
            counts['messages'],
            counts['frames'],
            dt,
            json.dumps({k: v for k, v in counts.items() if k.startswith('/')}),
        )
        if counts['ack_timeouts']:
            _log.warning('lockstep: %d frame(s) not acknowledged', counts['ack_timeouts'])
    except AdfVioError as exc:
        _log.error('%s', exc)
        code = 1
    except KeyboardInterrupt:
        _log.info('interrupted')
    finally:
        if replayer is not None:
            replayer.close()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
