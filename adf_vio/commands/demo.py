"""``adf-vio demo``: simulate a short EuRoC-like sequence, run the estimator, print its ATE."""

from __future__ import annotations

import argparse

HELP = 'simulate a short EuRoC-like sequence, run the estimator, print its ATE'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument('--duration', type=float, default=8.0, help='sequence length [s]')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed')
    parser.add_argument('--prediction', choices=('ekf', 'ukf'), default='ukf')
    parser.add_argument('--update', choices=('ekf', 'ukf', 'hybrid'), default='ekf')
    parser.add_argument('--keep', help='write the sequence here (default: a temporary folder)')


def run(args: argparse.Namespace) -> int:
    """Simulate into a folder (ASL), run the estimator on it, print the RMS ATE."""
    import os

    for var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(var, '1')
    import tempfile
    import time
    from pathlib import Path

    from adf_vio.eval.metrics import ate
    from adf_vio.io import AslWriter, open_dataset
    from adf_vio.io.types import StereoFrame
    from adf_vio.sim import make_sequence
    from adf_vio.vio.options import FrontEndOptions, Options
    from adf_vio.vio.runner import groundtruth_of, run_dataset

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='adf_vio_demo_') as tmp:
        folder = Path(args.keep) if args.keep else Path(tmp) / 'demo'
        seq = make_sequence(None, duration=args.duration, seed=args.seed, name='demo')
        print(f'simulating {args.duration:g} s of a procedural flight into {folder} ...')
        with AslWriter(folder, seq.calibration, overwrite=True) as writer:
            for item in seq.stream():
                if isinstance(item, StereoFrame):
                    writer.write_stereo(item)
                else:
                    writer.write_imu(item)
            writer.write_groundtruth(seq.groundtruth())
        t_sim = time.perf_counter() - t0
        ds = open_dataset(folder)
        # The render is noise-free: where the flight starts slowly, consecutive frames can be
        # equal to the bit, which a real camera's noise never is; track them as images (zero
        # flow), not as a frozen camera driver (the default, with its warning).
        opts = Options(
            prediction=args.prediction,
            update=args.update,
            frontend=FrontEndOptions(drop_frozen=False),
        )
        result = run_dataset(ds, opts, progress=True)
        gt = groundtruth_of(ds)
        if gt is None or len(result.trajectory) < 3:
            print('demo: no trajectory to evaluate')
            return 1
        res = ate(gt, result.trajectory)
    print(
        f'prediction {opts.prediction}, update {opts.update}: RMS ATE {res.stats.rmse:.4f} m '
        f'over {len(result.trajectory)} poses, resets {len(result.resets)}, '
        f'real-time factor {result.realtime_factor:.2f}x '
        f'(simulation {t_sim:.0f} s, total {time.perf_counter() - t0:.0f} s)'
    )
    return 0
