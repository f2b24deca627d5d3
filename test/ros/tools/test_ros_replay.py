"""``bag_replay`` / ``adf-vio replay``: raw CDR out with the recorded stamps (rclpy over DDS)."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, Imu

from adf_vio.io.bag import BagWriter
from adf_vio.io.types import ImuSample, StereoFrame
from adf_vio.ros.qos import ensure_dds_profile, sensor_qos
from adf_vio.ros.spin import Spinner
from adf_vio.ros.tools.replay import header_stamp_ns

# Before any rclpy.init in this process: a 16 MB SHM segment for images (see qos.py).
ensure_dds_profile()

pytestmark = pytest.mark.ros
T0 = 1_700_000_000_000_000_000
MS = 1_000_000


def write_bag(path: Path, seconds: float = 1.0, ros1: bool = False) -> tuple[int, int]:
    """A small bag (200 Hz IMU, 20 Hz 64x48 noise stereo); returns (IMU count, frames)."""
    rng = np.random.default_rng(0)
    n_imu, n_frames = round(seconds * 200), round(seconds * 20)
    with BagWriter(path, ros1=ros1) as w:
        for k in range(n_imu):
            s = T0 + k * 5 * MS
            w.write_imu(ImuSample(s, rng.normal(size=3) * 0.01, np.array([0.0, 0.0, 9.81])))
            if k % 10 == 0:
                img = rng.integers(0, 256, (48, 64), dtype=np.uint8)
                w.write_stereo(StereoFrame(s, img, img))
    return n_imu, n_frames


class Listener:
    """Subscribes (reliable) to the replayed topics in a thread and keeps what arrives."""

    def __init__(self, topics: dict[str, type]) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('test_listener', context=self.ctx)
        self.raw: dict[str, list[bytes]] = {t: [] for t in topics}
        for topic, cls in topics.items():
            self.node.create_subscription(
                cls,
                topic,
                lambda m, t=topic: self.raw[t].append(m),
                sensor_qos(True, 2000),
                raw=True,
            )
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def close(self) -> None:
        # The spin thread ends before the executor, node and context go (see adf_vio.ros.spin).
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def listener(ros_domain: int) -> Iterator[Callable[[dict[str, type]], Listener]]:
    made: list[Listener] = []

    def make(topics: dict[str, type]) -> Listener:
        made.append(Listener(topics))
        return made[-1]

    yield make
    for lst in made:
        lst.close()


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'adf_vio.cli', 'replay', *args],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip


def test_replay_at_real_time_delivers_every_message_as_recorded(
    tmp_path: Path, listener: Callable[[dict[str, type]], Listener]
) -> None:
    from rosbags.rosbag2 import Reader

    bag = tmp_path / 'seq'
    n_imu, n_frames = write_bag(bag)
    lst = listener(
        {'/imu0': Imu, '/cam0/image_raw': Image, '/cam1/image_raw': Image, '/clock': Clock}
    )
    res = _replay(str(bag), '--rate', '1.0')
    assert res.returncode == 0, res.stderr
    assert f'({n_frames} stereo frames)' in res.stderr
    time.sleep(0.5)
    assert len(lst.raw['/imu0']) == n_imu
    assert len(lst.raw['/cam0/image_raw']) == len(lst.raw['/cam1/image_raw']) == n_frames
    with Reader(bag) as reader:
        recorded = [bytes(raw) for c, _, raw in reader.messages() if c.topic == '/cam0/image_raw']
    assert lst.raw['/cam0/image_raw'] == recorded  # byte for byte: raw CDR, no conversion
    stamps = [header_stamp_ns(b) for b in lst.raw['/imu0']]
    assert stamps == [T0 + k * 5 * MS for k in range(n_imu)]
    assert len(lst.raw['/clock']) == n_imu + 2 * n_frames


def test_replay_reads_ros1_bags_with_topic_selection_remapping_and_a_window(
    tmp_path: Path, listener: Callable[[dict[str, type]], Listener]
) -> None:
    bag = tmp_path / 'seq.bag'
    write_bag(bag, ros1=True)
    lst = listener({'/imu_remapped': Imu})
    res = _replay(
        str(bag), '--rate', '0', '--topics', '/imu0', '--remap', '/imu0:=/imu_remapped',
        '--start', '0.2', '--duration', '0.5', '--no-clock',
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    time.sleep(0.5)
    stamps = [header_stamp_ns(b) for b in lst.raw['/imu_remapped']]
    expected = [T0 + k * 5 * MS for k in range(200) if 200 * MS <= k * 5 * MS < 700 * MS]
    assert stamps == expected


def test_replay_errors_are_one_line_naming_the_bag_or_the_topics(
    tmp_path: Path, ros_domain: int
) -> None:
    res = _replay(str(tmp_path / 'missing'))
    assert res.returncode == 1
    assert f'{tmp_path / "missing"}: no such bag' in res.stderr
    assert 'Traceback' not in res.stderr
    bag = tmp_path / 'seq'
    write_bag(bag, seconds=0.2)
    res = _replay(str(bag), '--topics', '/nope', '--wait', '0')
    assert res.returncode == 1
    assert 'no topic(s) /nope; the bag has: /cam0/image_raw (sensor_msgs/msg/Image)' in res.stderr
    res = _replay(str(bag), '--remap', 'nonsense', '--wait', '0')
    assert res.returncode == 1
    assert "--remap 'nonsense': expected FROM:=TO" in res.stderr
    res = _replay(str(bag), '--lockstep', '--lockstep-lead', '-0.01', '--wait', '0')
    assert res.returncode == 1
    assert '--lockstep-lead must be >= 0, got -0.01' in res.stderr
    (tmp_path / 'corrupt').mkdir()
    (tmp_path / 'corrupt' / 'metadata.yaml').write_text('not: [a bag')
    res = _replay(str(tmp_path / 'corrupt'), '--wait', '0')
    assert res.returncode == 1
    assert 'cannot read the bag' in res.stderr


def test_replayer_reports_each_imu_message_and_each_completed_stereo_pair(
    tmp_path: Path, ros_domain: int
) -> None:
    from adf_vio.ros.tools.replay import Replayer, ReplayOptions

    bag = tmp_path / 'seq'
    n_imu, n_frames = write_bag(bag, seconds=0.5)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    frames: list[int] = []
    imu: list[int] = []
    try:
        node = rclpy.create_node('test_replayer', context=ctx)
        replayer = Replayer(
            node,
            ReplayOptions(bag=bag, rate=0.0, wait_s=0.0),
            on_frame=lambda s, _t: frames.append(s),
            on_imu=lambda s, _t: imu.append(s),
        )
        try:
            counts = replayer.run()
        finally:
            replayer.close()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert imu == [T0 + k * 5 * MS for k in range(n_imu)]
    assert frames == [T0 + k * 50 * MS for k in range(n_frames)]
    assert counts['frames'] == n_frames
