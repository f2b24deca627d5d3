"""Issue 8, slow consumers: the node's reorder buffer stays bounded and loses nothing silently.

The node's callbacks push into :class:`adf_vio.ros.pairing.Sequencer` and its worker thread
pops; here a simulated clock replaces the threads (no DDS), so a consumer of any speed is
reproducible: 200 Hz IMU and 20 Hz frames arrive in real time, the consumer pops IMU samples
instantly and spends ``frame_cost_s`` on every frame.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from adf_vio.io.types import ImuSample, StereoFrame
from adf_vio.ros.pairing import Sequencer

MS = 1_000_000
IMG = np.zeros((2, 2), np.uint8)


class Clock:
    """A settable monotonic clock [s]."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def slow_consumer(
    seconds: float,
    frame_cost_s: float | Callable[[float], float],
    max_frames: int = 10,
    max_imu: int = 4000,
) -> dict[str, int]:
    """Stream ``seconds`` of data into a Sequencer drained by a consumer of that speed.

    ``frame_cost_s`` may be a function of the clock [s] (a stretch of expensive frames).
    """
    cost = frame_cost_s if callable(frame_cost_s) else (lambda _t: float(frame_cost_s))
    clock = Clock()
    seq = Sequencer(clock=clock, max_frames=max_frames, max_imu=max_imu)
    busy_until = 0.0
    imu_in = frames_in = imu_out = frames_out = 0
    max_pending_imu = max_pending_frames = 0
    for k in range(round(seconds * 200)):
        clock.t = k * 0.005
        seq.push_imu(ImuSample(k * 5 * MS, np.zeros(3), np.zeros(3)))
        imu_in += 1
        if k % 10 == 0:
            seq.push_frame(StereoFrame(k * 5 * MS, IMG, IMG))
            frames_in += 1
        pi, pf = seq.pending
        max_pending_imu, max_pending_frames = max(max_pending_imu, pi), max(max_pending_frames, pf)
        while clock.t >= busy_until and (item := seq.pop()) is not None:
            if isinstance(item, ImuSample):
                imu_out += 1
            else:
                frames_out += 1
                busy_until = clock.t + cost(clock.t)
    clock.t += 10.0
    for item in seq.flush():
        imu_out += isinstance(item, ImuSample)
        frames_out += isinstance(item, StereoFrame)
    return {
        'imu_in': imu_in,
        'frames_in': frames_in,
        'imu_out': imu_out,
        'frames_out': frames_out,
        'max_pending_imu': max_pending_imu,
        'max_pending_frames': max_pending_frames,
        'imu_dropped': sum(v for k, v in seq.counts.items() if k.startswith('imu_')),
        'frame_overflow': seq.counts['frame_overflow'],
        'frame_late': seq.counts['frame_late'],
        'frames_dropped': sum(
            v for k, v in seq.counts.items() if k.startswith('frame_') and k != 'frame_timeout'
        ),
    }


@pytest.mark.parametrize('frame_cost_s', [0.02, 0.12, 0.5])
def test_a_consumer_slower_than_the_camera_keeps_the_queues_bounded_and_counts_the_drops(
    frame_cost_s: float,
) -> None:
    r = slow_consumer(60.0, frame_cost_s)
    assert r['max_pending_frames'] <= 10
    assert r['max_pending_imu'] <= 4000
    assert r['imu_in'] == r['imu_out'] + r['imu_dropped']
    assert r['frames_in'] == r['frames_out'] + r['frames_dropped']
    assert r['imu_dropped'] == 0
    if frame_cost_s < 0.05:  # faster than 20 Hz: nothing dropped
        assert r['frames_out'] == r['frames_in']
    else:  # slower: frames go, counted, and the processed rate matches the consumer
        assert r['frame_overflow'] + r['frame_late'] > 0
        assert r['frames_out'] == pytest.approx(60.0 / frame_cost_s, rel=0.2)


def test_a_stalled_consumer_does_not_let_the_imu_queue_grow_without_bound() -> None:
    r = slow_consumer(30.0, frame_cost_s=3600.0, max_imu=1000)
    assert r['max_pending_frames'] <= 10
    assert r['max_pending_imu'] <= 1001


def test_the_node_default_queue_absorbs_a_stretch_of_slow_frames_that_ten_would_drop() -> None:
    """Measured on V2_01 at real time (bench_latency): for ~4 s the frames cost 50-80 ms wall
    (the machine busier) against 25 ms otherwise; with 10 pending frames the node dropped 19,
    with the default 30 none. The same pattern through the Sequencer alone:"""
    from adf_vio.ros.parameters import PARAMETERS

    def cost(t: float) -> float:
        return 0.065 if 10.0 <= t < 14.0 else 0.025

    default = int(PARAMETERS['max_pending_frames'])  # type: ignore[call-overload]
    assert slow_consumer(30.0, cost, max_frames=10)['frame_overflow'] > 0
    r = slow_consumer(30.0, cost, max_frames=default)
    assert r['frames_dropped'] == 0
    assert r['frames_out'] == r['frames_in']
    assert r['max_pending_frames'] <= default
