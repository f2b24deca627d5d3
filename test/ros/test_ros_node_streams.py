"""vio_node on bad and missing streams (issue 8): real node process, live DDS topics.

The test process publishes IMU and images itself; the node runs as ``adf-vio node``.
"""

from __future__ import annotations

import importlib.util
import json
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import Image, Imu
from std_msgs.msg import String
from std_srvs.srv import Trigger

from adf_vio.io.types import ImuSample
from adf_vio.ros import convert
from adf_vio.ros.qos import ensure_dds_profile, sensor_qos
from adf_vio.ros.spin import Spinner

# Before any rclpy.init in this process: a 16 MB SHM segment for images (see qos.py).
ensure_dds_profile()

pytestmark = pytest.mark.ros
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
W, H = 752, 480  # the packaged EuRoC calibration


class Peer:
    """The test's own rclpy node: publishers to the node, subscriptions to its outputs."""

    def __init__(self, reliable: bool = True, publishers: bool = True) -> None:
        ensure_dds_profile()
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('test_peer', context=self.ctx)
        if publishers:  # else only a listener (the sensors come from a bag_replay)
            qos = sensor_qos(reliable, 100)
            self.imu = self.node.create_publisher(Imu, '/imu0', sensor_qos(reliable, 1000))
            self.left = self.node.create_publisher(Image, '/cam0/image_raw', qos)
            self.right = self.node.create_publisher(Image, '/cam1/image_raw', qos)
        self.odom: list[Odometry] = []
        self.imu_odom: list[Odometry] = []
        self.status: list[dict[str, Any]] = []  # per frame (and 'imu_only')
        self.events: list[dict[str, Any]] = []  # streams stopped / resumed (no stamp)
        self.debug: list[Image] = []
        self.path: list[PathMsg] = []
        sub = self.node.create_subscription
        self.odom_sub = sub(Odometry, '/vio/odometry', self.odom.append, sensor_qos(True, 1000))
        sub(Odometry, '/vio/odometry_imu', self.imu_odom.append, sensor_qos(True, 1000))
        sub(Image, '/vio/debug_image', self.debug.append, sensor_qos(True, 10))
        sub(PathMsg, '/vio/path', self.path.append, sensor_qos(True, 100))
        self.status_sub = sub(String, '/vio/status', self._on_status, 1000)
        self.publishers = publishers
        self.reset = self.node.create_client(Trigger, '/vio/reset')
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def _on_status(self, msg: String) -> None:
        status = json.loads(msg.data)
        (self.events if 'event' in status else self.status).append(status)

    def wait_matched(self, timeout_s: float = 15.0) -> None:
        """Until the node's subscriptions match our publishers and its outputs our
        subscriptions (neither side keeps messages for a peer it has not matched yet)."""
        deadline = time.monotonic() + timeout_s
        pubs = (self.imu, self.left, self.right) if self.publishers else ()
        while any(p.get_subscription_count() == 0 for p in pubs):
            assert time.monotonic() < deadline, 'vio_node did not subscribe'
            time.sleep(0.05)
        while any(s.get_publisher_count() == 0 for s in (self.odom_sub, self.status_sub)):
            assert time.monotonic() < deadline, 'vio_node did not advertise its outputs'
            time.sleep(0.05)

    def send_imu(self, stamp_ns: int, gyro: Any = (0.0, 0.0, 0.0)) -> None:
        accel = np.array([0.0, 0.0, 9.81])
        self.imu.publish(convert.sample_to_imu(ImuSample(stamp_ns, np.asarray(gyro), accel)))

    def send_stereo(self, stamp_ns: int, img: np.ndarray, encoding: str = 'mono8') -> None:
        for pub in (self.left, self.right):
            msg = convert.mono8_to_image(img, stamp_ns, 'cam', encoding=encoding)
            pub.publish(msg)

    def close(self) -> None:
        # The spin thread ends before the executor, node and context go (see adf_vio.ros.spin).
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def peer(ros_domain: int) -> Iterator[Peer]:
    p = Peer()
    yield p
    p.close()


class NodeProcess:
    """``adf-vio node`` with parameters, its output in a log file."""

    def __init__(self, log: Path, remap: dict[str, str] | None = None, **params: object) -> None:
        args = [sys.executable, '-m', 'adf_vio.cli', 'node', '--ros-args']
        for src, dst in (remap or {}).items():
            args += ['-r', f'{src}:={dst}']
        for k, v in params.items():
            args += ['-p', f'{k}:={str(v).lower() if isinstance(v, bool) else v}']
        self.log = log
        self.file = log.open('wb')
        self.proc = subprocess.Popen(args, stdout=self.file, stderr=self.file)

    def text(self) -> str:
        return self.log.read_text(errors='replace')

    def wait_for(self, text: str, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.text():
                return True
            time.sleep(0.1)
        return False

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=20)
        finally:
            self.proc.kill()
            self.file.close()


