"""Tracking in a second process gives the serial loop's results, resets and bad frames too."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_vio_pipeline import ORDERS, _items_with_a_bad_frame_and_an_imu_gap, options

from adf_vio.errors import DataError
from adf_vio.io import open_dataset
from adf_vio.io.bag import BagWriter
from adf_vio.io.types import StereoFrame, Trajectory
from adf_vio.run.process_pipeline import WORKER_NAME, can_track_in_process
from adf_vio.run.runner import RunResult, run_dataset
from adf_vio.vio.options import Options


def _assert_same(a: RunResult, b: RunResult) -> None:
    assert a.resets == b.resets
    assert a.statuses == b.statuses
    assert (a.frames, a.imu_samples) == (b.frames, b.imu_samples)
    assert a.extra['skipped_frames'] == b.extra['skipped_frames']
    ta, tb = a.trajectory, b.trajectory
    assert np.array_equal(ta.stamps_ns, tb.stamps_ns)
    assert np.array_equal(ta.positions, tb.positions)
    assert np.array_equal(ta.orientations_wxyz, tb.orientations_wxyz)
    assert np.array_equal(a.covariances, b.covariances)
    assert np.array_equal(a.n_tracks, b.n_tracks)


def _write_bag(
    bag: Path, calibration: Any, items: list[Any], groundtruth: tuple[Trajectory, ...] = ()
) -> Path:
    with BagWriter(bag, calibration=calibration) as w:
        for it in items:
            if isinstance(it, StereoFrame):
                w.write_stereo(it)
            else:
                w.write_imu(it)
        for gt in groundtruth:
            w.write_groundtruth(gt)
    return bag


@pytest.mark.parametrize('td', [None, 0.0], ids=['stream-order', 'imu-clock-order'])
def test_the_process_run_of_a_bag_equals_the_serial_run(sim_bag: Path, td: float | None) -> None:
    ds = open_dataset(sim_bag)
    assert can_track_in_process(ds)
    serial = run_dataset(ds, options(td), progress=False)
    other = open_dataset(sim_bag)
    process = run_dataset(other, options(td), progress=False, track_process=True)
    _assert_same(process, serial)
    assert len(serial.trajectory) >= 17
    # the worker's CPU and memory are counted with the parent's
    assert process.extra['worker_cpu_s'] > 0.0
    assert process.peak_rss_mb > process.extra['worker_peak_rss_mb'] > 0.0
    assert other.defects.counts == ds.defects.counts


@pytest.mark.slow
@ORDERS
def test_the_process_run_equals_the_serial_run_through_a_reset_and_a_bad_frame(
    euroc_micro: Path, tmp_path: Path, td: float | None
) -> None:
    # The thread test's stream (a frame 8 rows short, a 0.6 s IMU gap), written to a bag;
    # with td estimated, the frames held for the IMU clock's order at the reset are tracked
    # again by the worker and wait for it.
    ds, items = _items_with_a_bad_frame_and_an_imu_gap(euroc_micro)
    bag = _write_bag(tmp_path / 'gap_bag', ds.calibration, items)
    serial = run_dataset(open_dataset(bag), options(td), progress=False)
    process = run_dataset(open_dataset(bag), options(td), progress=False, track_process=True)
    assert len(serial.resets) == 1
    assert 'IMU gap' in serial.resets[0][1]
    assert serial.extra['skipped_frames'] == 1
    # the frames the worker had tracked past the reset were tracked again after it
    _assert_same(process, serial)
    assert len(serial.trajectory) > 60


def test_a_source_that_fails_in_the_worker_raises_there_after_the_items_before_it(
    sim_bag: Path, tmp_path: Path
) -> None:
    import shutil

    bag = tmp_path / 'bag'
    shutil.copytree(sim_bag, bag)
    ds = open_dataset(bag)
    for db in bag.glob('*.db3'):  # the worker opens it after this: the data is gone
        db.write_bytes(db.read_bytes()[:4096])
    with pytest.raises(DataError, match=str(bag)):
        run_dataset(ds, Options(), progress=False, track_process=True)


def test_a_worker_that_dies_is_reported_not_waited_for(sim_bag: Path) -> None:
    import multiprocessing
    import os
    import signal

    from adf_vio.run.process_pipeline import process_stream
    from adf_vio.vio.estimator import Estimator

    ds = open_dataset(sim_bag)

    def workers() -> list[multiprocessing.Process]:  # other tests may leave other children
        return [p for p in multiprocessing.active_children() if p.name == WORKER_NAME]

    def run_and_kill_the_worker() -> None:
        stream = process_stream(Estimator(Options(), ds.calibration), ds, depth=2)
        for k, _ in enumerate(stream):
            if k == 20:
                (worker,) = workers()
                assert worker.pid is not None
                os.kill(worker.pid, signal.SIGKILL)

    with pytest.raises(DataError, match=r'the tracking process ended \(exit code -9\)'):
        run_and_kill_the_worker()
    assert not workers()


def test_the_worker_opens_without_ground_truth_and_the_report_keeps_its_defects(
    sim_bag: Path, tmp_path: Path
) -> None:
    # A bag whose ground truth repeats its poses: open counts 'out_of_order_stamp' defects on
    # the ground-truth topic; the tracking process opens the bag without reading them.
    src = open_dataset(sim_bag)
    items = list(src.stream())
    stamps = np.array([it.stamp_ns for it in items if isinstance(it, StereoFrame)][:5])
    gt = Trajectory(stamps, np.zeros((5, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (5, 1)))
    bag = _write_bag(tmp_path / 'gt_bag', src.calibration, items, (gt, gt))
    ds = open_dataset(bag)
    assert ds.groundtruth is not None
    assert len(ds.groundtruth) == 5
    assert ds.defects.counts == {'out_of_order_stamp': 5}
    bare = open_dataset(bag, groundtruth=False)
    assert bare.groundtruth is None
    assert not bare.defects
    serial = run_dataset(ds, Options(), progress=False)
    other = open_dataset(bag)
    process = run_dataset(other, Options(), progress=False, track_process=True)
    _assert_same(process, serial)
    assert other.defects.counts == ds.defects.counts == {'out_of_order_stamp': 5}


def test_the_process_run_of_an_asl_folder_equals_the_serial_run(sim_asl: Path) -> None:
    # the worker's reader decodes in its PNG thread and prepare_ahead equalises in another,
    # the serial run's reader does both in its PNG thread (frontend.reader_stream); one
    # unreadable PNG is counted in both runs
    root = sim_asl
    sorted((root / 'mav0' / 'cam0' / 'data').iterdir())[7].write_bytes(b'not a png')
    ds = open_dataset(root)
    serial = run_dataset(ds, Options(), progress=False)
    other = open_dataset(root)
    process = run_dataset(other, Options(), progress=False, track_process=True)
    _assert_same(process, serial)
    assert process.extra['worker_cpu_s'] > 0.0
    assert len(serial.trajectory) >= 15
    assert other.defects.counts == ds.defects.counts == {'unreadable_image': 1}


def test_a_wrapped_dataset_is_tracked_in_the_calling_process_with_its_cut(sim_bag: Path) -> None:
    from adf_vio.experiments.bench import FirstSeconds

    ds = open_dataset(sim_bag)
    full = run_dataset(ds, Options(), progress=False)
    cut = FirstSeconds(open_dataset(sim_bag), 0.6)
    assert not can_track_in_process(cut)  # a worker would reopen the whole bag
    res = run_dataset(cut, Options(), progress=False, track_process=True)
    assert 'worker_cpu_s' not in res.extra
    assert 0 < res.frames < full.frames
    _assert_same(
        res, run_dataset(FirstSeconds(open_dataset(sim_bag), 0.6), Options(), progress=False)
    )
