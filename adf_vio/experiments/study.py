"""The VIO stress study: where does moment matching matter? (``adf-vio study``)

Sweeps over stress axes, several seeds per level, for the prediction-update configurations
(``ekf-ekf``, ``ukf-ekf``, ``ekf-ukf``, ``ukf-ukf``, ``ukf-hybrid``). Each run follows a real
EuRoC flight with the simulator (:func:`adf_vio.sim.make_sequence`): by default on its
landmark projections (no rendering, no front end; the inputs of
:mod:`adf_vio.experiments.simrun`), or on a rendered ASL folder (``mode='rendered'``, the real
front end). The axes (:data:`AXES`):

- ``attitude``: the filter starts in flight with the true velocity but its roll/pitch wrong
  by 0-20 deg (:func:`adf_vio.experiments.corrupt.tilted_start`); the initial attitude std says so
  (``init.orientation_var*``), the velocity std covers the velocity error the tilt makes;
- ``velocity``: the filter starts in flight with the true attitude and the velocity wrong by
  0-2 m/s (``init.velocity_body``, ``init.velocity_std`` saying so);
- ``velocity_untold``: the same start, but ``init.velocity_std`` left at its default, as a
  restarted node that is told nothing has it;
- ``outage``: every frame dropped for 0-4 s from the middle of the flight (IMU only), then
  tracking must resume (:func:`adf_vio.experiments.corrupt.drop_frames`);
- ``imu_rate``: the 200 Hz IMU decimated to 100, 50, 25 Hz (block means), frames at 20 Hz;
- ``track_swap``, ``imu_noise``: the robustness study's corruptions (swapped track ids,
  inflated IMU noise; :mod:`adf_vio.experiments.corrupt`);
- ``real_imu``: the semi-real flight (:func:`adf_vio.sim.make_sequence` with ``imu=``): EuRoC
  V1_01_easy in flight, level 0 with the synthetic IMU along its ground truth, level 1 with
  the real, recorded IMU (its own flight and window, whatever the other axes follow).

The other axes start as the package does (gravity from the first accelerometer samples, zero
velocity with a broad std). A run is scored as in the bench
(:func:`adf_vio.experiments.bench.score_run`:
RMS ATE after SE(3) alignment, position NEES in the filter's gauge, divergence by
:func:`adf_vio.eval.divergence.divergence_reason`). Levels shared by two axes (no outage = 200 Hz
= no swaps = noise x1; no tilt error = no velocity error) are run once (:func:`canonical`).

Runs go to joblib processes or a Dask cluster (:func:`run_study`); each finished run is one row
appended to ``results.csv`` at once, so an interrupted sweep resumes without redoing runs.
Every value in a row except the timing columns (:data:`TIMING_COLUMNS`) is a deterministic
function of the task.
"""

from __future__ import annotations

import csv
import functools
import heapq
import importlib
import math
import time
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from adf_vio.errors import ConfigError
from adf_vio.eval.divergence import DivergenceCriteria
from adf_vio.experiments.bench import BenchConfig


@dataclass(frozen=True)
class Axis:
    """One stress axis.

    Attributes:
        name: Axis name (the ``axis`` column).
        levels: The default levels.
        label: x-axis label of its figure.
        nominal: The level that means 'no stress' (shared with other axes, see :func:`canonical`;
            NaN: none).
    """

    name: str
    levels: tuple[float, ...]
    label: str
    nominal: float


#: The stress axes and their default levels.
AXES: dict[str, Axis] = {
    a.name: a
    for a in (
        Axis('attitude', (0.0, 2.0, 5.0, 10.0, 20.0), 'initial roll/pitch error [deg]', 0.0),
        Axis('velocity', (0.0, 0.5, 1.0, 2.0), 'initial velocity error [m/s]', 0.0),
        Axis(
            'velocity_untold',
            (0.0, 2.0, 3.0),
            'initial velocity error, std not told [m/s]',
            math.nan,
        ),
        Axis('outage', (0.0, 0.5, 1.0, 2.0, 4.0), 'camera outage mid-flight [s]', 0.0),
        Axis('imu_rate', (200.0, 100.0, 50.0, 25.0), 'IMU rate [Hz] (frames at 20 Hz)', 200.0),
        Axis('track_swap', (0.0, 0.05, 0.10, 0.15), 'proportion of swapped tracks', 0.0),
        Axis('imu_noise', (1.0, 2.0, 4.0, 8.0, 16.0), 'IMU noise density factor', 1.0),
        Axis('real_imu', (0.0, 1.0), 'IMU on V1_01_easy: 0 synthetic, 1 the real one', math.nan),
    )
}

#: The semi-real window of the ``real_imu`` axis: start after the ground truth's first pose [s]
#: (in flight).
REAL_IMU_START = 60.0

#: Axes whose runs start in flight from a given state (the others start as the package does).
FLIGHT_START_AXES = ('attitude', 'velocity', 'velocity_untold')

#: The configurations of the study (prediction-update).
CONFIGS: tuple[str, ...] = ('ekf-ekf', 'ukf-ekf', 'ekf-ukf', 'ukf-ukf', 'ukf-hybrid')

