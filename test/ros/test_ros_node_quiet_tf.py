"""A quiet, honest vio_node (issue 13), and /tf + /tf_static through the built tf2_msgs.

Real node process (``adf-vio node``), the test's own rclpy peer over DDS.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from test_ros_node_streams import MS, T0, NodeProcess, Peer, _texture, _wait

from adf_vio.ros.node import same_value
from adf_vio.ros.qos import latched_qos, sensor_qos

pytestmark = pytest.mark.ros


@pytest.fixture
def tester(ros_domain: int) -> Iterator[Peer]:
    """The test's own publisher/subscriber node (see test_ros_node_streams.Peer)."""
    p = Peer()
    yield p
    p.close()


def test_list_parameters_compare_as_values() -> None:
    assert same_value([0.6, 1.2, 6.0], (0.6, 1.2, 6.0))
    assert same_value([1, 2], (1.0, 2.0))
    assert not same_value([0.6, 1.2], (0.6, 1.2, 6.0))
    assert not same_value([0.6, 1.3, 6.0], (0.6, 1.2, 6.0))
    assert same_value('abc', 'abc')
    assert not same_value('ab', ('a', 'b'))
    assert not same_value(3.0, 3.5)


def _send(peer: Peer, start: int, n_imu: int) -> int:
    """IMU at 200 Hz and a textured stereo frame every 10 samples; returns the next stamp."""
    stamp = start
    for k in range(n_imu):
        peer.send_imu(stamp)
        if k % 10 == 0:
            peer.send_stereo(stamp, _texture(k // 10))
        stamp += 5 * MS
        time.sleep(0.003)
    return stamp


def test_streams_that_stop_are_reported_once_and_their_return_too(
    tester: Peer, tmp_path: Path
) -> None:
    peer = tester
    node = NodeProcess(
        tmp_path / 'node.log',
        wait_warning_s=0.5,
        **{'frontend.stereo_depth_hypotheses_m': '[0.6, 1.2, 6.0]', 'visual.pixel_sigma': 2.0},
    )
    try:
        peer.wait_matched()
        stamp = _send(peer, T0, 60)
        assert _wait(lambda: bool(peer.status))
        assert _wait(lambda: any(set(s['streams'].values()) == {'stopped'} for s in peer.events))
        quiet_from = len(node.text())
        time.sleep(2.5)  # five diagnosis periods of silence
        stopped_text = node.text()
        stamp = _send(peer, stamp, 30)
        assert node.wait_for('/imu0: messages again after')
        assert _wait(lambda: any(s['event'] == 'streams_resumed' for s in peer.events))
    finally:
        code = node.stop()
    text = node.text()
    assert code == 0, text
    # Said once per stream (one line for those that stopped together), then nothing until
    # they came back.
    lines = [x for x in stopped_text.splitlines() if 'stream(s) stopped' in x]
    for topic in ('/imu0', '/cam0/image_raw', '/cam1/image_raw'):
        assert sum(topic + ',' in x or topic + ' for' in x for x in lines) == 1, lines
    assert 'no message on' not in stopped_text[quiet_from:]
    assert 'messages again' not in stopped_text
    for topic in ('/imu0', '/cam0/image_raw', '/cam1/image_raw'):
        assert f'{topic}: messages again after' in text
    # The test peer keeps the stream events (no stamp) apart from the frame statuses.
    assert all('event' not in s for s in peer.status)
    stops = [s for s in peer.events if s['event'] == 'streams_stopped']
    assert 1 <= len(stops) <= 3  # the streams may stop in different diagnosis periods
    assert all(s['stamp_ns'] is None for s in stops)
    assert set(stops[-1]['streams'].values()) == {'stopped'}
    frames = peer.status
    assert frames[0]['streams']['/imu0'] == 'receiving'
    # (the very last status may already say stopped again: wait_warning_s is 0.5 s here)
    receiving = dict.fromkeys(('/imu0', '/cam0/image_raw', '/cam1/image_raw'), 'receiving')
    assert any(f['streams'] == receiving for f in frames)
    # A list parameter equal to its default is not an override; a changed float is (the one
    # INFO line of overrides).
    (overrides,) = [ln for ln in text.splitlines() if ']: parameters: ' in ln]
    assert 'parameters: 2 of ' in overrides  # and wait_warning_s
    assert 'visual.pixel_sigma = 2.0 (default 1.5)' in overrides
    assert 'stereo_depth_hypotheses_m' not in overrides
    assert 'Traceback' not in text


def _tf_message() -> Any:
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        pytest.skip(
            'tf2_msgs is not importable: scripts/build-ros-interfaces builds it (needs cmake '
            'and a C/C++ compiler; scripts/setup-venv runs it where they exist)'
        )
    return TFMessage


def test_the_built_tf2_msgs_has_the_upstream_type_hash(ros_domain: int) -> None:
    """The generated TFMessage hashes like ROS 2 Jazzy's (rosbags' Jazzy type store)."""
    tf_message = _tf_message()
    import rclpy
    from geometry_msgs.msg import TransformStamped
    from rosbags.typesys import Stores, get_typestore

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node('hash_probe', context=ctx)
        node.create_publisher(tf_message, '/tf', 10)
        node.create_publisher(TransformStamped, '/probe', 10)
        infos = {i.topic_type: i for t in ('/tf', '/probe')
                 for i in node.get_publishers_info_by_topic(t)}  # fmt: skip
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    store = get_typestore(Stores.ROS2_JAZZY)
    for name in ('tf2_msgs/msg/TFMessage', 'geometry_msgs/msg/TransformStamped'):
        assert str(infos[name].topic_type_hash) == store.hash_rihs01(name), name


def test_tf_and_tf_static_reach_a_real_subscriber(tester: Peer, tmp_path: Path) -> None:
    peer = tester
    tf_message = _tf_message()
    node = NodeProcess(tmp_path / 'node.log')
    tf: list[Any] = []
    static: list[Any] = []
    try:
        peer.wait_matched()
        assert node.wait_for('publishing /vio/odometry')
        time.sleep(0.5)  # /tf_static went out before anyone listened: transient local
        sub = peer.node.create_subscription
        sub(tf_message, '/tf_static', static.append, latched_qos())
        sub(tf_message, '/tf', tf.append, sensor_qos(True, 100))
        assert _wait(lambda: bool(static), 15.0), node.text()
        _send(peer, T0, 200)
        assert _wait(lambda: len(tf) >= 5 and len(peer.odom) >= 5, 30.0), node.text()
    finally:
        code = node.stop()
    text = node.text()
    assert code == 0, text
    assert 'tf2_msgs is not importable' not in text
    frames = {(t.header.frame_id, t.child_frame_id) for t in static[0].transforms}
    assert frames == {('base_link', 'cam0'), ('base_link', 'cam1')}
    from adf_vio.io.calibration import default_calibration

    cam1 = static[0].transforms[[t.child_frame_id for t in static[0].transforms].index('cam1')]
    T = default_calibration().cam1.T_BS
    p = cam1.transform.translation
    assert (p.x, p.y, p.z) == pytest.approx(tuple(T[:3, 3]), abs=1e-12)
    # Every /tf transform is odom -> base_link at an Odometry's stamp and pose.
    odom = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in peer.odom}
    for msg in tf:
        (t,) = msg.transforms
        assert (t.header.frame_id, t.child_frame_id) == ('odom', 'base_link')
        o = odom[(t.header.stamp.sec, t.header.stamp.nanosec)]
        assert t.transform.translation.x == o.pose.pose.position.x
        assert t.transform.rotation.w == o.pose.pose.orientation.w
