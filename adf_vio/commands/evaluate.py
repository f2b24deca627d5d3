"""``adf-vio eval``: RMS ATE and RPE of an estimated trajectory against ground truth.

Reads TUM files, EuRoC state CSVs, ASL folders and pose topics of ROS 1 / ROS 2 bags; pairs
poses by the nearest stamp within ``--max-diff-ms`` (evo's default method and tolerance);
aligns by Umeyama SE(3) by default (``evo_ape -a``). The numbers equal ``evo_ape``'s, also
on files that write a stamp twice: such repeated poses are kept and scored, as evo does, and
their number is printed (``--drop-repeated`` skips them instead).
"""

from __future__ import annotations

import argparse

HELP = 'RMS ATE and RPE of an estimated trajectory against ground truth'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument(
        '--gt', required=True, help='ground truth: TUM file, EuRoC CSV, ASL folder or bag'
    )
    parser.add_argument('--est', required=True, help='estimate: TUM file, EuRoC CSV or bag')
    parser.add_argument(
        '--align',
        choices=('se3', 'sim3', 'none'),
        default='se3',
        help='Umeyama alignment of the estimate (default se3, as evo_ape -a)',
    )
    parser.add_argument('--gt-topic', help='bag topic of the ground truth (Odometry / Pose)')
    parser.add_argument('--est-topic', help='bag topic of the estimate (Odometry / Pose)')
    parser.add_argument(
        '--max-diff-ms',
        type=float,
        default=10.0,
        help='largest stamp difference of an associated pose pair [ms] (default 10)',
    )
    parser.add_argument(
        '--n-align', type=int, help='fit the alignment on the first N pairs only (default all)'
    )
    parser.add_argument(
        '--delta', type=int, default=1, help='RPE over this many associated poses (default 1)'
    )
    parser.add_argument(
        '--drop-repeated',
        action='store_true',
        help='skip poses that repeat the previous stamp (default: keep them, as evo_ape does)',
    )
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--plot', metavar='PNG', help='plot the top view and the ATE over time')


def run(args: argparse.Namespace) -> int:
    """Load both trajectories, compute ATE and RPE, print them; 0 on success."""
    import json
    import logging
    from pathlib import Path

    from adf_vio.errors import ConfigError
    from adf_vio.eval.load import load_trajectory, repeated_stamps
    from adf_vio.eval.metrics import ate, rpe_synced

    log = logging.getLogger(__name__)
    if args.max_diff_ms < 0:
        msg = f'--max-diff-ms must be >= 0, got {args.max_diff_ms}'
        raise ConfigError(msg)
    keep = not args.drop_repeated
    gt = load_trajectory(args.gt, args.gt_topic, keep_repeated=keep)
    est = load_trajectory(args.est, args.est_topic, keep_repeated=keep)
    repeats = {'gt': repeated_stamps(gt), 'est': repeated_stamps(est)}
    log.info(
        'ground truth %s: %d poses; estimate %s: %d poses', args.gt, len(gt), args.est, len(est)
    )
    result = ate(gt, est, args.align, round(args.max_diff_ms * 1e6), args.n_align)
    rel = rpe_synced(result.ref, result.est_aligned, args.delta)
    a = result.alignment
    n_max = min(len(gt), len(est))
    print(f'pairs      {result.stats.count} of {n_max} (max diff {args.max_diff_ms:g} ms)')
    for name, n in repeats.items():
        if n:
            print(f'repeated   {n} {name} poses repeat the previous stamp (kept, as evo_ape does)')
    print(f'alignment  {args.align}' + (f' (scale {a.scale:.6f})' if args.align == 'sim3' else ''))
    print('ATE [m]')
    for name in ('rmse', 'mean', 'median', 'std', 'min', 'max'):
        print(f'  {name:<8} {getattr(result.stats, name):.6f}')
    print(f'RPE over {args.delta} pose(s)   translation [m]   rotation [deg]')
    for name in ('rmse', 'mean', 'median', 'max'):
        t = getattr(rel.translation, name)
        r = getattr(rel.rotation_deg, name)
        print(f'  {name:<8} {t:17.6f} {r:16.6f}')
    if args.json:
        out = {
            'gt': str(args.gt),
            'est': str(args.est),
            'align': args.align,
            'alignment_sim3': a.matrix.tolist(),
            'repeated_stamps': repeats,
            'ate_m': result.stats.as_dict(),
            'rpe_delta_frames': args.delta,
            'rpe_translation_m': rel.translation.as_dict(),
            'rpe_rotation_deg': rel.rotation_deg.as_dict(),
        }
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2) + '\n')
    if args.plot:
        from adf_vio.eval.plots import plot_single_run

        plot_single_run(result, Path(args.plot), title=Path(args.est).name)
    return 0