#: results.csv columns, in order.
COLUMNS: tuple[str, ...] = (
    'key',
    'axis',
    'level',
    'config',
    'seed',
    'mode',
    'window',
    'duration_s',
    'status',
    'diverged',
    'ate_rmse_m',
    'nees_position',
    'n_poses',
    'n_resets',
    'cpu_s',
    'wall_s',
)
#: Columns that depend on the machine, not on the task.
TIMING_COLUMNS: tuple[str, ...] = ('cpu_s', 'wall_s')

#: The window name of the simulator's procedural flight (no trajectory file).
PROCEDURAL = 'procedural'

#: How long to try to reach a Dask scheduler.
DASK_CONNECT_TIMEOUT = '20s'

#: Initial std floors of a start in flight: attitude [deg], velocity [m/s].
MIN_TILT_STD_DEG = 1.0
MIN_VELOCITY_STD = 0.05


def canonical(axis: str, level: float) -> tuple[str, float]:
    """The (axis, level) whose run stands for this one (the nominal levels are shared).

    The nominal ``outage``, ``imu_rate``, ``track_swap`` and ``imu_noise`` levels are one run
    (filed as ``outage`` 0); the nominal ``velocity`` level is the nominal ``attitude`` run.
    """
    ax = AXES[axis]
    if level == ax.nominal:
        return ('attitude', 0.0) if axis in FLIGHT_START_AXES else ('outage', 0.0)
    return axis, float(level)


@dataclass(frozen=True)
class StudyTask:
    """One run of the study.

    Attributes:
        axis: Stress axis (a key of :data:`AXES`).
        level: Its level.
        config: The configuration.
        seed: Seed of the simulation and of the stress.
        window: Projections: trajectory file followed (TUM or EuRoC CSV); rendered: ASL folder.
        start: Start in the trajectory [s] (projections).
        duration: Run length [s].
        mode: ``'projections'`` or ``'rendered'``.
        criteria: Divergence bounds.
        options_path: Base options YAML (None: the defaults).
        imu: A recorded IMU of the window's flight (``imu0/data.csv``): the semi-real mode.
    """

    axis: str
    level: float
    config: BenchConfig
    seed: int
    window: str
    start: float
    duration: float
    mode: str = 'projections'
    criteria: DivergenceCriteria = field(default_factory=DivergenceCriteria)
    options_path: str | None = None
    imu: str | None = None

    @property
    def window_name(self) -> str:
        """The flight's name: the file's stem (its folder's name for ``groundtruth.*``)."""
        p = Path(self.window)
        return p.parent.name if p.stem == 'groundtruth' else p.stem

    @property
    def key(self) -> str:
        """Unique key of the run in results.csv."""
        return (
            f'{self.mode}/{self.window_name}@{self.start:g}+{self.duration:g}/'
            f'{self.axis}/{self.level:g}/{self.config.name}/{self.seed}'
        )


def make_tasks(
    windows: Sequence[tuple[str, float]],
    *,
    axes: Sequence[str] | None = None,
    levels: Mapping[str, Sequence[float]] | None = None,
    configs: Sequence[str] = CONFIGS,
    seeds: int = 3,
    duration: float = 20.0,
    mode: str = 'projections',
    criteria: DivergenceCriteria | None = None,
    options_path: str | None = None,
    real_imu: tuple[str, str] | None = None,
) -> list[StudyTask]:
    """The runs of a sweep: window x seed x axis level (shared levels once) x configuration.

    Args:
        windows: (trajectory file or ASL folder, start [s]) per flight.
        axes: Axis names (default all of :data:`AXES`).
        levels: Levels per axis (default each axis's own).
        configs: Configuration names.
        seeds: Seeds 0 .. seeds-1.
        duration: Run length [s].
        mode: ``'projections'`` or ``'rendered'``.
        criteria: Divergence bounds.
        options_path: Base options YAML.
        real_imu: ``(imu0/data.csv, ground truth)`` of the recorded flight of the ``real_imu``
            axis (run on its own window from :data:`REAL_IMU_START`, once, not per window).

    Raises:
        ConfigError: An unknown axis, configuration or mode, no seeds, or the ``real_imu``
            axis without ``real_imu`` files or in the rendered mode.
    """
    if mode not in ('projections', 'rendered'):
        msg = f"study: mode must be 'projections' or 'rendered', got {mode!r}"
        raise ConfigError(msg)
    if seeds < 1:
        msg = f'study: --seeds must be >= 1, got {seeds}'
        raise ConfigError(msg)
    names = list(axes) if axes else list(AXES)
    for a in names:
        if a not in AXES:
            msg = f'study: unknown axis {a!r}; valid: {", ".join(AXES)}'
            raise ConfigError(msg)
    cfgs = [BenchConfig.parse(c) for c in configs]
    crit = criteria or DivergenceCriteria()
    runs: list[tuple[str, float]] = []
    for a in names:
        for lv in (levels or {}).get(a, AXES[a].levels):
            c = canonical(a, float(lv))
            if c not in runs:
                runs.append(c)
    real = [(a, lv) for a, lv in runs if a == 'real_imu']
    runs = [r for r in runs if r not in real]
    # seeds outside the levels: a worker process reuses its simulated flight (one per seed)
    tasks = [
        StudyTask(a, lv, cfg, seed, w, start, duration, mode, crit, options_path)
        for w, start in windows
        for seed in range(seeds)
        for a, lv in runs
        for cfg in cfgs
    ]
    if real:
        if mode != 'projections' or real_imu is None:
            msg = (
                'study: the real_imu axis needs the projections mode and the recorded IMU and '
                'ground truth of its flight (../shared/data/euroc/V1_01_easy_imu)'
            )
            raise ConfigError(msg)
        imu_csv, gt_file = real_imu
        for f in real_imu:
            if not Path(f).is_file():
                msg = f'study: real_imu axis: {f}: no such file'
                raise ConfigError(msg)
        tasks += [
            StudyTask(
                a,
                lv,
                cfg,
                seed,
                gt_file,
                REAL_IMU_START,
                duration,
                mode,
                crit,
                options_path,
                imu=imu_csv if lv >= 1.0 else None,
            )
            for seed in range(seeds)
            for a, lv in real
            for cfg in cfgs
        ]
    return tasks


