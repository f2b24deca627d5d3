"""The estimator on the simulator's projections of landmarks along real EuRoC flights.

15 s windows of the three shared trajectories (MH_01_easy from 20 s, V1_02_medium and
V2_01_easy from 10 s), in motion at the start; the 60 s runs with rendered images and the
real front end are benchmarks (README, ``adf-vio run``), not tests.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import SHARED_DATA
from vio_minisim import run_sim_projections

from adf_vio.vio.options import Options

WINDOWS = [('MH_01_easy.txt', 20.0), ('V1_02_medium.csv', 10.0), ('V2_01_easy.csv', 10.0)]


@pytest.mark.slow
@pytest.mark.parametrize(('name', 'start'), WINDOWS)
def test_moment_matching_prediction_is_accurate_and_consistent_on_real_flights(
    groundtruth_dir: Path, name: str, start: float
) -> None:
    run = run_sim_projections(groundtruth_dir / name, start, 15.0, Options(prediction='ukf'))
    assert run.estimator.reset_count == 0
    assert run.ate_rmse < 0.03
    # average NEES (3 dof, ideal 3): not over-confident, not uselessly loose
    assert 0.1 < run.nees_position < 6.0
    assert 0.1 < run.nees_orientation < 6.0


@pytest.mark.slow
def test_moment_matching_is_no_worse_than_the_ekf_on_the_mh01_flight(
    groundtruth_dir: Path,
) -> None:
    name, start = WINDOWS[0]
    ekf = run_sim_projections(groundtruth_dir / name, start, 15.0, Options(prediction='ekf'))
    ukf = run_sim_projections(groundtruth_dir / name, start, 15.0, Options(prediction='ukf'))
    assert ukf.ate_rmse <= 1.05 * ekf.ate_rmse + 0.002


V1_01_IMU = SHARED_DATA / 'euroc' / 'V1_01_easy_imu'


@pytest.mark.slow
@pytest.mark.parametrize(('start', 'prediction'), [(0.0, 'ekf'), (60.0, 'ukf')])
def test_the_real_v1_01_imu_gives_an_accurate_and_consistent_filter(
    start: float, prediction: str
) -> None:
    """Semi-real: the real ADIS16448 stream as it is, landmarks projected along the ground
    truth in the IMU frame; 20 s at rest then taking off (0 s), and in flight (60 s)."""
    if not V1_01_IMU.is_dir():
        pytest.skip(f'shared V1_01_easy IMU recording not found at {V1_01_IMU}')
    from adf_vio.experiments.simrun import run_projections

    run = run_projections(
        V1_01_IMU / 'groundtruth.txt',
        start,
        20.0,
        Options(prediction=prediction),
        imu=V1_01_IMU / 'imu0' / 'data.csv',
    )
    assert run.estimator.reset_count == 0
    assert run.ate_rmse < 0.02
    assert 0.5 < run.nees_position < 6.0
    assert 0.5 < run.nees_orientation < 6.0
