"""``adf-vio slam2d``: the paper's 2D EKF-SLAM vs moment-matching SLAM study (METHOD.md §5A).

Writes ``DIR/results.csv`` (one row per run and method), ``DIR/slam2d_<study>.png`` (RMSE vs
level, like the paper's Figs. 3-4) and ``DIR/slam2d_<study>_frames.png`` (a frame strip with
95 % ellipses at the study's largest level, like Fig. 2), and prints the summary table.
"""

from __future__ import annotations

import argparse

HELP = "the paper's 2D EKF-SLAM vs moment-matching SLAM study"

#: Steps drawn in the frame strip (0-based).
FRAMES = (0, 24, 98, 150, 196)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument(
        '--study',
        required=True,
        choices=('init-noise', 'swap'),
        help='init-noise: variance of the corruption of the feature prior means; '
        'swap: proportion of observations swapped between nearby features',
    )
    parser.add_argument('--runs', type=int, default=20, help='runs per level (default 20)')
    parser.add_argument('--out', required=True, help='output directory (created)')
    parser.add_argument(
        '--jobs', type=int, default=0, help='worker processes (default 0: one per core)'
    )
    parser.add_argument(
        '--levels',
        type=float,
        nargs='+',
        metavar='LEVEL',
        help='only these levels of the study (default: all of them)',
    )


def run(args: argparse.Namespace) -> int:
    """Run the study, write the CSV and the figures, print the summary."""
    import logging
    import os
    import sys
    import time
    from pathlib import Path

    import numpy as np

    from adf_vio.errors import AdfVioError, ConfigError
    from adf_vio.sim import slam2d
    from adf_vio.sim.slam2d_plots import plot_frames, plot_rmse

    log = logging.getLogger(__name__)
    study: str = args.study
    all_levels = slam2d.STUDIES[study]
    if args.levels:
        idx = []
        for lv in args.levels:
            hits = [i for i, x in enumerate(all_levels) if abs(x - lv) <= 1e-9 * max(1.0, lv)]
            if not hits:
                valid = ' '.join(f'{x:g}' for x in all_levels)
                msg = f'slam2d: level {lv:g} is not one of the {study} levels ({valid})'
                raise ConfigError(msg)
            idx.append(hits[0])
    else:
        idx = list(range(len(all_levels)))
    jobs = args.jobs if args.jobs > 0 else (os.cpu_count() or 1)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        msg = f'slam2d: cannot create the output directory {out}: {exc.strerror}'
        raise ConfigError(msg) from None
    cfg = slam2d.Slam2dConfig()
    log.info('slam2d %s: %d levels x %d runs on %d workers', study, len(idx), args.runs, jobs)
    t0 = time.perf_counter()
    rows = slam2d.run_study(
        study, args.runs, cfg, jobs=jobs, levels=idx, progress=sys.stderr.isatty()
    )
    elapsed = time.perf_counter() - t0
    slam2d.write_results(out / 'results.csv', rows)
    summary = slam2d.summarize(rows)

    print(f'study {study}: {args.runs} runs per level, RMSE in metres (mean and std)')
    print(f'{"level":>8} {"method":>6} {"runs":>4} {"div":>3} '
          f'{"path_mean":>9} {"path_std":>8} {"map_mean":>8} {"map_std":>8}')  # fmt: skip
    for s in summary:
        print(
            f'{s.level:>8g} {s.method:>6} {s.runs:>4d} {s.diverged:>3d} '
            f'{s.path_mean:>9.3f} {s.path_std:>8.3f} {s.map_mean:>8.3f} {s.map_std:>8.3f}'
        )
    print(f'{len(rows) // 2} runs in {elapsed:.1f} s on {jobs} workers')
    plot_rmse(study, summary, out / f'slam2d_{study.replace("-", "_")}.png')

    # The frame strip at the study's largest selected level, run 0, both methods.
    li = max(idx)
    level = all_levels[li]
    world = slam2d.make_world(cfg)
    rng = np.random.default_rng(slam2d.run_seed(study, li, 0))
    if study == 'init-noise':
        scen = slam2d.simulate(world, cfg, level, 0.0, rng)
        what = f'initial feature corruption variance {level:g} m^2'
    else:
        scen = slam2d.simulate(world, cfg, cfg.swap_init_variance, level, rng)
        what = f'{100 * level:g} % swapped observations'
    runs = {}
    for method in slam2d.METHODS:
        try:
            runs[method] = slam2d.run_filter(world, scen, cfg, method, keep_covs=True)
        except AdfVioError as exc:
            log.warning('frame strip: %s diverged (%s), left out', method, exc)
    frames = [k for k in FRAMES if k < cfg.steps]
    plot_frames(
        world,
        runs,
        cfg,
        frames,
        title=f'{what} (run 0): truth x, estimate with 95 % ellipses, field of view dashed',
        path=out / f'slam2d_{study.replace("-", "_")}_frames.png',
    )
    print(f'wrote {out / "results.csv"} and the figures in {out}')
    return 0