# -- inputs -------------------------------------------------------------------------------------


class _Projections:
    """A flight's simulated IMU and landmark projections as a dataset (``stream()``).

    The projections are selected as in :func:`adf_vio.experiments.simrun.run_projections` (1500
    landmarks, 0.5 px noise, at most 150 per frame by a fixed priority) and given as
    :class:`~adf_vio.vio.frontend.FrameFeatures` items; :class:`_Passthrough` is their front end.
    """

    def __init__(
        self, trajectory: str, start: float, duration: float, seed: int, imu: str | None
    ) -> None:
        from adf_vio.geometry.camera import PinholeRadtan
        from adf_vio.sim import make_sequence
        from adf_vio.vio.frontend import FrameFeatures

        traj = None if trajectory == PROCEDURAL else trajectory
        seq = make_sequence(traj, start=start, duration=duration, seed=seed, render=False, imu=imu)
        n_landmarks, max_features = 1500, 150
        obs = seq.observations(seq.landmarks(n_landmarks, seed=seed), pixel_noise=0.5)
        c0 = PinholeRadtan.from_calibration(seq.calibration.cam0)
        c1 = PinholeRadtan.from_calibration(seq.calibration.cam1)
        priority = np.random.default_rng(seed).permutation(n_landmarks)
        self.frames = []
        for o in obs:
            sel = np.arange(o.ids.size)
            if sel.size > max_features:
                sel = np.sort(np.argsort(priority[o.ids])[:max_features])
            left, right = o.left[sel], o.right[sel]
            self.frames.append(
                FrameFeatures(
                    o.stamp_ns,
                    o.ids[sel].astype(np.int64),
                    left,
                    c0.undistort(left),
                    right,
                    c1.undistort(right),
                )
            )
        self.imu = list(seq.imu_samples())
        self.calibration = seq.calibration
        self.groundtruth = seq.groundtruth()
        self.duration_s = float(duration)
        self.name = seq.name

    def stream(self) -> Iterator[Any]:
        """IMU samples and frames in stamp order (a frame after the IMU sample of its stamp)."""
        return heapq.merge(self.imu, self.frames, key=lambda it: it.stamp_ns)


class _Passthrough:
    """The 'front end' of projected frames: they are already tracked."""

    def process(self, frame: Any) -> Any:
        return frame


@functools.lru_cache(maxsize=2)
def _projections(
    trajectory: str, start: float, duration: float, seed: int, imu: str | None = None
) -> _Projections:
    # shared by the runs of one worker process on the same flight and seed (read only)
    return _Projections(trajectory, start, duration, seed, imu)


def _rendered(source: str, duration: float) -> Any:
    from adf_vio.experiments.bench import FirstSeconds
    from adf_vio.io import open_dataset

    return FirstSeconds(open_dataset(source), duration)


def _stress_rng(task: StudyTask) -> np.random.Generator:
    """The stress's random generator: the same for every configuration of a run."""
    tag = zlib.crc32(f'{task.axis}/{task.level:g}'.encode())
    return np.random.default_rng([task.seed, tag])


def dataset_of(task: StudyTask) -> Any:
    """The task's input dataset (projections are cached per worker process)."""
    if task.mode == 'rendered':
        return _rendered(task.window, task.duration)
    return _projections(task.window, task.start, task.duration, task.seed, task.imu)


