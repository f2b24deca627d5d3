"""vio_node's ``/diagnostics``: a ``diagnostic_msgs/DiagnosticArray`` once a second.

That is the convention ``rqt_robot_monitor``, the diagnostic aggregator and fleet tools read.
One ``DiagnosticStatus`` named ``<node>: odometry`` carries the tracking state, the input
rates, the drops by cause, the latency (arrival of a frame to its published odometry, p50 and
p95 over the last 100 frames), the queues' fill and the resets. Its level follows
:func:`assess` (the thresholds are the constants below; docs/ROS.md lists them):

* ERROR: an input stream stopped (no message for ``wait_warning_s`` after it had come), the
  tracking is ``lost``, or the estimator's thread ended.
* WARN: an input never came yet (also while waiting for ``/clock``), the state is not
  ``tracking`` (initialising, reset, imu_only, no output), messages were dropped in the last
  second, a queue is at least :data:`QUEUE_WARN` full, or the latency p95 is above
  :data:`LATENCY_WARN_MS`.
* OK otherwise.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

#: Latency p95 above which the status is WARN [ms] (two frame intervals at 20 Hz).
LATENCY_WARN_MS = 100.0
#: Fill of the frame or IMU queue (pending / max_pending_*) from which the status is WARN.
QUEUE_WARN = 0.5

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


def assess(snap: dict[str, Any]) -> tuple[int, str]:
    """The level and message of a snapshot (:meth:`Diagnostics.snapshot`)."""
    errors, warnings = [], []
    stopped = [t for t, s in snap['streams'].items() if s == 'stopped']
    waiting = [t for t, s in snap['streams'].items() if s == 'waiting']
    if not snap['worker_alive']:
        errors.append("the estimator's thread ended")
    if stopped:
        errors.append(f'stopped: {", ".join(stopped)}')
    if snap['state'] == 'lost':
        errors.append('tracking lost')
    if snap['waiting_for_clock']:
        warnings.append('waiting for /clock')
    if waiting:
        warnings.append(f'waiting for {", ".join(waiting)}')
    if snap['state'] not in ('tracking', 'lost'):
        warnings.append(f'state {snap["state"]}')
    if snap['dropped_last_s']:
        warnings.append(f'{snap["dropped_last_s"]} dropped in the last second')
    for name in ('frames', 'imu'):
        if snap[f'queue_{name}_fill'] >= QUEUE_WARN:
            warnings.append(f'{name} queue {snap[f"queue_{name}_fill"]:.0%} full')
    p95 = snap['latency_p95_ms']
    if p95 is not None and p95 > LATENCY_WARN_MS:
        warnings.append(f'latency p95 {p95:.0f} ms > {LATENCY_WARN_MS:.0f} ms')
    if errors:
        return ERROR, '; '.join(errors + warnings)
    if warnings:
        return WARN, '; '.join(warnings)
    return OK, 'tracking'


class Diagnostics:
    """Builds the node's DiagnosticArray; the rates are taken between two calls."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self._last: tuple[float, dict[str, int], int] | None = None

    def snapshot(self) -> dict[str, Any]:
        """The node's figures now (rates since the previous snapshot)."""
        node = self.node
        now = time.monotonic()
        with node.lock:
            counts = dict(node.counts)
            drops = {k: int(v) for k, v in node.drops.items() if v}
            pending_imu, pending_frames = node.pending()
            latency = list(node._latency_ms)
        dropped = sum(drops.values())
        rates: dict[str, float] = {}
        dropped_last_s = 0
        if self._last is not None:
            t, before, dropped_before = self._last
            dt = max(now - t, 1e-6)
            for key in ('imu_in', 'left_in', 'right_in', 'frames_processed'):
                rates[key] = (counts.get(key, 0) - before.get(key, 0)) / dt
            dropped_last_s = dropped - dropped_before
        self._last = (now, counts, dropped)
        p50, p95 = (
            (float(np.percentile(latency, 50)), float(np.percentile(latency, 95)))
            if latency
            else (None, None)
        )
        max_frames, max_imu = int(node.p['max_pending_frames']), int(node.p['max_pending_imu'])
        return {
            'state': node._last_state,
            'streams': node._streams(),
            'worker_alive': node.worker.is_alive(),
            'waiting_for_clock': not node._clock_seen,
            'rates': rates,
            'drops': drops,
            'dropped_total': dropped,
            'dropped_last_s': dropped_last_s,
            'latency_p50_ms': p50,
            'latency_p95_ms': p95,
            'queue_frames': pending_frames,
            'queue_frames_fill': pending_frames / max_frames,
            'queue_imu': pending_imu,
            'queue_imu_fill': pending_imu / max_imu,
            'resets': int(getattr(node.estimator, 'reset_count', 0)),
            'resets_node': int(counts.get('resets_node', 0)),
            'counts': counts,
        }

    def message(self) -> Any:
        """The DiagnosticArray of :meth:`snapshot`, stamped with the node's clock."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        snap = self.snapshot()
        level, text = assess(snap)
        values = {'state': snap['state']}
        names = {'imu_in': 'imu', 'left_in': 'left', 'right_in': 'right'}
        names['frames_processed'] = 'frames_processed'
        for key, name in names.items():
            rate = snap['rates'].get(key)
            values[f'rate_{name}_hz'] = 'n/a' if rate is None else f'{rate:.1f}'
        for topic, state in snap['streams'].items():
            values[f'stream {topic}'] = state
        values['dropped_total'] = str(snap['dropped_total'])
        values['dropped_last_s'] = str(snap['dropped_last_s'])
        for cause, n in sorted(snap['drops'].items()):
            values[f'drops.{cause}'] = str(n)
        for q in ('p50', 'p95'):
            ms = snap[f'latency_{q}_ms']
            values[f'latency_{q}_ms'] = 'n/a' if ms is None else f'{ms:.1f}'
        for name in ('frames', 'imu'):
            values[f'queue_{name}'] = str(snap[f'queue_{name}'])
            values[f'queue_{name}_fill'] = f'{snap[f"queue_{name}_fill"]:.2f}'
        values['resets'] = str(snap['resets'])
        values['resets_node'] = str(snap['resets_node'])
        values['waiting_for_clock'] = str(snap['waiting_for_clock']).lower()
        full = self.node.get_fully_qualified_name()
        status = DiagnosticStatus(
            level=bytes([level]),
            name=f'{full.lstrip("/")}: odometry',
            message=text,
            hardware_id=full,
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.get_clock().now().to_msg()
        return array
