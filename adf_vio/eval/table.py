"""The benchmark table in the form of the paper's Table I.

Rows are configurations, columns are the sequences, then the mean, median and standard
deviation of the RMS ATE [m] over the sequences, then the number of diverged runs. A diverged
run (see :mod:`adf_vio.eval.divergence`) is shown as ``---`` and left out of the statistics; a
run that was not made is left blank.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: How a diverged run is shown.
DIVERGED = '---'


@dataclass(frozen=True)
class TableRow:
    """One configuration's results.

    Attributes:
        name: Configuration name.
        values: RMS ATE per sequence [m]; None for a diverged run, NaN for a missing run.
        mean: Mean over the non-diverged runs [m] (NaN when none).
        median: Median over the non-diverged runs [m] (NaN when none).
        std: Population standard deviation over the non-diverged runs [m] (NaN when none).
        diverged: Number of diverged runs.
    """

    name: str
    values: tuple[float | None, ...]
    mean: float
    median: float
    std: float
    diverged: int


@dataclass(frozen=True)
class BenchTable:
    """The whole table.

    Attributes:
        sequences: Column names, in order.
        rows: One row per configuration, in order.
    """

    sequences: tuple[str, ...]
    rows: tuple[TableRow, ...]


def make_row(name: str, values: Sequence[float | None]) -> TableRow:
    """Build a row: statistics over the finite values, diverged runs (None) counted.

    Args:
        name: Configuration name.
        values: RMS ATE per sequence [m]; None = diverged, NaN = not run.

    Returns:
        The row.
    """
    ok = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    nan = float('nan')
    return TableRow(
        name=name,
        values=tuple(values),
        mean=float(np.mean(ok)) if ok.size else nan,
        median=float(np.median(ok)) if ok.size else nan,
        std=float(np.std(ok)) if ok.size else nan,
        diverged=sum(v is None for v in values),
    )


def make_table(
    sequences: Sequence[str], configs: Sequence[str], ate: Mapping[tuple[str, str], float | None]
) -> BenchTable:
    """Assemble the table from per-run results.

    Args:
        sequences: Sequence names (columns), in order.
        configs: Configuration names (rows), in order.
        ate: ``(config, sequence) -> RMS ATE [m]``, None for a diverged run; missing keys are
            runs not made.

    Returns:
        The table.
    """
    rows = tuple(make_row(c, [ate.get((c, s), float('nan')) for s in sequences]) for c in configs)
    return BenchTable(tuple(sequences), rows)


def _cell(value: float | None, digits: int) -> str:
    if value is None:
        return DIVERGED
    if not math.isfinite(value):
        return ''
    return f'{value:.{digits}f}'


def _header(table: BenchTable) -> list[str]:
    return ['Configuration', *table.sequences, 'Mean', 'Median', 'Std', 'Diverged']


def _cells(row: TableRow, digits: int) -> list[str]:
    stats = [_cell(v, digits) for v in (row.mean, row.median, row.std)]
    return [row.name, *(_cell(v, digits) for v in row.values), *stats, str(row.diverged)]


def format_markdown(table: BenchTable, digits: int = 3) -> str:
    """The table as GitHub markdown (RMS ATE in metres; ``---`` = diverged)."""
    header = _header(table)
    lines = [
        '| ' + ' | '.join(header) + ' |',
        '|' + '|'.join([':---', *(['---:'] * (len(header) - 1))]) + '|',
    ]
    lines += ['| ' + ' | '.join(_cells(r, digits)) + ' |' for r in table.rows]
    return '\n'.join(lines) + '\n'


def format_csv(table: BenchTable, digits: int = 6) -> str:
    """The table as CSV (same cells as the markdown, more digits)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator='\n')
    writer.writerow(_header(table))
    for r in table.rows:
        writer.writerow(_cells(r, digits))
    return buf.getvalue()
