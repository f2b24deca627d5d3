"""Sensitivity benchmark: how far one run's accuracy moves under a small perturbation.

One estimator option is set to each of several nearby values, and every source is run once
per value, each run in a fresh ``adf-vio run`` process. The table gives, per source, the
median and the range of the RMS ATE, how many runs exceed ``--max-ate``, the ranges of the
position and orientation NEES, and the resets.

A value that barely changes the input makes the spread of these runs the spread of a single
run. For example, ``frontend.shading_sigma_px`` at 29.8-30.2 instead of 30 changes each image
by less than one grey level. A difference between two versions, or a threshold, that lies
inside that spread is not shown by one run. With ``--checkout`` (a source checkout of another
version, e.g. ``git worktree add ../base REV``) the same runs are made with that version as
well, and both tables are printed. ::

    python -m adf_vio.experiments.sensitivity SOURCE... --option frontend.shading_sigma_px \\
        --values 29.8 29.9 30 30.1 30.2 [--prediction ukf] [--config YAML] [--jobs 2] \\
        [--max-ate 0.03] [--checkout CHECKOUT] [--json FILE]

``SOURCE`` is an ASL folder or a bag with ground truth, as ``adf-vio run`` takes it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from adf_vio.errors import ConfigError
from adf_vio.run.fresh import RunFailedError, checkout_problem, run_one


def option_config(base: Path | None, key: str, value: float, path: Path) -> None:
    """Write an options YAML: the mapping of ``base`` (or an empty one) with the dotted ``key``
    set, and nothing else, so that another version reads it with its own defaults.

    Raises:
        ConfigError: ``base`` is bad, ``key`` is not a numeric option, or this version's checks
            reject ``value`` for it (the message names the key).
    """
    import yaml

    from adf_vio.vio.options import Options, load_options, options_to_flat, set_dotted

    opts = load_options(base) if base is not None else Options()
    flat = options_to_flat(opts)
    default = flat.get(key)
    if isinstance(default, bool) or not isinstance(default, int | float):
        msg = f'--option {key}: {"not a numeric option" if key in flat else "not an option"}'
        raise ConfigError(msg)
    typed: float | int = value
    if isinstance(default, int):
        if not float(value).is_integer():
            msg = f'--option {key}: an integer option, got {value}'
            raise ConfigError(msg)
        typed = int(value)
    data = (yaml.safe_load(base.read_text()) if base is not None else None) or {}
    set_dotted(data, key, typed)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    load_options(path)  # this version's checks of the value


def summarise(runs: list[dict[str, Any]], max_ate: float) -> dict[str, Any]:
    """Median and range of one source's runs (RMS ATE, NEES, resets)."""
    ate = [r['ate_rmse_m'] for r in runs if r.get('ate_rmse_m') is not None]

    def span(key: str) -> tuple[float, float] | None:
        vals = [r[key] for r in runs if r.get(key) is not None]
        return (min(vals), max(vals)) if vals else None

    return {
        'runs': len(runs),
        'ate_median': statistics.median(ate) if ate else None,
        'ate_range': (min(ate), max(ate)) if ate else None,
        'over': sum(a > max_ate for a in ate),
        'nees_position': span('nees_position'),
        'nees_orientation': span('nees_orientation'),
        'resets': sum(len(r.get('resets') or []) for r in runs),
    }