def stressed_inputs(task: StudyTask, dataset: Any) -> tuple[Any, Iterable[Any], Any]:
    """Options, input stream and front end of a task with its stress applied.

    Args:
        task: The run.
        dataset: Its dataset (:func:`dataset_of`).

    Returns:
        ``(options, stream, frontend)``.
    """
    from adf_vio.experiments import corrupt
    from adf_vio.experiments.bench import BenchTask, options_for

    options = options_for(BenchTask(task.window, task.config, task.options_path))
    frontend: Any
    if task.mode == 'rendered':
        from adf_vio.vio.frontend import FrontEnd

        frontend = FrontEnd(dataset.calibration, options.frontend)
    else:
        frontend = _Passthrough()
    rng = _stress_rng(task)
    axis, level = canonical(task.axis, task.level)
    items: Iterable[Any]
    if axis == 'imu_noise':
        items = corrupt.CorruptedDataset(dataset, level, seed=task.seed).stream()
    else:
        items = dataset.stream()
    if axis == 'track_swap':
        frontend = corrupt.SwappingFrontEnd(frontend, level, seed=task.seed)
    elif axis == 'outage' and level > 0:
        t0 = _first_stamp(dataset)
        mid = t0 + round(0.5 * task.duration * 1e9)
        items = corrupt.drop_frames(items, mid, mid + round(level * 1e9))
    elif axis == 'imu_rate':
        factor = round(dataset.calibration.imu.rate_hz / level)
        if factor < 1 or abs(dataset.calibration.imu.rate_hz / factor - level) > 1e-6 * level:
            msg = (
                f'study: IMU rate {level:g} Hz is not the {dataset.calibration.imu.rate_hz:g} Hz '
                'IMU divided by a whole number'
            )
            raise ConfigError(msg)
        items = corrupt.decimate_imu(items, factor)
    elif axis in FLIGHT_START_AXES:
        options, items = _flight_start(task, dataset, options, items, rng)
    return options, items, frontend


def _first_stamp(dataset: Any) -> int:
    gt = dataset.groundtruth
    return int(gt.stamps_ns[0]) if not callable(gt) else int(gt().stamps_ns[0])


def _flight_start(
    task: StudyTask, dataset: Any, options: Any, items: Iterable[Any], rng: np.random.Generator
) -> tuple[Any, Iterable[Any]]:
    """A start in flight: gravity (tilted by ``attitude`` deg) and the true body velocity
    (off by ``velocity`` m/s), with initial stds that say so."""
    from adf_vio.experiments import corrupt
    from adf_vio.geometry.quaternion import quat_to_rot
    from adf_vio.vio.options import Scalar, options_from_flat

    axis, level = canonical(task.axis, task.level)
    gt = dataset.groundtruth
    if gt.velocities is None:
        msg = f'study: {task.window} has no ground-truth velocities (needed to start in flight)'
        raise ConfigError(msg)
    imu_stamps = _imu_stamps(dataset, options)
    n = len(imu_stamps)
    k = int(np.clip(np.searchsorted(gt.stamps_ns, imu_stamps[-1]), 0, len(gt) - 1))
    R_WB = quat_to_rot(gt.orientations_wxyz[k])
    up_body = R_WB.T @ np.array([0.0, 0.0, 1.0])
    v_body = R_WB.T @ gt.velocities[k]
    tilt = math.radians(level) if axis == 'attitude' else 0.0
    dv = level if axis in ('velocity', 'velocity_untold') else 0.0
    direction = rng.normal(size=3)
    v0 = v_body + dv * direction / np.linalg.norm(direction)
    up = corrupt.tilted_gravity(up_body, tilt, rng)
    tilt_std = max(tilt, math.radians(MIN_TILT_STD_DEG))
    # the velocity error the attitude error makes in the world frame: |v| tilt
    v_std = max(dv, float(np.linalg.norm(v_body)) * tilt, MIN_VELOCITY_STD)
    flat: dict[str, Scalar] = {
        'init.orientation_var': tilt_std**2 / 4.0,
        'init.orientation_var_moving': tilt_std**2 / 4.0,
        'init.velocity_body': tuple(float(x) for x in v0),
        'init.velocity_std': v_std,
        'init.gyro_bias_from_rest': False,
    }
    if axis == 'velocity_untold':
        del flat['init.velocity_std']
    options = options_from_flat(flat, options)
    return options, corrupt.tilted_start(items, n, up, options.gravity)


def _imu_stamps(dataset: Any, options: Any) -> list[int]:
    """The stamps of the start-up window (:func:`adf_vio.vio.startup.window_complete`)."""
    from adf_vio.io.types import ImuSample
    from adf_vio.vio.startup import window_complete

    stamps: list[int] = []
    for item in dataset.stream():
        if isinstance(item, ImuSample):
            stamps.append(item.stamp_ns)
            if window_complete(options, len(stamps), stamps[-1] - stamps[0]):
                break
    return stamps


# -- one run ------------------------------------------------------------------------------------


