"""The Table I layout: '---' for diverged runs, left out of the statistics and counted."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from adf_vio.eval.table import format_csv, format_markdown, make_row, make_table


def test_a_diverged_run_is_dashed_excluded_from_the_statistics_and_counted() -> None:
    table = make_table(
        ['MH01', 'V102', 'V201'],
        ['ekf', 'ukf'],
        {
            ('ekf', 'MH01'): 0.1,
            ('ekf', 'V102'): None,
            ('ekf', 'V201'): 0.3,
            ('ukf', 'MH01'): 0.1,
            ('ukf', 'V102'): 0.2,
            ('ukf', 'V201'): 0.3,
        },
    )
    ekf, ukf = table.rows
    assert ekf.diverged == 1
    assert ekf.mean == pytest.approx(0.2)
    assert ekf.median == pytest.approx(0.2)
    assert ekf.std == pytest.approx(0.1)
    assert ukf.diverged == 0
    assert ukf.std == pytest.approx(np.std([0.1, 0.2, 0.3]))
    md = format_markdown(table).splitlines()
    assert md[0] == '| Configuration | MH01 | V102 | V201 | Mean | Median | Std | Diverged |'
    assert md[2] == '| ekf | 0.100 | --- | 0.300 | 0.200 | 0.200 | 0.100 | 1 |'
    assert md[3] == '| ukf | 0.100 | 0.200 | 0.300 | 0.200 | 0.200 | 0.082 | 0 |'
    rows = list(csv.reader(io.StringIO(format_csv(table))))
    assert rows[1][:3] == ['ekf', '0.100000', '---']
    assert rows[1][-1] == '1'


def test_a_run_not_made_is_blank_and_not_counted_as_diverged() -> None:
    row = make_row('ukf', [0.5, float('nan')])
    assert row.diverged == 0
    assert row.mean == 0.5
    table = make_table(['A', 'B'], ['ukf'], {('ukf', 'A'): 0.5})
    assert '| ukf | 0.500 |  | 0.500 |' in format_markdown(table)


def test_a_configuration_that_diverged_everywhere_has_empty_statistics() -> None:
    row = make_row('ekf', [None, None])
    assert row.diverged == 2
    assert np.isnan(row.mean)
    line = format_markdown(
        make_table(['A', 'B'], ['ekf'], {('ekf', 'A'): None, ('ekf', 'B'): None})
    )
    assert '| ekf | --- | --- |  |  |  | 2 |' in line
