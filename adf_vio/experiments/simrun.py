"""Run the estimator on the simulator's landmark projections (no rendering, no front end).

The filter's own accuracy benchmark along real EuRoC flights: ``adf_vio.sim.make_sequence``
follows a ground-truth trajectory, 1500 landmarks on the scene's surfaces are projected into
both cameras (occlusion checked) with 0.5 px noise, at most 150 per frame (a fixed priority
per landmark, so that a landmark stays tracked while it is visible), and fed to
:meth:`~adf_vio.vio.estimator.Estimator.feed_features` after undistortion with the project's
camera model. Benchmark (the three shared windows, 60 s, both predictions)::

    python -m adf_vio.experiments.simrun --duration 60

**Semi-real mode** (the real EuRoC IMU, no rendering): with ``imu=`` (an ``imu0/data.csv``, an
ASL folder or a :class:`~adf_vio.sim.realimu.RecordedImu`) the recorded samples drive the
filter as they are and the landmarks are projected along the flight's ground truth in the IMU
frame (:func:`adf_vio.sim.make_sequence` with ``imu=``), in a few seconds of CPU per minute of
data. ``pixel_correlation`` gives the projections a KLT-like temporally correlated error.
The semi-real windows of V1_01_easy::

    python -m adf_vio.experiments.simrun --semi-real --duration 60
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from adf_vio.vio.options import Options

Array = npt.NDArray[np.float64]

#: The shared windows: trajectory file and start [s].
WINDOWS = (('MH_01_easy.txt', 20.0), ('V1_02_medium.csv', 10.0), ('V2_01_easy.csv', 10.0))
#: The semi-real windows of V1_01_easy (real IMU): start after the ground truth's first pose
#: [s]; the first starts at rest before take-off, the second in flight.
SEMI_REAL_STARTS = (0.0, 60.0)


def shared_euroc_dir() -> Path:
    """``../shared/data/euroc`` next to the repository (dev and CI machines)."""
    return Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'euroc'


def semi_real_files(euroc_dir: str | Path | None = None) -> tuple[Path, Path]:
    """``(imu0/data.csv, groundtruth.txt)`` of the shared ``V1_01_easy_imu`` recording."""
    root = Path(euroc_dir) if euroc_dir is not None else shared_euroc_dir()
    base = root / 'V1_01_easy_imu'
    return base / 'imu0' / 'data.csv', base / 'groundtruth.txt'


@dataclass(frozen=True)
class _Feats:
    ids: npt.NDArray[np.int64]
    left_norm: Array
    right_norm: Array


@dataclass
class SimRun:
    """Result of :func:`run_projections`.

    Attributes:
        outputs: The estimator's per-frame :class:`~adf_vio.vio.estimator.Output`.
        estimator: The :class:`~adf_vio.vio.estimator.Estimator` after the run (``reset_count``).
        ate_rmse: RMS ATE after SE(3) alignment [m].
        nees_position: Mean position NEES (3 dof) in the filter's gauge (first pose aligned).
        nees_orientation: Mean orientation NEES (3 dof), same gauge.
        filter_cpu_s: CPU time of the estimator alone [s].
        sequence: The simulated sequence (``sequence.alignment`` for a semi-real one).
        estimate: The estimated trajectory (one pose per output).
    """

    outputs: list[Any]
    estimator: Any
    ate_rmse: float
    nees_position: float
    nees_orientation: float
    filter_cpu_s: float
    sequence: Any = None
    estimate: Any = None


def run_projections(
    trajectory_file: str | Path | None,
    start: float,
    duration: float,
    options: Options,
    *,
    seed: int = 1,
    max_features: int = 150,
    pixel_noise: float = 0.5,
    pixel_correlation: float = 0.0,
    imu: Any = None,
    sequence: Any = None,
    accel_markov: tuple[float, float] | None = None,
    imu_seed: int | None = None,
) -> SimRun:
    """Simulate, run the estimator on the projections, evaluate (ATE; NEES at the first pose).

    Args:
        trajectory_file: Ground truth to follow (TUM or EuRoC state CSV), or a Trajectory;
            None: the procedural flight.
        start: Window start after its first pose [s].
        duration: Window length [s].
        options: Estimator options.
        seed: Seed of the simulator (IMU noise, scene), landmarks and pixel noise.
        max_features: Landmarks fed per frame at most (a fixed priority per landmark).
        pixel_noise: Pixel error std [px].
        pixel_correlation: Lag-1 frame-to-frame correlation of each landmark's pixel error
            (0: independent; a KLT front end: about 0.88).
        imu: A recorded IMU (``imu0/data.csv``, ASL folder or
            :class:`~adf_vio.sim.realimu.RecordedImu`) of the trajectory's flight: the
            semi-real mode (the recorded samples as they are, projections along the
            ground truth in the IMU frame). None: the synthetic IMU.
        sequence: An already made :class:`~adf_vio.sim.SimSequence` (with ``render=False``)
            to reuse instead of simulating (``trajectory_file``, ``start``, ``duration``,
            ``imu``, ``accel_markov`` and ``imu_seed`` are then ignored).
        accel_markov: ``(std, tau)`` of a slow accelerometer error on the synthetic IMU
            (:func:`~adf_vio.sim.make_sequence`); None: none.
        imu_seed: Another draw of the synthetic IMU's error (:func:`~adf_vio.sim.make_sequence`).

    Returns:
        The :class:`SimRun`.
    """
    from adf_vio.eval.metrics import ate, gauge_nees
    from adf_vio.geometry.camera import PinholeRadtan
    from adf_vio.io.types import ImuSample, Trajectory
    from adf_vio.run.order import in_imu_clock_order
    from adf_vio.sim import make_sequence
    from adf_vio.vio.estimator import Estimator

    seq = sequence
    if seq is None:
        seq = make_sequence(
            trajectory_file,
            start=start,
            duration=duration,
            seed=seed,
            render=False,
            imu=imu,
            accel_markov=accel_markov,
            imu_seed=imu_seed,
        )
    n_landmarks = 1500
    obs = seq.observations(
        seq.landmarks(n_landmarks, seed=seed),
        pixel_noise=pixel_noise,
        correlation=pixel_correlation,
    )
    c0 = PinholeRadtan.from_calibration(seq.calibration.cam0)
    c1 = PinholeRadtan.from_calibration(seq.calibration.cam1)
    est = Estimator(options, seq.sensor_calibration, frontend=object())
    # a fixed priority per landmark: the same landmarks stay selected while visible (tracks)
    priority = np.random.default_rng(seed).permutation(n_landmarks)

    outs = []
    cpu0 = time.process_time()
    o: Any  # an IMU sample or a frame's projections
    for o in in_imu_clock_order(_in_stamp_order(seq.imu_samples(), obs), est.frame_ready_ns):
        if isinstance(o, ImuSample):
            est.feed_imu(o)
            continue
        sel = np.arange(o.ids.size)
        if sel.size > max_features:
            sel = np.sort(np.argsort(priority[o.ids])[:max_features])
        f = _Feats(
            o.ids[sel].astype(np.int64), c0.undistort(o.left[sel]), c1.undistort(o.right[sel])
        )
        out = est.feed_features(o.stamp_ns, f)
        if out is not None:
            outs.append(out)
    cpu = time.process_time() - cpu0
    tr = Trajectory(
        np.array([o.stamp_ns for o in outs]),
        np.array([o.position for o in outs]),
        np.array([o.orientation_wxyz for o in outs]),
    )
    r = ate(seq.groundtruth(), tr)
    n_p, n_o = gauge_nees(r, tr, np.array([o.pose_covariance for o in outs]))
    assert n_o is not None  # pose covariances give both
    return SimRun(outs, est, r.stats.rmse, n_p.mean, n_o.mean, cpu, seq, tr)


def _in_stamp_order(imu: Iterable[Any], obs: list[Any]) -> Iterator[Any]:
    """IMU samples and a frame's projections in stamp order (IMU first on equal stamps)."""
    j = 0
    for s in imu:
        yield s
        while j < len(obs) and obs[j].stamp_ns <= s.stamp_ns:
            yield obs[j]
            j += 1


