"""``adf-vio simulate``: ASL folder + bags that the dataset readers read back identically."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from adf_vio.cli import main
from adf_vio.io import ImuSample, StereoFrame, open_dataset
from adf_vio.sim.scene import Scene
from adf_vio.sim.sequence import make_sequence


def _items(stream) -> tuple[list[ImuSample], list[StereoFrame]]:
    imu, frames = [], []
    for item in stream:
        (imu if isinstance(item, ImuSample) else frames).append(item)
    return imu, frames


def _assert_same_stream(a, b) -> None:
    a, b = list(a), list(b)
    assert [type(x) for x in a] == [type(x) for x in b]
    for x, y in zip(a, b, strict=True):
        assert x.stamp_ns == y.stamp_ns
        if isinstance(x, ImuSample):
            assert np.array_equal(x.gyro, y.gyro)
            assert np.array_equal(x.accel, y.accel)
        else:
            assert np.array_equal(x.left, y.left)
            assert np.array_equal(x.right, y.right)


@pytest.fixture(scope='module')
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('sim') / 'seq'
    assert main(['simulate', '--duration', '0.3', '--seed', '2', '--out', str(out)]) == 0
    return out


@pytest.mark.slow
def test_simulate_writes_an_asl_folder_a_bag_and_the_truth(generated: Path):
    asl = open_dataset(generated)
    imu, frames = _items(asl.stream())
    assert len(imu) == 60
    assert len(frames) == 6
    assert frames[0].stamp_ns == imu[0].stamp_ns  # cameras on every 10th IMU stamp
    assert all(f.left.shape == (480, 752) for f in frames)
    gt = asl.groundtruth
    assert gt is not None
    assert len(gt) == 60
    assert np.array_equal(gt.stamps_ns, [s.stamp_ns for s in imu])  # exact integer ns
    assert asl.defects.total == 0
    assert (generated / 'mav0' / 'cam0' / 'sensor.yaml').is_file()
    truth = np.load(generated / 'truth.npz')
    assert truth['T_WC0'].shape == (6, 4, 4)
    assert np.array_equal(truth['frame_stamps_ns'], [f.stamp_ns for f in frames])
    scene = Scene.load(generated / 'truth.npz')
    assert scene.n_boxes > 5
    # The stored camera pose is the ground-truth body pose composed with cam0's T_BS.
    q = gt.orientations_wxyz[0]
    from scipy.spatial.transform import Rotation

    T_WB = np.eye(4)
    T_WB[:3, :3] = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    T_WB[:3, 3] = gt.positions[0]
    assert np.allclose(T_WB @ asl.calibration.cam0.T_BS, truth['T_WC0'][0], atol=1e-9)


def test_asl_to_bag_to_reader_gives_the_same_stream_as_the_asl_reader(generated: Path):
    asl = open_dataset(generated)
    bag = open_dataset(generated / 'procedural_bag')
    _assert_same_stream(asl.stream(), bag.stream())
    assert bag.groundtruth is not None
    assert np.allclose(bag.groundtruth.positions, asl.groundtruth.positions)


@pytest.mark.slow
def test_the_in_memory_stream_equals_what_was_written(generated: Path):
    seq = make_sequence(None, duration=0.3, seed=2)
    _assert_same_stream(seq.stream(), open_dataset(generated).stream())


@pytest.mark.parametrize(('flags', 'name'), [(['--storage', 'mcap'], 'procedural_bag'),
                                             (['--ros1'], 'procedural.bag')])  # fmt: skip
def test_mcap_and_ros1_bags_read_back_like_the_asl_folder(
    tmp_path: Path, flags: list[str], name: str
):
    out = tmp_path / 'seq'
    assert main(['simulate', '--duration', '0.1', '--seed', '2', *flags, '--out', str(out)]) == 0
    _assert_same_stream(open_dataset(out).stream(), open_dataset(out / name).stream())


@pytest.mark.slow
def test_no_bag_writes_only_the_asl_folder_and_trajectory_windows_are_named(
    tmp_path: Path, groundtruth_dir: Path
):
    out = tmp_path / 'mh'
    argv = ['simulate', '--trajectory', str(groundtruth_dir / 'V1_02_medium.csv'),
            '--start', '10', '--duration', '0.1', '--no-bag', '--out', str(out)]  # fmt: skip
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == ['mav0', 'truth.npz']
    gt = open_dataset(out).groundtruth
    assert gt is not None
    assert len(gt) == 20


def test_bad_arguments_and_files_end_in_one_line_errors(
    tmp_path: Path, generated: Path, caplog: pytest.LogCaptureFixture
):
    caplog.set_level(logging.ERROR)
    assert main(['simulate', '--duration', '0', '--out', str(tmp_path / 'a')]) == 1
    assert '--duration > 0' in caplog.text
    missing = tmp_path / 'nope.txt'
    assert main(['simulate', '--trajectory', str(missing), '--out', str(tmp_path / 'b')]) == 1
    assert 'nope.txt' in caplog.text
    traj = tmp_path / 'short.txt'
    traj.write_text(
        ''.join(f'{1000 + 0.005 * i:.3f} {0.001 * i} 0 1 0 0 0 1\n' for i in range(400))
    )
    argv = ['simulate', '--trajectory', str(traj), '--start', '1.5', '--duration', '5',
            '--out', str(tmp_path / 'c')]  # fmt: skip
    assert main(argv) == 1
    assert 'outside the trajectory' in caplog.text
    assert main(['simulate', '--duration', '0.1', '--out', str(generated)]) == 1
    assert 'already exists' in caplog.text
    assert main(['simulate', '--exposure', '1.5', '--out', str(tmp_path / 'd')]) == 1
    assert '--exposure must be below 1' in caplog.text
    assert main(['simulate', '--noise', '-1', '--out', str(tmp_path / 'e')]) == 1
    assert '--noise, --exposure and --blur must be >= 0' in caplog.text
    with pytest.raises(Exception, match='not a scene file'):
        Scene.load(tmp_path / 'missing.npz')
