"""Faults through the node (issue 15): real ``adf-vio node`` and ``adf-vio replay`` processes,
real ROS 2 bags of a rendered synthetic flight, live DDS.

- the replay killed and restarted mid-bag (time jumps back): one reset, then tracking again;
- the camera silent for 3 s: ``imu_only`` on the status topic, then tracking again, while the
  IMU rate drops from 200 to 100 Hz;
- the node started after a best-effort publisher: it re-subscribes best effort and tracks.

The bags are small (376x240 images at 10 Hz, 2 s and 6.6 s) so that the tests stay short.
"""

from __future__ import annotations

import dataclasses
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
from test_ros_node_streams import NodeProcess, Peer, _wait

from adf_vio.io.bag import BagWriter
from adf_vio.io.calibration import default_calibration
from adf_vio.io.types import ImuSample, StereoFrame, Trajectory
from adf_vio.ros import convert

pytestmark = pytest.mark.ros
PY = [sys.executable, '-m', 'adf_vio.cli']
GAP_S = (2.0, 5.0)  # the camera is silent in this window of bag B [s]
RATE_CHANGE_S = 3.5  # bag B's IMU goes from 200 to 100 Hz here [s]
JUMP_REASON = 'time jumped back (bag loop?)'


@dataclasses.dataclass
class Flight:
    """A rendered 6.6 s synthetic flight: IMU, the frames outside the camera gap, ground truth."""

    calibration: Any
    imu: list[ImuSample]
    frames: dict[int, StereoFrame]
    groundtruth: Trajectory
    t0: int

    def seconds(self, stamp_ns: int) -> float:
        return (stamp_ns - self.t0) * 1e-9


def _write_bag(
    path: Path, flight: Flight, imu: list[ImuSample], frames: list[StereoFrame]
) -> Path:
    items: list[tuple[int, int, Any]] = [(s.stamp_ns, 0, s) for s in imu]
    items += [(f.stamp_ns, 1, f) for f in frames]
    with BagWriter(path, calibration=flight.calibration) as w:
        for _, kind, item in sorted(items, key=lambda x: (x[0], x[1])):
            if kind:
                w.write_stereo(item)
            else:
                w.write_imu(item)
    return path


@pytest.fixture(scope='module')
def flight() -> Flight:
    from adf_vio.sim.sequence import make_sequence

    full = default_calibration()

    def half(cam: Any) -> Any:  # a quarter of the pixels to render and track
        k = np.asarray(cam.intrinsics) / 2
        return dataclasses.replace(cam, width=cam.width // 2, height=cam.height // 2,
                                   intrinsics=k, rate_hz=10.0)  # fmt: skip

    calib = dataclasses.replace(full, cam0=half(full.cam0), cam1=half(full.cam1))
    seq = make_sequence(duration=6.6, seed=3, calibration=calib)
    t0 = int(seq.frame_stamps_ns[0])
    frames = {}
    for j, stamp in enumerate(seq.frame_stamps_ns):
        t = (int(stamp) - t0) * 1e-9
        if not GAP_S[0] <= t < GAP_S[1]:
            frames[j] = seq.render_frame(j)
    return Flight(calib, list(seq.imu_samples()), frames, seq.groundtruth(), t0)


