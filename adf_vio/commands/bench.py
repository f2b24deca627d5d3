"""``adf-vio bench``: run EKF and moment-matching configurations; write the ATE table.

Every configuration runs on every sequence as its own process (joblib; ``--backend`` picks
local processes or a dask / ray cluster). Writes ``DIR/table.md`` and ``DIR/table.csv`` (the
paper's Table I: RMS ATE [m] after SE(3) alignment; ``---`` = diverged, left out of the
statistics and counted), ``DIR/runs.csv`` / ``runs.json`` (per run: ATE, RPE, NEES, timings,
real-time factor, divergence reason), ``DIR/<sequence>/<config>.tum`` and the plots
``DIR/bench_*.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HELP = 'run EKF and moment-matching configurations on sequences; write the ATE table'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    _add_sequence_arguments(parser)
    parser.add_argument(
        '--configs',
        nargs='+',
        metavar='PRED-UPD',
        help='configurations, prediction-update (default: ekf-ekf ukf-ekf ekf-ukf ukf-ukf '
        'ukf-hybrid)',
    )
    parser.add_argument('--config', metavar='YAML', help='base estimator options file')
    parser.add_argument(
        '--gt-dir',
        metavar='DIR',
        help="ground truth per source from DIR/<name>.csv|.txt|.tum instead of the sources' "
        'own (EuRoC bags carry no Odometry ground truth)',
    )
    parser.add_argument(
        '--readme',
        metavar='FILE',
        help='replace the table between <!-- bench-table:start/end --> in FILE (README.md)',
    )
    parser.add_argument(
        '--duration',
        type=float,
        metavar='S',
        help='run only the first S seconds of each sequence (default: all)',
    )
    parser.add_argument('--jobs', type=int, default=1, help='parallel runs (default 1)')
    parser.add_argument(
        '--backend',
        default='loky',
        choices=('loky', 'multiprocessing', 'threading', 'dask', 'ray'),
        help='joblib backend (default loky: local processes)',
    )
    parser.add_argument('--address', help='dask scheduler / ray cluster address')
    _add_study_arguments(parser)


def _add_sequence_arguments(parser: argparse.ArgumentParser) -> None:
    """The sources and the generated sequences."""
    parser.add_argument('sources', nargs='*', metavar='SOURCE', help='ASL folders or bags')
    parser.add_argument('--out', required=True, metavar='DIR', help='output folder')
    parser.add_argument(
        '--simulate',
        action='store_true',
        help='add the three standard synthetic sequences (generated once, cached in '
        'DIR/sequences): MH_01_easy from 20 s, V1_02_medium and V2_01_easy from 10 s',
    )
    parser.add_argument(
        '--hard',
        action='store_true',
        help='with --simulate, also the hard variants (<name>_hard: image noise 3 grey levels, '
        'exposure drift and steps differing between the cameras, vignetting, 5 ms motion '
        'blur), hardened from the plain images',
    )
    parser.add_argument(
        '--imu-seeds',
        type=int,
        nargs='+',
        default=[],
        metavar='K',
        help='with --simulate, also each synthetic sequence (and hard variant) with its IMU '
        'error (white noise, biases, vibration) drawn from seed K (<name>_imuK; the same '
        'flight and images); writes DIR/imu_spread.md: the RMS ATE and NEES over the draws',
    )
    parser.add_argument(
        '--accel-markov',
        type=float,
        nargs=2,
        metavar=('STD', 'TAU'),
        help='with --simulate, also each synthetic sequence (hard variants and IMU draws '
        'included) with a slow accelerometer error on its IMU (<name>_gm, <name>_gm_imuK; the '
        'plain images; columns of the table like the hard variants, the draws in imu_spread.md): '
        "the Gauss-Markov process of the filter's noise.accel_markov_* (e.g. 0.05 5)",
    )
    parser.add_argument(
        '--semi-real',
        action='store_true',
        help='add the semi-real sequences: the real EuRoC V1_01_easy IMU with images rendered '
        'along its ground truth, 60 s from 0 s and from 60 s (V1_01_real_imu_0, _60; needs '
        '../shared/data/euroc/V1_01_easy_imu or --semi-real-dir)',
    )
    parser.add_argument(
        '--semi-real-dir',
        metavar='DIR',
        help='folder holding V1_01_easy_imu/ (default ../shared/data/euroc)',
    )
    parser.add_argument(
        '--sim-duration', type=float, default=60.0, help='synthetic sequence length [s]'
    )
    parser.add_argument(
        '--sim-trajectories',
        metavar='DIR',
        help='folder of the EuRoC ground truths the synthetic sequences follow '
        '(default ../shared/data/euroc/groundtruth)',
    )


def _add_study_arguments(parser: argparse.ArgumentParser) -> None:
    """Divergence criteria, figures and the robustness study."""
    group = parser.add_argument_group('divergence (see adf_vio.eval.divergence)')
    group.add_argument(
        '--max-ate', type=float, default=1.0, help='RMS ATE above this [m] is diverged'
    )
    group.add_argument(
        '--max-std', type=float, default=5.0, help='position std above this [m] is diverged'
    )
    group.add_argument(
        '--resets-ok', action='store_true', help='do not count estimator resets as divergence'
    )
    parser.add_argument(
        '--figures', metavar='DIR', help='also write the bench_*.png plots here (docs/figures)'
    )
    study = parser.add_argument_group('robustness study (instead of the table)')
    study.add_argument(
        '--robustness',
        action='store_true',
        help='sweep track swaps and IMU noise inflation (configs default ekf-ekf ukf-ekf); '
        'writes DIR/robustness.md, robustness.csv and bench_robustness_*.png',
    )
    study.add_argument(
        '--swap-levels',
        type=float,
        nargs='+',
        default=[0.0, 0.05, 0.10, 0.15],
        help='proportions of swapped feature associations (default 0 0.05 0.1 0.15)',
    )
    study.add_argument(
        '--imu-levels',
        type=float,
        nargs='+',
        default=[1.0, 2.0, 4.0, 8.0],
        help='IMU noise density factors (default 1 2 4 8)',
    )
    study.add_argument('--seeds', type=int, default=3, help='repetitions per level (default 3)')


def run(args: argparse.Namespace) -> int:
    """Run the bench; print the table; 0 when every run was made (diverged or not)."""
    import os

    # One BLAS thread per run: the filter's small matrices are faster so, and the runs are
    # the parallelism (an explicit user setting wins; loky workers get the same limit).
    for var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(var, '1')
    import logging

    from adf_vio.errors import ConfigError
    from adf_vio.eval.divergence import DivergenceCriteria
    from adf_vio.eval.table import format_markdown
    from adf_vio.experiments.bench import (
        DEFAULT_CONFIGS,
        BenchConfig,
        imu_spread,
        run_tasks,
        tasks_for,
        write_report,
    )

    log = logging.getLogger(__name__)
    out = Path(args.out)
    default = ('ekf-ekf', 'ukf-ekf') if args.robustness else [c.name for c in DEFAULT_CONFIGS]
    configs = [BenchConfig.parse(c) for c in (args.configs or default)]
    if len({c.name for c in configs}) != len(configs):
        msg = f'--configs lists a configuration twice: {" ".join(c.name for c in configs)}'
        raise ConfigError(msg)
    sources = [str(s) for s in args.sources]
    for s in sources:
        if not Path(s).exists():
            msg = f'{s}: no such sequence (expected an ASL folder or a bag)'
            raise ConfigError(msg)
    _check_variants(args)
    if args.simulate or args.semi_real:
        sources += [str(p) for p in _simulate(args, out / 'sequences')]
    if not sources:
        msg = 'no sequences: give ASL folders or bags, or --simulate / --semi-real'
        raise ConfigError(msg)
    criteria = DivergenceCriteria(
        max_ate_m=args.max_ate, max_position_std_m=args.max_std, resets_diverge=not args.resets_ok
    )
    if args.readme:
        _check_readme(Path(args.readme))
    if args.robustness:
        return _robustness(args, sources, configs, criteria, out)
    tasks = tasks_for(
        sources,
        configs,
        options_path=args.config,
        criteria=criteria,
        out_dir=str(out),
        max_duration_s=args.duration,
        groundtruth_dir=args.gt_dir,
    )
    log.info(
        'bench: %d runs (%d sequences x %d configurations), %d jobs on %s',
        len(tasks),
        len(sources),
        len(configs),
        args.jobs,
        args.backend,
    )
    records = run_tasks(tasks, n_jobs=args.jobs, backend=args.backend, address=args.address)
    figures = Path(args.figures) if args.figures else None
    table = write_report(records, out, [c.name for c in configs], figures)
    print(format_markdown(table), end='')
    print()
    spread = imu_spread(records)
    if spread:
        print('Over the IMU draws:')
        print(spread)
    _print_runs(records)
    if args.readme:
        _update_readme(Path(args.readme), format_markdown(table), records)
        log.info('bench: updated the table in %s', args.readme)
    log.info(
        'bench: wrote %s', ', '.join(str(out / n) for n in ('table.md', 'table.csv', 'runs.csv'))
    )
    return 0


def _check_variants(args: argparse.Namespace) -> None:
    """The sequence-variant flags need --simulate and valid values."""
    from adf_vio.errors import ConfigError

    if args.hard and not args.simulate:
        msg = '--hard needs --simulate (it adds the hard variants of the synthetic sequences)'
        raise ConfigError(msg)
    if args.accel_markov and not args.simulate:
        msg = '--accel-markov needs --simulate (it adds variants of the synthetic sequences)'
        raise ConfigError(msg)
    if args.accel_markov:
        from adf_vio.sim.imu import markov_parameters_ok

        if not markov_parameters_ok(*args.accel_markov):
            std, tau = args.accel_markov
            msg = f'--accel-markov {std:g} {tau:g}: give a std >= 0 [m/s^2] and a time > 0 [s]'
            raise ConfigError(msg)
    if args.imu_seeds and not args.simulate:
        msg = '--imu-seeds needs --simulate (it adds IMU draws of the synthetic sequences)'
        raise ConfigError(msg)
    if min(args.imu_seeds, default=1) < 1 or len(set(args.imu_seeds)) != len(args.imu_seeds):
        msg = (
            f'--imu-seeds {" ".join(map(str, args.imu_seeds))}: give distinct seeds of 1 or '
            'more (the standard sequences are seed 0)'
        )
        raise ConfigError(msg)


def _print_runs(records: list[Any]) -> None:
    """One table row per run: its RMS ATE, wall time, real-time factor and status."""
    print('| Sequence | Configuration | RMS ATE [m] | Wall [s] | Real-time factor | Status |')
    print('|:---|:---|---:|---:|---:|:---|')
    for r in records:
        ate = '' if r.ate_rmse_m is None else f'{r.ate_rmse_m:.3f}'
        status = f'diverged: {r.diverged}' if r.diverged else 'ok'
        print(
            f'| {r.sequence} | {r.config} | {ate} | {r.wall_s:.1f} | '
            f'{r.realtime_factor:.2f} | {status} |'
        )


def _simulate(args: argparse.Namespace, root: Path) -> list[Path]:
    """Generate (or reuse) the standard synthetic sequences (with --hard their hard variants,
    hardened from the plain ones; with --imu-seeds their IMU draws and with --accel-markov
    their variants with the slow accelerometer error, with the plain ones' images) and the
    semi-real ones, in parallel like the runs."""
    import dataclasses

    from joblib import Parallel, delayed

    from adf_vio.experiments.sequences import (
        HARD_SEQUENCES,
        SEMI_REAL_SEQUENCES,
        STANDARD_SEQUENCES,
        default_groundtruth_dir,
        generate,
    )

    gt_dir = Path(args.sim_trajectories) if args.sim_trajectories else default_groundtruth_dir()
    jobs: list[tuple[Any, Path, Path | None]] = []
    if args.simulate:
        jobs += [
            (dataclasses.replace(s, duration_s=args.sim_duration), gt_dir, None)
            for s in STANDARD_SEQUENCES
        ]
    if args.semi_real:
        real_dir = Path(args.semi_real_dir) if args.semi_real_dir else gt_dir.parent
        jobs += [
            (dataclasses.replace(s, duration_s=args.sim_duration), real_dir, None)
            for s in SEMI_REAL_SEQUENCES
        ]
    n_jobs = max(1, min(args.jobs, len(jobs)))

    def run(batch: list[tuple[Any, Path, Path | None]]) -> list[Path]:
        if n_jobs == 1:
            return [generate(s, root / s.name, d, None, p) for s, d, p in batch]
        out: list[Path] = Parallel(n_jobs=n_jobs)(
            delayed(generate)(s, root / s.name, d, False, p) for s, d, p in batch
        )
        return out

    done = run(jobs)
    # after the plain ones, whose images they take (or harden)
    plain = {s.groundtruth_file: root / s.name for s in STANDARD_SEQUENCES}
    kinds = list(STANDARD_SEQUENCES) + (list(HARD_SEQUENCES) if args.hard else [])
    derived = list(HARD_SEQUENCES) if args.hard else []
    for k in args.imu_seeds:
        derived += [dataclasses.replace(s, name=f'{s.name}_imu{k}', imu_seed=k) for s in kinds]
    if args.accel_markov:
        markov = (float(args.accel_markov[0]), float(args.accel_markov[1]))
        derived += [
            dataclasses.replace(
                s,
                name=f'{s.name}_gm' + ('' if k is None else f'_imu{k}'),
                imu_seed=k,
                accel_markov=markov,
            )
            for k in (None, *args.imu_seeds)
            for s in kinds
        ]
    done += run(
        [
            (
                dataclasses.replace(s, duration_s=args.sim_duration),
                gt_dir,
                plain[s.groundtruth_file],
            )
            for s in derived
        ]
    )
    return done


def _robustness(
    args: argparse.Namespace,
    sources: list[str],
    configs: list[Any],
    criteria: Any,
    out: Path,
) -> int:
    """Run the robustness sweeps; write and print their summary."""
    import csv
    import dataclasses

    from adf_vio.errors import ConfigError
    from adf_vio.experiments.bench import run_tasks, write_runs
    from adf_vio.experiments.robustness import format_study, plot_study, study_tasks, summarise

    if args.seeds < 1:
        msg = f'--seeds must be >= 1, got {args.seeds}'
        raise ConfigError(msg)
    tasks = study_tasks(
        sources,
        configs,
        swap_levels=args.swap_levels,
        imu_levels=args.imu_levels,
        seeds=args.seeds,
        options_path=args.config,
        criteria=criteria,
        max_duration_s=args.duration,
    )
    records = run_tasks(tasks, n_jobs=args.jobs, backend=args.backend, address=args.address)
    points = summarise(records)
    out.mkdir(parents=True, exist_ok=True)
    write_runs(records, out / 'robustness_runs')
    text = format_study(points)
    (out / 'robustness.md').write_text(text)
    with (out / 'robustness.csv').open('w', newline='') as f:
        rows = [dataclasses.asdict(p) for p in points]
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ['sweep'])
        writer.writeheader()
        writer.writerows(rows)
    for folder in [out] + ([Path(args.figures)] if args.figures else []):
        plot_study(points, folder)
    print(text, end='')
    return 0


START, END = '<!-- bench-table:start -->', '<!-- bench-table:end -->'


def _check_readme(path: Path) -> None:
    """Fail early when ``path`` has no table block to replace."""
    from adf_vio.errors import ConfigError

    text = path.read_text() if path.is_file() else ''
    if START not in text or END not in text:
        msg = f'{path}: no {START} ... {END} block to replace'
        raise ConfigError(msg)


def _update_readme(path: Path, table_md: str, records: list[Any]) -> None:
    """Replace the text between the bench-table markers of ``path`` with the new table."""
    import statistics

    text = path.read_text()
    rtf = [
        r.realtime_factor_cpu for r in records if r.realtime_factor_cpu == r.realtime_factor_cpu
    ]
    speed = (
        f'Median real-time factor {statistics.median(rtf):.2f}x per CPU core '
        f'(data seconds per CPU second; runs.csv has every run and stage).'
        if rtf
        else ''
    )
    block = f'{START}\n{table_md}\n{speed}\n{END}'
    head, rest = text.split(START, 1)
    tail = rest.split(END, 1)[1]
    path.write_text(head + block + tail)