def _texture(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (H // 8, W // 8), dtype=np.uint8)
    return np.kron(small, np.ones((8, 8), np.uint8))


def _wait(cond: Any, timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)
    return True


def test_bad_encodings_sizes_and_missing_publishers_are_logged_clearly(
    peer: Peer, tmp_path: Path
) -> None:
    node = NodeProcess(tmp_path / 'node.log', wait_warning_s=1.0)
    try:
        peer.wait_matched()
        for k in range(5):
            peer.send_stereo(T0 + k * 50 * MS, np.zeros((H, W, 2), np.uint8)[..., 0], 'yuv422')
            peer.send_stereo(T0 + k * 50 * MS, np.zeros((10, 10), np.uint8))
        assert node.wait_for("unsupported image encoding 'yuv422'")
        assert node.wait_for('image size 10x10 differs from the calibration 752x480')
        assert node.wait_for(
            'nothing received on /imu0 (sensor_msgs/msg/Imu, subscribed reliable)'
        )
        assert node.wait_for('1 publisher(s): /test_peer (sensor_msgs/msg/Imu, reliable volatile')
    finally:
        code = node.stop()
    text = node.text()
    assert code == 0, text
    assert text.count("/cam0/image_raw: unsupported image encoding 'yuv422'") == 1
    assert text.count('/cam0/image_raw: image size 10x10') == 1
    assert '"bad_encoding": 10' in text
    assert '"bad_size": 10' in text
    # Without tf2_msgs (not built by scripts/build-ros-interfaces) one warning says so.
    warned = 'tf2_msgs is not importable (it has no PyPI wheel): not publishing /tf' in text
    assert warned == (importlib.util.find_spec('tf2_msgs') is None)
    assert 'Traceback' not in text


def test_a_best_effort_camera_is_accepted_and_a_missing_stream_named(
    ros_domain: int, tmp_path: Path
) -> None:
    node = NodeProcess(tmp_path / 'node.log', wait_warning_s=1.0)
    try:
        assert node.wait_for('waiting for /imu0')
        peer = Peer(reliable=False)  # like a camera driver with qos_profile_sensor_data
        try:
            assert node.wait_for('/cam0/image_raw: a best-effort publisher appeared')
            assert node.wait_for('re-subscribing best effort')
            assert node.wait_for('/imu0: a best-effort publisher appeared')
            # Best effort keeps nothing for a subscription not yet matched: the one frame
            # must wait for the node's re-created subscriptions (CI's load: seconds).
            peer.wait_matched()
            for k in range(500):  # IMU only: the camera stays silent after one frame
                peer.send_imu(T0 + k * 5 * MS)
                if k == 0:
                    peer.send_stereo(T0, _texture(0))
                time.sleep(0.005)
                if 'propagating on IMU only' in node.text():
                    break
            # Both cameras stopped together: one line, while the IMU still comes.
            assert node.wait_for('no message on /cam0/image_raw, /cam1/image_raw for')
            assert node.wait_for('(propagating on IMU only)')
        finally:
            peer.close()
    finally:
        code = node.stop()
    assert code == 0, node.text()
    assert '"left_in": 1' in node.text()


def test_nan_imu_gaps_duplicates_black_frozen_frames_and_resets_never_publish_nan(
    peer: Peer, tmp_path: Path
) -> None:
    node = NodeProcess(
        tmp_path / 'node.log',
        publish_imu_odometry=True,
        publish_debug_image=True,
        max_pending_frames=1000,
        path_max_length=5,
    )
    rng = np.random.default_rng(1)
    nan_sent = 0
    reordered = 0
    held: tuple[int, np.ndarray] = (0, np.zeros(3))
    try:
        peer.wait_matched()
        assert peer.reset.wait_for_service(timeout_sec=15.0)
        stamp = T0
        for k in range(400):
            if k == 200:
                stamp += 500 * MS  # a 0.5 s IMU gap
            stamp += 5 * MS
            gyro = rng.normal(0.0, 0.01, 3)
            if k % 37 == 5:
                gyro[1] = np.nan
                nan_sent += 1
            if k % 53 == 7:  # a duplicated (re-sent) sample
                peer.send_imu(stamp - 5 * MS)
            if k % 40 == 15:  # two samples between frames swapped on the wire
                held = (stamp, gyro)
            else:
                peer.send_imu(stamp, gyro)
            if k % 40 == 16:
                peer.send_imu(*held)
                reordered += 1
            if k % 10 == 0:
                j = k // 10
                img = _texture(j)
                if 12 <= j < 16:
                    img = np.zeros((H, W), np.uint8)  # black frames
                elif 16 <= j < 20:
                    img = _texture(15)  # a frozen camera: identical frames
                peer.send_stereo(stamp, img)
            if k == 300:
                future = peer.reset.call_async(Trigger.Request())
                assert _wait(future.done)
                assert future.result().success
            time.sleep(0.004)
        assert _wait(lambda: len(peer.status) >= 40, timeout_s=60.0)
        time.sleep(1.0)
    finally:
        code = node.stop()
    text = node.text()
    assert code == 0, text
    assert peer.odom, text
    for msg in peer.odom + peer.imu_odom:
        assert convert.odometry_is_finite(msg)
        assert msg.header.frame_id == 'odom'
        assert msg.child_frame_id == 'base_link'
    assert len(peer.imu_odom) > len(peer.odom)
    for msg in peer.imu_odom:  # the filter's covariance, not zeros
        assert min(np.diag(np.reshape(msg.pose.covariance, (6, 6)))) > 0.0
    assert [len(p.poses) for p in peer.path][:6] == [1, 2, 3, 4, 5, 5]
    assert max(len(p.poses) for p in peer.path) == 5
    last_pose = peer.path[-1].poses[-1].pose.position
    assert last_pose.x == peer.odom[-1].pose.pose.position.x
    # the path is the last 5 outputs, oldest first (each Path was sent with its Odometry)
    path_stamps = [convert.stamp_to_ns(p.header.stamp) for p in peer.path[-1].poses]
    assert path_stamps == [convert.stamp_to_ns(m.header.stamp) for m in peer.odom[-5:]]
    assert peer.debug
    assert peer.debug[-1].encoding == 'bgr8'
    assert (peer.debug[-1].width, peer.debug[-1].height) == (W, H)
    last = peer.status[-1]
    assert last['drops']['imu_nonfinite'] == nan_sent
    assert last['resets'] >= 1
    assert 'reset requested through vio/reset' in text
    assert 'non-finite' in text  # one warning line
    assert text.count('IMU message with non-finite') == 1
    assert 'Traceback' not in text
    summary = re.search(r'summary: counts (\{.*?\}), drops (\{.*?\})', text)
    assert summary is not None
    counts, drops = json.loads(summary.group(1)), json.loads(summary.group(2))
    imu_dropped = sum(v for k, v in drops.items() if k.startswith('imu'))
    assert counts['imu_in'] == 400 + 8
    assert counts['imu_in'] == counts['imu_processed'] + imu_dropped  # nothing silently lost
    assert reordered >= 9
    assert drops.get('imu_late', 0) == 0  # swapped samples are put back in order
    assert counts['frames_in'] == counts['frames_processed'] == 40


def test_a_slow_consumer_drops_frames_from_a_bounded_queue_and_counts_them(
    peer: Peer, tmp_path: Path
) -> None:
    node = NodeProcess(tmp_path / 'node.log', max_pending_frames=2)
    try:
        peer.wait_matched()
        for j in range(20):  # 20 frames in a burst, far faster than the estimator
            for k in range(10):
                peer.send_imu(T0 + (j * 10 + k) * 5 * MS)
            peer.send_stereo(T0 + j * 50 * MS, _texture(j))
        peer.send_imu(T0 + 200 * 5 * MS)
        assert _wait(
            lambda: bool(peer.status) and peer.status[-1]['stamp_ns'] == T0 + 19 * 50 * MS
        ), node.text()[-3000:]
        time.sleep(0.5)
    finally:
        code = node.stop()
    text = node.text()
    summary = text[text.rfind('summary:') :]  # what the node counted, if an assert fails
    assert code == 0, text
    assert all(s['pending']['frames'] <= 2 for s in peer.status)
    last = peer.status[-1]
    overflow = last['drops']['frame_overflow']
    assert overflow > 0
    # DDS orders nothing across topics: when the burst's IMU samples are handled before its
    # frames, samples past a frame may already have left, and that frame is late (counted).
    dropped = overflow + last['drops'].get('frame_late', 0)
    assert last['counts']['frames_in'] == 20, summary
    assert last['counts']['frames_processed'] + dropped == 20, summary
    assert len(peer.status) == 20 - dropped, summary
