"""Equalising ahead in one more thread gives the tracking thread's results, in order."""

from __future__ import annotations

import copy
import dataclasses
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_vio_pipeline import _items_with_a_bad_frame_and_an_imu_gap

from adf_vio.errors import DataError
from adf_vio.experiments.bench import FirstSeconds
from adf_vio.experiments.corrupt import CorruptedDataset
from adf_vio.io import open_dataset
from adf_vio.io.types import ImuSample, StereoFrame
from adf_vio.run.ahead import prepare_ahead, reader_stream
from adf_vio.run.runner import RunResult, run_dataset, run_stream
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.frontend import FrontEnd, PreparedFrame
from adf_vio.vio.options import FrontEndOptions, Options


def _run(calibration: Any, items: list[Any], ahead: int) -> RunResult:
    options = Options(frontend=FrontEndOptions(equalize_ahead=ahead))
    est = Estimator(options, calibration)
    seen: list[type] = []
    process = est.frontend.process

    def recorded(frame: StereoFrame) -> Any:
        seen.append(type(frame))
        return process(frame)

    est.frontend.process = recorded  # type: ignore[method-assign]
    res = run_stream(est, items, progress=False)
    n_frames = sum(isinstance(it, StereoFrame) for it in items)
    assert len(seen) == n_frames
    if ahead:  # every good frame came prepared (the bad one as it was)
        assert seen.count(PreparedFrame) >= n_frames - 1
    else:
        assert PreparedFrame not in seen
    return res


def _assert_same(a: RunResult, b: RunResult) -> None:
    assert a.statuses == b.statuses
    assert a.resets == b.resets
    assert a.extra['skipped_frames'] == b.extra['skipped_frames']
    assert np.array_equal(a.trajectory.stamps_ns, b.trajectory.stamps_ns)
    assert np.array_equal(a.trajectory.positions, b.trajectory.positions)
    assert np.array_equal(a.trajectory.orientations_wxyz, b.trajectory.orientations_wxyz)
    assert np.array_equal(a.covariances, b.covariances)
    assert np.array_equal(a.n_tracks, b.n_tracks)


def test_equalising_ahead_equals_the_tracking_thread_on_a_bag(sim_bag: Path) -> None:
    ds = open_dataset(sim_bag)
    items = list(ds.stream())
    ahead, inline = _run(ds.calibration, items, 2), _run(ds.calibration, items, 0)
    assert len(ahead.trajectory) > 10
    _assert_same(ahead, inline)


@pytest.mark.slow
def test_equalising_ahead_equals_it_through_a_reset_and_a_bad_frame(euroc_micro: Path) -> None:
    ds, items = _items_with_a_bad_frame_and_an_imu_gap(euroc_micro)
    ahead, inline = _run(ds.calibration, items, 3), _run(ds.calibration, items, 0)
    assert len(inline.resets) == 1
    assert inline.extra['skipped_frames'] == 1
    _assert_same(ahead, inline)


def test_frames_prepared_in_the_asl_reader_give_the_same_run(sim_bag: Path, sim_asl: Path) -> None:
    root = sim_asl
    sorted((root / 'mav0' / 'cam1' / 'data').iterdir())[5].write_bytes(b'not a png')
    runs, kinds = [], []
    for ahead in (2, 0):  # decoded and prepared in the reader's thread / tracked as decoded
        ds = open_dataset(root)
        est = Estimator(Options(frontend=FrontEndOptions(equalize_ahead=ahead)), ds.calibration)
        stream, in_reader = reader_stream(est.frontend, ds)
        assert in_reader == (ahead > 0)
        items = list(stream)
        assert ds.defects.counts == {'unreadable_image': 1}  # counted either way, in order
        kinds.append({type(x) for x in items if isinstance(x, StereoFrame)})
        runs.append(run_stream(est, items, progress=False))
    assert kinds == [{PreparedFrame}, {StereoFrame}]
    assert len(runs[0].trajectory) > 10
    _assert_same(*runs)
    # a later stream of the same reader yields the frames as decoded
    assert {type(x) for x in ds.stream() if isinstance(x, StereoFrame)} == {StereoFrame}
    # through run_dataset, also through the bench's wrappers: the reader prepares, and no
    # equalising thread starts
    ds = open_dataset(root)
    threads: set[str] = set()
    real = FrontEnd.prepare

    def prepare(self: FrontEnd, frame: StereoFrame) -> PreparedFrame:
        threads.add(threading.current_thread().name)
        return real(self, frame)

    for dataset in (ds, FirstSeconds(CorruptedDataset(ds, 1.0), 1e6)):
        threads.clear()
        FrontEnd.prepare = prepare  # type: ignore[method-assign]
        try:
            res = run_dataset(dataset, Options(), progress=False)
        finally:
            FrontEnd.prepare = real  # type: ignore[method-assign]
        assert threads
        assert all(t.startswith('adf_vio_png') for t in threads), threads
        _assert_same(res, runs[0])
    assert FirstSeconds(ds, 1.0).prepares_frames
    # a wrapper is not reopened by a tracking process (that would drop its cut), and copies
    assert ds.open_args is not None
    assert FirstSeconds(ds, 1.0).open_args is None
    assert copy.copy(FirstSeconds(ds, 1.0)).seconds == 1.0
    assert not FirstSeconds(open_dataset(sim_bag), 1.0).prepares_frames
    with pytest.raises(TypeError, match='no decoding thread'):
        next(open_dataset(sim_bag).stream(prepare=FrontEnd(ds.calibration).prepare))

    class Forwarding:  # forwards prepares_frames, but its stream() takes no prepare
        def __init__(self, inner: Any) -> None:
            self.inner = inner

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

        def stream(self) -> Iterator[Any]:
            return iter(self.inner.stream())

    assert Forwarding(ds).prepares_frames
    stream, in_reader = reader_stream(FrontEnd(ds.calibration), Forwarding(ds))
    assert not in_reader
    assert {type(x) for x in stream if isinstance(x, StereoFrame)} == {StereoFrame}


def test_prepare_ahead_keeps_the_order_and_raises_the_source_error_in_its_turn(
    sim_bag: Path,
) -> None:
    ds = open_dataset(sim_bag)
    items = list(ds.stream())[:80]
    frames = [i for i, it in enumerate(items) if isinstance(it, StereoFrame)]
    bad = frames[1]
    items[bad] = dataclasses.replace(items[bad], left=items[bad].left[:-4])
    fe = FrontEnd(ds.calibration)

    def failing() -> Iterator[Any]:
        yield from items
        raise DataError('bag.db3: truncated')

    got: list[Any] = []
    with pytest.raises(DataError, match='truncated'):
        got.extend(prepare_ahead(fe, failing(), depth=3))
    assert len(got) == len(items)  # every item before the error, then the error
    for it, ref in zip(got, items, strict=True):
        assert it.stamp_ns == ref.stamp_ns
        if isinstance(ref, ImuSample):
            assert it is ref
    assert got[bad] is items[bad]  # rejected by prepare: passed as it was
    with pytest.raises(DataError, match='shape'):
        fe.process(got[bad])
    good = got[frames[0]]
    assert isinstance(good, PreparedFrame)
    assert np.array_equal(good.left_eq, fe.prepare(items[frames[0]]).left_eq)
    # a front end with other equalisation ignores the prepared images
    plain = FrontEnd(ds.calibration, FrontEndOptions(equalize='none'))
    a = plain.process(good)
    b = FrontEnd(ds.calibration, FrontEndOptions(equalize='none')).process(items[frames[0]])
    assert np.array_equal(a.left_px, b.left_px)