@pytest.fixture(scope='module')
def bag_a(flight: Flight, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 2 s (up to the camera gap): 200 Hz IMU, 10 Hz stereo."""
    end = flight.t0 + int(GAP_S[0] * 1e9)
    imu = [s for s in flight.imu if s.stamp_ns < end]
    frames = [f for f in flight.frames.values() if f.stamp_ns < end]
    return _write_bag(tmp_path_factory.mktemp('faults') / 'bag_a', flight, imu, frames)


@pytest.fixture(scope='module')
def bag_b(flight: Flight, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """All 6.6 s, no frame in GAP_S, the IMU at 100 Hz (every other sample) from RATE_CHANGE_S."""
    imu = [
        s
        for k, s in enumerate(flight.imu)
        if flight.seconds(s.stamp_ns) < RATE_CHANGE_S or k % 2 == 0
    ]
    frames = list(flight.frames.values())
    return _write_bag(tmp_path_factory.mktemp('faults') / 'bag_b', flight, imu, frames)


@pytest.fixture
def listener(ros_domain: int) -> Iterator[Peer]:
    p = Peer(publishers=False)
    yield p
    p.close()


def _replay(bag: Path, log: Path, *args: str) -> subprocess.Popen[bytes]:
    with log.open('ab') as f:
        return subprocess.Popen(
            [*PY, 'replay', str(bag), '--rate', '1', *args], stdout=f, stderr=f
        )


def _finish(proc: subprocess.Popen[bytes], timeout_s: float = 90.0) -> int:
    try:
        return proc.wait(timeout=timeout_s)
    finally:
        proc.kill()


def _stop(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGINT)
    _finish(proc, 20.0)


def _stamped(peer: Peer) -> list[dict[str, Any]]:
    """The status messages of frames and of IMU-only propagation (not the stream events)."""
    return [s for s in list(peer.status) if s.get('stamp_ns') is not None]


def _newest(peer: Peer) -> int:
    return max((s['stamp_ns'] for s in _stamped(peer)), default=0)


def _odometry(peer: Peer) -> tuple[list[int], np.ndarray]:
    stamps, positions = [], []
    for msg in list(peer.odom):
        assert convert.odometry_is_finite(msg)
        s, p, _ = convert.odometry_to_arrays(msg)
        stamps.append(int(s))
        positions.append(p)
    return stamps, np.array(positions)


def _strictly_increasing_runs(stamps: list[int]) -> list[list[int]]:
    """Split at every step back in time."""
    runs: list[list[int]] = [[]]
    for s in stamps:
        if runs[-1] and s <= runs[-1][-1]:
            runs.append([])
        runs[-1].append(s)
    return runs


def test_a_replay_killed_and_restarted_mid_bag_resets_once_then_tracks_again(
    flight: Flight, bag_a: Path, listener: Peer, tmp_path: Path
) -> None:
    node = NodeProcess(tmp_path / 'node.log', calibration=bag_a / 'calibration.yaml')
    replay_log = tmp_path / 'replay.log'
    try:
        assert node.wait_for('waiting for /imu0'), node.text()
        listener.wait_matched()
        first = _replay(bag_a, replay_log, '--wait', '30')
        tracking_late = lambda: any(  # noqa: E731
            s['state'] == 'tracking' and flight.seconds(s['stamp_ns']) >= 0.8
            for s in _stamped(listener)
        )
        assert _wait(tracking_late, timeout_s=60.0), node.text()
        first.kill()  # a crash mid-bag, no goodbye
        first.wait(timeout=10)
        killed_at = max(s['stamp_ns'] for s in _stamped(listener))
        assert flight.seconds(killed_at) < 1.9, 'the first replay ran to the end'
        second = _replay(bag_a, replay_log, '--wait', '30')
        assert _finish(second) == 0, replay_log.read_text()
        assert _wait(lambda: _newest(listener) >= flight.t0 + 1_800_000_000)
        time.sleep(0.5)
    finally:
        node.stop()
    text = node.text()
    assert 'Traceback' not in text
    status = _stamped(listener)
    assert text.count(f'resetting the estimator: {JUMP_REASON}') == 1, text
    before = [s for s in status if s['resets'] == 0]
    after = [s for s in status if s['resets'] == 1]
    assert len(before) + len(after) == len(status)  # one reset, no other
    assert after[0]['reset_reason'] == JUMP_REASON
    assert 'tracking' in [s['state'] for s in before]
    tail = [(s['state'], flight.seconds(s['stamp_ns']), s.get('since_frame_s')) for s in after]
    assert [s['state'] for s in after][-5:] == ['tracking'] * 5, tail[-8:]
    # The second pass starts from the bag's beginning and runs to its end.
    assert flight.seconds(after[0]['stamp_ns']) < 0.5
    assert flight.seconds(after[-1]['stamp_ns']) > 1.8
    stamps, _ = _odometry(listener)
    runs = _strictly_increasing_runs(stamps)
    assert len(runs) == 2, [(flight.seconds(r[0]), flight.seconds(r[-1])) for r in runs]


def test_a_camera_silent_for_3_s_propagates_on_imu_then_tracks_while_the_imu_halves_its_rate(
    flight: Flight, bag_b: Path, listener: Peer, tmp_path: Path
) -> None:
    from adf_vio.eval.metrics import ate

    node = NodeProcess(tmp_path / 'node.log', calibration=bag_b / 'calibration.yaml')
    replay_log = tmp_path / 'replay.log'
    try:
        assert node.wait_for('waiting for /imu0'), node.text()
        listener.wait_matched()
        assert _finish(_replay(bag_b, replay_log, '--wait', '30')) == 0, replay_log.read_text()
        assert _wait(lambda: _newest(listener) >= flight.t0 + 6_400_000_000)
        time.sleep(0.5)
    finally:
        node.stop()
    text = node.text()
    assert 'Traceback' not in text
    status = _stamped(listener)
    states = [s['state'] for s in status]
    imu_only = [s for s in status if s['state'] == 'imu_only']
    # tracking, then IMU only through the gap (from camera_timeout_s = 1 s on), then tracking
    assert imu_only, states
    first, last = status.index(imu_only[0]), status.index(imu_only[-1])
    assert 'tracking' in states[:first]
    assert states[first : last + 1] == ['imu_only'] * len(imu_only)
    assert states[last + 1 :][-10:] == ['tracking'] * 10, states
    # the last frame before the gap is at 1.9 s: 'imu_only' from 2.9 s to the gap's end
    assert GAP_S[0] + 0.85 < flight.seconds(imu_only[0]['stamp_ns']) < GAP_S[0] + 1.3
    assert flight.seconds(imu_only[-1]['stamp_ns']) < GAP_S[1]
    assert len(imu_only) >= 8  # every 0.2 s of the last 2 s of the gap
    assert 1.0 <= imu_only[0]['since_frame_s'] < imu_only[-1]['since_frame_s'] <= 3.1
    assert all(s['resets'] == 0 for s in status)
    assert text.count('of stream time: propagating on IMU only') == 1
    # Every IMU sample through, at both rates, and the trajectory stays accurate.
    n_imu = sum(1 for k, s in enumerate(flight.imu)
                if flight.seconds(s.stamp_ns) < RATE_CHANGE_S or k % 2 == 0)  # fmt: skip
    summary = re.search(r'summary: counts (\{.*?\}), drops (\{.*?\})', text)
    assert summary is not None, text
    counts, drops = json.loads(summary.group(1)), json.loads(summary.group(2))
    assert counts['imu_in'] == counts['imu_processed'] == n_imu
    assert not [k for k, v in drops.items() if k.startswith('imu') and v], drops
    stamps, positions = _odometry(listener)
    assert stamps == sorted(set(stamps))
    assert any(flight.seconds(s) > GAP_S[1] + 1.2 for s in stamps)
    n = len(stamps)
    est = Trajectory(np.array(stamps), positions, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
    assert ate(flight.groundtruth, est).stats.rmse < 0.15


def test_a_node_started_after_a_best_effort_publisher_switches_and_tracks(
    flight: Flight, bag_a: Path, listener: Peer, tmp_path: Path
) -> None:
    replay_log = tmp_path / 'replay.log'
    replay = _replay(bag_a, replay_log, '--best-effort', '--loop', '--wait', '0')
    node = None
    try:
        time.sleep(1.0)  # the camera driver is already publishing into the void
        node = NodeProcess(tmp_path / 'node.log', calibration=bag_a / 'calibration.yaml')
        for topic in ('/imu0', '/cam0/image_raw', '/cam1/image_raw'):
            assert node.wait_for(f'{topic}: a best-effort publisher appeared', 40), node.text()
        assert _wait(lambda: 'tracking' in [s['state'] for s in _stamped(listener)], 60.0)
    finally:
        _stop(replay)
        if node is not None:
            node.stop()
    text = node.text()
    assert 'Traceback' not in text
    assert 're-subscribing best effort' in text
    _odometry(listener)  # all finite


def test_the_soak_benchmark_on_a_looped_bag_keeps_memory_flat_and_resets_once_per_loop(
    bag_a: Path, ros_domain: int, tmp_path: Path
) -> None:
    # A short soak (the 10 min one is a benchmark, see docs/RELIABILITY.md): 2 s bag, ~4 loops.
    res = subprocess.run(
        [
            *(sys.executable, '-m', 'adf_vio.ros.tools.soak', str(bag_a), '--minutes', '0.15'),
            *('--sample-s', '1', '--warmup-s', '3', '--allow-drops', '--log-dir', str(tmp_path)),
        ],
        capture_output=True, text=True, timeout=180, check=False,
    )  # fmt: skip
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert 'PASS  memory flat' in out
    assert 'PASS  odometry strictly increasing between loop restarts' in out
    m = re.search(
        r'(\d+) loop restarts, (\d+) resets "time jumped back \(bag loop\?\)", 0 other', out
    )
    assert m is not None, out
    assert int(m.group(1)) == int(m.group(2)) >= 2, out
    assert len(re.findall(r'node RSS +[\d.]+ MB', out)) >= 9
