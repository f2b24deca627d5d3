"""TUM and EuRoC state CSV trajectories: exact round trips, evo compatibility, bad rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adf_vio.errors import DataError
from adf_vio.io import (
    DefectReport,
    Trajectory,
    read_euroc_state_csv,
    read_trajectory,
    read_tum,
    write_euroc_state_csv,
    write_tum,
)
from adf_vio.io.trajectory import ns_to_seconds_str, seconds_to_ns


def random_trajectory(n: int = 50, seed: int = 3) -> Trajectory:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    stamps = 1_403_636_580_838_560_123 + np.cumsum(rng.integers(1, 10_000_000, n))
    return Trajectory(
        stamps.astype(np.int64), rng.normal(size=(n, 3)) * 10, q, rng.normal(size=(n, 3))
    )


def test_a_tum_file_round_trips_stamps_exactly_and_poses_to_nine_decimals(tmp_path: Path) -> None:
    traj = random_trajectory()
    write_tum(tmp_path / 'est.txt', traj)
    back = read_tum(tmp_path / 'est.txt')
    np.testing.assert_array_equal(back.stamps_ns, traj.stamps_ns)
    np.testing.assert_allclose(back.positions, traj.positions, atol=1e-9)
    np.testing.assert_allclose(back.orientations_wxyz, traj.orientations_wxyz, atol=2e-9)
    assert back.velocities is None


def test_a_tum_line_is_seconds_with_nine_decimals_then_xyz_then_xyzw(tmp_path: Path) -> None:
    traj = Trajectory(
        np.array([1_500_000_000_000_000_001], dtype=np.int64),
        np.array([[1.0, 2.0, 3.0]]),
        np.array([[0.5, 0.5, -0.5, 0.5]]),
    )
    write_tum(tmp_path / 't.txt', traj)
    line = (tmp_path / 't.txt').read_text().splitlines()[1]
    assert line == (
        '1500000000.000000001 1.000000000 2.000000000 3.000000000 '
        '0.500000000 -0.500000000 0.500000000 0.500000000'
    )


def test_evo_reads_the_tum_files_written_here(tmp_path: Path) -> None:
    file_interface = pytest.importorskip('evo.tools.file_interface')
    traj = random_trajectory()
    write_tum(tmp_path / 'est.txt', traj)
    evo_traj = file_interface.read_tum_trajectory_file(str(tmp_path / 'est.txt'))
    np.testing.assert_allclose(evo_traj.timestamps, traj.stamps_ns * 1e-9, rtol=0, atol=1e-6)
    np.testing.assert_allclose(evo_traj.positions_xyz, traj.positions, atol=1e-9)
    np.testing.assert_allclose(evo_traj.orientations_quat_wxyz, traj.orientations_wxyz, atol=2e-9)


def test_a_euroc_state_csv_round_trips_with_velocities(tmp_path: Path) -> None:
    traj = random_trajectory()
    write_euroc_state_csv(tmp_path / 'data.csv', traj)
    back = read_euroc_state_csv(tmp_path / 'data.csv')
    np.testing.assert_array_equal(back.stamps_ns, traj.stamps_ns)
    np.testing.assert_array_equal(back.positions, traj.positions)
    assert back.velocities is not None
    np.testing.assert_array_equal(back.velocities, traj.velocities)
    assert read_trajectory(tmp_path / 'data.csv').stamps_ns[0] == traj.stamps_ns[0]


def test_seconds_strings_convert_to_nanoseconds_without_float_rounding() -> None:
    assert seconds_to_ns('1403636580.83856') == 1_403_636_580_838_560_000
    assert seconds_to_ns('1403715273.262142976') == 1_403_715_273_262_142_976
    assert seconds_to_ns('1.5e3') == 1_500_000_000_000
    assert ns_to_seconds_str(-1_500_000_000) == '-1.500000000'
    with pytest.raises(ValueError, match='not a number'):
        seconds_to_ns('12a')
    with pytest.raises(ValueError, match='not a finite number'):
        seconds_to_ns('nan')


def test_malformed_tum_rows_are_skipped_counted_and_named(tmp_path: Path) -> None:
    path = tmp_path / 'bad.txt'
    path.write_text(
        '# t x y z qx qy qz qw\n'
        '1.0 0 0 0 0 0 0 1\n'
        '2.0 0 0 0 0 0 1\n'  # 7 columns
        '3.0 0 0 x 0 0 0 1\n'  # not a number
        '4.0 0 0 0 0 0 0 0\n'  # zero quaternion
        '5.0 0 nan 0 0 0 0 1\n'  # non-finite
        '5.5 0 0 0 0 0 0 1\n'
        '5.5 0 0 0 0 0 0 1\n'  # duplicate stamp
        '5.2 0 0 0 0 0 0 1\n'  # out of order
        '6.0 1 2 3 0 0 0 2\n'  # quaternion normalised
    )
    defects = DefectReport(str(path))
    traj = read_tum(path, defects)
    assert traj.stamps_ns.tolist() == [1_000_000_000, 5_500_000_000, 6_000_000_000]
    np.testing.assert_allclose(traj.orientations_wxyz[-1], [1.0, 0.0, 0.0, 0.0])
    assert defects.counts == {'malformed_row': 4, 'duplicate_stamp': 1, 'out_of_order_stamp': 1}
    assert f'{path}:3:' in defects.examples['malformed_row'][0]


def test_repeated_stamps_are_kept_in_file_order_when_asked_and_out_of_order_still_skipped(
    tmp_path: Path,
) -> None:
    path = tmp_path / 'repeats.txt'
    path.write_text(
        '1.0 0 0 0 0 0 0 1\n'
        '2.0 1 0 0 0 0 0 1\n'
        '2.0 2 0 0 0 0 0 1\n'  # the same stamp written twice (an update re-published)
        '2.0 3 0 0 0 0 0 1\n'
        '1.5 9 0 0 0 0 0 1\n'  # out of order: skipped in both modes
        '3.0 4 0 0 0 0 0 1\n'
    )
    defects = DefectReport(str(path))
    traj = read_trajectory(path, defects, keep_repeated=True)
    assert traj.stamps_ns.tolist() == [k * 1_000_000_000 for k in (1, 2, 2, 2, 3)]
    assert traj.positions[:, 0].tolist() == [0, 1, 2, 3, 4]
    assert defects.counts == {'out_of_order_stamp': 1}
    defects = DefectReport(str(path))
    traj = read_trajectory(path, defects)  # the default of the io readers: strictly increasing
    assert traj.positions[:, 0].tolist() == [0, 1, 4]
    assert defects.counts == {'duplicate_stamp': 2, 'out_of_order_stamp': 1}


def test_malformed_euroc_csv_rows_are_skipped_and_counted(tmp_path: Path) -> None:
    path = tmp_path / 'data.csv'
    path.write_text(
        '#timestamp, p xyz, q wxyz\n'
        '100,0,0,0,1,0,0,0\n'
        '200,0,0\n'
        '2.5e2,0,0,0,1,0,0,0\n'
        '300,0,0,0,1,0,0,0\n'
    )
    defects = DefectReport(str(path))
    traj = read_euroc_state_csv(path, defects)
    assert traj.stamps_ns.tolist() == [100, 300]
    assert traj.velocities is None
    assert defects.counts == {'malformed_row': 2}


@pytest.mark.parametrize('reader', [read_tum, read_euroc_state_csv, read_trajectory])
def test_a_trajectory_file_without_valid_rows_is_an_error(tmp_path: Path, reader) -> None:
    path = tmp_path / 'empty.txt'
    path.write_text('# only a comment\n')
    with pytest.raises(DataError, match=r'empty.txt: no valid trajectory rows'):
        reader(path)


def test_a_missing_trajectory_file_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r'missing\.txt: file not found'):
        read_tum(tmp_path / 'missing.txt')
    with pytest.raises(DataError, match='expected a trajectory file'):
        read_tum(tmp_path)
    with pytest.raises(DataError, match=r'no state_groundtruth_estimate0/data\.csv'):
        read_trajectory(tmp_path)
