"""The sensitivity benchmark: its option files, summary, table and a real two-value sweep."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from conftest import REPO

from adf_vio.errors import ConfigError
from adf_vio.experiments.sensitivity import main, option_config, summarise, table
from adf_vio.vio.options import load_options


def test_the_option_file_sets_one_key_on_the_base_options(tmp_path: Path) -> None:
    base = tmp_path / 'base.yaml'
    base.write_text('visual:\n  pixel_sigma: 2.0\nfrontend:\n  max_features: 150\n')
    out = tmp_path / 'o.yaml'
    option_config(base, 'frontend.shading_sigma_px', 29.8, out)
    opts = load_options(out)
    assert opts.frontend.shading_sigma_px == 29.8
    assert opts.visual.pixel_sigma == 2.0  # the base's other keys are kept
    option_config(None, 'frontend.max_features', 120.0, out)  # an integer option
    assert load_options(out).frontend.max_features == 120
    # only the key: another version reads the file with its own defaults
    assert yaml.safe_load(out.read_text()) == {'frontend': {'max_features': 120}}
    for key, value, says in (
        ('frontend.no_such_key', 1.0, 'not an option'),
        ('prediction', 1.0, 'not a numeric option'),
        ('frontend.max_features', 120.5, 'an integer option'),
        ('frontend.shading_sigma_px', 3.0, 'shading_sigma_px'),  # the option's own check
    ):
        with pytest.raises(ConfigError, match=says):
            option_config(None, key, value, out)


def test_the_summary_gives_medians_ranges_and_counts() -> None:
    runs = [
        {'ate_rmse_m': a, 'nees_position': p, 'nees_orientation': o, 'resets': r}
        for a, p, o, r in (
            (0.0276, 3.75, 1.83, []),
            (0.0346, 9.45, 4.43, [{'frame': 3}]),
            (0.0317, 2.99, 1.40, []),
        )
    ]
    s = summarise(runs, 0.03)
    assert s['ate_median'] == 0.0317
    assert s['ate_range'] == (0.0276, 0.0346)
    assert s['over'] == 2
    assert s['nees_position'] == (2.99, 9.45)
    assert s['resets'] == 1
    text = table({'V1_02_medium': s, 'no_gt': summarise([{'resets': []}], 0.03)}, 0.03)
    assert '| V1_02_medium | 0.0317 (0.0276-0.0346) | 2 of 3 | 2.99-9.45 | 1.40-4.43 | 1 |' in text
    assert '| no_gt | n/a (no ground truth) | 0 of 1 | n/a | n/a | 0 |' in text


@pytest.mark.slow
def test_a_two_value_sweep_runs_each_value_and_the_checkout(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / 'runs.json'
    argv = [str(sim_bag), '--option', 'visual.max_updates', '--values', '1', '20']
    assert main([*argv, '--checkout', str(REPO), '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'visual.max_updates = 1 / 20, ukf' in printed
    assert printed.count(f'| {sim_bag.name} |') == 2  # this version and the checkout
    runs = json.loads(out.read_text())['runs']
    assert sorted((r['version'] != 'this version', r['value']) for r in runs) == [
        (False, 1.0), (False, 20.0), (True, 1.0), (True, 20.0),
    ]  # fmt: skip
    assert all(r['poses'] > 0 for r in runs)
    # each run has its value: at most one track update per frame with 1, more with 20
    by = {(r['version'], r['value']): r for r in runs}
    for version in ('this version', str(REPO)):
        assert by[(version, 1.0)]['mean_updates'] <= 1.0 < by[(version, 20.0)]['mean_updates']
    # a checkout whose run fails: one line naming it, exit 1
    fake = tmp_path / 'fake'
    (fake / 'adf_vio').mkdir(parents=True)
    (fake / 'adf_vio' / '__init__.py').write_text('')
    (fake / 'adf_vio' / 'cli.py').write_text('raise SystemExit(3)\n')
    assert main([*argv, '--checkout', str(fake)]) == 1
    assert f'adf-vio run failed (exit 3) in {fake}' in capsys.readouterr().err
    # a bad option: one line, exit 1, nothing run
    assert main([str(sim_bag), '--option', 'visual.nope', '--values', '1']) == 1
    err = capsys.readouterr().err
    assert err.strip() == 'error: --option visual.nope: not an option'
    bag, opt = str(sim_bag), ['--option', 'visual.max_updates']
    for bad, says in (
        ([bag, *opt, '--values', '1', '1'], '--values: give distinct values'),
        ([bag, bag, *opt, '--values', '1'], 'sources with the same name'),
        ([bag, *opt, '--values', '1', '--json', str(tmp_path / 'no' / 'r.json')], 'no such'),
    ):
        with pytest.raises(SystemExit):
            main(bad)
        assert says in capsys.readouterr().err