def run_study_task(task: StudyTask) -> dict[str, str]:
    """Run one task in this process; its results.csv row (never raises for a bad run).

    A run that raises is recorded with ``status`` ``failed`` (and counts as diverged, as in the
    bench); ``diverged`` holds the divergence reason.
    """
    from adf_vio.experiments.bench import score_run
    from adf_vio.run.runner import run_stream
    from adf_vio.vio.estimator import Estimator

    t0 = time.perf_counter()
    c0 = time.process_time()
    row = {
        'key': task.key,
        'axis': task.axis,
        'level': f'{task.level:g}',
        'config': task.config.name,
        'seed': str(task.seed),
        'mode': task.mode,
        'window': task.window_name,
        'duration_s': f'{task.duration:g}',
    }
    try:
        dataset = dataset_of(task)
        options, items, frontend = stressed_inputs(task, dataset)
        est = Estimator(options, dataset.calibration, frontend=frontend)
        result = run_stream(est, items, progress=False)
        cov = np.asarray(result.covariances)
        rec = score_run(
            sequence=dataset.name,
            config=task.config.name,
            source=task.window,
            groundtruth=dataset.groundtruth,
            estimate=result.trajectory,
            position_covariances=cov[:, :3, :3] if cov.size else None,
            n_resets=len(result.resets),
            criteria=task.criteria,
        )
        status = 'ok' if rec.diverged is None else 'diverged'
        row.update(
            status=status,
            diverged=rec.diverged or '',
            ate_rmse_m='' if rec.ate_rmse_m is None else f'{rec.ate_rmse_m:.6f}',
            nees_position='' if math.isnan(rec.nees_position) else f'{rec.nees_position:.4f}',
            n_poses=str(rec.n_poses),
            n_resets=str(rec.n_resets),
        )
    except Exception as err:  # a stress run may fail in any way: recorded
        row.update(
            status='failed',
            diverged=f'failed: {type(err).__name__}: {err}'.replace('\n', ' ')[:200],
            ate_rmse_m='',
            nees_position='',
            n_poses='0',
            n_resets='0',
        )
    row['cpu_s'] = f'{time.process_time() - c0:.3f}'
    row['wall_s'] = f'{time.perf_counter() - t0:.3f}'
    return row


# -- the sweep ----------------------------------------------------------------------------------


def read_results(path: Path) -> list[dict[str, str]]:
    """The rows of a results.csv (empty when it does not exist).

    Raises:
        ConfigError: The file is not a study's results.csv.
    """
    if not path.is_file():
        return []
    with path.open(newline='') as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or 'key' not in reader.fieldnames:
            msg = f'{path}: not a study results.csv (no key column)'
            raise ConfigError(msg)
        return list(reader)


@dataclass
class SweepCounts:
    """What a sweep did.

    Attributes:
        total: Tasks asked for. skipped: Already in results.csv (``resume``).
        done: Runs finished and written. diverged: Of them, diverged (including failed).
        failed: Runs that raised (written, ``status`` failed). lost: Runs whose worker was lost
            (not written: a resume redoes them). wall_s: Wall time of the sweep [s].
    """

    total: int = 0
    skipped: int = 0
    done: int = 0
    diverged: int = 0
    failed: int = 0
    lost: int = 0
    wall_s: float = 0.0


def run_study(
    tasks: Sequence[StudyTask],
    results_path: Path,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool | None = None,
    worker: Callable[[StudyTask], dict[str, str]] = run_study_task,
) -> SweepCounts:
    """Run the tasks on joblib processes or Dask, appending each finished row to results.csv.

    Args:
        tasks: The runs.
        results_path: results.csv (created; with ``resume`` the runs in it are skipped).
        jobs: Local worker processes (joblib; and the workers of ``scheduler='local'``).
        scheduler: None: joblib processes; ``'local'``: a Dask ``LocalCluster`` of ``jobs``
            single-threaded worker processes; ``'tcp://HOST:PORT'``: a running Dask scheduler.
        resume: Keep results.csv and skip the runs it holds; otherwise it must not exist.
        progress: Show the tqdm bar (None: only on a terminal).
        worker: The function run per task (picklable).

    Returns:
        The counts.

    Raises:
        ConfigError: results.csv exists without ``resume``, jobs < 1, or Dask is missing or
            its scheduler unreachable.
    """
    from tqdm import tqdm

    if jobs < 1:
        msg = f'study: --jobs must be >= 1, got {jobs}'
        raise ConfigError(msg)
    if results_path.exists() and not resume:
        msg = f'{results_path} exists: use --resume to continue it (or remove it)'
        raise ConfigError(msg)
    done_keys = {r['key'] for r in read_results(results_path)}
    todo = [t for t in tasks if t.key not in done_keys]
    counts = SweepCounts(total=len(tasks), skipped=len(tasks) - len(todo))
    results_path.parent.mkdir(parents=True, exist_ok=True)
    new_file = not results_path.exists() or results_path.stat().st_size == 0
    t0 = time.perf_counter()
    disable = None if progress is None else not progress
    with results_path.open('a', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=list(COLUMNS))
        if new_file:
            writer.writeheader()
            f.flush()
        bar = tqdm(total=len(todo), desc='study', unit='run', disable=disable)

        def record(row: dict[str, str] | None) -> None:
            if row is None:
                counts.lost += 1
            else:
                writer.writerow(row)
                f.flush()
                counts.done += 1
                counts.diverged += row['status'] != 'ok'
                counts.failed += row['status'] == 'failed'
            bar.update(1)
            bar.set_postfix(
                done=counts.done,
                diverged=counts.diverged,
                failed=counts.failed + counts.lost,
                remaining=len(todo) - counts.done - counts.lost,
                refresh=False,
            )

        try:
            if scheduler is None:
                _run_joblib(todo, jobs, worker, record)
            else:
                _run_dask(todo, jobs, scheduler, worker, record)
        finally:
            bar.close()
    counts.wall_s = time.perf_counter() - t0
    return counts


