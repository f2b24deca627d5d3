"""Estimator options: the YAML file, unknown keys, types, dotted flat keys."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

from adf_vio.errors import ConfigError
from adf_vio.vio.options import (
    Options,
    format_changed_options,
    format_options,
    load_options,
    options_from_flat,
    options_to_flat,
)

CONFIG = REPO / 'config' / 'euroc.yaml'


def test_config_file_holds_every_parameter_at_its_default() -> None:
    loaded = load_options(CONFIG)
    ours = {k: v for k, v in options_to_flat(loaded).items() if not k.startswith('frontend.')}
    defaults = {
        k: v for k, v in options_to_flat(Options()).items() if not k.startswith('frontend.')
    }
    assert ours == defaults
    text = CONFIG.read_text()
    for key in options_to_flat(Options()):
        assert f'{key.split(".")[-1]}:' in text, key


def test_unknown_key_is_an_error_listing_the_valid_keys(tmp_path: Path) -> None:
    cfg = tmp_path / 'bad.yaml'
    cfg.write_text('visual:\n  pixel_sigmaa: 2.0\n')
    with pytest.raises(
        ConfigError, match=r'unknown key\(s\) pixel_sigmaa; valid keys: .*pixel_sigma'
    ):
        load_options(cfg)


def test_a_renamed_key_is_an_error_that_names_its_replacement(tmp_path: Path) -> None:
    cfg = tmp_path / 'old.yaml'
    cfg.write_text('noise:\n  random_walk_scale: 20.0\n')
    with pytest.raises(ConfigError, match=r'random_walk_scale: split on 18 Dec into gyro_random'):
        load_options(cfg)
    with pytest.raises(ConfigError, match='accel_random_walk_scale'):
        options_from_flat({'noise.random_walk_scale': 20.0})
    for bad in (
        '  accel_markov_std: -0.1\n',
        '  accel_markov_std: .nan\n',
        '  accel_markov_time: 0\n',
    ):
        cfg.write_text('noise:\n' + bad)
        with pytest.raises(ConfigError, match=r'accel_markov_(std|time) must be (>=|>) 0'):
            load_options(cfg)


def test_wrong_types_and_values_are_errors(tmp_path: Path) -> None:
    cfg = tmp_path / 'bad.yaml'
    cfg.write_text('trail:\n  size: many\n')
    with pytest.raises(ConfigError, match=r'trail.size: expected int'):
        load_options(cfg)
    cfg.write_text('prediction: pf\n')
    with pytest.raises(ConfigError, match="prediction must be 'ekf' or 'ukf'"):
        load_options(cfg)
    cfg.write_text('- a list\n')
    with pytest.raises(ConfigError, match='expected a mapping'):
        load_options(cfg)
    cfg.write_text('a: [1\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_options(cfg)
    with pytest.raises(ConfigError, match='cannot read'):
        load_options(tmp_path / 'missing.yaml')
    with pytest.raises(ConfigError, match='update must be'):
        Options(update='pf')
    with pytest.raises(ConfigError, match='imu_integration'):
        Options(imu_integration='rk4')


def test_flat_dotted_keys_round_trip_and_reject_unknown_keys() -> None:
    base = Options()
    flat = options_to_flat(base)
    assert flat['visual.max_updates'] == 20
    assert all(isinstance(v, (bool, int, float, str, tuple)) for v in flat.values())
    changed = options_from_flat({'visual.pixel_sigma': 2.5, 'prediction': 'ekf'}, base)
    assert changed.visual.pixel_sigma == 2.5
    assert changed.prediction == 'ekf'
    assert options_from_flat(flat, base) == base
    assert dataclasses.replace(changed, prediction='ukf').visual.pixel_sigma == 2.5
    with pytest.raises(ConfigError, match=r"unknown key 'visual\.nope'"):
        options_from_flat({'visual.nope': 1})
    assert 'trail.size: 20' in format_options(base)


def test_the_run_log_lists_only_the_options_that_differ_from_the_defaults() -> None:
    n = len(options_to_flat(Options()))
    assert format_changed_options(Options()) == (
        f'configuration: the built-in defaults ({n} options; -v lists them)'
    )
    changed = options_from_flat({'visual.pixel_sigma': 2.5, 'prediction': 'ekf'}, Options())
    lines = format_changed_options(changed).splitlines()
    assert lines[0] == f'configuration: 2 of {n} options differ from the defaults (-v lists all):'
    assert sorted(lines[1:]) == [
        '  prediction: ekf (default ukf)',
        '  visual.pixel_sigma: 2.5 (default 1.5)',
    ]


def test_the_speed_preset_changes_only_the_front_end_knobs_it_documents() -> None:
    preset = CONFIG.parent / 'fast.yaml'
    changed = {
        k: v
        for k, v in options_to_flat(load_options(preset)).items()
        if v != options_to_flat(Options())[k]
    }
    assert changed == {
        'frontend.max_features': 120,
        'frontend.lk_levels': 3,
        'frontend.stereo_lk_window_px': 15,
    }
    text = preset.read_text()
    assert all(f'{k.split(".")[1]}: {v}' in text for k, v in changed.items())


def test_importing_the_options_does_not_load_opencv() -> None:
    # A fresh interpreter: this one has cv2 loaded by other tests.
    code = (
        'import sys; import adf_vio.vio.options as o; o.FrontEndOptions(); '
        "print('cv2' in sys.modules, 'rclpy' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, check=True
    ).stdout
    assert out.split() == ['False', 'False']


def test_every_option_but_the_flags_has_a_range_and_a_description() -> None:
    from adf_vio.vio.options import option_descriptions, option_ranges

    flat = options_to_flat(Options())
    ranges = option_ranges()
    assert sorted(ranges) == sorted(k for k, v in flat.items() if not isinstance(v, bool))
    for key, allowed in ranges.items():
        assert allowed.accepts(flat[key]), f'{key}: the default is out of its own range'
    descriptions = option_descriptions()
    assert sorted(descriptions) == sorted(flat)
    assert all(descriptions.values()), [k for k, v in descriptions.items() if not v]


@pytest.mark.parametrize(
    ('key', 'value', 'text'),
    [
        ('visual.pixel_sigma', -1.0, 'options: visual.pixel_sigma must be > 0, got -1.0'),
        ('visual.chi2_prob', 1.0, 'options: visual.chi2_prob must be in (0, 1), got 1.0'),
        ('noise.noise_scale', float('nan'), 'noise.noise_scale must be > 0, got nan'),
        ('init.velocity_body', (0.0, float('inf'), 0.0), 'init.velocity_body must be finite'),
        ('gravity', 0.0, 'options: gravity must be > 0, got 0.0'),
    ],
)
def test_an_option_out_of_its_range_is_named_with_the_allowed_values(
    key: str, value: object, text: str
) -> None:
    with pytest.raises(ConfigError) as info:
        options_from_flat({key: value})  # type: ignore[dict-item]
    assert text in str(info.value)
