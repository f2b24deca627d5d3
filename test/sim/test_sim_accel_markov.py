"""The simulator's slow accelerometer error: the Gauss-Markov process the estimator models."""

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
from adf_vio.experiments.sequences import generate
from adf_vio.experiments.simrun import run_projections
from adf_vio.io import ImuSample, open_dataset
from adf_vio.sim import make_sequence
from adf_vio.sim.imu import gauss_markov
from adf_vio.vio.options import Options, options_from_flat


def test_the_process_has_its_std_and_its_exponential_correlation() -> None:
    rng = np.random.default_rng(4)
    std, tau, rate = 0.05, 5.0, 200.0
    c = gauss_markov(1_000_000, rate, std, tau, rng)  # 5000 s, 1000 correlation times
    assert c.shape == (1_000_000, 3)
    assert np.allclose(c.std(axis=0), std, rtol=0.08)
    lag = int(rate)  # 1 s
    rho = [np.corrcoef(c[:-lag, k], c[lag:, k])[0, 1] for k in range(3)]
    assert np.allclose(rho, np.exp(-1.0 / tau), atol=0.03)
    # stationary from the first sample on (no warm-up transient)
    first = np.array([gauss_markov(2, rate, std, tau, rng)[0] for _ in range(500)])
    assert np.std(first) == pytest.approx(std, rel=0.08)


def test_bad_process_parameters_are_refused() -> None:
    rng = np.random.default_rng(0)
    for std, tau in ((-0.1, 5.0), (0.05, 0.0), (float('nan'), 5.0), (0.05, float('inf'))):
        with pytest.raises(ValueError, match='gauss_markov'):
            gauss_markov(10, 200.0, std, tau, rng)
        with pytest.raises(ConfigError, match='slow accelerometer error'):
            make_sequence(None, duration=1.0, render=False, accel_markov=(std, tau))
    with pytest.raises(ConfigError, match='not a recorded one'):
        make_sequence('flight.txt', imu='imu0/data.csv', accel_markov=(0.05, 5.0))


def test_the_slow_error_is_added_to_the_accelerometer_alone() -> None:
    base = make_sequence(None, duration=3.0, seed=2, render=False)
    slow = make_sequence(None, duration=3.0, seed=2, render=False, accel_markov=(0.05, 5.0))
    assert base.imu.accel_markov is None
    c = slow.imu.accel_markov
    assert c is not None
    assert c.shape == base.imu.accel.shape
    np.testing.assert_allclose(slow.imu.accel - base.imu.accel, c, atol=1e-12)
    # the white noise, biases, vibration and gyro are the same draw
    np.testing.assert_array_equal(slow.imu.gyro, base.imu.gyro)
    np.testing.assert_array_equal(slow.imu.accel_bias, base.imu.accel_bias)
    # a slow error: it barely moves from one IMU sample to the next (5 ms; white noise of
    # its size would)
    assert np.max(np.abs(np.diff(c, axis=0))) < 0.01
    assert 0.005 < np.max(np.abs(c)) < 0.3


def _accel_error_tracking(markov_std: float) -> tuple[float, float, float, float]:
    """Projections of a 30 s procedural flight whose IMU has a slow error (0.05 m/s^2, 5 s),
    the filter's ``c_a`` at ``markov_std``: (RMS ATE, orientation NEES, RMS error of the
    estimated accelerometer error after 10 s, RMS of the true one)."""
    opts = options_from_flat(
        {'prediction': 'ekf', 'noise.accel_markov_std': markov_std}, Options()
    )
    r = run_projections(None, 0.0, 30.0, opts, seed=5, accel_markov=(0.05, 5.0))
    assert r.estimator.reset_count == 0
    imu = r.sequence.imu
    stamps = np.array([o.stamp_ns for o in r.outputs])
    k = np.searchsorted(r.sequence.imu_stamps_ns, stamps).clip(0, len(imu.t) - 1)
    truth = imu.accel_bias[k] + imu.accel_markov[k]
    # the filter reads the accelerometer as T_a^-1 (f + b_a + c_a), T_a diagonal
    force = r.sequence.motion.specific_force(imu.t[k])
    scale = np.array([o.accel_scale for o in r.outputs])
    b_plus_c = np.array([o.accel_bias + o.accel_slow_error for o in r.outputs])
    est = (force + b_plus_c) / scale - force
    late = stamps >= stamps[0] + 10e9
    err = float(np.sqrt(np.mean((est[late] - truth[late]) ** 2)))
    return r.ate_rmse, r.nees_orientation, err, float(np.sqrt(np.mean(truth[late] ** 2)))