def _run_joblib(
    todo: Sequence[StudyTask],
    jobs: int,
    worker: Callable[[StudyTask], dict[str, str]],
    record: Callable[[dict[str, str] | None], None],
) -> None:
    import joblib

    if jobs == 1:
        for t in todo:
            record(worker(t))
        return
    with joblib.parallel_config(backend='loky', n_jobs=jobs, inner_max_num_threads=1):
        parallel = joblib.Parallel(return_as='generator_unordered', batch_size=1)
        for row in parallel(joblib.delayed(worker)(t) for t in todo):
            record(row)


def _run_dask(
    todo: Sequence[StudyTask],
    jobs: int,
    scheduler: str,
    worker: Callable[[StudyTask], dict[str, str]],
    record: Callable[[dict[str, str] | None], None],
) -> None:
    try:
        distributed = importlib.import_module('dask.distributed')
    except ImportError:
        msg = "study: --scheduler needs dask.distributed: pip install 'dask[distributed]'"
        raise ConfigError(msg) from None
    import logging

    # the scheduler's and workers' INFO lines (start, stop, connections) are not the study's
    logging.getLogger('distributed').setLevel(logging.WARNING)
    cluster = None
    try:
        if scheduler == 'local':
            cluster = distributed.LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None
            )
            client = distributed.Client(cluster)
        else:
            client = distributed.Client(scheduler, timeout=DASK_CONNECT_TIMEOUT)
    except OSError as err:
        msg = f'study: cannot reach the Dask scheduler {scheduler}: {err}'
        raise ConfigError(msg) from None
    try:
        futures = [client.submit(worker, t, pure=False) for t in todo]
        for fut in distributed.as_completed(futures):
            try:
                row = fut.result()
            except Exception:  # a lost worker: counted, redone on resume
                row = None
            record(row)
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# -- summary ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LevelStats:
    """One axis level and configuration over its seeds (and windows).

    Attributes:
        mode: ``projections`` or ``rendered``. axis: Axis. level: Level. config: Configuration.
        runs: Runs. diverged: Diverged runs (failed ones included).
        ate_mean_m, ate_std_m: RMS ATE mean and std over the non-diverged runs [m] (NaN: none).
        nees_mean: Mean position NEES of the non-diverged runs (3 is consistent).
        cpu_s: Mean CPU time per run [s]. wall_s: Mean wall time per run [s].
        ates_m: The non-diverged runs' ATE by seed (for paired comparisons) [m].
    """

    mode: str
    axis: str
    level: float
    config: str
    runs: int
    diverged: int
    ate_mean_m: float
    ate_std_m: float
    nees_mean: float
    cpu_s: float
    wall_s: float
    ates_m: tuple[tuple[str, float], ...] = ()

    @property
    def divergence_rate(self) -> float:
        """Diverged / runs."""
        return self.diverged / self.runs if self.runs else float('nan')


def _num(text: str) -> float:
    return float(text) if text not in ('', None) else float('nan')


def summarise(rows: Sequence[dict[str, str]]) -> list[LevelStats]:
    """Per mode, axis (in :data:`AXES` order), level and configuration: the statistics.

    A shared run (:func:`canonical`) counts at the nominal level of every swept axis it stands
    for.
    """
    by_run: dict[tuple[str, str, float, str], list[dict[str, str]]] = {}
    for r in rows:
        by_run.setdefault((r['mode'], r['axis'], float(r['level']), r['config']), []).append(r)
    present = {(m, a, lv) for m, a, lv, _ in by_run}
    configs = list(dict.fromkeys(r['config'] for r in rows))
    out: list[LevelStats] = []
    nan = float('nan')
    for mode in dict.fromkeys(r['mode'] for r in rows):
        for name, ax in AXES.items():
            own = {lv for m, a, lv in present if m == mode and a == name}
            if not own:
                continue  # an axis not swept (its nominal level alone is another axis's run)
            levels = sorted(
                own | ({ax.nominal} if (mode, *canonical(name, ax.nominal)) in present else set()),
                key=lambda x: ax.levels.index(x) if x in ax.levels else len(ax.levels) + x,
            )
            for lv in levels:
                ca, cl = canonical(name, lv)
                for cfg in configs:
                    recs = by_run.get((mode, ca, cl, cfg), [])
                    if not recs:
                        continue
                    ok = [r for r in recs if r['status'] == 'ok']
                    ate = np.array([_num(r['ate_rmse_m']) for r in ok])
                    nees = np.array([_num(r['nees_position']) for r in ok])
                    out.append(
                        LevelStats(
                            mode=mode,
                            axis=name,
                            level=lv,
                            config=cfg,
                            runs=len(recs),
                            diverged=len(recs) - len(ok),
                            ate_mean_m=float(ate.mean()) if ate.size else nan,
                            ate_std_m=float(ate.std()) if ate.size else nan,
                            nees_mean=float(np.nanmean(nees)) if np.isfinite(nees).any() else nan,
                            cpu_s=float(np.mean([_num(r['cpu_s']) for r in recs])),
                            wall_s=float(np.mean([_num(r['wall_s']) for r in recs])),
                            ates_m=tuple(
                                (f'{r["window"]}/{r["seed"]}', _num(r['ate_rmse_m'])) for r in ok
                            ),
                        )
                    )
    return out


