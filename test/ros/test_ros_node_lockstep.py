"""Replay -> vio_node -> record with --lockstep: nothing lost, same trajectory as offline.

Real processes over DDS (each test its own ROS_DOMAIN_ID): ``adf-vio node``, ``adf-vio
record`` and ``adf-vio replay --lockstep --rate 0`` on a short synthetic ROS 2 bag.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros
PY = [sys.executable, '-m', 'adf_vio.cli']


def _wait_for_text(path: Path, text: str, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors='replace'):
            return True
        time.sleep(0.1)
    return False


def _stop(proc: subprocess.Popen[bytes]) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=20)
    finally:
        proc.kill()


def offline_outputs(bag: Path, online: bool = False) -> list[tuple[int, np.ndarray]]:
    """(stamp, position) of every frame output of the offline run (``adf-vio run``'s path)."""
    from adf_vio.io import open_dataset
    from adf_vio.run.runner import run_dataset
    from adf_vio.vio.options import AdaptiveNoiseOptions, OnlineCalibrationOptions, Options

    if not online:  # the node's defaults
        opts = Options()
    else:
        opts = Options(
            online_calibration=OnlineCalibrationOptions(True, True),
            adaptive_noise=AdaptiveNoiseOptions(enabled=True),
        )
    traj = run_dataset(open_dataset(bag), opts, progress=False).trajectory
    return [(int(s), np.asarray(p)) for s, p in zip(traj.stamps_ns, traj.positions, strict=True)]


@pytest.mark.parametrize('online', [False, True], ids=['plain', 'online_calibration'])
def test_lockstep_replay_loses_nothing_and_matches_the_offline_run(
    sim_bag: Path, tmp_path: Path, ros_domain: int, online: bool
) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    node_log, rec_log = tmp_path / 'node.log', tmp_path / 'record.log'
    calib = sim_bag / 'calibration.yaml'
    with node_log.open('wb') as nl, rec_log.open('wb') as rl:
        flags = ['online_calibration.estimate_time_offset:=true',
                 'online_calibration.estimate_extrinsics:=true',
                 'adaptive_noise.enabled:=true'] if online else []  # fmt: skip
        params = [a for f in flags for a in ('-p', f)]
        node = subprocess.Popen(
            [*PY, 'node', '--ros-args', '-p', f'calibration:={calib}', *params],
            stdout=nl, stderr=nl,
        )  # fmt: skip
        out = tmp_path / 'out_bag'
        rec = subprocess.Popen(
            [*PY, 'record', '/vio/odometry', '/vio/status', '--out', str(out), '--wait', '30'],
            stdout=rl, stderr=rl,
        )  # fmt: skip
        try:
            assert _wait_for_text(rec_log, 'recording', 40), rec_log.read_text()
            replay = subprocess.run(
                [*PY, 'replay', str(sim_bag), '--rate', '0', '--lockstep', '--wait', '20'],
                capture_output=True, text=True, timeout=150, check=False,
            )  # fmt: skip
            assert replay.returncode == 0, replay.stderr
            time.sleep(1.0)
        finally:
            rec_code = _stop(rec)
            node_code = _stop(node)
    assert rec_code == 0, rec_log.read_text()
    assert node_code == 0, node_log.read_text()
    n_frames = 20
    assert f'lockstep: {n_frames} frames, {n_frames} acknowledged' in replay.stderr
    ts = get_typestore(Stores.ROS2_JAZZY)
    odom, status = [], []
    with AnyReader([out], default_typestore=ts) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/vio/odometry':
                p = msg.pose.pose.position
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                odom.append((stamp, np.array([p.x, p.y, p.z])))
            else:
                status.append(json.loads(msg.data))
    # One status per stereo frame, every IMU sample and frame processed, nothing dropped.
    assert len(status) == n_frames
    last = status[-1]
    assert last['counts']['frames_in'] == last['counts']['frames_processed'] == n_frames
    assert last['dropped_total'] == 0, last['drops']
    summary = re.search(r'summary: counts (\{.*?\}), drops (\{.*?\})', node_log.read_text())
    assert summary is not None, node_log.read_text()
    counts, drops = json.loads(summary.group(1)), json.loads(summary.group(2))
    assert counts['imu_in'] == counts['imu_processed'] == 200
    assert counts['frames_in'] == counts['frames_processed'] == n_frames
    assert drops == {}
    # One Odometry per frame the estimator output (all but the start-up frames), as offline.
    reference = offline_outputs(sim_bag, online)
    assert len(reference) >= n_frames - 3
    assert [s for s, _ in odom] == [s for s, _ in reference]
    err = max(float(np.max(np.abs(p - q))) for (_, p), (_, q) in zip(odom, reference, strict=True))
    assert err <= 1e-6
    assert all(s['published'] for s in status[-len(odom) :])
    if online:  # the estimates on vio/status and in the log (the first time: they moved)
        cal = last['online_calibration']
        assert {'time_offset_s', 'time_offset_std_s', 'T_BS_cam0'} <= set(cal)
        # the bag's second is at rest (the procedural flight starts still): td keeps its prior
        assert cal['time_offset_std_s'] == pytest.approx(0.02)
        assert cal['rotation_std_deg'] < 2.0  # the extrinsics are estimated
        assert 'online calibration: time offset' in node_log.read_text()
    else:  # the defaults: the time offset alone (the bag's second is at rest: its prior)
        cal = last['online_calibration']
        assert set(cal) == {'time_offset_s', 'time_offset_std_s'}
        assert cal['time_offset_std_s'] == pytest.approx(0.02)
    from adf_vio.vio.options import Options

    if online or Options().adaptive_noise.enabled:  # the learned IMU noise on vio/status
        noise = last['imu_noise']
        assert len(noise['gyro_density']) == len(noise['accel_density']) == 3
        assert all(0.0 < f <= 1.0 for f in noise['gyro_factor'] + noise['accel_factor'])
    else:
        assert 'imu_noise' not in last
