"""Run the estimator on the simulator's landmark projections (no rendering, no front end).

The filter's own accuracy benchmark along real EuRoC flights: ``adf_vio.sim.make_sequence``
follows a ground-truth trajectory, 1500 landmarks on the scene's surfaces are projected into
both cameras (occlusion checked) with 0.5 px noise, at most 150 per frame (a fixed priority
per landmark, so that a landmark stays tracked while it is visible), and fed to
:meth:`~adf_vio.vio.estimator.Estimator.feed_features` after undistortion with the project's
camera model. Benchmark (the three shared windows, 60 s, both predictions)::

    python -m adf_vio.eval.simrun --duration 60
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from adf_vio.vio.options import Options

Array = npt.NDArray[np.float64]

#: The shared windows: trajectory file and start [s].
WINDOWS = (('MH_01_easy.txt', 20.0), ('V1_02_medium.csv', 10.0), ('V2_01_easy.csv', 10.0))


@dataclass(frozen=True)
class _Feats:
    ids: npt.NDArray[np.int64]
    left_norm: Array
    right_norm: Array


@dataclass
class SimRun:
    """Result of :func:`run_projections`."""

    outputs: list[Any]
    estimator: Any
    ate_rmse: float
    nees_position: float
    nees_orientation: float
    filter_cpu_s: float


def run_projections(
    trajectory_file: str | Path,
    start: float,
    duration: float,
    options: Options,
    *,
    seed: int = 1,
    max_features: int = 150,
    pixel_noise: float = 0.5,
) -> SimRun:
    """Simulate, run the estimator on the projections, evaluate (ATE; NEES at the first pose)."""
    from adf_vio.eval.align import Alignment
    from adf_vio.eval.metrics import ate, pose_nees
    from adf_vio.geometry.camera import PinholeRadtan
    from adf_vio.io.types import Trajectory
    from adf_vio.sim import make_sequence
    from adf_vio.vio.estimator import Estimator
    from adf_vio.vio.runner import first_pose_alignment

    seq = make_sequence(trajectory_file, start=start, duration=duration, seed=seed, render=False)
    n_landmarks = 1500
    obs = seq.observations(seq.landmarks(n_landmarks, seed=seed), pixel_noise=pixel_noise)
    c0 = PinholeRadtan.from_calibration(seq.calibration.cam0)
    c1 = PinholeRadtan.from_calibration(seq.calibration.cam1)
    est = Estimator(options, seq.calibration, frontend=object())
    # a fixed priority per landmark: the same landmarks stay selected while visible (tracks)
    priority = np.random.default_rng(seed).permutation(n_landmarks)
    outs = []
    j = 0
    cpu0 = time.process_time()
    for s in seq.imu_samples():
        est.feed_imu(s)
        while j < len(obs) and obs[j].stamp_ns <= s.stamp_ns:
            o = obs[j]
            j += 1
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
    idx = np.searchsorted(tr.stamps_ns, r.stamps_ns)
    sub = Trajectory(tr.stamps_ns[idx], tr.positions[idx], tr.orientations_wxyz[idx])
    C = np.array([o.pose_covariance for o in outs])[idx]
    R, t = first_pose_alignment(
        sub.positions, r.ref.positions, sub.orientations_wxyz, r.ref.orientations_wxyz
    )
    n_p, n_o = pose_nees(r.ref, sub, C, Alignment(R, t, 1.0, 'se3'))
    return SimRun(outs, est, r.stats.rmse, n_p.mean, n_o.mean, cpu)


def main(argv: list[str] | None = None) -> int:
    """Benchmark: the three windows, ekf and ukf prediction; prints one line per run."""
    import os

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--groundtruth-dir', default=None)
    parser.add_argument('--update', default='ekf')
    args = parser.parse_args(argv)
    gt_dir = (
        Path(args.groundtruth_dir)
        if args.groundtruth_dir
        else Path(__file__).resolve().parents[2].parent
        / 'shared'
        / 'data'
        / 'euroc'
        / 'groundtruth'
    )
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    for name, start in WINDOWS:
        for pred in ('ekf', 'ukf'):
            r = run_projections(
                gt_dir / name, start, args.duration, Options(prediction=pred, update=args.update)
            )
            print(
                f'{name} from {start:g} s, {args.duration:g} s, prediction {pred}, update '
                f'{args.update}: RMS ATE {r.ate_rmse:.4f} m, NEES position '
                f'{r.nees_position:.2f} orientation {r.nees_orientation:.2f}, resets '
                f'{r.estimator.reset_count}, filter CPU {r.filter_cpu_s:.1f} s',
                flush=True,
            )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
