"""Soak benchmark: vio_node for minutes on a bag replayed in a loop at real time (or faster).

``python -m adf_vio.ros.tools.soak BAG [--minutes 10] [--rate 1.0] [-p name:=value ...]``

Starts ``vio_node`` and ``bag_replay BAG --loop --rate RATE`` as their own processes and
listens to ``/vio/odometry`` and ``/vio/status`` from this one. Every ``--sample-s`` (10 s) it
reads the node's resident memory (``VmRSS`` of ``/proc/PID/status``) and prints a line. At the
end it stops both (SIGINT), reads the node's summary line and checks:

- memory flat: the largest RSS after ``--warmup-s`` (60 s) is at most ``--rss-limit``
  (+10 %) above the RSS at ``--warmup-s``;
- drops: the node's dropped messages (its own counters, including DDS losses), expected 0 at
  real time on an idle machine; reported, not checked, with ``--allow-drops``. The IMU
  samples of a finished pass that are still pending when the next pass begins (its tail
  after the last frame) are discarded by design at each restart: reported apart;
- Odometry stamps strictly increasing between loop restarts: a step back in time (or a
  repeated stamp) only where the status topic shows a loop restart;
- each loop restart reset on the status topic: a reset with the reason
  ``time jumped back (bag loop?)`` per restart, and no reset for any other reason.

Exit code 0 when every check passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

JUMP_REASON = 'time jumped back (bag loop?)'


def rss_mb(pid: int) -> float | None:
    """Resident memory of a process [MB] (``VmRSS``), or None when it is gone."""
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return None
    m = re.search(r'^VmRSS:\s+(\d+)\s+kB', text, re.MULTILINE)
    return None if m is None else int(m.group(1)) / 1024.0


@dataclass
class Observed:
    """What the listener saw (only what the checks need, so that it stays small itself)."""

    odom_stamps: list[int] = field(default_factory=list)
    status_stamps: list[int] = field(default_factory=list)
    resets: list[tuple[int, int, str]] = field(default_factory=list)  # (stamp, count, reason)
    #: The reset count of the first status seen: resets from before the listener matched the
    #: node (discovery can take seconds, longer than one pass of a short bag), not checked.
    resets_before_first: int = 0
    states: dict[str, int] = field(default_factory=dict)
    last: dict[str, Any] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_odometry(self, msg: Any) -> None:
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        with self.lock:
            self.odom_stamps.append(stamp)

    def on_status(self, msg: Any) -> None:
        s = json.loads(msg.data)
        if s.get('stamp_ns') is None:  # a stream stopped / resumed event
            return
        with self.lock:
            self.status_stamps.append(int(s['stamp_ns']))
            self.states[s['state']] = self.states.get(s['state'], 0) + 1
            count = int(s.get('resets', 0))
            if not self.last:  # resets before the listener matched can't be attributed
                self.resets_before_first = count
            previous = self.resets[-1][1] if self.resets else self.resets_before_first
            for k in range(previous + 1, count + 1):  # each reset since the last status
                self.resets.append((int(s['stamp_ns']), k, str(s.get('reset_reason', ''))))
            self.last = s


def backward_steps(stamps: list[int], strict: bool = True) -> list[int]:
    """Indices ``i`` with ``stamps[i] <= stamps[i - 1]`` (``<`` when not ``strict``).

    Odometry stamps must increase strictly; status stamps may repeat (an ``imu_only`` status
    at an IMU stamp, then the frame of the same stamp), only a step back is a loop restart.
    """
    if strict:
        return [i for i in range(1, len(stamps)) if stamps[i] <= stamps[i - 1]]
    return [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]


@dataclass
class Report:
    """The soak's measurements and the result of each check."""

    lines: list[str] = field(default_factory=list)
    checks: dict[str, bool] = field(default_factory=dict)

    def line(self, text: str) -> None:
        self.lines.append(text)
        print(text, flush=True)

    def check(self, name: str, ok: bool, detail: str) -> None:
        self.checks[name] = ok
        self.line(f'{"PASS" if ok else "FAIL"}  {name}: {detail}')


