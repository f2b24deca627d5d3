"""vio_node on sensor_msgs/CompressedImage: live rclpy topics and lockstep bag replays.

The node (``adf-vio node``) keeps its default image topics; the replayed bags have only
``/cam*/image_raw/compressed``, which the node and the replay find by themselves.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_io_compressed import compress_bag
from test_ros_node_lockstep import offline_outputs
from test_ros_node_streams import MS, T0, NodeProcess, Peer, _texture

from adf_vio.ros import convert
from adf_vio.ros.qos import ensure_dds_profile, sensor_qos

ensure_dds_profile()
pytestmark = pytest.mark.ros
PY = [sys.executable, '-m', 'adf_vio.cli']

#: JPEG (quality 95) against the raw images, on the 1 s synthetic flight: largest position
#: difference of any frame output [m]; measured 0.00028 m (issue 13), so an 18x margin.
JPEG_TOLERANCE_M = 0.005


class Listener(Peer):
    """The streams tests' peer without its raw-image publishers (they would hide the
    compressed topics from the node), optionally with CompressedImage ones instead."""

    def __init__(self, publish_compressed: bool = False) -> None:
        super().__init__(publishers=False)
        if publish_compressed:
            from sensor_msgs.msg import CompressedImage, Imu

            qos = sensor_qos(True, 100)
            self.imu = self.node.create_publisher(Imu, '/imu0', sensor_qos(True, 1000))
            self.cams = [
                self.node.create_publisher(CompressedImage, f'/cam{i}/image_raw/compressed', qos)
                for i in (0, 1)
            ]

    def positions(self) -> list[tuple[int, np.ndarray]]:
        out = []
        for m in self.odom:
            p = m.pose.pose.position
            out.append((convert.stamp_to_ns(m.header.stamp), np.array([p.x, p.y, p.z])))
        return out


@pytest.fixture
def listener(ros_domain: int) -> Iterator[Listener]:
    lst = Listener()
    yield lst
    lst.close()


@pytest.fixture(scope='module')
def compressed_bags(sim_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('compressed')
    return {c: compress_bag(sim_bag, root / f'{c}_bag', c) for c in ('png', 'jpeg')}


def _lockstep_run(bag: Path, calibration: Path, tmp_path: Path, listener: Listener) -> Any:
    node = NodeProcess(tmp_path / 'node.log', calibration=calibration)
    try:
        assert node.wait_for('waiting for /imu0', 40.0), node.text()
        listener.wait_matched()  # it hears only what the node publishes after matching
        replay = subprocess.run(
            [*PY, 'replay', str(bag), '--rate', '0', '--lockstep', '--wait', '20'],
            capture_output=True, text=True, timeout=150, check=False,
        )  # fmt: skip
        assert replay.returncode == 0, replay.stderr
        time.sleep(1.0)
    finally:
        code = node.stop()
    assert code == 0, node.text()
    return node.text(), replay.stderr


@pytest.mark.parametrize('codec', ['png', 'jpeg'])
def test_a_replayed_compressed_bag_gives_the_raw_image_trajectory(
    codec: str,
    sim_bag: Path,
    compressed_bags: dict[str, Path],
    listener: Listener,
    tmp_path: Path,
) -> None:
    bag = compressed_bags[codec]
    node_text, replay_text = _lockstep_run(bag, sim_bag / 'calibration.yaml', tmp_path, listener)
    assert 'no /cam0/image_raw in the bag; the image topic is /cam0/image_raw/compressed' in (
        replay_text
    )
    assert 'lockstep: 20 frames, 20 acknowledged' in replay_text
    for i in (0, 1):
        assert f'no publisher on /cam{i}/image_raw, but /cam{i}/image_raw/compressed' in node_text
        assert f'subscribing to /cam{i}/image_raw/compressed instead' in node_text
    assert '"bad_encoding"' not in node_text
    assert 'Traceback' not in node_text
    reference = offline_outputs(sim_bag)  # the raw-image run, as the raw node gives it
    got = listener.positions()
    assert [s for s, _ in got] == [s for s, _ in reference]
    err = max(float(np.max(np.abs(p - q))) for (_, p), (_, q) in zip(got, reference, strict=True))
    print(f'{codec}: {len(got)} outputs, largest position difference to raw {err:.3g} m')
    if codec == 'png':
        assert err == 0.0  # lossless: the same pixels, the same trajectory
    else:
        assert 0.0 < err <= JPEG_TOLERANCE_M


def test_live_compressed_images_through_rclpy(ros_domain: int, tmp_path: Path) -> None:
    """Compressed frames published live on the default topics' /compressed reach the estimator."""
    lst = Listener(publish_compressed=True)
    node = NodeProcess(tmp_path / 'node.log', max_pending_frames=100)
    try:
        assert node.wait_for('subscribing to /cam1/image_raw/compressed instead', 30.0)
        deadline = time.monotonic() + 15
        while any(p.get_subscription_count() == 0 for p in [lst.imu, *lst.cams]):
            assert time.monotonic() < deadline, node.text()
            time.sleep(0.05)
        lst.wait_matched()  # and the node's outputs to the listener
        from adf_vio.io.types import ImuSample

        for k in range(200):
            stamp = T0 + k * 5 * MS
            sample = ImuSample(stamp, np.zeros(3), np.array([0.0, 0.0, 9.81]))
            lst.imu.publish(convert.sample_to_imu(sample))
            if k % 10 == 0:
                for i, pub in enumerate(lst.cams):
                    codec = 'png' if (k // 10) % 2 else 'jpeg'
                    pub.publish(convert.mono8_to_compressed(_texture(k + i), stamp, 'cam', codec))
            time.sleep(0.003)
        bad = convert.mono8_to_compressed(_texture(0), T0 + 2000 * MS, 'cam', 'png')
        bad.data = bytes(bad.data)[:10]
        lst.cams[0].publish(bad)
        assert node.wait_for('cannot decode 10 bytes of compressed image', 15.0), node.text()
        last = T0 + 190 * 5 * MS
        deadline = time.monotonic() + 30
        while not any(s['stamp_ns'] == last for s in lst.status):
            assert time.monotonic() < deadline, node.text()
            time.sleep(0.05)
    finally:
        code = node.stop()
        lst.close()
    text = node.text()
    assert code == 0, text
    assert '"frames_in": 20' in text, text
    assert '"frames_processed": 20' in text, text
    assert '"bad_encoding": 1' in text
    assert text.count('cannot decode') == 1
    assert 'grfmt_png' not in text  # OpenCV's own complaints are silenced
    assert lst.odom, text


def test_the_compressed_fallback_and_camera_info_follow_remapped_image_topics(
    ros_domain: int, tmp_path: Path
) -> None:
    """``-r /cam0/image_raw:=/left/image_raw``: /left/image_raw/compressed, /left/camera_info."""
    from sensor_msgs.msg import CompressedImage

    lst = Listener()
    qos = sensor_qos(True, 10)
    for side in ('left', 'right'):
        lst.node.create_publisher(CompressedImage, f'/{side}/image_raw/compressed', qos)
    remap = {'/cam0/image_raw': '/left/image_raw', '/cam1/image_raw': '/right/image_raw'}
    node = NodeProcess(tmp_path / 'node.log', remap=remap)
    try:
        for side in ('left', 'right'):
            assert node.wait_for(f'subscribing to /{side}/image_raw/compressed instead', 30.0)
    finally:
        code = node.stop()
        lst.close()
    text = node.text()
    assert code == 0, text
    for side in ('left', 'right'):
        assert f'subscribed to /{side}/camera_info (sensor_msgs/msg/CameraInfo' in text
        assert f'no publisher on /{side}/image_raw, but /{side}/image_raw/compressed' in text
