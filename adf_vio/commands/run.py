"""``adf-vio run``: run the estimator offline on an ASL folder or a bag."""

from __future__ import annotations

import argparse

HELP = 'run the estimator offline on an ASL folder or a bag'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument('source', help='EuRoC ASL folder, ROS 2 bag folder or ROS 1 .bag')
    parser.add_argument(
        '--config',
        help='options YAML (default: the built-in defaults; config/fast.yaml: the speed preset, '
        '1.15-1.20x the speed from bags for an RMS ATE about 7 %% higher)',
    )
    parser.add_argument(
        '--calibration',
        help="calibration YAML or EuRoC mav0 folder (default: the source's own sensor.yaml)",
    )
    parser.add_argument('--prediction', choices=('ekf', 'ukf'), help='override the prediction')
    parser.add_argument(
        '--update', choices=('ekf', 'ukf', 'hybrid'), help='override the visual update'
    )
    parser.add_argument('--out', required=True, help='output trajectory (TUM format)')
    parser.add_argument('--stats', help='write a JSON summary (ATE, timings, resets) here')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument(
        '--track-ahead',
        type=int,
        default=0,
        metavar='N',
        help='read and track up to N items ahead in a worker thread (the same results; '
        'default 0: one thread, which used less CPU and less wall time on a 2-core machine)',
    )
    parser.add_argument(
        '--track-process',
        action='store_true',
        help='read and track in a second process while the filter runs (the same results; '
        'from bags about 1.2x the speed at the same CPU, for about twice the memory)',
    )
    # --serial (the former opt-out of tracking ahead) is the default now: kept as --track-ahead 0
    parser.add_argument(
        '--serial', dest='track_ahead', action='store_const', const=0, help=argparse.SUPPRESS
    )


def _single_threaded_blas() -> None:
    """Small-matrix filter math is several times faster with one BLAS thread (measured:
    a 19x19 triangular solve 170 us -> 38 us with OpenBLAS on 2 cores). Only effective
    before numpy is imported; an explicit user setting wins."""
    import os

    for var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(var, '1')


def run(args: argparse.Namespace) -> int:
    """Run, write the trajectory, print ATE (when ground truth exists), timings, speed."""
    _single_threaded_blas()
    import dataclasses
    import json
    import logging
    from pathlib import Path

    from adf_vio.io import open_dataset, write_tum
    from adf_vio.run.runner import groundtruth_of, run_dataset
    from adf_vio.vio.calib import format_calibration
    from adf_vio.vio.options import Options, load_options

    log = logging.getLogger(__name__)
    opts = load_options(args.config) if args.config else Options()
    if args.prediction:
        opts = dataclasses.replace(opts, prediction=args.prediction)
    if args.update:
        opts = dataclasses.replace(opts, update=args.update)
    ds = open_dataset(args.source, calibration=args.calibration)
    log.info('running %s (prediction %s, update %s)', args.source, opts.prediction, opts.update)
    result = run_dataset(
        ds,
        opts,
        progress=not args.no_progress,
        track_ahead=args.track_ahead,
        track_process=args.track_process,
    )
    write_tum(args.out, result.trajectory)
    summary = result.summary()
    summary.update(
        {'source': str(args.source), 'prediction': opts.prediction, 'update': opts.update}
    )
    print(f'poses: {len(result.trajectory)} written to {args.out}')
    gt = groundtruth_of(ds)
    if gt is not None and len(result.trajectory) >= 3:
        from adf_vio.eval.metrics import ate, gauge_nees

        res = ate(gt, result.trajectory)
        summary['ate_rmse_m'] = res.stats.rmse
        print(f'RMS ATE (SE(3)): {res.stats.rmse:.4f} m over {res.errors.size} poses')
        try:
            n_p, n_o = gauge_nees(res, result.trajectory, result.covariances)
            assert n_o is not None  # pose covariances give both
            summary['nees_position'] = n_p.mean
            summary['nees_orientation'] = n_o.mean
            print(
                f'NEES (first-pose yaw + position alignment): position {n_p.mean:.2f}, '
                f'orientation {n_o.mean:.2f} (3 dof each, ideal 3)'
            )
        except Exception as exc:
            log.warning('NEES not computed: %s', exc)
    else:
        print('RMS ATE: no ground truth in the source')
    st = result.stage_ms
    print('per frame [ms]: ' + ', '.join(f'{k} {v:.2f}' for k, v in st.items()))
    rtf_cpu = result.data_s / result.cpu_s if result.cpu_s > 0 else float('inf')
    print(
        f'real-time factor: {result.realtime_factor:.2f}x wall ({result.data_s:.1f} s of data '
        f'in {result.wall_s:.1f} s), {rtf_cpu:.2f}x CPU ({result.cpu_s:.1f} s CPU)'
    )
    print(
        f'status: {result.status_counts}, resets: {len(result.resets)}'
        + ''.join(f'\n  reset at {s * 1e-9:.2f} s: {r}' for s, r in result.resets)
    )
    if result.extra.get('online_calibration'):
        print(format_calibration(result.extra['online_calibration']))
    if result.extra.get('imu_noise'):
        from adf_vio.vio.adaptive import format_noise

        print(format_noise(result.extra['imu_noise']))
    if result.extra.get('skipped_frames'):
        print(f'frames skipped as bad input: {result.extra["skipped_frames"]} (see the warnings)')
    print(f'peak RSS: {result.peak_rss_mb:.0f} MB')
    if args.stats:
        Path(args.stats).parent.mkdir(parents=True, exist_ok=True)
        Path(args.stats).write_text(json.dumps(summary, indent=2, default=float) + '\n')
    return 0
