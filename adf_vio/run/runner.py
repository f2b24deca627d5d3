"""One code path for the offline run, the ROS replay and the node: feed a stream, collect.

:func:`run_stream` feeds any iterable of ImuSample / StereoFrame into an
:class:`~adf_vio.vio.estimator.Estimator` and collects a compact :class:`RunResult` (per-frame
arrays only: memory grows with the output trajectory, nothing else). :func:`run_dataset`
does it for an opened dataset (``adf_vio.io.open_dataset``) or a simulated sequence.
"""

from __future__ import annotations

import dataclasses
import logging
import resource
import sys
import time
from collections import Counter
from collections.abc import Generator, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from adf_vio.errors import DataError
from adf_vio.io.types import Calibration, ImuSample, StereoFrame, Trajectory
from adf_vio.run.ahead import prepare_ahead, reader_stream
from adf_vio.run.order import in_imu_clock_order
from adf_vio.run.pipeline import tracked_stream
from adf_vio.run.process_pipeline import can_track_in_process, process_stream
from adf_vio.vio.estimator import Estimator, Output
from adf_vio.vio.options import Options, format_changed_options

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

#: Rejected frames at the start of a stream after which the source is taken to be wrong.
MAX_LEADING_BAD_FRAMES = 10


@dataclass
class RunResult:
    """What a run produced.

    Attributes:
        trajectory: Body poses at the frames (after start-up), with velocities.
        covariances: 6x6 pose covariances per frame (position, world rotation vector).
        statuses: Status per frame.
        n_tracks, n_updates: Per frame.
        stage_ms: Per-stage mean time per frame [ms] (frontend, predict, update, total).
        wall_s: Wall time of the run [s]. data_s: Time span of the data [s].
        cpu_s: CPU time of this process during the run [s] (the fair speed measure on a
            loaded machine), plus the tracking process's when there was one.
        realtime_factor: data_s / wall_s (> 1 is faster than real time).
        resets: (stamp_ns, reason) of every reset.
        status_counts: Frames per status.
        frames: Stereo frames fed. imu_samples: IMU samples fed.
        peak_rss_mb: Peak resident memory of the process at the end [MB] (with a tracking
            process: the sum of the two processes' peaks).
        gravity_body: Mean accelerometer direction of the start-up window (unit, body).
    """

    trajectory: Trajectory
    covariances: Array
    statuses: list[str]
    n_tracks: npt.NDArray[np.int64]
    n_updates: npt.NDArray[np.int64]
    stage_ms: dict[str, float]
    wall_s: float
    data_s: float
    realtime_factor: float
    resets: list[tuple[int, str]]
    status_counts: dict[str, int]
    frames: int
    imu_samples: int
    peak_rss_mb: float
    cpu_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (no per-frame arrays)."""
        return {
            'frames': self.frames,
            'imu_samples': self.imu_samples,
            'poses': len(self.trajectory),
            'wall_s': round(self.wall_s, 3),
            'data_s': round(self.data_s, 3),
            'realtime_factor': round(self.realtime_factor, 3),
            'cpu_s': round(self.cpu_s, 3),
            'realtime_factor_cpu': round(self.data_s / self.cpu_s, 3) if self.cpu_s else None,
            'stage_ms': {k: round(v, 3) for k, v in self.stage_ms.items()},
            'resets': [{'stamp_ns': s, 'reason': r} for s, r in self.resets],
            'status_counts': self.status_counts,
            'mean_tracks': float(np.mean(self.n_tracks)) if self.n_tracks.size else 0.0,
            'mean_updates': float(np.mean(self.n_updates)) if self.n_updates.size else 0.0,
            'peak_rss_mb': round(self.peak_rss_mb, 1),
            **self.extra,
        }


class _Collector:
    """Accumulates per-frame outputs into growing arrays."""

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.p: list[Array] = []
        self.q: list[Array] = []
        self.v: list[Array] = []
        self.C: list[Array] = []
        self.status: list[str] = []
        self.tracks: list[int] = []
        self.updates: list[int] = []
        self.stage_sum: dict[str, float] = {}
        self.resets: list[tuple[int, str]] = []
        self._last_resets = 0

    def add(self, out: Output) -> None:
        self.stamps.append(out.stamp_ns)
        self.p.append(out.position)
        self.q.append(out.orientation_wxyz)
        self.v.append(out.velocity)
        self.C.append(out.pose_covariance)
        self.status.append(out.status)
        self.tracks.append(out.n_tracks)
        self.updates.append(out.n_updates)
        for k, v in out.timings_ms.items():
            self.stage_sum[k] = self.stage_sum.get(k, 0.0) + v
        if out.reset_count > self._last_resets:
            self.resets.append((out.stamp_ns, out.reset_reason))
            self._last_resets = out.reset_count

    def result(
        self,
        *,
        wall_s: float,
        cpu_s: float,
        data_s: float,
        frames: int,
        imu_samples: int,
        skipped: int,
    ) -> RunResult:
        """The :class:`RunResult` of the collected outputs and the run's counts and times."""
        n = len(self.stamps)
        traj = Trajectory(
            np.array(self.stamps, dtype=np.int64),
            np.array(self.p).reshape(n, 3),
            np.array(self.q).reshape(n, 4),
            np.array(self.v).reshape(n, 3),
        )
        stage = {k: v / max(n, 1) for k, v in self.stage_sum.items()}
        counts = dict(Counter(self.status))
        return RunResult(
            trajectory=traj,
            covariances=np.array(self.C).reshape(n, 6, 6),
            statuses=self.status,
            n_tracks=np.array(self.tracks, dtype=np.int64),
            n_updates=np.array(self.updates, dtype=np.int64),
            stage_ms=stage,
            wall_s=wall_s,
            data_s=data_s,
            realtime_factor=data_s / wall_s if wall_s > 0 else float('inf'),
            resets=self.resets,
            status_counts=counts,
            frames=frames,
            imu_samples=imu_samples,
            peak_rss_mb=peak_rss_mb(),
            cpu_s=cpu_s,
            extra={'skipped_frames': skipped},
        )