def format_table(stats: Sequence[LevelStats]) -> str:
    """The long table: one line per mode, axis, level and configuration."""
    lines = [
        f'{"mode":<11} {"axis":<10} {"level":>6} {"config":<10} {"runs":>4} {"div%":>5} '
        f'{"ATE mean":>9} {"ATE std":>8} {"NEES":>6} {"cpu s":>6}'
    ]
    for s in stats:
        lines.append(
            f'{s.mode:<11} {s.axis:<10} {s.level:>6g} {s.config:<10} {s.runs:>4d} '
            f'{100 * s.divergence_rate:>5.0f} {s.ate_mean_m:>9.4f} {s.ate_std_m:>8.4f} '
            f'{s.nees_mean:>6.2f} {s.cpu_s:>6.2f}'
        )
    return '\n'.join(lines) + '\n'


def format_markdown(stats: Sequence[LevelStats], what: str = 'ate') -> str:
    """The wide table: one row per axis level, one cell per configuration.

    Args:
        stats: From :func:`summarise`.
        what: ``'ate'``: ``ATE mean ± std (diverged/runs)`` [m] and the mean CPU time per run;
            ``'nees'``: the mean position NEES of the non-diverged runs.
    """
    cfgs = list(dict.fromkeys(s.config for s in stats))
    modes = list(dict.fromkeys(s.mode for s in stats))
    rows: dict[tuple[str, str, float], dict[str, LevelStats]] = {}
    for s in stats:
        rows.setdefault((s.mode, s.axis, s.level), {})[s.config] = s
    lead = '| Mode | Axis | Level | ' if len(modes) > 1 else '| Axis | Level | '
    tail = ' CPU s/run |' if what == 'ate' else ''
    lines = [
        lead + ' | '.join(cfgs) + ' |' + tail,
        '|' + ':---|' * (lead.count('|') - 2) + '---:|' * (len(cfgs) + 1 + (what == 'ate')),
    ]
    for (mode, axis, level), by_cfg in rows.items():
        cells = []
        for c in cfgs:
            q = by_cfg.get(c)
            if q is None:
                cells.append('')
            elif what == 'nees':
                cells.append('---' if math.isnan(q.nees_mean) else f'{q.nees_mean:.2f}')
            elif math.isnan(q.ate_mean_m):
                cells.append(f'--- ({q.diverged}/{q.runs})')
            else:
                cells.append(f'{q.ate_mean_m:.4f} ± {q.ate_std_m:.4f} ({q.diverged}/{q.runs})')
        head = f'| {mode} ' if len(modes) > 1 else ''
        head += f'| {axis} | {level:g} | '
        cpu = f' {np.mean([q.cpu_s for q in by_cfg.values()]):.2f} |' if what == 'ate' else ''
        lines.append(head + ' | '.join(cells) + ' |' + cpu)
    return '\n'.join(lines) + '\n'


#: The comparisons of :func:`contrasts`: (name, configuration, reference).
CONTRASTS: tuple[tuple[str, str, str], ...] = (
    ('prediction', 'ukf-ekf', 'ekf-ekf'),
    ('update', 'ekf-ukf', 'ekf-ekf'),
    ('both', 'ukf-ukf', 'ekf-ekf'),
    ('hybrid', 'ukf-hybrid', 'ukf-ekf'),
)


@dataclass(frozen=True)
class Contrast:
    """A configuration against its reference at one level.

    Attributes:
        mode, axis, level: The level. name: Which change (``prediction``, ``update``, ...).
        config, reference: The two configurations.
        delta_ate_m: Mean over the common non-diverged seeds of ATE(config) - ATE(reference) [m].
        delta_std_m: Std of those paired differences [m].
        n: Number of paired runs.
        spread_m: The larger of the two configurations' ATE stds (the seed spread) [m].
        delta_divergence: Divergence rate of config minus that of the reference.
        separated: The means differ by more than the seed spreads, ``|mean_a - mean_b| >
            std_a + std_b`` (at least two non-diverged runs of each), or the divergence rates
            differ.
    """

    mode: str
    axis: str
    level: float
    name: str
    config: str
    reference: str
    delta_ate_m: float
    delta_std_m: float
    n: int
    spread_m: float
    delta_divergence: float
    separated: bool


