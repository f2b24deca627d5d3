"""Tracking ahead in a worker thread gives the serial loop's results, resets and bad frames too."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from adf_vio.io import open_dataset
from adf_vio.io.types import ImuSample, StereoFrame
from adf_vio.run.runner import RunResult, run_stream
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.options import OnlineCalibrationOptions, Options


def _items_with_a_bad_frame_and_an_imu_gap(path: Path) -> tuple[Any, list[Any]]:
    ds = open_dataset(path)
    items = list(ds.stream())
    frames = [i for i, it in enumerate(items) if isinstance(it, StereoFrame)]
    bad = frames[20]
    frame = items[bad]
    items[bad] = dataclasses.replace(frame, left=frame.left[:-8], right=frame.right[:-8])
    # no IMU for 0.6 s from frame 50 on: the next sample resets the filter
    t0 = items[frames[50]].stamp_ns
    items = [
        it
        for it in items
        if not (isinstance(it, ImuSample) and t0 < it.stamp_ns < t0 + 600_000_000)
    ]
    return ds, items


def options(td: float | None) -> Options:
    """The defaults, with the time offset not estimated (None) or estimated from the prior
    ``td`` [s] (then the frames go to the filter in the IMU clock's order, after the tracking
    worker: adf_vio.run.order)."""
    oc = OnlineCalibrationOptions(estimate_time_offset=td is not None, time_offset_s=td or 0.0)
    return dataclasses.replace(Options(), online_calibration=oc)


#: The orders the pipelines are compared in: the stream's; the IMU clock's, where the frames
#: that came during the IMU gap are ready when the reset comes; the IMU clock's with a 0.1 s
#: prior (the snippet's start is at rest: td stays there), where two frames are still held.
ORDERS = pytest.mark.parametrize(
    'td', [None, 0.0, 0.1], ids=['stream-order', 'imu-clock-order', 'frames-held-at-the-reset']
)


def _run(ds: Any, items: list[Any], track_ahead: int, td: float | None) -> tuple[RunResult, int]:
    est = Estimator(options(td), ds.calibration)
    fe = est.frontend
    calls = 0
    process = fe.process

    def counted(frame: StereoFrame) -> Any:
        nonlocal calls
        calls += 1
        return process(frame)

    fe.process = counted
    res = run_stream(est, items, progress=False, track_ahead=track_ahead)
    return res, calls


@pytest.mark.slow
@ORDERS
def test_tracking_ahead_equals_the_serial_run_through_a_reset_and_a_bad_frame(
    euroc_micro: Path, td: float | None
) -> None:
    # With td estimated, the frames ready or held for the IMU clock's order when the reset
    # comes were tracked before it: they are tracked again.
    ds, items = _items_with_a_bad_frame_and_an_imu_gap(euroc_micro)
    serial, calls_serial = _run(ds, items, track_ahead=0, td=td)
    ahead, calls_ahead = _run(ds, items, track_ahead=40, td=td)
    assert len(serial.resets) == 1
    assert 'IMU gap' in serial.resets[0][1]
    assert serial.extra['skipped_frames'] == 1
    # frames tracked ahead of the reset were tracked again after it
    assert calls_ahead > calls_serial
    assert ahead.resets == serial.resets
    assert ahead.extra['skipped_frames'] == 1
    assert ahead.statuses == serial.statuses
    assert ahead.frames == serial.frames
    assert ahead.imu_samples == serial.imu_samples
    tr_s, tr_a = serial.trajectory, ahead.trajectory
    assert len(tr_s) > 60
    assert np.array_equal(tr_a.stamps_ns, tr_s.stamps_ns)
    assert np.array_equal(tr_a.positions, tr_s.positions)
    assert np.array_equal(tr_a.orientations_wxyz, tr_s.orientations_wxyz)
    assert np.array_equal(ahead.covariances, serial.covariances)
    assert np.array_equal(ahead.n_tracks, serial.n_tracks)
