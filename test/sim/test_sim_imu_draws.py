"""IMU draws: another seed of the synthetic IMU's error along the same flight and images."""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from adf_vio.cli import main
from adf_vio.errors import ConfigError
from adf_vio.experiments.bench import RunRecord, imu_spread, write_report
from adf_vio.experiments.sequences import generate
from adf_vio.sim import make_sequence


def test_an_imu_seed_draws_another_imu_along_the_same_flight_and_images() -> None:
    base = make_sequence(None, duration=2.0, seed=3, render=False)
    same = make_sequence(None, duration=2.0, seed=3, render=False, imu_seed=3)
    other = make_sequence(None, duration=2.0, seed=3, render=False, imu_seed=1)
    # the seed's own draw is the default one, bit for bit
    np.testing.assert_array_equal(same.imu.gyro, base.imu.gyro)
    np.testing.assert_array_equal(same.imu.accel, base.imu.accel)
    # another draw: other white noise, biases and vibration ...
    assert not np.allclose(other.imu.gyro, base.imu.gyro)
    assert not np.allclose(other.imu.accel_bias[0], base.imu.accel_bias[0])
    # ... on the same stamps, flight, scene and images
    np.testing.assert_array_equal(other.imu_stamps_ns, base.imu_stamps_ns)
    np.testing.assert_array_equal(other.frame_stamps_ns, base.frame_stamps_ns)
    np.testing.assert_array_equal(other.groundtruth().positions, base.groundtruth().positions)
    a, b = base.render_frame(20), other.render_frame(20)
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.right, b.right)


def test_an_imu_seed_with_a_recorded_imu_is_refused() -> None:
    with pytest.raises(ConfigError, match='a recorded IMU'):
        make_sequence('flight.txt', imu='imu0/data.csv', imu_seed=1)


@pytest.mark.slow
def test_an_imu_draw_takes_the_plain_sequences_images(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, plain_sim_flight: tuple[Any, Path]
) -> None:
    spec, plain = plain_sim_flight
    draw = dataclasses.replace(spec, name='flight_imu2', imu_seed=2)
    with caplog.at_level(logging.INFO, logger='adf_vio.experiments.sequences'):
        folder = generate(draw, tmp_path / 'flight_imu2', tmp_path, progress=False, plain=plain)
    assert 'taking the images of' in caplog.text
    assert json.loads((folder / 'sim.json').read_text())['imu_seed'] == 2
    assert 'imu_seed' not in json.loads((plain / 'sim.json').read_text())  # old caches match
    images = sorted((plain / 'mav0' / 'cam1' / 'data').glob('*.png'))
    assert len(images) == 10
    for png in images:
        again = folder / 'mav0' / 'cam1' / 'data' / png.name
        np.testing.assert_array_equal(cv2.imread(str(again), 0), cv2.imread(str(png), 0))
    imu_a = np.loadtxt(plain / 'mav0' / 'imu0' / 'data.csv', delimiter=',')
    imu_b = np.loadtxt(folder / 'mav0' / 'imu0' / 'data.csv', delimiter=',')
    np.testing.assert_array_equal(imu_a[:, 0], imu_b[:, 0])
    assert np.abs(imu_a[:, 1:] - imu_b[:, 1:]).max() > 1e-3
    gt = 'state_groundtruth_estimate0/data.csv'
    assert (plain / 'mav0' / gt).read_text() == (folder / 'mav0' / gt).read_text()
    # a hard draw hardens the plain images: as the hard sequence's, with the draw's IMU
    hard = dataclasses.replace(spec, name='flight_hard', hard=True)
    hard_dir = generate(hard, tmp_path / 'flight_hard', tmp_path, progress=False, plain=plain)
    hard_draw = dataclasses.replace(hard, name='flight_hard_imu2', imu_seed=2)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger='adf_vio.experiments.sequences'):
        generate(hard_draw, tmp_path / 'hd', tmp_path, progress=False, plain=hard_dir)
    assert 'hardening the images of' not in caplog.text  # a hard folder is no plain one
    with caplog.at_level(logging.INFO, logger='adf_vio.experiments.sequences'):
        hd = generate(hard_draw, tmp_path / 'hd2', tmp_path, progress=False, plain=plain)
    assert 'hardening the images of' in caplog.text
    png = images[3].name
    for cam in ('cam0', 'cam1'):
        a = cv2.imread(str(hard_dir / 'mav0' / cam / 'data' / png), 0)
        np.testing.assert_array_equal(cv2.imread(str(hd / 'mav0' / cam / 'data' / png), 0), a)
    imu_hd = np.loadtxt(hd / 'mav0' / 'imu0' / 'data.csv', delimiter=',')
    np.testing.assert_array_equal(imu_hd, imu_b)


def _record(sequence: str, ate: float | None, nees: float = 3.0) -> RunRecord:
    return RunRecord(
        sequence=sequence,
        config='ukf-ekf',
        source='/s',
        ate_rmse_m=ate,
        diverged=None if ate is not None else 'failed',
        nees_position=nees,
        nees_orientation=nees / 2,
    )


def test_the_spread_over_imu_draws_gives_the_standard_draw_beside_median_and_range() -> None:
    records = [
        _record('V1_02_medium', 0.030, 3.4),
        _record('V1_02_medium_imu1', 0.026, 2.0),
        _record('V1_02_medium_imu2', 0.041, 5.0),
        _record('V1_02_medium_imu3', None),
        _record('MH_01_easy', 0.013),  # no draws: not in the spread
    ]
    text = imu_spread(records)
    rows = [line for line in text.splitlines() if line.startswith('| V1_02')]
    assert rows == [
        '| V1_02_medium | ukf-ekf | 4 | 0.0300 (3.40, 1.70) | 0.0300 (0.0260-0.0410) | '
        '3.40 (2.00-5.00) | 1.70 (1.00-2.50) | 1 |'
    ]
    assert 'MH_01' not in text
    assert imu_spread(records[-1:]) == ''
    # a NEES that could not be computed is left out, not turned into nan
    records[1] = _record('V1_02_medium_imu1', 0.026, float('nan'))
    assert '| 4.20 (3.40-5.00) |' in imu_spread(records)


def test_the_imu_draws_stay_out_of_the_table(tmp_path: Path) -> None:
    records = [
        _record('MH_01_easy', 0.013),
        _record('MH_01_easy_imu1', 0.011),
        _record('V1_02_medium', 0.030),
    ]
    table = write_report(records, tmp_path)
    assert table.sequences == ('MH_01_easy', 'V1_02_medium')
    assert 'MH_01_easy_imu1' in (tmp_path / 'runs.csv').read_text()
    assert 'MH_01_easy' in (tmp_path / 'imu_spread.md').read_text()


def test_the_bench_checks_its_imu_seeds_in_one_line(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    assert main(['bench', '--imu-seeds', '1', '--out', str(tmp_path)]) == 1
    assert '--imu-seeds needs --simulate' in caplog.text
    for seeds in (['0', '1'], ['2', '2'], ['-1']):
        caplog.clear()
        argv = ['bench', '--simulate', '--imu-seeds', *seeds, '--out', str(tmp_path)]
        assert main(argv) == 1
        assert 'give distinct seeds of 1 or more' in caplog.text
    caplog.clear()
    assert main(['simulate', '--imu-seed', '-2', '--out', str(tmp_path / 's')]) == 1
    assert '--imu-seed must be >= 0 (got -2)' in caplog.text
