"""Speed benchmark: ``adf-vio run`` per source kind (ROS 2 bag, ASL folder) and prediction.

Each configuration runs as its own ``adf-vio run`` process (peak RSS per run), one at a time,
and the table gives, per frame, the front end (wall time; with ``--track-ahead`` its worker
thread's), the prediction (the IMU samples since the last frame) and the update [ms], then
the real-time factor on the wall clock and on the CPU time (data duration / CPU seconds, the
fair figure on a shared machine), the peak RSS and the RMS ATE. Each runs in one process
(``serial``) and with ``--track-process`` (``process``: reading and front end in a second
process; CPU and RSS are then the two processes' sums). The machine's
load average is printed before and after: timings are only comparable within one run of this
command. With ``--repeat N`` the whole sweep runs N times, one round after the other (a
slow spell of the machine then falls on every configuration alike), and each row is the run
with the median wall real-time factor, the range of the N beside it. With ``--baseline
CHECKOUT`` (a source checkout of another version, e.g. ``git worktree add ../base REV``)
each run is paired with the same run of that version, the baseline's first in every second
round, and each row gets the baseline's median wall real-time factor and the median of the
pairs' ratios with their range (a slow spell of the machine then falls on both versions
alike, which two tables made an hour apart do not give). With ``--options
default YAML...`` each configuration also runs with each options file (``adf-vio run
--config``; ``default``: the built-in options), and the table gets an options column (e.g.
the speed preset ``config/fast.yaml`` beside the defaults). ::

    python -m adf_vio.benchmarks.speed SEQ_DIR... [--kinds bag asl] [--predictions ekf ukf] \\
        [--modes serial process] [--options default YAML...] [--repeat N] \\
        [--baseline CHECKOUT] [--readme README.md]

``SEQ_DIR`` is a folder written by ``adf-vio simulate`` (``mav0/`` and ``<name>_bag/``) or an
ASL folder; with ``--readme`` the table replaces the block between ``<!-- speed-table:start
-->`` and ``<!-- speed-table:end -->``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path
from typing import Any

from adf_vio.errors import ConfigError
from adf_vio.run.fresh import RunFailedError, checkout_problem, run_one
from adf_vio.vio.options import load_options

#: The comparison figure quoted beside ours (measured by the issue's author, not here).
PEER = (
    'Python S-MSCKF port on a 40 s ASL sequence of this machine: 1.09x real time '
    '(`adf-vio run --prediction ukf` before this work: 1.71x there)'
)

#: Benchmark mode -> (table label, adf-vio run flags).
MODES: dict[str, tuple[str, list[str]]] = {
    'serial': ('one process', []),
    'process': ('second process', ['--track-process']),
}

#: ``--options`` name of the built-in options (no ``--config``).
DEFAULT_OPTIONS = 'default'

MARK_START = '<!-- speed-table:start -->'
MARK_END = '<!-- speed-table:end -->'


def sources(seq_dir: Path, kinds: list[str]) -> list[tuple[str, Path]]:
    """``(kind, path)`` of the sources of one sequence folder that exist."""
    out: list[tuple[str, Path]] = []
    for kind in kinds:
        if kind == 'asl' and (seq_dir / 'mav0').is_dir():
            out.append(('asl', seq_dir))
        elif kind == 'bag':
            out.extend(('bag', b) for b in sorted(seq_dir.glob('*_bag')) if b.is_dir())
    return out


def option_labels(names: list[str]) -> dict[str, str]:
    """The table's name of each ``--options`` entry: the file's stem, or the path as given
    where stems collide or a stem reads as the built-in options."""
    stems = [Path(n).stem if n != DEFAULT_OPTIONS else n for n in names]
    if len(set(stems)) == len(stems) and all(
        st != DEFAULT_OPTIONS or n == DEFAULT_OPTIONS for n, st in zip(names, stems, strict=True)
    ):
        return dict(zip(names, stems, strict=True))
    return {n: n for n in names}


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of the runs (an options column when a row names its options)."""
    baseline = any('baseline_realtime_factor' in r for r in rows)
    with_options = any('options' in r for r in rows)
    head = (
        '| sequence | source | prediction | tracking '
        + ('| options ' if with_options else '')
        + '| front end [ms/frame] '
        '| prediction [ms/frame] | update [ms/frame] | real-time factor wall '
        + ('| baseline wall | ratio ' if baseline else '')
        + '| real-time factor CPU | peak RSS [MB] | RMS ATE [m] |\n'
        '|:---|:---|:---|:---|'
        + (':---|' if with_options else '')
        + '---:|---:|---:|---:|'
        + ('---:|---:|' if baseline else '')
        + '---:|---:|---:|\n'
    )
    lines = []
    for r in rows:
        st = r['stage_ms']
        ate = r.get('ate_rmse_m')
        spread = r.get('realtime_factor_range')
        wall = f'{r["realtime_factor"]:.2f}x'
        if spread is not None:
            wall += f' ({spread[0]:.2f}-{spread[1]:.2f})'
        if baseline:
            base = r.get('baseline_realtime_factor')
            if base is None:
                wall += ' | n/a | n/a'
            else:
                ratio = r.get('ratio', r['realtime_factor'] / base)
                wall += f' | {base:.2f}x | {ratio:.2f}'
                if (rr := r.get('ratio_range')) is not None:
                    wall += f' ({rr[0]:.2f}-{rr[1]:.2f})'
        lines.append(
            f'| {r["sequence"]} | {r["kind"]} | {r["prediction"]} | {MODES[r["mode"]][0]} '
            + (f'| {r.get("options", DEFAULT_OPTIONS)} ' if with_options else '')
            + f'| {st.get("frontend", 0):.1f} '
            f'| {st.get("predict", 0):.1f} | {st.get("update", 0):.1f} '
            f'| {wall} | {r["realtime_factor_cpu"]:.2f}x '
            f'| {r["peak_rss_mb"]:.0f} | {"n/a" if ate is None else f"{ate:.4f}"} |'
        )
    return head + '\n'.join(lines) + '\n'


