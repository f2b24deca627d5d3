"""vio_node's /diagnostics (diagnostic_msgs/DiagnosticArray, 1 Hz) and its levels; /tf_static.

The replay test runs real processes over DDS (its own ROS_DOMAIN_ID): ``adf-vio node`` on
the synthetic bag's calibration, ``adf-vio replay`` of the bag at a quarter of real time,
and a subscriber in this process.
"""

from __future__ import annotations

import itertools
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from adf_vio.ros.diagnostics import ERROR, LATENCY_WARN_MS, OK, QUEUE_WARN, WARN, assess

PY = [sys.executable, '-m', 'adf_vio.cli']


def _snap(**changes: Any) -> dict[str, Any]:
    snap: dict[str, Any] = {
        'state': 'tracking',
        'streams': {'/imu0': 'receiving', '/cam0/image_raw': 'receiving'},
        'worker_alive': True,
        'waiting_for_clock': False,
        'dropped_last_s': 0,
        'queue_frames_fill': 0.1,
        'queue_imu_fill': 0.0,
        'latency_p95_ms': 30.0,
    }
    snap.update(changes)
    return snap


@pytest.mark.parametrize(
    ('changes', 'level', 'text'),
    [
        ({}, OK, 'tracking'),
        ({'state': 'initialising'}, WARN, 'state initialising'),
        ({'state': 'imu_only'}, WARN, 'state imu_only'),
        ({'streams': {'/imu0': 'waiting'}, 'state': 'waiting'}, WARN, 'waiting for /imu0'),
        ({'waiting_for_clock': True}, WARN, 'waiting for /clock'),
        ({'dropped_last_s': 3}, WARN, '3 dropped in the last second'),
        ({'queue_frames_fill': QUEUE_WARN}, WARN, 'frames queue 50% full'),
        ({'queue_imu_fill': 0.49}, OK, 'tracking'),
        ({'latency_p95_ms': LATENCY_WARN_MS + 1}, WARN, 'latency p95 101 ms > 100 ms'),
        ({'latency_p95_ms': None}, OK, 'tracking'),
        ({'state': 'lost'}, ERROR, 'tracking lost'),
        ({'streams': {'/imu0': 'stopped'}}, ERROR, 'stopped: /imu0'),
        ({'worker_alive': False}, ERROR, "the estimator's thread ended"),
    ],
)
def test_the_level_follows_the_documented_thresholds(
    changes: dict[str, Any], level: int, text: str
) -> None:
    got_level, got_text = assess(_snap(**changes))
    assert got_level == level
    assert text in got_text


def test_the_thresholds_are_documented() -> None:
    from conftest import REPO

    doc = (REPO / 'docs' / 'ROS.md').read_text()
    assert f'{LATENCY_WARN_MS:.0f} ms' in doc
    assert f'{QUEUE_WARN:.0%}' in doc
    for key in ('rate_imu_hz', 'latency_p50_ms', 'latency_p95_ms', 'queue_frames_fill'):
        assert f'`{key}`' in doc


def _stop(proc: subprocess.Popen[bytes]) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=20)
    finally:
        proc.kill()


@pytest.mark.ros
def test_diagnostics_are_received_during_a_replay_with_their_fields(
    sim_bag: Path, tmp_path: Path, ros_domain: int
) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    # tf2_msgs has no PyPI wheel; scripts/setup-venv builds it (scripts/build-ros-interfaces)
    tf2_msgs = pytest.importorskip('tf2_msgs.msg', reason='tf2_msgs not built: no /tf_static')

    from adf_vio.ros.qos import ensure_dds_profile, latched_qos
    from adf_vio.ros.spin import Spinner

    ensure_dds_profile()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('test_diagnostics', context=ctx)
    got: list[tuple[float, Any]] = []
    static: list[Any] = []
    sub = node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: got.append((time.monotonic(), m)), 10
    )
    node.create_subscription(tf2_msgs.TFMessage, '/tf_static', static.append, latched_qos())
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = Spinner(executor)
    log = tmp_path / 'node.log'
    calib = sim_bag / 'calibration.yaml'
    started_ns = time.time_ns()
    with log.open('wb') as f:
        proc = subprocess.Popen(
            [*PY, 'node', '--ros-args', '-p', f'calibration:={calib}'], stdout=f, stderr=f
        )
    try:
        deadline = time.monotonic() + 30
        while sub.get_publisher_count() == 0:
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        replay = subprocess.run(
            [*PY, 'replay', str(sim_bag), '--rate', '0.25', '--wait', '30'],
            capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
        assert replay.returncode == 0, replay.stderr
        time.sleep(1.5)
    finally:
        code = _stop(proc)
        spinner.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert code == 0, log.read_text()
    assert len(got) >= 4, log.read_text()
    times = [t for t, _ in got]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert 0.7 < sorted(gaps)[len(gaps) // 2] < 1.3, gaps  # 1 Hz
    statuses = [m.status[0] for _, m in got]
    assert all(s.name == 'vio_node: odometry' and s.hardware_id == '/vio_node' for s in statuses)
    assert {s.level for s in statuses} <= {bytes([OK]), bytes([WARN]), bytes([ERROR])}
    keys = {kv.key for kv in statuses[-1].values}
    for key in (
        'state', 'rate_imu_hz', 'rate_left_hz', 'rate_right_hz', 'rate_frames_processed_hz',
        'dropped_total', 'dropped_last_s', 'latency_p50_ms', 'latency_p95_ms', 'queue_frames',
        'queue_frames_fill', 'queue_imu', 'queue_imu_fill', 'resets', 'resets_node',
    ):  # fmt: skip
        assert key in keys, keys
    values = [{kv.key: kv.value for kv in s.values} for s in statuses]
    during = [v for v in values if v['rate_imu_hz'] != 'n/a' and float(v['rate_imu_hz']) > 20]
    assert during, values  # the replay's 200 Hz IMU at 0.25x: about 50 Hz
    assert any(v['state'] == 'tracking' for v in values), [v['state'] for v in values]
    assert any(v['latency_p95_ms'] != 'n/a' for v in values), values
    # the first and last windows hold part of the replay: the fullest one is about 50 Hz
    assert 35 < max(float(v['rate_imu_hz']) for v in during) < 80, during
    # The static transforms: stamped with the node's clock at its start, not 0.
    assert static, 'no /tf_static'
    stamp = static[-1].transforms[0].header.stamp
    stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    assert started_ns - 1e9 < stamp_ns < time.time_ns()
