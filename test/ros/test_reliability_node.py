"""Issue 8, the node: a reset the estimator decides itself appears on the status topic.

A real ``adf-vio node`` process gets 3.5 s of live IMU and black stereo frames (nothing to
track): the status topic first says 'lost', then, after ``health.max_lost_s`` (2 s), 'reset'
with the reason and the reset count; no odometry message is ever non-finite.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from test_ros_node_streams import MS, T0, H, NodeProcess, Peer, W, _wait

from adf_vio.ros import convert

pytestmark = pytest.mark.ros


@pytest.fixture
def peer(ros_domain: int) -> Iterator[Peer]:
    p = Peer()
    yield p
    p.close()


def test_black_frames_for_longer_than_max_lost_s_reset_and_the_status_topic_says_why(
    peer: Peer, tmp_path: Path
) -> None:
    node = NodeProcess(tmp_path / 'node.log', max_pending_frames=1000)
    black = np.zeros((H, W), np.uint8)
    rng = np.random.default_rng(2)
    n_frames = 70
    try:
        peer.wait_matched()
        for k in range(n_frames * 10):
            stamp = T0 + k * 5 * MS
            peer.send_imu(stamp, rng.normal(0.0, 0.002, 3))
            if k % 10 == 0:
                peer.send_stereo(stamp, black)
            time.sleep(0.003)
        peer.send_imu(T0 + n_frames * 50 * MS)
        assert _wait(lambda: len(peer.status) >= n_frames - 20, timeout_s=60.0), node.text()
        time.sleep(0.5)
    finally:
        code = node.stop()
    text = node.text()
    assert code == 0, text
    assert 'Traceback' not in text
    states = [s['state'] for s in peer.status]
    assert 'lost' in states, states
    first_reset = next(s for s in peer.status if s['state'] == 'reset')
    assert first_reset['resets'] >= 1
    assert first_reset['reset_reason'] == 'fewer than 8 tracks for 2.0 s'
    lost_at = next(s['stamp_ns'] for s in peer.status if s['state'] == 'lost')
    assert (first_reset['stamp_ns'] - lost_at) * 1e-9 == pytest.approx(2.05, abs=0.11)
    assert 'estimator reset #1: fewer than 8 tracks' in text
    for msg in peer.odom:
        assert convert.odometry_is_finite(msg)