def evaluate(
    obs: Observed,
    samples: list[tuple[float, float]],
    drops: dict[str, int],
    *,
    warmup_s: float,
    rss_limit: float,
    allow_drops: bool,
    report: Report,
) -> None:
    """Run the checks on what was observed (see the module docstring)."""
    after = [(t, m) for t, m in samples if t >= warmup_s]
    if after:
        base = after[0][1]
        peak_t, peak = max(after, key=lambda x: x[1])
        growth = peak / base - 1.0
        report.check(
            'memory flat',
            growth <= rss_limit,
            f'RSS {base:.1f} MB at {after[0][0]:.0f} s, max {peak:.1f} MB at {peak_t:.0f} s, '
            f'last {after[-1][1]:.1f} MB: {growth * 100:+.1f} % (limit +{rss_limit * 100:.0f} %)',
        )
    else:
        report.check('memory flat', False, f'no sample after the {warmup_s:g} s warm-up')
    # The IMU tail of a pass (after its last frame, or delivered after the next pass began)
    # is discarded at each loop restart by design: reported, not a drop.
    tail = int(drops.get('imu_cleared_time_jump', 0))
    lost = {k: v for k, v in drops.items() if v and k != 'imu_cleared_time_jump'}
    total = int(sum(lost.values()))
    note = ' (reported, not checked)' if allow_drops else ''
    report.check(
        'drops',
        allow_drops or total == 0,
        f'{total} dropped {json.dumps(lost)}{note}; {tail} IMU samples of a finished pass '
        'discarded at the loop restarts',
    )
    loops = backward_steps(obs.status_stamps, strict=False)
    odom_loops = backward_steps(obs.odom_stamps)
    report.check(
        'odometry strictly increasing between loop restarts',
        len(odom_loops) <= len(loops) and bool(obs.odom_stamps),
        f'{len(obs.odom_stamps)} Odometry messages, {len(odom_loops)} steps back in time, '
        f'{len(loops)} loop restarts on vio/status',
    )
    jump_resets = [r for r in obs.resets if r[2] == JUMP_REASON]
    other = [r for r in obs.resets if r[2] != JUMP_REASON]
    report.check(
        "each loop's reset on the status topic",
        len(jump_resets) == len(loops) and not other,
        f'{len(loops)} loop restarts, {len(jump_resets)} resets "{JUMP_REASON}", '
        f'{len(other)} other resets {[r[2] for r in other]}'
        + (
            f' ({obs.resets_before_first} before the first status seen, not counted)'
            if obs.resets_before_first
            else ''
        ),
    )


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='python -m adf_vio.ros.tools.soak', description=__doc__)
    parser.add_argument('bag', type=Path, help='ROS 2 bag folder (or ROS 1 .bag) to loop')
    parser.add_argument('--minutes', type=float, default=10.0, help='how long [min]')
    parser.add_argument('--rate', type=float, default=1.0, help='replay rate (1.0 real time)')
    parser.add_argument('--sample-s', type=float, default=10.0, help='RSS sampling period [s]')
    parser.add_argument('--warmup-s', type=float, default=60.0, help='memory baseline at [s]')
    parser.add_argument('--rss-limit', type=float, default=0.10, help='allowed RSS growth')
    parser.add_argument('--allow-drops', action='store_true', help='report drops, no check')
    parser.add_argument('--calibration', help='default: <bag>/calibration.yaml when present')
    parser.add_argument('-p', dest='params', action='append', default=[], help='node parameter')
    parser.add_argument('--log-dir', type=Path, help='node and replay logs (default: a temp dir)')
    return parser


def _commands(args: argparse.Namespace) -> tuple[list[str], list[str]]:
    """The node's and the looped replay's command lines."""
    calib = args.calibration
    if calib is None and (args.bag / 'calibration.yaml').is_file():
        calib = str(args.bag / 'calibration.yaml')
    py = [sys.executable, '-m', 'adf_vio.cli']
    node_cmd = [*py, 'node', '--ros-args']
    for p in ([f'calibration:={calib}'] if calib else []) + list(args.params):
        node_cmd += ['-p', p]
    replay_cmd = [*py, 'replay', str(args.bag), '--loop', '--rate', f'{args.rate:g}']
    replay_cmd += ['--wait', '60']
    return node_cmd, replay_cmd