def median_runs(runs: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per configuration, the run with the median wall real-time factor of the rounds.

    ``runs[k]`` are the configurations' summaries of round k, in the same order; with more
    than one round each row also gets ``realtime_factor_range`` (min, max).
    """
    rows = []
    for same in zip(*runs, strict=True):
        factor = statistics.median_low(r['realtime_factor'] for r in same)
        row = dict(next(r for r in same if r['realtime_factor'] == factor))
        if len(same) > 1:
            values = [r['realtime_factor'] for r in same]
            row['realtime_factor_range'] = (min(values), max(values))
        rows.append(row)
    return rows


def baseline_first(round_index: int) -> bool:
    """Whether the baseline's run comes first in this round's pairs (every second round).

    Two runs of the same code back to back differ by up to 14 % here, and the first of the
    pair won 6 of 9 such pairs on 22 Dec: alternating the order keeps such a bias out of the
    ratios' median.
    """
    return round_index % 2 == 1


def pair_ratios(
    rows: list[dict[str, Any]],
    runs: list[list[dict[str, Any]]],
    base_runs: list[list[dict[str, Any]]],
) -> None:
    """Give each row its baseline's median wall real-time factor and the pairs' ratios.

    ``runs[k][i]`` and ``base_runs[k][i]`` are configuration i's pair of round k. Each row
    gets ``baseline_realtime_factor`` (the median baseline run's), ``ratio`` (the median of
    the rounds' ratios this / baseline, each pair's own) and, with more than one round,
    ``ratio_range`` (min, max).
    """
    for i, (row, base) in enumerate(zip(rows, median_runs(base_runs), strict=True)):
        ratios = [
            this[i]['realtime_factor'] / other[i]['realtime_factor']
            for this, other in zip(runs, base_runs, strict=True)
        ]
        row['baseline_realtime_factor'] = base['realtime_factor']
        row['ratio'] = statistics.median(ratios)
        if len(ratios) > 1:
            row['ratio_range'] = (min(ratios), max(ratios))


def replace_block(text: str, block: str) -> str:
    """``text`` with the speed-table block replaced (appended when the markers are absent)."""
    if MARK_START in text and MARK_END in text:
        before, rest = text.split(MARK_START, 1)
        _, after = rest.split(MARK_END, 1)
        return f'{before}{MARK_START}\n{block}{MARK_END}{after}'
    return f'{text.rstrip()}\n\n{MARK_START}\n{block}{MARK_END}\n'


def _load() -> str:
    a, b, c = os.getloadavg()
    return f'{a:.1f} {b:.1f} {c:.1f}'


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print (and optionally write) the table."""
    parser = argparse.ArgumentParser(
        prog='python -m adf_vio.benchmarks.speed', description=__doc__
    )
    parser.add_argument('sequences', nargs='+', type=Path, help='sequence folders')
    parser.add_argument('--kinds', nargs='+', default=['bag', 'asl'], choices=['bag', 'asl'])
    parser.add_argument('--predictions', nargs='+', default=['ekf', 'ukf'])
    parser.add_argument(
        '--track-ahead', type=int, default=0, metavar='N', help='adf-vio run --track-ahead N'
    )
    parser.add_argument(
        '--modes', nargs='+', default=['serial', 'process'], choices=list(MODES),
        help='one process, and/or reading and tracking in a second one (--track-process)',
    )  # fmt: skip
    parser.add_argument(
        '--options', nargs='+', default=None, metavar='YAML',
        help=f'run each configuration with each of these options files (adf-vio run --config; '
        f'{DEFAULT_OPTIONS!r}: the built-in options) and add an options column',
    )  # fmt: skip
    parser.add_argument(
        '--repeat', type=int, default=1, metavar='N',
        help='run the whole sweep N times; each row is the median run (default 1)',
    )  # fmt: skip
    parser.add_argument(
        '--baseline', type=Path, metavar='CHECKOUT',
        help='a source checkout of another version (e.g. git worktree add ../base REV): each '
        "run is paired with the same run of that version's adf_vio (the baseline first in "
        "every second round), and each row gets the baseline's median wall real-time factor "
        "and the median of the pairs' ratios (a slow spell of the machine falls on both)",
    )  # fmt: skip
    parser.add_argument('--readme', type=Path, help='write the table into this README')
    parser.add_argument('--json', type=Path, help='write every run summary here')
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f'--repeat must be at least 1, got {args.repeat}')
    if args.baseline is not None and (problem := checkout_problem(args.baseline)):
        parser.error(f'--baseline {args.baseline}: {problem}')
    for name in args.options or []:
        if name == DEFAULT_OPTIONS:
            continue
        if not Path(name).is_file():
            parser.error(f'--options {name}: no such file')
        try:  # a bad key fails here, not minutes into the sweep
            load_options(name)
        except ConfigError as exc:
            parser.error(f'--options {name}: {exc}')
    try:
        return _sweep(args)
    except RunFailedError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1


