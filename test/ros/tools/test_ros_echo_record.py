"""``adf-vio echo`` and ``adf-vio record`` on a live topic (real rclpy over DDS)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry

from adf_vio.ros import convert
from adf_vio.ros.qos import ensure_dds_profile

# Before any rclpy.init in this process: a 16 MB SHM segment for images (see qos.py).
ensure_dds_profile()

pytestmark = pytest.mark.ros
TOPIC = '/test/odometry'


@pytest.fixture
def odometry_publisher(ros_domain: int) -> Iterator[list[int]]:
    """Publishes Odometry on TOPIC at 50 Hz (x = message index) until the test ends."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('test_odometry_publisher', context=ctx)
    pub = node.create_publisher(Odometry, TOPIC, 10)
    sent = [0]
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            k = sent[0]
            msg = convert.odometry_message(
                1_000_000_000 + k * 20_000_000,
                np.array([float(k), 0.0, 0.0]),
                np.array([1.0, 0.0, 0.0, 0.0]),
                velocity_world=np.zeros(3),
                pose_covariance=np.eye(6),
                frame_id='odom',
                child_frame_id='base_link',
            )
            pub.publish(msg)
            sent[0] += 1
            time.sleep(0.02)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    yield sent
    stop.set()
    thread.join()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _adf_vio(*args: str, timeout: float = 40.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'adf_vio.cli', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_echo_prints_one_message_yaml_like_with_arrays_elided(
    odometry_publisher: list[int],
) -> None:
    res = _adf_vio('echo', TOPIC, '--once', '--no-arr')
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0] == 'header:'
    assert '  frame_id: odom' in lines
    assert 'child_frame_id: base_link' in lines
    assert "  covariance: '<sequence type: double[36], length: 36>'" in lines
    assert lines[-1] == '---'
    assert res.stdout.count('---') == 1


def test_echo_field_selects_a_sub_message(odometry_publisher: list[int]) -> None:
    res = _adf_vio('echo', TOPIC, '--count', '2', '--field', 'pose.pose.orientation')
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[:5] == ['x: 0.0', 'y: 0.0', 'z: 0.0', 'w: 1.0', '---']
    assert res.stdout.count('---') == 2


def test_echo_names_a_bad_field_and_a_missing_topic(odometry_publisher: list[int]) -> None:
    res = _adf_vio('echo', TOPIC, '--once', '--field', 'pose.nope')
    assert res.returncode == 1
    assert "no field 'nope' (valid: pose, covariance)" in res.stderr
    assert 'Traceback' not in res.stderr
    res = _adf_vio('echo', '/no/such/topic', '--timeout', '1')
    assert res.returncode == 1
    assert '/no/such/topic: no such topic after 1 s' in res.stderr


def test_record_writes_a_bag_that_evo_reads(odometry_publisher: list[int], tmp_path: Path) -> None:
    from evo.tools import file_interface
    from rosbags.rosbag2 import Reader

    out = tmp_path / 'odom_bag'
    res = _adf_vio('record', TOPIC, '--out', str(out), '--count', '20')
    assert res.returncode == 0, res.stderr
    with Reader(out) as reader:
        traj = file_interface.read_bag_trajectory(reader, TOPIC)
    assert traj.num_poses == 20
    xs = traj.positions_xyz[:, 0]
    np.testing.assert_array_equal(np.diff(xs), 1.0)  # consecutive messages, none lost
    assert (np.diff(traj.timestamps) > 0).all()
    res = _adf_vio('record', TOPIC, '--out', str(out), '--count', '1')
    assert res.returncode == 1
    assert 'already exists' in res.stderr
