"""The speed benchmark: its table, README block, sources and baseline (no timing asserted)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import REPO

from adf_vio.benchmarks.speed import (
    MARK_END,
    MARK_START,
    baseline_first,
    main,
    median_runs,
    option_labels,
    pair_ratios,
    replace_block,
    sources,
    table,
)

ROW = {
    'sequence': 'MH_01_easy',
    'kind': 'bag',
    'prediction': 'ukf',
    'mode': 'serial',
    'stage_ms': {'frontend': 5.04, 'predict': 1.26, 'update': 2.51},
    'realtime_factor': 5.123,
    'realtime_factor_cpu': 4.2,
    'peak_rss_mb': 161.4,
    'ate_rmse_m': 0.00961,
}


def test_table_has_one_row_per_run_with_stages_factors_memory_and_ate() -> None:
    text = table([ROW, {**ROW, 'kind': 'asl', 'mode': 'process', 'ate_rmse_m': None}])
    lines = text.strip().splitlines()
    assert len(lines) == 4
    assert lines[2] == (
        '| MH_01_easy | bag | ukf | one process | 5.0 | 1.3 | 2.5 | 5.12x | 4.20x | 161 | 0.0096 |'
    )
    assert '| asl | ukf | second process |' in lines[3]
    assert lines[3].endswith('| n/a |')


def test_repeated_rounds_give_each_configuration_its_median_run_and_range() -> None:
    asl = {**ROW, 'kind': 'asl'}
    factors = [(4.0, 3.1), (5.0, 3.5), (4.5, 2.9)]  # (bag, asl) per round
    rounds = [
        [
            {**ROW, 'realtime_factor': b, 'peak_rss_mb': 100 + k},
            {**asl, 'realtime_factor': a, 'peak_rss_mb': 200 + k},
        ]
        for k, (b, a) in enumerate(factors)
    ]
    bag_row, asl_row = median_runs(rounds)
    assert bag_row['realtime_factor'] == 4.5
    assert bag_row['peak_rss_mb'] == 102  # the median run's own figures, not a mix
    assert bag_row['realtime_factor_range'] == (4.0, 5.0)
    assert asl_row['realtime_factor'] == 3.1
    assert asl_row['peak_rss_mb'] == 200
    assert '| 4.50x (4.00-5.00) |' in table([bag_row])
    assert 'realtime_factor_range' not in median_runs([[ROW]])[0]


def test_readme_block_is_replaced_between_the_markers_or_appended() -> None:
    text = f'# T\n\nbefore\n{MARK_START}\nold table\n{MARK_END}\nafter\n'
    out = replace_block(text, 'new table\n')
    assert out == f'# T\n\nbefore\n{MARK_START}\nnew table\n{MARK_END}\nafter\n'
    appended = replace_block('# T\n', 'new table\n')
    assert appended == f'# T\n\n{MARK_START}\nnew table\n{MARK_END}\n'


def test_sources_finds_the_bag_and_the_asl_folder_of_a_simulated_sequence(
    tmp_path: Path,
) -> None:
    (tmp_path / 'mav0').mkdir()
    (tmp_path / 'X_bag').mkdir()
    assert sources(tmp_path, ['bag', 'asl']) == [('bag', tmp_path / 'X_bag'), ('asl', tmp_path)]
    assert sources(tmp_path / 'none', ['bag', 'asl']) == []


def test_a_baseline_adds_its_wall_factor_and_the_ratio_to_each_row() -> None:
    text = table([{**ROW, 'baseline_realtime_factor': 4.0}, ROW])
    lines = text.strip().splitlines()
    assert '| real-time factor wall | baseline wall | ratio | real-time factor CPU |' in lines[0]
    assert lines[1].count('|') == lines[2].count('|') == lines[3].count('|')
    assert '| 5.12x | 4.00x | 1.28 | 4.20x |' in lines[2]
    assert '| 5.12x | n/a | n/a | 4.20x |' in lines[3]
    assert 'baseline' not in table([ROW])


def test_the_ratio_is_the_median_of_the_pairs_ratios_with_the_order_alternating() -> None:
    # three rounds of one configuration: (this version, baseline) wall factors per round
    pairs = [(3.0, 2.0), (2.0, 2.5), (2.6, 2.6)]
    runs = [[{**ROW, 'realtime_factor': a}] for a, _ in pairs]
    base = [[{**ROW, 'realtime_factor': b}] for _, b in pairs]
    rows = median_runs(runs)
    pair_ratios(rows, runs, base)
    row = rows[0]
    assert row['baseline_realtime_factor'] == 2.5
    # the pairs' own ratios 1.5, 0.8, 1.0: median 1.0, not 2.6 / 2.5 of the two medians
    assert row['ratio'] == pytest.approx(1.0)
    assert row['ratio_range'] == pytest.approx((0.8, 1.5))
    assert '| 2.60x (2.00-3.00) | 2.50x | 1.00 (0.80-1.50) |' in table(rows)
    assert [baseline_first(k) for k in range(4)] == [False, True, False, True]


def test_baseline_must_be_a_source_checkout(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path), '--baseline', str(tmp_path)])
    assert exc.value.code == 2
    assert 'not a source checkout (no adf_vio/cli.py)' in capsys.readouterr().err


@pytest.mark.slow
def test_the_sweep_runs_each_configuration_against_the_baseline_checkout(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    # this checkout as its own baseline: one bag configuration, run by both
    out = tmp_path / 'runs.json'
    args = [str(sim_bag.parent), '--kinds', 'bag', '--predictions', 'ukf', '--modes', 'serial']
    assert main([*args, '--baseline', str(REPO), '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert '| baseline wall | ratio |' in printed
    data = json.loads(out.read_text())
    assert len(data['runs']) == 1
    assert len(data['baseline_rounds'][0]) == 1
    assert data['runs'][0]['poses'] == data['baseline_rounds'][0][0]['poses'] > 0
    # a baseline whose run fails: one line naming it, exit 1
    fake = tmp_path / 'fake'
    (fake / 'adf_vio').mkdir(parents=True)
    (fake / 'adf_vio' / '__init__.py').write_text('')
    (fake / 'adf_vio' / 'cli.py').write_text('raise SystemExit(3)\n')
    assert main([*args, '--baseline', str(fake)]) == 1
    err = capsys.readouterr().err
    assert f'adf-vio run failed (exit 3) in {fake}' in err


def test_an_options_column_names_each_rows_options_file() -> None:
    text = table([{**ROW, 'options': 'default'}, {**ROW, 'options': 'fast'}])
    assert '| tracking | options | front end [ms/frame] |' in text
    assert '| one process | default | 5.0 |' in text
    assert '| one process | fast | 5.0 |' in text
    lines = text.splitlines()
    assert lines[0].count('|') == lines[1].count('|') == lines[2].count('|')
    assert 'options' not in table([ROW])


def test_options_are_named_by_their_stem_unless_that_is_ambiguous() -> None:
    assert option_labels(['default', 'config/fast.yaml']) == {
        'default': 'default',
        'config/fast.yaml': 'fast',
    }
    assert option_labels(['a/fast.yaml', 'b/fast.yaml']) == {
        'a/fast.yaml': 'a/fast.yaml',
        'b/fast.yaml': 'b/fast.yaml',
    }
    assert option_labels(['default', 'x/default.yaml'])['x/default.yaml'] == 'x/default.yaml'


def test_options_must_be_files_or_default(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path), '--options', 'default', str(tmp_path / 'nope.yaml')])
    assert exc.value.code == 2
    assert f'--options {tmp_path / "nope.yaml"}: no such file' in capsys.readouterr().err
    bad = tmp_path / 'bad.yaml'
    bad.write_text('frontend:\n  max_featurez: 120\n')
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path), '--options', str(bad)])
    assert exc.value.code == 2
    assert f'--options {bad}: ' in (err := capsys.readouterr().err)
    assert 'max_featurez' in err


def test_the_sweep_runs_each_configuration_with_each_options_file(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / 'runs.json'
    fast = REPO / 'config' / 'fast.yaml'
    args = [str(sim_bag.parent), '--kinds', 'bag', '--predictions', 'ukf', '--modes', 'serial']
    assert main([*args, '--options', 'default', str(fast), '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert '| one process | default |' in printed
    assert '| one process | fast |' in printed
    runs = json.loads(out.read_text())
    assert [r['options'] for r in runs] == ['default', 'fast']
    assert all(r['poses'] > 0 for r in runs)
    # the preset reached the run: at most 120 tracks instead of 180
    assert runs[1]['mean_tracks'] <= 120 < runs[0]['mean_tracks']