def peak_rss_mb() -> float:
    """Peak resident set size of this process [MB] (``getrusage``)."""
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024.0 if sys.platform != 'darwin' else kb / 1024.0 / 1024.0


def _serial(
    estimator: Estimator, items: Iterable[ImuSample | StereoFrame]
) -> Iterator[tuple[ImuSample | StereoFrame, Output | DataError | None]]:
    """The plain loop (as :func:`~adf_vio.run.pipeline.tracked_stream`, one thread)."""
    for it in items:
        if isinstance(it, ImuSample):
            estimator.feed_imu(it)
            yield it, None
            continue
        try:
            out = estimator.feed_stereo(it)
        except DataError as exc:
            yield it, exc
            continue
        yield it, out


def run_stream(
    estimator: Estimator,
    items: Iterable[ImuSample | StereoFrame],
    *,
    total: int | None = None,
    progress: bool = True,
    source: str = 'stream',
    track_ahead: int = 0,
    tracked: Iterator[tuple[ImuSample | StereoFrame, Output | DataError | None]] | None = None,
    prepare_frames: bool = True,
) -> RunResult:
    """Feed a time-ordered stream into the estimator and collect the frame outputs.

    A frame the estimator rejects as bad input (a :class:`~adf_vio.errors.DataError`, e.g.
    an image size that does not match the calibration) is skipped, counted in
    ``extra['skipped_frames']`` and logged; when the first ``MAX_LEADING_BAD_FRAMES`` frames
    are all rejected the source itself is wrong and the error is raised, naming it.

    Args:
        estimator: The estimator (fresh or running).
        items: ImuSample / StereoFrame in stamp order.
        total: Number of items, for the progress bar.
        progress: Show a tqdm bar on stderr (only when stderr is a terminal).
        source: Name of the source (a path) for error messages.
        track_ahead: Read and track up to this many items ahead in a worker thread while the
            filter runs (:func:`adf_vio.run.pipeline.tracked_stream`; the same results);
            0 (the default): everything in the calling thread, which measured less CPU and
            less wall time on 2 cores (the two threads contend for the GIL).
        tracked: A stream that feeds the estimator itself and yields ``(item, result)``
            (:func:`~adf_vio.run.process_pipeline.process_stream`); ``items`` is then unused.
        prepare_frames: Check and equalise the frames ahead in one more thread
            (:func:`~adf_vio.run.ahead.prepare_ahead`); False where the reader prepares
            them (:func:`~adf_vio.run.ahead.reader_stream`). Only for the one-thread
            loop (``track_ahead`` 0 and no ``tracked``).

    Returns:
        The :class:`RunResult`.

    Raises:
        DataError: Every one of the first ``MAX_LEADING_BAD_FRAMES`` frames was rejected.
    """
    from tqdm import tqdm

    col = _Collector()
    n_imu = n_frames = n_bad = 0
    first = last = None
    t0 = time.perf_counter()
    c0 = time.process_time()
    bar = tqdm(total=total, unit='msg', disable=not (progress and sys.stderr.isatty()))
    in_imu_clock = estimator.options.online_calibration.estimate_time_offset
    stream = tracked_stream(estimator, items, track_ahead) if track_ahead > 0 else tracked
    if stream is None:
        ahead = prepare_ahead(estimator.frontend, items) if prepare_frames else items
        if in_imu_clock:  # (in this thread: the order follows the estimate as it is fed)
            ahead = in_imu_clock_order(ahead, estimator.frame_ready_ns)
        stream = _serial(estimator, ahead)
    try:
        for it, res in stream:
            stamp = it.stamp_ns
            first = stamp if first is None else first
            last = stamp
            if isinstance(it, ImuSample):
                n_imu += 1
            else:
                n_frames += 1
                if isinstance(res, DataError):
                    n_bad += 1
                    if n_bad == n_frames and n_bad >= MAX_LEADING_BAD_FRAMES:
                        msg = f'{source}: the first {n_bad} frames were rejected: {res}'
                        raise DataError(msg) from None
                    log.warning('%s: frame skipped: %s', source, res)
                    continue
                if res is not None:
                    col.add(res)
            bar.update(1)
    finally:
        if isinstance(stream, Generator):
            stream.close()
        bar.close()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    data_s = (last - first) * 1e-9 if first is not None and last is not None else 0.0
    return col.result(
        wall_s=wall, cpu_s=cpu, data_s=data_s, frames=n_frames, imu_samples=n_imu, skipped=n_bad
    )


