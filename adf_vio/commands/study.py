"""``adf-vio study``: the VIO stress study (where moment matching matters), on joblib or Dask.

Writes ``DIR/results.csv`` (one row per run, appended as runs finish; ``--resume`` continues
an interrupted sweep), ``DIR/summary.md`` (the wide table), ``DIR/contrasts.txt`` and
``DIR/study_<axis>.png`` (ATE and divergence rate against each axis, one line per
configuration), and prints the summary table and the contrasts (see
:mod:`adf_vio.experiments.study`).
"""

from __future__ import annotations

import argparse

HELP = 'stress study of the VIO: EKF vs moment matching over stress axes (joblib or Dask)'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    from adf_vio.experiments.study import AXES, CONFIGS

    parser.add_argument('--out', required=True, help='output directory (created)')
    parser.add_argument(
        '--trajectory',
        action='append',
        metavar='FILE[@START]',
        help='a ground-truth flight to follow (TUM or EuRoC CSV), from START s (default 0); '
        "repeatable; default: the simulator's procedural flight",
    )
    parser.add_argument(
        '--rendered',
        nargs='+',
        metavar='SOURCE',
        help='run on these rendered sequences (ASL folders or bags with ground truth and '
        'velocities) through the real front end, instead of projections',
    )
    parser.add_argument(
        '--axes',
        nargs='+',
        choices=list(AXES),
        help='axes to sweep (default: all; real_imu only when its recording is there)',
    )
    parser.add_argument(
        '--real-imu',
        metavar='DIR',
        help='the recorded flight of the real_imu axis: DIR/imu0/data.csv and '
        'DIR/groundtruth.txt (default: ../shared/data/euroc/V1_01_easy_imu)',
    )
    parser.add_argument(
        '--levels',
        action='append',
        metavar='AXIS=L1,L2,...',
        help='levels of one axis (repeatable), e.g. attitude=0,10,20',
    )
    parser.add_argument(
        '--configs',
        nargs='+',
        default=list(CONFIGS),
        metavar='PRED-UPD',
        help=f'configurations (default: {" ".join(CONFIGS)})',
    )
    parser.add_argument('--seeds', type=int, default=3, help='seeds per level (default 3)')
    parser.add_argument('--duration', type=float, default=20.0, help='run length [s] (default 20)')
    parser.add_argument('--config', help='base estimator options YAML (default: the defaults)')
    parser.add_argument('--jobs', type=int, default=1, help='local worker processes (default 1)')
    parser.add_argument(
        '--scheduler',
        help="run on Dask: 'local' starts a LocalCluster of --jobs workers, or a scheduler "
        'address tcp://HOST:PORT (default: joblib processes)',
    )
    parser.add_argument(
        '--resume', action='store_true', help='continue DIR/results.csv, skipping finished runs'
    )
    parser.add_argument('--max-ate', type=float, default=1.0, help='divergence: ATE bound [m]')
    parser.add_argument(
        '--max-std', type=float, default=5.0, help='divergence: position std bound [m]'
    )
    parser.add_argument('--figures', help='also write the figures to this folder')


def _levels(texts: list[str] | None) -> dict[str, list[float]]:
    from adf_vio.errors import ConfigError
    from adf_vio.experiments.study import AXES

    out: dict[str, list[float]] = {}
    for text in texts or []:
        name, sep, values = text.partition('=')
        if not sep or name not in AXES:
            valid = ', '.join(AXES)
            msg = f'study: --levels {text!r}: expected AXIS=L1,L2 with AXIS one of {valid}'
            raise ConfigError(msg)
        try:
            out[name] = [float(v) for v in values.split(',') if v.strip()]
        except ValueError:
            msg = f'study: --levels {text!r}: the levels must be numbers'
            raise ConfigError(msg) from None
    return out