def _parser() -> argparse.ArgumentParser:
    """The command line of ``python -m adf_vio.experiments.simrun``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--groundtruth-dir', default=None)
    parser.add_argument('--update', default='ekf')
    parser.add_argument('--predictions', nargs='+', default=['ekf', 'ukf'])
    parser.add_argument(
        '--semi-real',
        action='store_true',
        help='the V1_01_easy windows with the real IMU (../shared/data/euroc/V1_01_easy_imu)',
    )
    parser.add_argument('--pixel-noise', type=float, default=0.5, help='[px]')
    parser.add_argument(
        '--pixel-correlation', type=float, default=0.0, help='lag-1 correlation of the errors'
    )
    parser.add_argument(
        '--accel-markov',
        type=float,
        nargs=2,
        metavar=('STD', 'TAU'),
        help='a slow accelerometer error on the synthetic IMU [m/s^2, s] (adf-vio simulate)',
    )
    parser.add_argument(
        '--imu-seeds',
        type=int,
        nargs='+',
        default=[None],
        metavar='K',
        help='draws of the synthetic IMU error along each flight (default: the standard one, '
        'which is draw 1: the simulator seed of these runs)',
    )
    parser.add_argument(
        '--set',
        nargs='*',
        default=[],
        metavar='KEY=VALUE',
        help='options overrides, dotted keys (noise.noise_scale=4)',
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Benchmark: the windows, ekf and ukf prediction; prints one line per run."""
    import os

    parser = _parser()
    args = parser.parse_args(argv)
    if args.semi_real and (args.accel_markov or args.imu_seeds != [None]):
        parser.error(
            '--accel-markov and --imu-seeds draw a synthetic IMU; --semi-real uses a real one'
        )
    from adf_vio.sim.imu import markov_parameters_ok

    if args.accel_markov and not markov_parameters_ok(*args.accel_markov):
        parser.error('--accel-markov STD TAU: give a std >= 0 [m/s^2] and a time > 0 [s]')
    if any(k is not None and k < 0 for k in args.imu_seeds):
        parser.error('--imu-seeds: give seeds of 0 or more')
    import yaml

    from adf_vio.vio.options import options_from_flat

    overrides = {}
    for item in args.set:
        key, _, value = item.partition('=')
        overrides[key] = yaml.safe_load(value)
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    runs: list[tuple[Path, float, Path | None, int | None]] = []
    if args.semi_real:
        imu_csv, gt_file = semi_real_files()
        runs = [(gt_file, s, imu_csv, None) for s in SEMI_REAL_STARTS]
    else:
        gt_dir = (
            Path(args.groundtruth_dir)
            if args.groundtruth_dir
            else shared_euroc_dir() / 'groundtruth'
        )
        runs = [(gt_dir / n, s, None, k) for n, s in WINDOWS for k in args.imu_seeds]
    markov = tuple(args.accel_markov) if args.accel_markov else None
    slow = (
        '' if markov is None else f' with a slow accel error {markov[0]:g} m/s^2, {markov[1]:g} s'
    )
    for gt_file, start, imu, imu_seed in runs:
        seq = None
        for pred in args.predictions:
            opts = options_from_flat(
                {**overrides, 'prediction': pred, 'update': args.update}, Options()
            )
            r = run_projections(
                gt_file,
                start,
                args.duration,
                opts,
                imu=imu,
                sequence=seq,
                pixel_noise=args.pixel_noise,
                pixel_correlation=args.pixel_correlation,
                accel_markov=markov,
                imu_seed=imu_seed,
            )
            seq = r.sequence
            if seq.alignment is not None and pred == args.predictions[0]:
                print(seq.alignment.summary())
            print(
                f'{gt_file.stem}{" (real IMU)" if imu else ""}'
                f'{"" if imu_seed is None else f" IMU draw {imu_seed}"}'
                f'{slow}'
                f' from {start:g} s, '
                f'{args.duration:g} s, prediction {pred}, update '
                f'{args.update}: RMS ATE {r.ate_rmse:.4f} m, NEES position '
                f'{r.nees_position:.2f} orientation {r.nees_orientation:.2f}, resets '
                f'{r.estimator.reset_count}, filter CPU {r.filter_cpu_s:.1f} s',
                flush=True,
            )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