def run_dataset(
    dataset: Any,
    options: Options,
    *,
    progress: bool = True,
    estimator: Estimator | None = None,
    track_ahead: int = 0,
    track_process: bool = False,
) -> RunResult:
    """Run the estimator over a dataset (``open_dataset``) or a simulated sequence.

    Args:
        dataset: Has ``calibration`` and ``stream()``; ``counts.total`` for the progress bar
            if present.
        options: Estimator options (those that differ from the defaults are logged at INFO,
            all of them at DEBUG).
        progress: Show a progress bar.
        estimator: Use this estimator instead of a new one.
        track_ahead: As :func:`run_stream` (0: no worker thread).
        track_process: Read and track in a second process
            (:func:`~adf_vio.run.process_pipeline.process_stream`; the same results) when the
            dataset came from ``open_dataset`` (else the calling thread does it).

    Returns:
        The :class:`RunResult`.
    """
    calib: Calibration = dataset.calibration
    log.info('%s', format_changed_options(options))  # all of them at DEBUG (Estimator)
    est = Estimator(options, calib) if estimator is None else estimator
    counts = getattr(dataset, 'counts', None)
    total = getattr(counts, 'total', None) if counts is not None else None
    source = str(getattr(dataset, 'path', getattr(dataset, 'name', 'dataset')))
    if track_process and can_track_in_process(dataset):
        usage: dict[str, float] = {}
        tracked = process_stream(est, dataset, usage=usage)
        res = run_stream(est, (), total=total, progress=progress, source=source, tracked=tracked)
        # the two processes together: CPU adds up, and so (at most) do the peaks of memory
        cpu = res.cpu_s + usage.get('cpu_s', 0.0)
        extra = {
            **res.extra,
            'worker_cpu_s': round(usage.get('cpu_s', 0.0), 3),
            'worker_peak_rss_mb': round(usage.get('peak_rss_mb', 0.0), 1),
        }
        res = dataclasses.replace(
            res,
            cpu_s=cpu,
            peak_rss_mb=res.peak_rss_mb + usage.get('peak_rss_mb', 0.0),
            extra=extra,
        )
    else:
        items, in_reader = reader_stream(est.frontend, dataset)
        res = run_stream(
            est,
            items,
            total=total,
            progress=progress,
            source=source,
            track_ahead=track_ahead,
            prepare_frames=not in_reader,
        )
    calibration = est.calibration_estimates()
    if calibration:  # online calibration on: the final estimates (the --stats key)
        res = dataclasses.replace(res, extra={**res.extra, 'online_calibration': calibration})
    noise = est.noise_estimates()
    if noise:  # adaptive noise on: the learned densities and their trace (the --stats keys)
        res = dataclasses.replace(res, extra={**res.extra, 'imu_noise': noise})
    return res