def table(rows: dict[str, dict[str, Any]], max_ate: float) -> str:
    """The markdown table: one row per source (from :func:`summarise`)."""

    def rng(v: tuple[float, float] | None, fmt: str) -> str:
        return 'n/a' if v is None else f'{v[0]:{fmt}}-{v[1]:{fmt}}'

    lines = [
        f'| source | RMS ATE [m]: median (range) | over {max_ate:g} m | NEES position '
        '| NEES orientation | resets |',
        '| --- | --- | --- | --- | --- | --- |',
    ]
    for name, s in rows.items():
        ate = (
            'n/a (no ground truth)'
            if s['ate_median'] is None
            else f'{s["ate_median"]:.4f} ({rng(s["ate_range"], ".4f")})'
        )
        lines.append(
            f'| {name} | {ate} | {s["over"]} of {s["runs"]} | '
            f'{rng(s["nees_position"], ".2f")} | {rng(s["nees_orientation"], ".2f")} | '
            f'{s["resets"]} |'
        )
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the sweep and print the table(s)."""
    parser = argparse.ArgumentParser(
        prog='python -m adf_vio.experiments.sensitivity',
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument('sources', nargs='+', type=Path, help='ASL folders or bags')
    parser.add_argument('--option', required=True, help='dotted option key to perturb')
    parser.add_argument(
        '--values', nargs='+', type=float, required=True, help='its values, one run each'
    )
    parser.add_argument('--prediction', default='ukf', choices=['ekf', 'ukf'])
    parser.add_argument('--config', type=Path, help='base options YAML (default: defaults)')
    parser.add_argument('--jobs', type=int, default=2, help='runs at a time (default 2)')
    parser.add_argument(
        '--max-ate', type=float, default=0.03, help='count the runs above this [m]'
    )
    parser.add_argument(
        '--checkout', type=Path,
        help='also run the adf_vio of this source checkout (another version) the same way',
    )  # fmt: skip
    parser.add_argument('--json', type=Path, help='write every run summary here')
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f'--jobs must be at least 1, got {args.jobs}')
    for src in args.sources:
        if not src.exists():
            parser.error(f'{src}: no such source')
    names = [src.name for src in args.sources]
    if len(set(names)) != len(names):
        parser.error(f'sources with the same name: {" ".join(map(str, args.sources))}')
    if len(set(args.values)) != len(args.values):
        parser.error(f'--values: give distinct values, got {" ".join(map(str, args.values))}')
    if args.json is not None and not args.json.parent.is_dir():
        parser.error(f'--json {args.json}: no such folder {args.json.parent}')
    if args.checkout is not None and (problem := checkout_problem(args.checkout)):
        parser.error(f'--checkout {args.checkout}: {problem}')
    try:
        return _sweep(args)
    except (ConfigError, RunFailedError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1


def _run(prediction: str, job: tuple[str, Path | None, Path, float, Path]) -> dict[str, Any]:
    label, checkout, src, value, cfg = job
    summary = run_one(src, prediction, ['--config', str(cfg.resolve())], checkout)
    summary.update({'version': label, 'source': str(src), 'value': value})
    return summary


def _sweep(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    versions: list[tuple[str, Path | None]] = [('this version', None)]
    if args.checkout is not None:
        versions.append((str(args.checkout), args.checkout))
    with tempfile.TemporaryDirectory(prefix='adf_vio_sensitivity_') as tmp:
        configs = []
        for k, value in enumerate(args.values):
            cfg = Path(tmp) / f'value{k}.yaml'
            option_config(args.config, args.option, value, cfg)
            configs.append((value, cfg))
        jobs = [
            (label, checkout, src, value, cfg)
            for label, checkout in versions
            for src in args.sources
            for value, cfg in configs
        ]
        runs: list[dict[str, Any]] = []
        with (
            tqdm(total=len(jobs), unit='run', desc='sensitivity', file=sys.stderr) as bar,
            ThreadPoolExecutor(max_workers=args.jobs) as pool,
        ):
            futures = {pool.submit(_run, args.prediction, job): job for job in jobs}
            try:
                for done in as_completed(futures):
                    runs.append(done.result())
                    bar.update()
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    runs.sort(key=lambda r: (r['version'] != 'this version', r['source'], r['value']))
    print(f'{args.option} = {" / ".join(f"{v:g}" for v in args.values)}, {args.prediction}')
    for label, _ in versions:
        rows = {
            src.name: summarise(
                [r for r in runs if r['version'] == label and r['source'] == str(src)],
                args.max_ate,
            )
            for src in args.sources
        }
        print(f'\n{label}:\n{table(rows, args.max_ate)}')
    if args.json is not None:
        args.json.write_text(json.dumps({'option': args.option, 'runs': runs}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
