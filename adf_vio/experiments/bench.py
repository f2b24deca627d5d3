"""The benchmark: every configuration on every sequence, in parallel processes, as one table.

A task is one (sequence, configuration) run: open the dataset, run the estimator offline
(:func:`adf_vio.run.runner.run_dataset`, the same code path as ``adf-vio run``), align the
estimate to the ground truth (SE(3) Umeyama) and score it (RMS ATE, RPE, position NEES,
divergence by :func:`adf_vio.eval.divergence.divergence_reason`). Tasks run through joblib
with a pluggable backend: local processes (``loky``, the default, or ``multiprocessing``), or
a cluster through ``dask`` (``dask.distributed``) or ``ray`` (``ray.util.joblib``), so that a
sweep is not bound to one machine's cores. No scheduling of our own.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import logging
import math
import re
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from adf_vio.errors import AdfVioError, ConfigError
from adf_vio.eval.divergence import DivergenceCriteria, divergence_reason
from adf_vio.io.dataset import ForwardingDataset
from adf_vio.io.types import StereoFrame, Trajectory

_log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: joblib backends offered; dask and ray need their packages (and a cluster, optionally).
BACKENDS: tuple[str, ...] = ('loky', 'multiprocessing', 'threading', 'dask', 'ray')

_CLIENTS: list[Any] = []


@dataclass(frozen=True)
class BenchConfig:
    """One estimator configuration (a row of the table).

    Attributes:
        name: Row name, e.g. ``'ukf-ekf'``.
        prediction: Options ``prediction`` (``'ekf'`` or ``'ukf'``).
        update: Options ``update`` (``'ekf'``, ``'ukf'`` or ``'hybrid'``).
        overrides: Further dotted options overrides (``{'visual.max_updates': 10}``).
    """

    name: str
    prediction: str
    update: str
    overrides: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def parse(cls, text: str) -> BenchConfig:
        """Parse ``PRED-UPD`` (e.g. ``'ukf-ekf'``), prediction then update; a moment-matching
        prediction may name its rule, ``ukf/RULE-UPD`` (``'ukf/imu-ekf'``: ``ukf_rule``; a
        rule other than 'tangent' also sets ``ukf_spread`` to 0, its own ``sqrt(n)``).

        Raises:
            ConfigError: Not of that form or an unknown method.
        """
        from adf_vio.vio.options import UKF_RULES

        parts = text.strip().lower().split('-')
        pred, _, rule = parts[0].partition('/')
        if (
            len(parts) != 2
            or pred not in ('ekf', 'ukf')
            or parts[1] not in ('ekf', 'ukf', 'hybrid')
            or (rule and (pred != 'ukf' or rule not in UKF_RULES))
        ):
            msg = (
                f'bad configuration {text!r}: expected PREDICTION-UPDATE with prediction ekf|ukf '
                f'(or ukf/RULE, RULE one of {"|".join(UKF_RULES)}) and update ekf|ukf|hybrid, '
                'e.g. ukf-ekf'
            )
            raise ConfigError(msg)
        overrides: tuple[tuple[str, Any], ...] = (('ukf_rule', rule),) if rule else ()
        if rule and rule != 'tangent':  # the paper's and the imu rule at the cubature's spread
            overrides += (('ukf_spread', 0.0),)
        return cls(f'{parts[0]}-{parts[1]}', pred, parts[1], overrides)


#: The default rows: the paper's EKF and moment-matching (UKF) prediction, each with the EKF
#: visual update (the paper's setting), then the moment-matching update and the hybrid.
DEFAULT_CONFIGS: tuple[BenchConfig, ...] = tuple(
    BenchConfig.parse(c) for c in ('ekf-ekf', 'ukf-ekf', 'ekf-ukf', 'ukf-ukf', 'ukf-hybrid')
)


@dataclass(frozen=True)
class BenchTask:
    """One run to make.

    Attributes:
        source: ASL folder or bag of the sequence.
        config: The configuration.
        options_path: Base options YAML (None: the defaults).
        criteria: Divergence bounds.
        seed: Seed for any randomness of the run (corruption studies).
        corruption: Robustness study levels ``{'track_swap': 0.05, 'imu_noise': 2.0}``.
        out_dir: Where to write the estimate (``<sequence>/<config>.tum``), or None.
        max_duration_s: Run only the first this many seconds of the sequence (None: all).
        groundtruth_path: Ground truth file to use instead of the dataset's own (TUM or EuRoC
            CSV), e.g. for EuRoC bags, whose ground truth is not an Odometry topic.
    """

    source: str
    config: BenchConfig
    options_path: str | None = None
    criteria: DivergenceCriteria = field(default_factory=DivergenceCriteria)
    seed: int = 0
    corruption: tuple[tuple[str, float], ...] = ()
    out_dir: str | None = None
    max_duration_s: float | None = None
    groundtruth_path: str | None = None


class FirstSeconds(ForwardingDataset):
    """A dataset cut to its first ``seconds`` (stream and duration; the rest is the dataset's).

    Args:
        dataset: An opened dataset.
        seconds: Length of the window from the first item [s].
    """

    def __init__(self, dataset: Any, seconds: float) -> None:
        if not seconds > 0:
            msg = f'the run window must be positive, got {seconds:g} s'
            raise ConfigError(msg)
        super().__init__(dataset)
        self.seconds = float(seconds)

    @property
    def duration_s(self) -> float:
        """The window length [s] (at most the dataset's)."""
        return min(float(self._dataset.duration_s), self.seconds)

    @property
    def counts(self) -> None:
        """Unknown after the cut (no progress total)."""
        return None

    def stream(self, prepare: Callable[[StereoFrame], StereoFrame] | None = None) -> Iterator[Any]:
        """The dataset's items up to ``seconds`` after the first one."""
        end = None
        for item in self._inner_stream(prepare):
            if end is None:
                end = item.stamp_ns + round(self.seconds * 1e9)
            if item.stamp_ns > end:
                break
            yield item


@dataclass(frozen=True)
class RunRecord:
    """The outcome of one task.

    Attributes:
        sequence: Sequence name.
        config: Configuration name.
        source: The dataset path.
        ate_rmse_m: RMS ATE after SE(3) alignment [m], None when not computable.
        diverged: Divergence reason, None when the run did not diverge.
        n_poses: Estimated poses.
        n_resets: Estimator resets.
        duration_s: Sequence duration [s].
        wall_s: Wall-clock time of the estimator run [s].
        realtime_factor: ``duration_s / wall_s`` (> 1: faster than real time).
        cpu_s: CPU time of the estimator run [s] (the fair speed on a loaded machine).
        realtime_factor_cpu: ``duration_s / cpu_s``.
        timings_ms: Mean time per frame of each estimator stage [ms].
        rpe_trans_m: RPE translation RMSE over 10 poses (0.5 s at 20 Hz) [m], or NaN.
        rpe_rot_deg: RPE rotation RMSE over 10 poses [deg], or NaN.
        nees_position: Mean position NEES (3 for a consistent filter) after aligning the first
            pose (the filter's gauge), or NaN.
        nees_orientation: Mean orientation NEES (3 dof), the same gauge, or NaN.
        seed: The task's seed.
        corruption: The task's corruption levels.
        times_s: Time from start of each associated pose, shape (M,) [s] (for plots).
        errors_m: Position error of each associated pose, shape (M,) [m].
        gt_xy: Ground-truth positions, shape (M, 2) [m] (x, y; for plots).
        est_xy: Aligned estimated positions, shape (M, 2) [m].
        imu_noise: With ``adaptive_noise`` on, the learned densities and their trace
            (:meth:`~adf_vio.vio.estimator.Estimator.noise_estimates`); else empty.
    """

    sequence: str
    config: str
    source: str
    ate_rmse_m: float | None
    diverged: str | None
    n_poses: int = 0
    n_resets: int = 0
    duration_s: float = float('nan')
    wall_s: float = float('nan')
    realtime_factor: float = float('nan')
    cpu_s: float = float('nan')
    realtime_factor_cpu: float = float('nan')
    timings_ms: dict[str, float] = field(default_factory=dict)
    rpe_trans_m: float = float('nan')
    rpe_rot_deg: float = float('nan')
    nees_position: float = float('nan')
    nees_orientation: float = float('nan')
    seed: int = 0
    corruption: tuple[tuple[str, float], ...] = ()
    times_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    errors_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    gt_xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    est_xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    imu_noise: dict[str, Any] = field(default_factory=dict)

    @property
    def table_value(self) -> float | None:
        """The table cell: the ATE, or None ('---') when diverged."""
        return None if self.diverged is not None else self.ate_rmse_m

    def summary(self) -> dict[str, Any]:
        """A flat dict of the scalar fields (one row of runs.csv), timings as ``t_<stage>_ms``."""
        out: dict[str, Any] = {
            'sequence': self.sequence,
            'config': self.config,
            'ate_rmse_m': '' if self.ate_rmse_m is None else f'{self.ate_rmse_m:.6f}',
            'diverged': self.diverged or '',
            'n_poses': self.n_poses,
            'n_resets': self.n_resets,
            'duration_s': f'{self.duration_s:.3f}',
            'wall_s': f'{self.wall_s:.3f}',
            'realtime_factor': f'{self.realtime_factor:.3f}',
            'cpu_s': f'{self.cpu_s:.3f}',
            'realtime_factor_cpu': f'{self.realtime_factor_cpu:.3f}',
            'rpe_trans_m': f'{self.rpe_trans_m:.6f}',
            'rpe_rot_deg': f'{self.rpe_rot_deg:.6f}',
            'nees_position': f'{self.nees_position:.3f}',
            'nees_orientation': f'{self.nees_orientation:.3f}',
            'seed': self.seed,
        }
        for key, value in self.corruption:
            out[key] = value
        for stage, ms in sorted(self.timings_ms.items()):
            out[f't_{stage}_ms'] = f'{ms:.3f}'
        out['source'] = self.source
        return out


def options_for(task: BenchTask) -> Any:
    """The estimator options of a task: base YAML, then the configuration's overrides.

    Returns:
        An :class:`adf_vio.vio.options.Options`.

    Raises:
        ConfigError: Bad YAML or overrides.
    """
    from adf_vio.vio.options import Options, load_options, options_from_flat

    base = load_options(task.options_path) if task.options_path else Options()
    flat: dict[str, Any] = {'prediction': task.config.prediction, 'update': task.config.update}
    flat.update(dict(task.config.overrides))
    return options_from_flat(flat, base)


def score_run(
    *,
    sequence: str,
    config: str,
    source: str,
    groundtruth: Trajectory | None,
    estimate: Trajectory | None,
    position_covariances: FloatArray | None = None,
    pose_covariances: FloatArray | None = None,
    n_resets: int = 0,
    duration_s: float = float('nan'),
    wall_s: float = float('nan'),
    cpu_s: float = float('nan'),
    timings_ms: dict[str, float] | None = None,
    error: str | None = None,
    criteria: DivergenceCriteria | None = None,
    seed: int = 0,
    corruption: tuple[tuple[str, float], ...] = (),
) -> RunRecord:
    """Score one estimate against its ground truth and decide divergence.

    Args:
        sequence: Sequence name.
        config: Configuration name.
        source: Dataset path.
        groundtruth: Ground truth (None: cannot score; the run counts as failed).
        estimate: The estimated trajectory, None when the run failed.
        position_covariances: Position covariances of the estimate, shape (N, 3, 3), or None.
        pose_covariances: Full pose covariances, shape (N, 6, 6) (position, world rotation
            vector), or None: also gives the orientation NEES.
        n_resets: Estimator resets.
        duration_s: Sequence duration [s].
        wall_s: Estimator wall time [s]. cpu_s: Estimator CPU time [s].
        timings_ms: Mean per-frame stage timings [ms].
        error: Failure message of the run, or None.
        criteria: Divergence bounds.
        seed: The task seed.
        corruption: The task's corruption levels.

    Returns:
        The record (with plot arrays when the ATE could be computed).
    """
    from adf_vio.eval.metrics import ate, rpe_synced

    if error is None and groundtruth is None:
        error = 'the sequence has no ground truth'
    rtf = duration_s / wall_s if wall_s > 0 else float('nan')
    common: dict[str, Any] = {
        'sequence': sequence,
        'config': config,
        'source': source,
        'n_resets': n_resets,
        'duration_s': duration_s,
        'wall_s': wall_s,
        'realtime_factor': rtf,
        'cpu_s': cpu_s,
        'realtime_factor_cpu': duration_s / cpu_s if cpu_s > 0 else float('nan'),
        'timings_ms': dict(timings_ms or {}),
        'seed': seed,
        'corruption': corruption,
        'n_poses': 0 if estimate is None else len(estimate),
    }
    result = None
    if error is None and estimate is not None and groundtruth is not None:
        finite = (
            np.isfinite(estimate.positions).all() and np.isfinite(estimate.orientations_wxyz).all()
        )
        if finite and len(estimate) >= 3:
            try:
                result = ate(groundtruth, estimate, 'se3')
            except AdfVioError as err:
                error = str(err)
    reason = divergence_reason(
        positions=None if estimate is None else estimate.positions,
        orientations_wxyz=None if estimate is None else estimate.orientations_wxyz,
        ate_rmse_m=None if result is None else result.stats.rmse,
        position_covariances=position_covariances,
        n_resets=n_resets,
        error=error,
        criteria=criteria,
    )
    if result is None:
        return RunRecord(ate_rmse_m=None, diverged=reason, **common)
    extra: dict[str, Any] = {}
    with contextlib.suppress(AdfVioError):
        rel = rpe_synced(result.ref, result.est_aligned, 10)
        extra = {'rpe_trans_m': rel.translation.rmse, 'rpe_rot_deg': rel.rotation_deg.rmse}
    if position_covariances is not None and estimate is not None:
        extra.update(_nees(result, estimate, position_covariances, pose_covariances))
    t0 = result.stamps_ns[0]
    return RunRecord(
        ate_rmse_m=result.stats.rmse,
        diverged=reason,
        times_s=(result.stamps_ns - t0) * 1e-9,
        errors_m=result.errors,
        gt_xy=result.ref.positions[:, :2].copy(),
        est_xy=result.est_aligned.positions[:, :2].copy(),
        **common,
        **extra,
    )


def _nees(
    result: Any, estimate: Trajectory, position_cov: FloatArray, pose_cov: FloatArray | None
) -> dict[str, float]:
    """The run's mean position (and, with pose covariances, orientation) NEES in the filter's
    gauge (:func:`~adf_vio.eval.metrics.gauge_nees`); none when it cannot be computed."""
    from adf_vio.eval.metrics import gauge_nees

    out: dict[str, float] = {}
    with contextlib.suppress(AdfVioError):
        n_p, _ = gauge_nees(result, estimate, position_cov)
        out['nees_position'] = n_p.mean
    if pose_cov is not None:
        with contextlib.suppress(AdfVioError):
            _, n_o = gauge_nees(result, estimate, pose_cov)
            assert n_o is not None
            out['nees_orientation'] = n_o.mean
    return out


def run_task(task: BenchTask) -> RunRecord:
    """Run one task in the calling process (the joblib worker function).

    Every expected failure of the run becomes a diverged record, never an exception.
    """
    from adf_vio.io import open_dataset

    name = Path(task.source).name
    try:
        dataset: Any = open_dataset(task.source)
        name = dataset.name
        if task.max_duration_s is not None:
            dataset = FirstSeconds(dataset, task.max_duration_s)
        options = options_for(task)
        if task.groundtruth_path is not None:
            from adf_vio.io.trajectory import read_trajectory

            groundtruth = read_trajectory(task.groundtruth_path)
        else:
            groundtruth = dataset.groundtruth
    except AdfVioError as err:
        return score_run(
            sequence=name,
            config=task.config.name,
            source=task.source,
            groundtruth=None,
            estimate=None,
            error=str(err),
            seed=task.seed,
            corruption=task.corruption,
        )
    t0 = time.perf_counter()
    try:
        est = _estimate(dataset, options, task)
    except (AdfVioError, FloatingPointError, np.linalg.LinAlgError) as err:
        wall = time.perf_counter() - t0
        return score_run(
            sequence=name,
            config=task.config.name,
            source=task.source,
            groundtruth=groundtruth,
            estimate=None,
            duration_s=dataset.duration_s,
            wall_s=wall,
            error=f'{type(err).__name__}: {err}',
            criteria=task.criteria,
            seed=task.seed,
            corruption=task.corruption,
        )
    if task.out_dir is not None and est.trajectory is not None and len(est.trajectory):
        from adf_vio.io.trajectory import write_tum

        write_tum(Path(task.out_dir) / name / f'{task.config.name}.tum', est.trajectory)
    rec = score_run(
        sequence=name,
        config=task.config.name,
        source=task.source,
        groundtruth=groundtruth,
        estimate=est.trajectory,
        position_covariances=est.position_covariances,
        pose_covariances=est.pose_covariances,
        n_resets=est.n_resets,
        duration_s=dataset.duration_s,
        wall_s=est.wall_s if math.isfinite(est.wall_s) else time.perf_counter() - t0,
        cpu_s=est.cpu_s,
        timings_ms=est.timings_ms,
        criteria=task.criteria,
        seed=task.seed,
        corruption=task.corruption,
    )
    return dataclasses.replace(rec, imu_noise=est.imu_noise) if est.imu_noise else rec


@dataclass(frozen=True)
class _Estimate:
    trajectory: Trajectory | None
    position_covariances: FloatArray | None
    pose_covariances: FloatArray | None
    n_resets: int
    wall_s: float
    cpu_s: float
    timings_ms: dict[str, float]
    imu_noise: dict[str, Any] = field(default_factory=dict)


def _estimate(dataset: Any, options: Any, task: BenchTask) -> _Estimate:
    """Run the estimator through the offline runner (the same path as ``adf-vio run``).

    A task's corruption wraps the inputs: :class:`~adf_vio.experiments.corrupt.CorruptedDataset`
    for IMU noise, :class:`~adf_vio.experiments.corrupt.SwappingFrontEnd` around the estimator's
    own front end for track swaps (both seeded by the task's seed).
    """
    from adf_vio.run.runner import run_dataset
    from adf_vio.vio.estimator import Estimator

    corruption = dict(task.corruption)
    swap = float(corruption.get('track_swap', 0.0))
    imu = float(corruption.get('imu_noise', 1.0))
    estimator = None
    if imu > 1.0:
        from adf_vio.experiments.corrupt import CorruptedDataset

        dataset = CorruptedDataset(dataset, imu, seed=task.seed)
    if swap > 0.0:
        from adf_vio.experiments.corrupt import SwappingFrontEnd
        from adf_vio.vio.frontend import FrontEnd

        frontend = SwappingFrontEnd(
            FrontEnd(dataset.calibration, options.frontend), swap, seed=task.seed
        )
        estimator = Estimator(options, dataset.calibration, frontend=frontend)
    result = run_dataset(dataset, options, progress=False, estimator=estimator)
    cov = np.asarray(result.covariances)
    return _Estimate(
        trajectory=result.trajectory,
        position_covariances=cov[:, :3, :3] if cov.size else None,
        pose_covariances=cov if cov.size else None,
        n_resets=len(result.resets),
        wall_s=float(result.wall_s),
        cpu_s=float(result.cpu_s),
        timings_ms=dict(result.stage_ms),
        imu_noise=dict(result.extra.get('imu_noise', {})),
    )


def _parallel_context(backend: str, n_jobs: int, address: str | None) -> Any:
    """A ``joblib.parallel_config`` for the backend (connecting to a cluster if asked)."""
    import joblib

    if backend not in BACKENDS:
        msg = f'unknown backend {backend!r}; valid: {", ".join(BACKENDS)}'
        raise ConfigError(msg)
    if backend == 'dask':
        try:
            client_cls = importlib.import_module('dask.distributed').Client
        except ImportError:
            msg = "backend 'dask' needs dask.distributed: pip install 'dask[distributed]'"
            raise ConfigError(msg) from None
        # joblib's dask backend uses the current client; keep it alive for the context.
        _CLIENTS.append(
            client_cls(address) if address else client_cls(n_workers=n_jobs, threads_per_worker=1)
        )
    elif backend == 'ray':
        try:
            ray = importlib.import_module('ray')
            register_ray = importlib.import_module('ray.util.joblib').register_ray
        except ImportError:
            msg = "backend 'ray' needs ray: pip install 'ray[default]'"
            raise ConfigError(msg) from None
        register_ray()
        if not ray.is_initialized():
            ray.init(address=address) if address else ray.init(num_cpus=n_jobs)
    elif address:
        msg = f'--address is only for the dask and ray backends, not {backend}'
        raise ConfigError(msg)
    kwargs: dict[str, Any] = {'backend': backend, 'n_jobs': n_jobs}
    if backend in ('loky', 'multiprocessing'):
        kwargs['inner_max_num_threads'] = 1
    return joblib.parallel_config(**kwargs)


def run_tasks(
    tasks: Sequence[BenchTask],
    *,
    n_jobs: int = 1,
    backend: str = 'loky',
    address: str | None = None,
    progress: bool | None = None,
    worker: Callable[[BenchTask], RunRecord] = run_task,
) -> list[RunRecord]:
    """Run tasks in parallel through joblib, with a tqdm progress bar on stderr.

    Args:
        tasks: The runs.
        n_jobs: Parallel workers (local processes, or cluster workers for dask/ray).
        backend: One of :data:`BACKENDS`.
        address: dask scheduler or ray cluster address (None: start a local one).
        progress: Show the bar (None: only on a TTY).
        worker: The function run per task (picklable; default :func:`run_task`).

    Returns:
        The records, in the order of ``tasks``.

    Raises:
        ConfigError: Unknown backend, a backend package missing, or n_jobs < 1.
    """
    from joblib import Parallel, delayed
    from tqdm import tqdm

    if n_jobs < 1:
        msg = f'--jobs must be >= 1, got {n_jobs}'
        raise ConfigError(msg)
    records: list[RunRecord | None] = [None] * len(tasks)
    unordered = backend in ('loky', 'multiprocessing', 'threading')
    with _parallel_context(backend, n_jobs, address):
        parallel = Parallel(return_as='generator_unordered' if unordered else 'generator')
        results: Iterator[tuple[int, RunRecord]] = parallel(
            delayed(_indexed)(worker, i, t) for i, t in enumerate(tasks)
        )
        disable = None if progress is None else not progress  # None: tqdm's own TTY check
        bar = tqdm(results, total=len(tasks), desc='bench', unit='run', disable=disable)
        for i, rec in bar:
            records[i] = rec
            status = f'--- ({rec.diverged})' if rec.diverged else f'{rec.ate_rmse_m:.3f} m'
            _log.info('%s %s: %s', rec.sequence, rec.config, status)
    return [r for r in records if r is not None]


def _indexed(
    worker: Callable[[BenchTask], RunRecord], index: int, task: BenchTask
) -> tuple[int, RunRecord]:
    return index, worker(task)


def tasks_for(
    sources: Iterable[str],
    configs: Iterable[BenchConfig],
    *,
    options_path: str | None = None,
    criteria: DivergenceCriteria | None = None,
    out_dir: str | None = None,
    max_duration_s: float | None = None,
    groundtruth_dir: str | None = None,
) -> list[BenchTask]:
    """All (source, config) tasks, sources outermost.

    Args:
        sources: ASL folders or bags.
        configs: The configurations.
        options_path: Base options YAML.
        criteria: Divergence bounds.
        out_dir: Where runs write their estimates.
        max_duration_s: Run window from the start [s].
        groundtruth_dir: Folder of ground-truth files ``<name>.csv`` / ``.txt`` / ``.tum``
            (``<name>``: the source's file or folder name without suffix), used instead of the
            datasets' own.

    Raises:
        ConfigError: ``groundtruth_dir`` lacks the file of a source.
    """
    crit = criteria or DivergenceCriteria()
    cfgs = list(configs)
    tasks = []
    for s in sources:
        gt = None if groundtruth_dir is None else str(groundtruth_file(groundtruth_dir, s))
        tasks += [
            BenchTask(
                s,
                c,
                options_path,
                crit,
                out_dir=out_dir,
                max_duration_s=max_duration_s,
                groundtruth_path=gt,
            )
            for c in cfgs
        ]
    return tasks


def groundtruth_file(folder: str | Path, source: str | Path) -> Path:
    """The ground-truth file of a source in ``folder``: ``<name>.csv``, ``.txt`` or ``.tum``.

    Raises:
        ConfigError: None of them exists.
    """
    p = Path(source)
    name = p.parent.name if p.name == 'mav0' else p.stem
    cands = [Path(folder) / f'{name}{ext}' for ext in ('.csv', '.txt', '.tum')]
    for c in cands:
        if c.is_file():
            return c
    msg = f'{folder}: no ground truth for {source} (looked for {", ".join(c.name for c in cands)})'
    raise ConfigError(msg)


def replace_config(config: BenchConfig, **overrides: Any) -> BenchConfig:
    """A copy of ``config`` with extra dotted options overrides (name unchanged)."""
    return dataclasses.replace(config, overrides=(*config.overrides, *overrides.items()))


def table_of(records: Sequence[RunRecord], configs: Sequence[str] | None = None) -> Any:
    """The Table I of the records (sequences and configs in first-seen order).

    Returns:
        A :class:`adf_vio.eval.table.BenchTable`.
    """
    from adf_vio.eval.table import make_table

    seqs = list(dict.fromkeys(r.sequence for r in records))
    cfgs = list(configs) if configs is not None else list(dict.fromkeys(r.config for r in records))
    return make_table(seqs, cfgs, {(r.config, r.sequence): r.table_value for r in records})


#: Suffix of a sequence drawn with another synthetic IMU (``adf-vio bench --imu-seeds``).
IMU_DRAW = re.compile(r'^(?P<base>.+)_imu(?P<seed>\d+)$')


def imu_spread(records: Sequence[RunRecord]) -> str:
    """The spread over IMU draws: per sequence with ``<name>_imu<K>`` draws and configuration,
    the standard sequence's RMS ATE and NEES beside the median and range over all its draws
    (the standard one included). Empty when no record is such a draw.

    Returns:
        A markdown table (diverged draws are counted, not averaged; a NEES that could not be
        computed is left out of its column).
    """
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for r in records:
        m = IMU_DRAW.match(r.sequence)
        groups.setdefault((m.group('base') if m else r.sequence, r.config), []).append(r)
    lines = []
    for (base, config), runs in groups.items():
        if len(runs) < 2:
            continue
        std = next((r for r in runs if r.sequence == base), None)
        ok = [r for r in runs if r.table_value is not None]
        ate = np.array([r.ate_rmse_m for r in ok], dtype=np.float64)
        pos = np.array([r.nees_position for r in ok], dtype=np.float64)
        ori = np.array([r.nees_orientation for r in ok], dtype=np.float64)
        n_diverged = sum(r.diverged is not None for r in runs)

        def rng(v: FloatArray, fmt: str) -> str:
            v = v[np.isfinite(v)]  # a NEES that could not be computed is NaN
            if v.size == 0:
                return '---'
            return f'{np.median(v):{fmt}} ({v.min():{fmt}}-{v.max():{fmt}})'

        first = (
            '---'
            if std is None or std.table_value is None
            else f'{std.ate_rmse_m:.4f} ({std.nees_position:.2f}, {std.nees_orientation:.2f})'
        )
        lines.append(
            f'| {base} | {config} | {len(runs)} | {first} | {rng(ate, ".4f")} | '
            f'{rng(pos, ".2f")} | {rng(ori, ".2f")} | {n_diverged} |'
        )
    if not lines:
        return ''
    head = (
        '| sequence | configuration | IMU draws | standard draw: RMS ATE [m] (NEES position, '
        'orientation) | RMS ATE median (range) [m] | NEES position | NEES orientation | '
        'diverged |\n|:---|:---|---:|---:|---:|---:|---:|---:|\n'
    )
    return head + '\n'.join(lines) + '\n'


def write_runs(records: Sequence[RunRecord], out_dir: Path) -> None:
    """Write ``runs.csv`` (one row per run: ATE, divergence, timings, real-time factor) and
    ``runs.json`` (the same plus the divergence reason and corruption levels).
    """
    import csv
    import json

    out_dir.mkdir(parents=True, exist_ok=True)
    rows = [r.summary() for r in records]
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with (out_dir / 'runs.csv').open('w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    (out_dir / 'runs.json').write_text(json.dumps(rows, indent=1) + '\n')


def write_report(
    records: Sequence[RunRecord],
    out_dir: Path,
    configs: Sequence[str] | None = None,
    figures_dir: Path | None = None,
) -> Any:
    """Write table.md, table.csv, runs.csv, runs.json, the bench_*.png plots and, with IMU
    draws, imu_spread.md (:func:`imu_spread`; the draws are in runs.csv and the spread, not in
    the table and its plots).

    Args:
        records: The runs.
        out_dir: Output folder.
        configs: Row order (default: first seen).
        figures_dir: Also write the plots there (e.g. ``docs/figures``).

    Returns:
        The :class:`adf_vio.eval.table.BenchTable`.
    """
    from adf_vio.eval.table import format_csv, format_markdown

    out_dir.mkdir(parents=True, exist_ok=True)
    # Table I and its plots: the standard sequences; the IMU draws go to imu_spread.md
    standard = [r for r in records if not IMU_DRAW.match(r.sequence)] or list(records)
    table = table_of(standard, configs)
    (out_dir / 'table.md').write_text(format_markdown(table))
    (out_dir / 'table.csv').write_text(format_csv(table))
    write_runs(records, out_dir)
    spread = imu_spread(records)
    if spread:
        (out_dir / 'imu_spread.md').write_text(spread)
    for folder in [out_dir] + ([figures_dir] if figures_dir is not None else []):
        plot_bench(standard, table, folder)
    return table


def plot_bench(records: Sequence[RunRecord], table: Any, folder: Path) -> list[Path]:
    """The bench plots: top views, position error over time, configurations compared, and
    with ``adaptive_noise`` on the learned IMU noise over time.

    Returns:
        The written files (``bench_top_view.png``, ``bench_position_error.png``,
        ``bench_ekf_vs_ukf.png``, and ``bench_imu_noise.png`` when a run learned its noise).
    """
    from adf_vio.eval.plots import (
        plot_config_comparison,
        plot_imu_noise,
        plot_position_errors,
        plot_top_views,
    )

    by_seq: dict[str, list[RunRecord]] = {}
    for r in records:
        by_seq.setdefault(r.sequence, []).append(r)
    tops: dict[str, tuple[Trajectory, dict[str, Trajectory]]] = {}
    errs: dict[str, dict[str, tuple[FloatArray, FloatArray]]] = {}
    for seq, recs in by_seq.items():
        scored = [r for r in recs if r.errors_m.size]
        if not scored:
            continue
        longest = max(scored, key=lambda r: r.gt_xy.shape[0])
        tops[seq] = (
            _xy_traj(longest.gt_xy),
            {_label(r): _xy_traj(r.est_xy) for r in scored},
        )
        errs[seq] = {_label(r): (r.times_s, r.errors_m) for r in scored}
    written = [
        folder / 'bench_top_view.png',
        folder / 'bench_position_error.png',
        folder / 'bench_ekf_vs_ukf.png',
    ]
    plot_top_views(tops, written[0])
    plot_position_errors(errs, written[1])
    plot_config_comparison(
        table.sequences,
        {row.name: row.values for row in table.rows},
        written[2],
        title='RMS ATE, EKF vs UKF (prediction-update)',
    )
    noise: dict[str, dict[str, Any]] = {}
    seen: set[str] = set()
    for r in records:  # the first configuration of each sequence that learned its noise
        if r.imu_noise.get('trace') and r.sequence not in seen:
            seen.add(r.sequence)
            noise[f'{r.sequence} ({r.config})'] = r.imu_noise
    if noise:
        written.append(folder / 'bench_imu_noise.png')
        plot_imu_noise(noise, written[-1])
    return written


def _label(r: RunRecord) -> str:
    return r.config + (' (diverged)' if r.diverged else '')


def _xy_traj(xy: FloatArray) -> Trajectory:
    n = xy.shape[0]
    return Trajectory(
        stamps_ns=np.arange(n, dtype=np.int64),
        positions=np.column_stack([xy, np.zeros(n)]),
        orientations_wxyz=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
    )
