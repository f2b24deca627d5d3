"""``adf-vio record TOPIC... --out BAG``: record topics into a ROS 2 bag with rosbags.

Messages are written as the CDR bytes received (raw subscriptions: no conversion), stamped
with their receive time. evo reads nav_msgs/Odometry from such bags
(``evo_traj bag2 BAG /vio/odometry``), not nav_msgs/Path.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from adf_vio.errors import DataError

_log = logging.getLogger(__name__)


def record(
    topics: Sequence[str],
    out: str | Path,
    *,
    storage: str = 'sqlite3',
    duration_s: float | None = None,
    count: int | None = None,
    wait_s: float = 10.0,
    ros_args: Sequence[str] = (),
) -> Counter[str]:
    """Record ``topics`` into the ROS 2 bag ``out`` until Ctrl-C, ``duration_s`` or ``count``.

    Args:
        topics: Topic names; their types are discovered from the graph.
        out: The bag folder to create (must not exist).
        storage: 'sqlite3' or 'mcap'.
        duration_s: Stop after this long [s] (from the start of recording).
        count: Stop after this many messages in total.
        wait_s: How long to wait for the topics to appear [s].
        ros_args: Extra ``--ros-args`` for rclpy.

    Returns:
        Messages written per topic.

    Raises:
        DataError: The output exists, a bad storage, or none of the topics appears.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from adf_vio.ros.qos import ensure_dds_profile, message_class, publishers_reliable, sensor_qos

    out = Path(out)
    if out.exists():
        msg = f'{out}: already exists; bags are never overwritten'
        raise DataError(msg)
    if storage not in ('sqlite3', 'mcap'):
        msg = f'{out}: unknown storage {storage!r} (expected sqlite3 or mcap)'
        raise DataError(msg)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    counts: Counter[str] = Counter()
    ensure_dds_profile()
    rclpy.init(args=['adf_vio_record', *ros_args])
    writer: Any = None
    try:
        node = rclpy.create_node(f'adf_vio_record_{int(time.time() * 1000) % 100000}')
        types: dict[str, str] = {}
        deadline = time.monotonic() + wait_s
        while len(types) < len(topics) and time.monotonic() < deadline:
            graph = dict(node.get_topic_names_and_types())
            types.update({t: graph[t][0] for t in topics if graph.get(t)})
            rclpy.spin_once(node, timeout_sec=0.1)
        missing = [t for t in topics if t not in types]
        if len(missing) == len(topics):
            msg = f'{", ".join(topics)}: no such topic(s) after {wait_s:g} s'
            raise DataError(msg)
        for t in missing:
            _log.warning('%s: no such topic after %g s; not recorded', t, wait_s)
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        writer = Writer(out, version=9, storage_plugin=plugin)
        writer.open()
        subs = []
        for topic, type_name in types.items():
            cls = message_class(type_name)
            conn = writer.add_connection(topic, type_name, typestore=typestore)
            reliable = publishers_reliable(node, topic) is not False

            def on_raw(data: bytes, conn: Any = conn, topic: str = topic) -> None:
                writer.write(conn, time.time_ns(), data)
                counts[topic] += 1

            sub = node.create_subscription(
                cls, topic, on_raw, sensor_qos(reliable, 1000), raw=True
            )
            subs.append(sub)
        deadline = time.monotonic() + wait_s
        while any(s.get_publisher_count() == 0 for s in subs) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        _log.info('recording %s into %s', ', '.join(types), out)
        start = time.monotonic()
        while rclpy.ok():
            if duration_s is not None and time.monotonic() - start >= duration_s:
                break
            if count is not None and sum(counts.values()) >= count:
                break
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if writer is not None:
            writer.close()
        rclpy.try_shutdown()
    _log.info('recorded %s into %s', dict(counts), out)
    return counts
