"""Benchmark: does vio_node keep up with a bag replayed at real time? Drops and latency.

::

    python -m adf_vio.ros.tools.bench_latency BAG [--rate 1.0] [--calibration PATH] \\
        [-p name:=value]

Starts ``vio_node`` as its own process, replays BAG from this process (the same
:class:`~adf_vio.ros.tools.replay.Replayer` as ``bag_replay``, reliable QoS, not lockstep) and
listens to ``/vio/odometry`` and ``/vio/status``. The latency of a frame is the wall time from
the publication of its second image (when, at ``--rate 1.0``, the image stamp "happens") to
the arrival of its Odometry here. Prints frames published / processed / dropped (the node's
own counters) and latency percentiles; with ``-p publish_imu_odometry:=true`` also the latency
from each IMU message to its IMU-rate Odometry (``/vio/odometry_imu``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


def _percentiles(values: list[float]) -> str:
    if not values:
        return 'n/a'
    v = np.asarray(values)
    p50, p95, p99 = np.percentile(v, [50, 95, 99])
    return f'p50 {p50:.1f}  p95 {p95:.1f}  p99 {p99:.1f}  max {v.max():.1f} ms (n={len(v)})'


def _node_failed(node_proc: subprocess.Popen[bytes], log_path: Path, when: str) -> int:
    """Say in one line that the node ended (or never came up) ``when``, with its last error
    line and its log; returns 2."""
    code = node_proc.poll()
    lines = [ln.strip() for ln in log_path.read_text(errors='replace').splitlines() if ln.strip()]
    errors = [ln for ln in lines if 'ERROR' in ln or 'Error' in ln]
    last = (errors or lines or ['(no output)'])[-1]
    state = 'did not start' if code is None else f'exited with code {code}'
    print(f'bench_latency: vio_node {state} {when}: {last} (log: {log_path})', file=sys.stderr)
    return 2


@dataclass
class _Observed:
    """What the listener saw: publish and receive times by stamp [s], the status messages."""

    published: dict[int, float] = field(default_factory=dict)
    received: dict[int, float] = field(default_factory=dict)
    imu_published: dict[int, float] = field(default_factory=dict)
    imu_received: dict[int, float] = field(default_factory=dict)
    statuses: list[dict[str, Any]] = field(default_factory=list)


def _node_command(args: argparse.Namespace) -> list[str]:
    """The command line of the node process, with the calibration and the -p parameters."""
    calib = args.calibration
    if calib is None and (args.bag / 'calibration.yaml').is_file():
        calib = str(args.bag / 'calibration.yaml')
    # through the entry point of `ros2 run adf_vio vio_node`, which sets up the process as a
    # user's node runs (adf_vio.ros.entry)
    entry = 'import sys; from adf_vio.ros.entry import vio_node; sys.exit(vio_node())'
    node_cmd = [sys.executable, '-c', entry, '--ros-args']
    if calib:
        node_cmd += ['-p', f'calibration:={calib}']
    for p in args.params:
        node_cmd += ['-p', p]
    return node_cmd


def _frame_latencies(
    published: dict[int, float], received: dict[int, float], statuses: list[dict[str, Any]]
) -> list[float]:
    """Image publish -> Odometry received per frame [ms]. With the time offset estimated an
    Odometry is stamped at the IMU clock's time of its frame (``stamp + td``), so the k-th one
    belongs to the k-th frame whose status says ``published``; else (or when some status was
    not seen) by equal stamps."""
    frames = sorted(int(s['stamp_ns']) for s in statuses if s.get('published'))
    odometry = sorted(received)
    if len(frames) == len(odometry) and frames != odometry:
        return [
            (received[o] - published[f]) * 1e3
            for f, o in zip(frames, odometry, strict=True)
            if f in published
        ]
    return [(received[s] - t) * 1e3 for s, t in published.items() if s in received]


def _report(
    args: argparse.Namespace,
    obs: _Observed,
    *,
    counts: dict[str, Any],
    replay_s: float,
    node_summary: tuple[dict[str, Any], dict[str, Any], dict[str, Any]],
    log_path: Path,
) -> int:
    """Print the drops and latencies; 0 when none was dropped and p95 is within the limit."""
    node_counts, drops, node_cpu = node_summary
    published, received = obs.published, obs.received
    imu_published, imu_received = obs.imu_published, obs.imu_received
    statuses = obs.statuses
    statuses = [s for s in statuses if 'event' not in s]  # frames only
    lat = _frame_latencies(published, received, statuses)
    # per-frame statuses only (IMU-only and stream events carry no processing time)
    frames = [s for s in statuses if s.get('process_ms') is not None]
    process = [float(s['process_ms']) for s in frames]
    cpu = [float(s['process_cpu_ms']) for s in frames if s.get('process_cpu_ms') is not None]
    waits = [
        float(s['queue_ms']) - float(s['process_ms'])
        for s in frames
        if s.get('queue_ms') is not None
    ]
    n_frames = int(counts['frames'])
    dropped = int(sum(drops.values())) if drops else 0
    print(
        f'bag {args.bag}: {n_frames} stereo frames, {counts["messages"]} messages, '
        f'replayed in {replay_s:.2f} s at rate {args.rate:g}'
    )
    print(
        f'node: frames in {node_counts.get("frames_in")}, processed '
        f'{node_counts.get("frames_processed")}, imu in {node_counts.get("imu_in")}, '
        f'processed {node_counts.get("imu_processed")}; drops {json.dumps(drops)}'
    )
    print(
        f'odometry received for {len(lat)} of {n_frames} frames '
        f'({n_frames - len(lat)} without output: start-up before initialisation or dropped)'
    )
    print(f'latency image publish -> Odometry received: {_percentiles(lat)}')
    if imu_received:
        imu_lat = [
            (imu_received[s] - t) * 1e3 for s, t in imu_published.items() if s in imu_received
        ]
        print(
            f'latency IMU publish -> IMU-rate Odometry received: {_percentiles(imu_lat)} '
            f'({len(imu_lat)} of {len(imu_published)} samples)'
        )
    print(f'node processing per frame, wall (status process_ms): {_percentiles(process)}')
    print(f'node processing per frame, CPU of its worker thread: {_percentiles(cpu)}')
    print(f'node queueing per frame (stereo pair complete -> processing): {_percentiles(waits)}')
    if node_cpu:
        rest = node_cpu['process_s'] - node_cpu['worker_s']
        print(
            f'node CPU: {node_cpu["process_s"]:.1f} s in {node_cpu["wall_s"]:.1f} s of wall time '
            f'(estimator worker thread {node_cpu["worker_s"]:.1f} s, callbacks, start-up and '
            f'DDS {rest:.1f} s)'
        )
    load = os.getloadavg()
    print(
        f'machine: {os.cpu_count()} CPUs, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}'
    )
    print(f'node log: {log_path}')
    ok = dropped == 0 and bool(lat) and float(np.percentile(lat, 95)) <= args.p95_limit_ms
    print('PASS' if ok else 'FAIL', f'(no drops and p95 <= {args.p95_limit_ms:g} ms)')
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0, 1 when frames were dropped or latency p95 > 50 ms, or 2
    when the node did not start or ended during the replay."""
    parser = argparse.ArgumentParser(prog='python -m adf_vio.ros.tools.bench_latency')
    parser.add_argument('bag', type=Path)
    parser.add_argument('--rate', type=float, default=1.0)
    parser.add_argument('--calibration', default=None, help='default: <bag>/calibration.yaml')
    parser.add_argument('-p', dest='params', action='append', default=[], help='node parameter')
    parser.add_argument('--p95-limit-ms', type=float, default=50.0)
    args = parser.parse_args(argv)

    import rclpy
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    from adf_vio.ros.convert import stamp_to_ns
    from adf_vio.ros.qos import ensure_dds_profile, sensor_qos
    from adf_vio.ros.spin import Spinner
    from adf_vio.ros.tools.replay import Replayer, ReplayOptions

    ensure_dds_profile()
    node_cmd = _node_command(args)
    log_path = Path(os.environ.get('TMPDIR', '/tmp')) / f'adf_vio_bench_node_{os.getpid()}.log'
    log_file = log_path.open('wb')
    node_proc = subprocess.Popen(node_cmd, stdout=log_file, stderr=log_file)

    rclpy.init()
    listener = rclpy.create_node('bench_listener')
    obs = _Observed()
    published, received = obs.published, obs.received
    imu_published, imu_received, statuses = obs.imu_published, obs.imu_received, obs.statuses

    def on_odom(msg: Any) -> None:
        received.setdefault(stamp_to_ns(msg.header.stamp), time.time())

    def on_imu_odom(msg: Any) -> None:
        imu_received.setdefault(stamp_to_ns(msg.header.stamp), time.time())

    listener.create_subscription(Odometry, '/vio/odometry', on_odom, sensor_qos(True, 1000))
    # only with -p publish_imu_odometry:=true
    listener.create_subscription(
        Odometry, '/vio/odometry_imu', on_imu_odom, sensor_qos(True, 1000)
    )
    listener.create_subscription(
        String, '/vio/status', lambda m: statuses.append(json.loads(m.data)), 1000
    )
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(listener)
    spinner = Spinner(executor)

    replay_node = rclpy.create_node('bench_replay')
    options = ReplayOptions(bag=args.bag, rate=args.rate, wait_s=30.0)
    replayer = Replayer(
        replay_node, options, on_frame=published.__setitem__, on_imu=imu_published.__setitem__
    )
    try:
        deadline = time.monotonic() + 30
        while listener.count_publishers('/vio/odometry') == 0 and time.monotonic() < deadline:
            if node_proc.poll() is not None:
                break  # the node is gone: no point in waiting, nor in replaying
            time.sleep(0.05)
        if node_proc.poll() is not None or listener.count_publishers('/vio/odometry') == 0:
            return _node_failed(node_proc, log_path, 'before it published /vio/odometry')
        replayer.wait_for_subscribers()
        time.sleep(0.5)
        t0 = time.monotonic()
        counts = replayer.run()
        replay_s = time.monotonic() - t0
        time.sleep(2.0)
    finally:
        replayer.close()
        node_proc.send_signal(signal.SIGINT)
        try:
            node_proc.wait(timeout=20)
        finally:
            node_proc.kill()
            log_file.close()
        spinner.stop()
        rclpy.try_shutdown()

    text = log_path.read_text(errors='replace')
    summary = re.search(r'summary: counts (\{.*?\}), drops (\{.*?\})(?:, cpu (\{.*?\}))?', text)
    if summary is None and node_proc.returncode not in (0, -signal.SIGINT):
        return _node_failed(node_proc, log_path, 'during the replay')
    node_counts, drops, node_cpu = (
        ({}, {}, {}) if summary is None else (json.loads(g) if g else {} for g in summary.groups())
    )
    return _report(
        args,
        obs,
        counts=counts,
        replay_s=replay_s,
        node_summary=(node_counts, drops, node_cpu),
        log_path=log_path,
    )


if __name__ == '__main__':
    sys.exit(main())
