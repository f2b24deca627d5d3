"""A synthetic stream written as ASL, ROS 2 sqlite3 / mcap and ROS 1 reads back identically."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from adf_vio.io import (
    AslWriter,
    BagWriter,
    Calibration,
    ImuSample,
    StereoFrame,
    Trajectory,
    default_calibration,
    load_calibration_yaml,
    open_dataset,
)

T0 = 1_403_715_273_262_142_976  # a EuRoC-sized stamp [ns]: exercises 64-bit stamps


def synthetic_stream(seed: int = 7) -> tuple[list[ImuSample | StereoFrame], Trajectory]:
    """100 IMU samples at 200 Hz and 10 random-texture 96x128 stereo pairs at 20 Hz."""
    rng = np.random.default_rng(seed)
    items: list[ImuSample | StereoFrame] = []
    for k in range(100):
        stamp = T0 + k * 5_000_000
        items.append(ImuSample(stamp, rng.normal(0.0, 0.1, 3), rng.normal(0.0, 1.0, 3) + 9.81))
        if k % 10 == 0:  # same stamp as an IMU sample: the IMU comes first
            texture = rng.integers(0, 256, (24, 32), dtype=np.uint8)
            left = cv2.resize(texture, (128, 96), interpolation=cv2.INTER_CUBIC)
            right = np.roll(left, -3, axis=1) ^ rng.integers(0, 4, left.shape, dtype=np.uint8)
            items.append(StereoFrame(stamp, left, right))
    n = 10
    angles = np.linspace(0.0, 0.5, n)
    q = np.stack([np.cos(angles / 2), 0 * angles, 0 * angles, np.sin(angles / 2)], axis=1)
    gt = Trajectory(
        stamps_ns=T0 + np.arange(n, dtype=np.int64) * 50_000_000,
        positions=rng.normal(size=(n, 3)),
        orientations_wxyz=q,
        velocities=rng.normal(size=(n, 3)),
    )
    return items, gt


def write_all(writer: AslWriter | BagWriter, items: list[ImuSample | StereoFrame]) -> None:
    for item in items:
        if isinstance(item, ImuSample):
            writer.write_imu(item)
        else:
            writer.write_stereo(item)


def assert_same_stream(got: list[ImuSample | StereoFrame], want: list[ImuSample | StereoFrame]):
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert type(a) is type(b)
        assert a.stamp_ns == b.stamp_ns
        if isinstance(a, ImuSample):
            assert isinstance(b, ImuSample)
            np.testing.assert_array_equal(a.gyro, b.gyro)
            np.testing.assert_array_equal(a.accel, b.accel)
        else:
            assert isinstance(b, StereoFrame)
            assert a.left.dtype == np.uint8
            np.testing.assert_array_equal(a.left, b.left)
            np.testing.assert_array_equal(a.right, b.right)


def assert_same_trajectory(got: Trajectory | None, want: Trajectory) -> None:
    assert got is not None
    np.testing.assert_array_equal(got.stamps_ns, want.stamps_ns)
    np.testing.assert_allclose(got.positions, want.positions, atol=1e-12)
    np.testing.assert_allclose(got.orientations_wxyz, want.orientations_wxyz, atol=1e-12)
    assert got.velocities is not None
    assert want.velocities is not None
    np.testing.assert_allclose(got.velocities, want.velocities, atol=1e-12)


def write_dataset(kind: str, root: Path, cal: Calibration) -> Path:
    items, gt = synthetic_stream()
    if kind == 'asl':
        with AslWriter(root / 'asl', cal) as w:
            write_all(w, items)
            w.write_groundtruth(gt)
        return root / 'asl'
    path = root / ('seq.bag' if kind == 'ros1' else f'seq_{kind}')
    storage = 'mcap' if kind == 'mcap' else 'sqlite3'
    with BagWriter(path, storage=storage, ros1=kind == 'ros1', calibration=cal) as w:
        write_all(w, items)
        w.write_groundtruth(gt)
    return path


@pytest.mark.parametrize('kind', ['asl', 'sqlite3', 'mcap', 'ros1'])
def test_every_format_reads_back_the_stream_it_was_written_with(tmp_path: Path, kind: str) -> None:
    items, gt = synthetic_stream()
    path = write_dataset(kind, tmp_path, default_calibration())
    ds = open_dataset(path)
    assert ds.counts.imu == 100
    assert ds.counts.stereo == 10
    assert ds.duration_s == pytest.approx(0.495)
    got = list(ds.stream())
    assert_same_stream(got, items)
    assert not ds.defects, ds.defects.summary()
    assert_same_trajectory(ds.groundtruth, gt)


@pytest.mark.parametrize('kind', ['asl', 'sqlite3', 'mcap', 'ros1'])
def test_the_calibration_written_with_a_dataset_is_the_one_read(tmp_path: Path, kind: str) -> None:
    base = default_calibration()
    imu = type(base.imu)(1e-3, 2e-4, 3e-2, 4e-3, rate_hz=400.0)
    cal = Calibration(cam0=base.cam0, cam1=base.cam1, imu=imu)
    ds = open_dataset(write_dataset(kind, tmp_path, cal))
    assert ds.calibration.imu.gyro_noise_density == 1e-3
    assert ds.calibration.imu.rate_hz == 400.0
    np.testing.assert_array_equal(ds.calibration.cam1.T_BS, base.cam1.T_BS)
    np.testing.assert_array_equal(ds.calibration.cam0.distortion, base.cam0.distortion)


def test_bag_messages_carry_header_stamps_frame_ids_and_imu_covariances(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    cal = default_calibration()
    path = write_dataset('sqlite3', tmp_path, cal)
    with AnyReader([path]) as reader:
        frames: dict[str, set[str]] = {}
        first: dict[str, object] = {}
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            frames.setdefault(conn.topic, set()).add(msg.header.frame_id)
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
            first.setdefault(conn.topic, msg)
    assert frames == {
        '/imu0': {'imu0'},
        '/cam0/image_raw': {'cam0'},
        '/cam1/image_raw': {'cam1'},
        '/groundtruth': {'world'},
    }
    imu = first['/imu0']
    var = cal.imu.gyro_noise_density**2 * cal.imu.rate_hz
    assert imu.angular_velocity_covariance[0] == pytest.approx(var)  # type: ignore[attr-defined]
    assert imu.orientation_covariance[0] == -1.0  # type: ignore[attr-defined]
    assert first['/cam0/image_raw'].encoding == 'mono8'  # type: ignore[attr-defined]
    assert first['/groundtruth'].child_frame_id == 'body'  # type: ignore[attr-defined]


def test_a_ros1_bag_converted_by_rosbags_convert_reads_the_same(tmp_path: Path) -> None:
    items, gt = synthetic_stream()
    base = default_calibration()
    cal = Calibration(base.cam0, base.cam1, type(base.imu)(1e-3, 2e-4, 3e-2, 4e-3))
    bag = write_dataset('ros1', tmp_path, cal)
    dst = tmp_path / 'seq'  # the README's workflow: --src seq.bag --dst seq
    cli = Path(sys.executable).with_name('rosbags-convert')
    cmd = [str(cli), '--src', str(bag), '--dst', str(dst)]
    subprocess.run(cmd, check=True, capture_output=True, timeout=60)
    assert (dst / 'metadata.yaml').is_file()
    ds = open_dataset(dst)
    assert ds.calibration.imu.gyro_noise_density == 1e-3  # seq.calibration.yaml, found
    assert_same_stream(list(ds.stream()), items)
    assert_same_trajectory(ds.groundtruth, gt)


def test_a_ros2_bag_converted_to_ros1_with_the_converter_api_reads_the_same(
    tmp_path: Path,
) -> None:
    from rosbags.convert import convert

    items, _ = synthetic_stream()
    src = write_dataset('mcap', tmp_path, default_calibration())
    dst = tmp_path / 'back.bag'
    convert([src], dst, 'sqlite3', 9, None, 'file', None, None, [], [], [], [])
    assert_same_stream(list(open_dataset(dst, calibration=src).stream()), items)


def test_a_bag_without_calibration_uses_the_packaged_euroc_one_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    items, _ = synthetic_stream()
    path = tmp_path / 'nocal'
    with BagWriter(path) as w:
        write_all(w, items)
    with caplog.at_level(logging.WARNING):
        ds = open_dataset(path)
    assert 'packaged EuRoC calibration' in caplog.text
    assert ds.calibration.cam0.width == 752
    assert ds.groundtruth is None


def test_a_calibration_argument_overrides_the_sensor_yaml_files(tmp_path: Path) -> None:
    path = write_dataset('asl', tmp_path, default_calibration())
    from adf_vio.io import save_calibration_yaml

    base = default_calibration()
    imu = type(base.imu)(5e-3, 2e-4, 3e-2, 4e-3)
    save_calibration_yaml(tmp_path / 'cal.yaml', Calibration(base.cam0, base.cam1, imu))
    ds = open_dataset(path, calibration=tmp_path / 'cal.yaml')
    assert ds.calibration.imu.gyro_noise_density == 5e-3
    assert load_calibration_yaml(tmp_path / 'cal.yaml').imu.gyro_noise_density == 5e-3


def test_a_dataset_can_be_given_as_its_mav0_folder(tmp_path: Path) -> None:
    path = write_dataset('asl', tmp_path, default_calibration())
    assert open_dataset(path / 'mav0').counts == open_dataset(path).counts
    assert open_dataset(path).name == 'asl'


def test_streaming_twice_gives_the_same_items_and_does_not_double_the_defects(
    tmp_path: Path,
) -> None:
    path = write_dataset('asl', tmp_path, default_calibration())
    (path / 'mav0' / 'cam1' / 'data' / f'{T0}.png').unlink()
    ds = open_dataset(path)
    first = list(ds.stream())
    assert ds.defects.counts == {'missing_image': 1, 'unpaired_frame': 1}
    assert_same_stream(list(ds.stream()), first)
    assert ds.defects.counts == {'missing_image': 1, 'unpaired_frame': 1}


def test_bag_topics_can_be_renamed(tmp_path: Path) -> None:
    items, _ = synthetic_stream()
    path = tmp_path / 'renamed'
    topics = {'imu_topic': '/imu', 'left_topic': '/left', 'right_topic': '/right'}
    with BagWriter(path, storage='mcap', **topics) as w:
        write_all(w, items)
    ds = open_dataset(path, calibration=default_calibration(), **topics)
    assert_same_stream(list(ds.stream()), items)


def test_a_bag_can_be_given_by_its_storage_file(tmp_path: Path) -> None:
    path = write_dataset('sqlite3', tmp_path, default_calibration())
    db3 = next(path.glob('*.db3'))
    assert open_dataset(db3).counts == open_dataset(path).counts


def test_the_io_package_does_not_import_rclpy() -> None:
    code = 'import sys, adf_vio.io; adf_vio.io.open_dataset; assert "rclpy" not in sys.modules'
    subprocess.run([sys.executable, '-c', code], check=True, timeout=60)


@pytest.mark.parametrize('frame_id', ['', 'i', 'imu0', 'imu_link', 'a_longer_frame'])
def test_imu_read_from_its_cdr_bytes_is_the_deserialised_sample(frame_id: str) -> None:
    from rosbags.typesys import Stores, get_typestore

    from adf_vio.io.bag import imu_msg_to_sample, imu_sample_from_cdr

    ts = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(3)
    T = ts.types
    vec = T['geometry_msgs/msg/Vector3']
    msg = T['sensor_msgs/msg/Imu'](
        header=T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=1_403_715_273, nanosec=262_142_976),
            frame_id=frame_id,
        ),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.1, y=0.2, z=0.3, w=0.9),
        orientation_covariance=rng.normal(size=9),
        angular_velocity=vec(*rng.normal(size=3)),
        angular_velocity_covariance=rng.normal(size=9),
        linear_acceleration=vec(*rng.normal(size=3)),
        linear_acceleration_covariance=rng.normal(size=9),
    )
    raw = bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))
    want = imu_msg_to_sample(ts.deserialize_cdr(raw, 'sensor_msgs/msg/Imu'))
    got = imu_sample_from_cdr(raw)
    assert got is not None
    assert got.stamp_ns == want.stamp_ns == T0
    np.testing.assert_array_equal(got.gyro, want.gyro)
    np.testing.assert_array_equal(got.accel, want.accel)
    big = bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/Imu', little_endian=False))
    assert imu_sample_from_cdr(big) is None  # left to rosbags' deserialiser
    with pytest.raises(ValueError, match='too short'):
        imu_sample_from_cdr(raw[:-8])


def test_a_bag_reads_the_same_imu_with_and_without_the_cdr_shortcut(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from adf_vio.io.bag import BagDataset

    path = write_dataset('sqlite3', tmp_path, default_calibration())
    fast = list(open_dataset(path).stream())
    monkeypatch.setattr(BagDataset, 'fast_imu', False)
    assert_same_stream(fast, list(open_dataset(path).stream()))