def _windows(args: argparse.Namespace) -> list[tuple[str, float]]:
    from pathlib import Path

    from adf_vio.errors import ConfigError

    if args.rendered:
        return [(str(s), 0.0) for s in args.rendered]
    if not args.trajectory:
        from adf_vio.experiments.study import PROCEDURAL

        return [(PROCEDURAL, 0.0)]
    out = []
    for text in args.trajectory:
        path, _, start = text.partition('@')
        if not Path(path).is_file():
            msg = f'study: {path}: no such trajectory file'
            raise ConfigError(msg)
        try:
            out.append((path, float(start) if start else 0.0))
        except ValueError:
            msg = f'study: --trajectory {text!r}: START must be a number of seconds'
            raise ConfigError(msg) from None
    return out


def _real_imu(args: argparse.Namespace) -> tuple[str, str] | None:
    """The real_imu axis's (imu0/data.csv, groundtruth.txt), None when absent (default)."""
    from pathlib import Path

    from adf_vio.experiments.simrun import semi_real_files

    if args.real_imu:
        base = Path(args.real_imu)
        files = (base / 'imu0' / 'data.csv', base / 'groundtruth.txt')
    else:
        files = semi_real_files()
        if not all(f.is_file() for f in files):
            return None
    return str(files[0]), str(files[1])


def run(args: argparse.Namespace) -> int:
    """Run the sweep, write the outputs, print the summary."""
    import os
    import sys
    import time
    from pathlib import Path

    from adf_vio.eval.divergence import DivergenceCriteria
    from adf_vio.experiments import study

    out = Path(args.out)
    real_imu = _real_imu(args)
    axes = args.axes
    if not axes:
        axes = [a for a in study.AXES if a != 'real_imu' or real_imu is not None]
    tasks = study.make_tasks(
        _windows(args),
        axes=axes,
        levels=_levels(args.levels),
        configs=args.configs,
        seeds=args.seeds,
        duration=args.duration,
        mode='rendered' if args.rendered else 'projections',
        criteria=DivergenceCriteria(max_ate_m=args.max_ate, max_position_std_m=args.max_std),
        options_path=args.config,
        real_imu=real_imu,
    )
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    where = f'Dask ({args.scheduler})' if args.scheduler else 'joblib'
    print(f'study: {len(tasks)} runs on {where} with {args.jobs} worker(s)', flush=True)
    t0 = time.perf_counter()
    counts = study.run_study(
        tasks,
        out / 'results.csv',
        jobs=args.jobs,
        scheduler=args.scheduler,
        resume=args.resume,
        progress=sys.stderr.isatty(),
    )
    rows = study.read_results(out / 'results.csv')
    keys = {t.key for t in tasks}
    rows = [r for r in rows if r['key'] in keys]
    stats = study.summarise(rows)
    con = study.contrasts(stats)
    print(study.format_table(stats), end='')
    print('\ncontrasts (paired over seeds; * = outside the seed spread or divergence differs):')
    print(study.format_contrasts(con), end='')
    (out / 'summary.md').write_text(
        'RMS ATE [m], mean ± std over the non-diverged runs (diverged/runs)\n\n'
        + study.format_markdown(stats)
        + '\nPosition NEES (mean over the non-diverged runs; 3 is consistent)\n\n'
        + study.format_markdown(stats, 'nees')
    )
    (out / 'contrasts.txt').write_text(study.format_contrasts(con))
    figs = study.plot_axes(stats, out)
    if args.figures:
        figs += study.plot_axes(stats, Path(args.figures))
    elapsed = time.perf_counter() - t0
    print(
        f'{counts.done} runs done ({counts.diverged} diverged, {counts.failed} failed, '
        f'{counts.lost} lost), {counts.skipped} already in results.csv; '
        f'{elapsed:.1f} s wall ({counts.wall_s:.1f} s for the runs)'
    )
    print(f'wrote {out / "results.csv"}, summary.md, contrasts.txt and {len(figs)} figures')
    return 1 if counts.lost else 0