def contrasts(stats: Sequence[LevelStats]) -> list[Contrast]:
    """The :data:`CONTRASTS` at every level where both configurations ran."""
    idx = {(s.mode, s.axis, s.level, s.config): s for s in stats}
    out = []
    for mode, axis, level in dict.fromkeys((s.mode, s.axis, s.level) for s in stats):
        for name, cfg, ref in CONTRASTS:
            a, b = idx.get((mode, axis, level, cfg)), idx.get((mode, axis, level, ref))
            if a is None or b is None:
                continue
            ra, rb = dict(a.ates_m), dict(b.ates_m)
            d = np.array([ra[k] - rb[k] for k in ra if k in rb])
            dmean = float(d.mean()) if d.size else float('nan')
            ddiv = a.divergence_rate - b.divergence_rate
            # a spread needs two runs of each
            sep_ate = bool(
                len(ra) >= 2
                and len(rb) >= 2
                and abs(a.ate_mean_m - b.ate_mean_m) > a.ate_std_m + b.ate_std_m
            )
            out.append(
                Contrast(
                    mode,
                    axis,
                    level,
                    name,
                    cfg,
                    ref,
                    dmean,
                    float(d.std()) if d.size else float('nan'),
                    int(d.size),
                    max(a.ate_std_m, b.ate_std_m),
                    ddiv,
                    sep_ate or abs(ddiv) > 1e-12,
                )
            )
    return out


def format_contrasts(items: Sequence[Contrast]) -> str:
    """One line per contrast, ``*`` marking those outside the seed spread."""
    lines = [
        f'{"mode":<11} {"axis":<10} {"level":>6} {"change":<10} {"config vs reference":<22} '
        f'{"dATE mm":>8} {"+-":>6} {"n":>2} {"spread mm":>9} {"ddiv%":>6}'
    ]
    for c in items:
        mark = ' *' if c.separated else ''
        lines.append(
            f'{c.mode:<11} {c.axis:<10} {c.level:>6g} {c.name:<10} '
            f'{c.config + " vs " + c.reference:<22} {1e3 * c.delta_ate_m:>8.2f} '
            f'{1e3 * c.delta_std_m:>6.2f} {c.n:>2d} {1e3 * c.spread_m:>9.2f} '
            f'{100 * c.delta_divergence:>6.0f}{mark}'
        )
    return '\n'.join(lines) + '\n'


def plot_axes(stats: Sequence[LevelStats], folder: Path, prefix: str = 'study') -> list[Path]:
    """Per mode and axis, ``<prefix>_<axis>.png`` (``<prefix>_rendered_<axis>.png``): RMS ATE
    (mean +- std over the non-diverged runs) and divergence rate against the level, one line
    per configuration (the style of the paper's Figs. 3-4)."""
    from matplotlib.figure import Figure

    written = []
    for mode, axis in dict.fromkeys((s.mode, s.axis) for s in stats):
        pts = [s for s in stats if s.mode == mode and s.axis == axis]
        levels = list(dict.fromkeys(s.level for s in pts))
        x_of = {lv: float(i) for i, lv in enumerate(levels)}
        cfgs = list(dict.fromkeys(s.config for s in pts))
        fig = Figure(figsize=(10, 3.6), dpi=110, layout='constrained')
        ax_ate, ax_div = fig.subplots(1, 2)
        width = 0.3
        for j, cfg in enumerate(cfgs):
            rows = [s for s in pts if s.config == cfg]
            off = (j - (len(cfgs) - 1) / 2) * width / max(len(cfgs) - 1, 1)
            x = np.array([x_of[s.level] + off for s in rows])
            mean = np.array([s.ate_mean_m for s in rows])
            std = np.array([s.ate_std_m for s in rows])
            ax_ate.errorbar(x, mean, yerr=std, marker='o', ms=4, capsize=3, label=cfg)
            ax_div.plot(x, [100 * s.divergence_rate for s in rows], 'o-', ms=4, label=cfg)
        for a in (ax_ate, ax_div):
            a.set_xticks(range(len(levels)), [f'{lv:g}' for lv in levels])
            a.set_xlabel(AXES[axis].label)
            a.grid(alpha=0.3)
        runs = max(s.runs for s in pts)
        ax_ate.set_ylabel('RMS ATE [m] (non-diverged)')
        ax_ate.set_ylim(bottom=0)
        ax_ate.set_title(f'RMS ATE, mean +- std over {runs} runs per level', fontsize=9)
        ax_div.set_ylabel('diverged runs [%]')
        ax_div.set_ylim(-5, 105)
        ax_div.set_title('divergence rate', fontsize=9)
        ax_ate.legend(fontsize=7)
        name = f'{prefix}_{axis}.png' if mode == 'projections' else f'{prefix}_{mode}_{axis}.png'
        fig.suptitle(f'VIO stress study ({mode}): {AXES[axis].label}', fontsize=10)
        folder.mkdir(parents=True, exist_ok=True)
        fig.savefig(folder / name)
        written.append(folder / name)
    return written