def _sample(
    args: argparse.Namespace,
    pid: int,
    obs: Observed,
    samples: list[tuple[float, float]],
) -> bool:
    """Sample the node's RSS every ``--sample-s`` for ``--minutes``, printing a line each;
    False when the node exited."""
    t0 = time.monotonic()
    duration = args.minutes * 60.0
    next_sample = 0.0
    while True:
        now = time.monotonic() - t0
        if now >= next_sample:
            mem = rss_mb(pid)
            if mem is None:
                return False
            samples.append((now, mem))
            with obs.lock:
                last = dict(obs.last)
                n_odom, n_status = len(obs.odom_stamps), len(obs.status_stamps)
                n_loops = len(backward_steps(obs.status_stamps, strict=False))
            print(
                f'{now:6.0f} s  node RSS {mem:7.1f} MB  odometry {n_odom:6d}  '
                f'status {n_status:6d}  loop restarts {n_loops:3d}  '
                f'resets {last.get("resets", 0):3d}  dropped {last.get("dropped_total", 0):5d}'
                f'  state {last.get("state", "?")}',
                flush=True,
            )
            next_sample += args.sample_s
        if now >= duration:
            break
        time.sleep(min(0.5, max(0.01, next_sample - now)))
    return True


def main(argv: list[str] | None = None) -> int:
    """Run the soak; returns 0 when every check passes, 1 otherwise."""
    args = _parser().parse_args(argv)

    import rclpy
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    from adf_vio.ros.qos import ensure_dds_profile, sensor_qos
    from adf_vio.ros.spin import Spinner

    if not args.bag.exists():
        print(f'ERROR {args.bag}: no such bag', file=sys.stderr)
        return 1
    ensure_dds_profile()
    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix='adf_vio_soak_'))
    log_dir.mkdir(parents=True, exist_ok=True)
    node_cmd, replay_cmd = _commands(args)

    report = Report()
    load0 = os.getloadavg()
    report.line(
        f'soak: {args.bag} looped at rate {args.rate:g} for {args.minutes:g} min; '
        f'{os.cpu_count()} CPUs, load average {load0[0]:.1f} {load0[1]:.1f} {load0[2]:.1f}'
    )
    obs = Observed()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    listener = rclpy.create_node('soak_listener', context=ctx)
    listener.create_subscription(
        Odometry, '/vio/odometry', obs.on_odometry, sensor_qos(True, 1000)
    )
    listener.create_subscription(String, '/vio/status', obs.on_status, sensor_qos(True, 1000))
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(listener)
    spinner = Spinner(executor)

    node_log, replay_log = (log_dir / 'node.log').open('wb'), (log_dir / 'replay.log').open('wb')
    node = subprocess.Popen(node_cmd, stdout=node_log, stderr=node_log)
    replay = subprocess.Popen(replay_cmd, stdout=replay_log, stderr=replay_log)
    samples: list[tuple[float, float]] = []
    try:
        # The clock starts with the first status: the node is up and the replay matched.
        deadline = time.monotonic() + 120.0
        while not obs.status_stamps:
            if time.monotonic() > deadline or node.poll() is not None:
                report.line(f'ERROR no vio/status within 120 s; logs in {log_dir}')
                return 1
            time.sleep(0.1)
        if not _sample(args, node.pid, obs, samples):
            report.line(f'ERROR the node exited; logs in {log_dir}')
            return 1
    finally:
        replay.send_signal(signal.SIGINT)
        try:
            replay.wait(timeout=20)
        except subprocess.TimeoutExpired:
            replay.kill()
        time.sleep(1.0)  # the node drains its queues
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=30)
        except subprocess.TimeoutExpired:
            node.kill()
        node_log.close()
        replay_log.close()
        spinner.stop()
        listener.destroy_node()
        rclpy.try_shutdown(context=ctx)

    text = (log_dir / 'node.log').read_text(errors='replace')
    summary = re.search(r'summary: counts (\{.*?\}), drops (\{.*?\})', text)
    if summary is None:
        report.line(f'ERROR no summary line in the node log {log_dir / "node.log"}')
        return 1
    counts, drops = json.loads(summary.group(1)), json.loads(summary.group(2))
    load1 = os.getloadavg()
    report.line(
        f'node: frames in {counts.get("frames_in", 0)}, processed '
        f'{counts.get("frames_processed", 0)}; IMU in {counts.get("imu_in", 0)}, processed '
        f'{counts.get("imu_processed", 0)}; states {json.dumps(obs.states)}'
    )
    report.line(f'load average at the end {load1[0]:.1f} {load1[1]:.1f} {load1[2]:.1f}')
    evaluate(
        obs,
        samples,
        drops,
        warmup_s=args.warmup_s,
        rss_limit=args.rss_limit,
        allow_drops=args.allow_drops,
        report=report,
    )
    report.line(f'logs: {log_dir}')
    ok = all(report.checks.values())
    report.line('PASS' if ok else 'FAIL')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