def groundtruth_of(dataset: Any) -> Trajectory | None:
    """The dataset's ground truth (a property on datasets, a method on simulations)."""
    gt = getattr(dataset, 'groundtruth', None)
    if callable(gt):
        gt = gt()
    return gt if isinstance(gt, Trajectory) else None


def posyaw_alignment(
    est: Array, ref: Array, est_q: Array | None = None, ref_q: Array | None = None
) -> tuple[Array, Array]:
    """A rotation about z and a translation mapping the estimate onto the reference.

    The 4-DoF gauge of VIO (yaw and position are unobservable). With orientations, the yaw is
    the circular mean of the yaw of ``R_ref R_est^T`` over the poses (well defined also when
    the trajectory is a vertical line, where positions do not fix it); without, the
    least-squares yaw of the centred positions. The translation maps the centroids. Used for
    the NEES, which a full SE(3) alignment of positions corrupts on near-degenerate
    trajectories (the rotation about the line is then arbitrary).

    Args:
        est: Estimated positions, shape (N, 3).
        ref: Associated reference positions, shape (N, 3).
        est_q: Estimated orientations (wxyz), shape (N, 4), or None.
        ref_q: Reference orientations (wxyz), shape (N, 4), or None.

    Returns:
        ``(R (3, 3), t (3,))`` with ``ref ~ R est + t``.
    """
    from adf_vio.geometry.quaternion import quat_to_rot

    me, mr = est.mean(axis=0), ref.mean(axis=0)
    if est_q is not None and ref_q is not None:
        D = quat_to_rot(ref_q) @ np.swapaxes(quat_to_rot(est_q), -1, -2)
        yaw = float(np.arctan2(np.sum(D[:, 1, 0] - D[:, 0, 1]), np.sum(D[:, 0, 0] + D[:, 1, 1])))
    else:
        e, r = est - me, ref - mr
        yaw = float(
            np.arctan2(
                np.sum(e[:, 0] * r[:, 1] - e[:, 1] * r[:, 0]),
                np.sum(e[:, 0] * r[:, 0] + e[:, 1] * r[:, 1]),
            )
        )
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R, mr - R @ me