@pytest.mark.slow
def test_the_slow_error_state_keeps_the_filter_consistent_on_an_imu_that_has_one() -> None:
    """With c_a the filter follows the simulated slow error and stays honest about its
    attitude; with the random-walk bias alone it is over-confident (measured on seed 5:
    orientation NEES 1.13 against 11.3, RMS ATE 0.0107 against 0.0123 m, the accelerometer
    error followed to 0.043 against 0.075 m/s^2, of 0.063)."""
    ate_on, nees_on, err_on, spread = _accel_error_tracking(0.05)
    ate_off, nees_off, err_off, _ = _accel_error_tracking(0.0)
    assert 0.5 < nees_on < 3.0
    assert nees_off > 5.0
    assert ate_on < ate_off
    assert err_on < 0.8 * err_off
    assert err_on < 0.8 * spread


def test_simulate_writes_the_slow_error_into_the_imu_and_the_truth(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / 'seq'
    argv = ['simulate', '--duration', '0.2', '--seed', '2', '--no-bag', '--out', str(out)]
    assert main([*argv, '--accel-markov', '0.05', '5']) == 0
    assert main([*argv[:-1], str(tmp_path / 'plain')]) == 0
    truth = np.load(out / 'truth.npz')
    assert 'accel_markov' not in np.load(tmp_path / 'plain' / 'truth.npz')
    c = truth['accel_markov']
    assert c.shape == (40, 3)
    imu = [s for s in open_dataset(out).stream() if isinstance(s, ImuSample)]
    plain = [s for s in open_dataset(tmp_path / 'plain').stream() if isinstance(s, ImuSample)]
    diff = np.array([a.accel - b.accel for a, b in zip(imu, plain, strict=True)])
    np.testing.assert_allclose(diff, c, atol=1e-12)
    assert main([*argv[:-1], str(tmp_path / 'bad'), '--accel-markov', '0.05', '0']) == 1
    assert 'needs std >= 0 and tau > 0' in caplog.text


def test_simrun_refuses_a_slow_error_on_the_recorded_imu(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from adf_vio.experiments import simrun

    with pytest.raises(SystemExit) as exc:
        simrun.main(['--semi-real', '--accel-markov', '0.05', '5'])
    assert exc.value.code == 2
    assert '--semi-real uses a real one' in capsys.readouterr().err


def test_a_standard_sequence_with_the_slow_error_takes_the_plain_images(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, plain_sim_flight: tuple[Any, Path]
) -> None:
    spec, plain = plain_sim_flight
    slow = dataclasses.replace(spec, name='flight_gm', accel_markov=(0.05, 5.0))
    with caplog.at_level(logging.INFO, logger='adf_vio.experiments.sequences'):
        folder = generate(slow, tmp_path / 'flight_gm', tmp_path, progress=False, plain=plain)
    assert 'taking the images of' in caplog.text
    assert json.loads((folder / 'sim.json').read_text())['accel_markov'] == [0.05, 5.0]
    assert 'accel_markov' not in json.loads((plain / 'sim.json').read_text())
    caplog.clear()
    with caplog.at_level(logging.INFO, logger='adf_vio.experiments.sequences'):
        generate(slow, tmp_path / 'flight_gm', tmp_path, progress=False, plain=plain)
    assert 'reusing the cached sequence' in caplog.text
    imu_a = np.loadtxt(plain / 'mav0' / 'imu0' / 'data.csv', delimiter=',')
    imu_b = np.loadtxt(folder / 'mav0' / 'imu0' / 'data.csv', delimiter=',')
    np.testing.assert_array_equal(imu_a[:, :4], imu_b[:, :4])  # stamps and gyro
    assert 1e-4 < np.abs(imu_a[:, 4:] - imu_b[:, 4:]).max() < 0.3  # the accelerometer
    png = sorted((plain / 'mav0' / 'cam0' / 'data').glob('*.png'))[4].name
    a = cv2.imread(str(plain / 'mav0' / 'cam0' / 'data' / png), 0)
    np.testing.assert_array_equal(cv2.imread(str(folder / 'mav0' / 'cam0' / 'data' / png), 0), a)


def test_the_bench_checks_its_slow_error_in_one_line(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    assert main(['bench', '--accel-markov', '0.05', '5', '--out', str(tmp_path)]) == 1
    assert '--accel-markov needs --simulate' in caplog.text
    for values in (['-0.1', '5'], ['0.05', '0'], ['0.05', 'inf']):
        caplog.clear()
        argv = ['bench', '--simulate', '--accel-markov', *values, '--out', str(tmp_path)]
        assert main(argv) == 1
        assert 'give a std >= 0 [m/s^2] and a time > 0 [s]' in caplog.text


def test_simrun_checks_its_slow_error_and_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    from adf_vio.experiments import simrun

    for argv, want in (
        (['--accel-markov', '0.05', '0'], 'give a std >= 0 [m/s^2] and a time > 0 [s]'),
        (['--accel-markov', '0.05', 'inf'], 'give a std >= 0 [m/s^2] and a time > 0 [s]'),
        (['--imu-seeds', '-1'], 'give seeds of 0 or more'),
    ):
        with pytest.raises(SystemExit) as exc:
            simrun.main(argv)
        assert exc.value.code == 2
        assert want in capsys.readouterr().err
