"""QoS profiles and graph helpers shared by the node, the replay, echo and record.

A reliable subscription does not match a best-effort publisher, and a best-effort subscription
to a reliable publisher can lose messages under load. So subscriptions start reliable (zero
loss with reliable publishers such as ``bag_replay``) and switch to best effort when a
best-effort publisher (most camera drivers: ``qos_profile_sensor_data``) is seen.
"""

from __future__ import annotations

import importlib
import time
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def sensor_qos(reliable: bool, depth: int = 100) -> QoSProfile:
    """Volatile keep-last QoS, reliable or best effort (volatile matches any durability)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def latched_qos() -> QoSProfile:
    """Reliable transient-local depth 1 (``/tf_static``)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def describe_qos(qos: Any) -> str:
    """A short human-readable QoS description, e.g. ``reliable volatile keep_last(10)``."""
    rel = getattr(qos.reliability, 'name', str(qos.reliability)).lower()
    dur = getattr(qos.durability, 'name', str(qos.durability)).lower()
    hist = getattr(qos.history, 'name', str(qos.history)).lower()
    depth = f'({qos.depth})' if hist == 'keep_last' else ''
    return f'{rel} {dur} {hist}{depth}'


def publishers_description(node: Node, topic: str) -> str:
    """Who publishes ``topic``, with their types and QoS (``none`` when nobody does)."""
    infos = node.get_publishers_info_by_topic(topic)
    if not infos:
        return 'no publishers'
    parts = []
    for i in infos:
        name = f'{i.node_namespace.rstrip("/")}/{i.node_name}'
        parts.append(f'{name} ({i.topic_type}, {describe_qos(i.qos_profile)})')
    return f'{len(infos)} publisher(s): ' + '; '.join(parts)


def publishers_reliable(node: Node, topic: str) -> bool | None:
    """True when every publisher of ``topic`` is reliable, False if any is best effort.

    Returns None when there are no publishers.
    """
    infos = node.get_publishers_info_by_topic(topic)
    if not infos:
        return None
    return all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)


def message_class(type_name: str) -> Any:
    """Import a ROS message class from its name (``pkg/msg/Name`` or ``pkg/Name``).

    Raises:
        ImportError: The package or message is not installed.
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        msg = f'not a ROS message type name: {type_name!r}'
        raise ImportError(msg)
    module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    try:
        return getattr(module, parts[2])
    except AttributeError:
        msg = f'message type {type_name!r} not found in {parts[0]}.{parts[1]}'
        raise ImportError(msg) from None


def wait_for_topic_type(node: Node, topic: str, timeout_s: float) -> str | None:
    """Spin until ``topic`` appears in the graph; returns its type name or None on timeout."""
    import rclpy

    deadline = time.monotonic() + timeout_s
    while True:
        for name, types in node.get_topic_names_and_types():
            if name == topic and types:
                return str(types[0])
        if time.monotonic() >= deadline:
            return None
        rclpy.spin_once(node, timeout_sec=0.1)


def wait_for(node: Node, condition: Any, timeout_s: float, spin: bool = True) -> bool:
    """Spin (or sleep) until ``condition()`` is true; returns whether it became true in time."""
    import rclpy

    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() >= deadline:
            return False
        if spin:
            rclpy.spin_once(node, timeout_sec=0.05)
        else:
            time.sleep(0.05)
    return True


FASTDDS_PROFILE = """\
<?xml version="1.0" encoding="UTF-8" ?>
<!-- Written by adf_vio: Fast DDS with a 16 MB shared-memory segment (default 512 kB). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>adf_vio_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>adf_vio_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="adf_vio_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>adf_vio_shm</transport_id>
        <transport_id>adf_vio_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""

_PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def ensure_dds_profile() -> str | None:
    """Give this process a Fast DDS profile with a 16 MB shared-memory segment.

    Fast DDS's default 512 kB segment holds one 752x480 image: a stereo pair plus IMU
    messages overflow it, and the overflowing samples wait for reliable repair (IMU delayed by
    hundreds of ms, some lost). Applied only when the user set no profile
    (``FASTRTPS_DEFAULT_PROFILES_FILE`` / ``FASTDDS_DEFAULT_PROFILES_FILE``), the RMW is Fast
    DDS (or unset) and ``ADF_VIO_NO_DDS_PROFILE`` is not set. Call it before ``rclpy.init``.

    Returns:
        The profile path when applied, else None.
    """
    import os
    import tempfile
    from pathlib import Path

    env = os.environ
    if env.get('ADF_VIO_NO_DDS_PROFILE') or any(env.get(v) for v in _PROFILE_VARS):
        return None
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    path = Path(tempfile.gettempdir()) / f'adf_vio_fastdds_{os.getuid()}.xml'
    try:
        if not path.is_file() or path.read_text() != FASTDDS_PROFILE:
            tmp = path.with_suffix(f'.{os.getpid()}.tmp')
            tmp.write_text(FASTDDS_PROFILE)
            tmp.replace(path)
    except OSError:
        return None
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    return str(path)