def _sweep(args: argparse.Namespace) -> int:
    extra = ['--track-ahead', str(args.track_ahead)] if args.track_ahead else []
    load_before = _load()
    print(f'{os.cpu_count()} CPUs, load average {load_before}', flush=True)
    options = args.options or [None]
    labels = option_labels(args.options or [])
    configs: list[tuple[Path, str, Path, str, str, str | None]] = []
    for seq in args.sequences:
        found = sources(seq, args.kinds)
        if not found:
            print(f'{seq}: no bag or ASL folder found; skipped', file=sys.stderr)
        for kind, src in found:
            configs += [
                (seq, kind, src, p, m, o)
                for p in args.predictions
                for m in args.modes
                for o in options
            ]
    rounds: list[list[dict[str, Any]]] = []
    base_rounds: list[list[dict[str, Any]]] = []
    for k in range(args.repeat):
        runs = []
        base_runs = []
        for seq, kind, src, pred, mode, opt in configs:
            flags = extra + MODES[mode][1]
            if opt is not None and opt != DEFAULT_OPTIONS:
                flags += ['--config', str(Path(opt).resolve())]
            base_first = args.baseline is not None and baseline_first(k)
            if base_first:
                base_runs.append(run_one(src, pred, flags, args.baseline))
            summary = run_one(src, pred, flags)
            summary.update({'sequence': seq.name, 'kind': kind, 'prediction': pred, 'mode': mode})
            if opt is not None:
                summary['options'] = labels[opt]
            runs.append(summary)
            if args.baseline is not None and not base_first:
                base_runs.append(run_one(src, pred, flags, args.baseline))
            st = summary['stage_ms']
            label = f'round {k + 1}/{args.repeat} ' if args.repeat > 1 else ''
            named = f' {summary["options"]}' if opt is not None else ''
            print(
                f'{label}{seq.name} {kind} {pred} {mode}{named}: '
                f'front end {st.get("frontend", 0):.1f}, '
                f'prediction {st.get("predict", 0):.1f}, update {st.get("update", 0):.1f} '
                f'ms/frame; {summary["realtime_factor"]:.2f}x wall, '
                f'{summary["realtime_factor_cpu"]:.2f}x CPU, '
                f'{summary["peak_rss_mb"]:.0f} MB, ATE {summary.get("ate_rmse_m")}'
                + (
                    f'; baseline {base_runs[-1]["realtime_factor"]:.2f}x wall, '
                    f'{base_runs[-1]["realtime_factor_cpu"]:.2f}x CPU'
                    if base_runs
                    else ''
                )
                + f'; load {_load()}',
                flush=True,
            )
        rounds.append(runs)
        base_rounds.append(base_runs)
    rows = median_runs(rounds)
    if args.baseline is not None:
        pair_ratios(rows, rounds, base_rounds)
    load_after = _load()
    text = table(rows)
    median = (
        f'The median of {args.repeat} rounds (wall real-time factor, its range in brackets). '
        if args.repeat > 1
        else ''
    )
    if args.baseline is not None:
        median += (
            f'Baseline: {args.baseline}, each of its runs next to the same run of this version, '
            'the baseline first in every second round (ratio: the median over the rounds of '
            "this version's wall real-time factor over the baseline's in the same pair"
            + (', its range in brackets' if args.repeat > 1 else '')
            + '). '
        )
    block = (
        f'{text}\n{median}{os.cpu_count()} CPUs, load average {load_before} before and '
        f'{load_after} after (1, 5, 15 min; other jobs slow every figure down: compare within '
        f'one table). For comparison: {PEER}.\n'
    )
    print(block)
    if args.json:
        dump: Any = rounds if args.repeat > 1 else rows
        if args.baseline is not None:
            dump = {'runs': dump, 'baseline_rounds': base_rounds}
        args.json.write_text(json.dumps(dump, indent=2) + '\n')
    if args.readme:
        args.readme.write_text(replace_block(args.readme.read_text(), block))
        print(f'table written into {args.readme}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
