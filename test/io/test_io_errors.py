"""Bad files and partial defects (issue 8): one-line errors, or skipped, counted and reported."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from adf_vio.errors import DataError
from adf_vio.io import (
    AslWriter,
    BagWriter,
    ImuSample,
    StereoFrame,
    default_calibration,
    image_msg_to_mono8,
    open_dataset,
)

TS = get_typestore(Stores.ROS2_JAZZY)
T0 = 1_000_000_000


def small_stream(n_imu: int = 40, every: int = 10, seed: int = 1) -> list[ImuSample | StereoFrame]:
    rng = np.random.default_rng(seed)
    items: list[ImuSample | StereoFrame] = []
    for k in range(n_imu):
        stamp = T0 + k * 5_000_000
        items.append(ImuSample(stamp, rng.normal(size=3), rng.normal(size=3)))
        if k % every == 0:
            img = rng.integers(0, 256, (24, 32), dtype=np.uint8)
            items.append(StereoFrame(stamp, img, img[::-1].copy()))
    return items


def write_bag(path: Path, items: list[ImuSample | StereoFrame], **kw: Any) -> Path:
    with BagWriter(path, calibration=default_calibration(), **kw) as w:
        for item in items:
            if isinstance(item, ImuSample):
                w.write_imu(item)
            else:
                w.write_stereo(item)
    return path


def write_asl(root: Path, items: list[ImuSample | StereoFrame]) -> Path:
    with AslWriter(root, default_calibration()) as w:
        for item in items:
            if isinstance(item, ImuSample):
                w.write_imu(item)
            else:
                w.write_stereo(item)
    return root


def header(stamp_ns: int, frame_id: str) -> Any:
    sec, nsec = divmod(stamp_ns, 10**9)
    time = TS.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)
    return TS.types['std_msgs/msg/Header'](stamp=time, frame_id=frame_id)


def imu_msg(stamp_ns: int, gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Any:
    t = TS.types
    v = t['geometry_msgs/msg/Vector3']
    return t['sensor_msgs/msg/Imu'](
        header=header(stamp_ns, 'imu0'),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9),
        angular_velocity=v(x=gyro[0], y=gyro[1], z=gyro[2]),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=v(x=0.0, y=0.0, z=9.81),
        linear_acceleration_covariance=np.zeros(9),
    )


def image_msg(stamp_ns: int, data: np.ndarray, encoding: str, step: int, **kw: Any) -> Any:
    h = data.shape[0]
    w = kw.pop('width', data.shape[1])
    return TS.types['sensor_msgs/msg/Image'](
        header=header(stamp_ns, 'cam'),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=kw.pop('is_bigendian', 0),
        step=step,
        data=np.ascontiguousarray(data).view(np.uint8).reshape(-1),
    )


def mono(stamp_ns: int, value: int = 7) -> Any:
    return image_msg(stamp_ns, np.full((4, 6), value, dtype=np.uint8), 'mono8', 6)


def raw_bag(path: Path, messages: list[tuple[str, int, Any]], storage: str = 'sqlite3') -> Path:
    """A ROS 2 bag of (topic, receive time [ns], message), written with rosbags directly."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns: dict[str, Any] = {}
        for topic, log_ns, msg in messages:
            typ = msg.__msgtype__
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, typ, typestore=TS)
            writer.write(conns[topic], log_ns, bytes(TS.serialize_cdr(msg, typ)))
    return path


def test_a_missing_path_is_an_error_naming_it(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r'nope: no such file or folder'):
        open_dataset(tmp_path / 'nope')


def test_an_empty_folder_is_an_error(tmp_path: Path) -> None:
    (tmp_path / 'empty').mkdir()
    with pytest.raises(DataError, match=r'empty: empty folder'):
        open_dataset(tmp_path / 'empty')


def test_a_folder_that_is_no_dataset_lists_what_it_holds(tmp_path: Path) -> None:
    (tmp_path / 'notes.txt').write_text('hi')
    (tmp_path / 'sub').mkdir()
    with pytest.raises(DataError, match=r'not an ASL folder .* it holds: notes.txt, sub/'):
        open_dataset(tmp_path)


def test_a_file_that_is_no_dataset_is_an_error(tmp_path: Path) -> None:
    (tmp_path / 'x.csv').write_text('1,2\n')
    with pytest.raises(DataError, match=r'x.csv: not a dataset'):
        open_dataset(tmp_path / 'x.csv')


def test_a_negative_pair_tolerance_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(DataError, match='pair_tolerance_ns must be >= 0'):
        open_dataset(tmp_path, pair_tolerance_ns=-1)


def test_a_ros2_bag_folder_without_metadata_is_an_error(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'bag', small_stream())
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(DataError, match=r'bag: ROS 2 bag folder without metadata.yaml'):
        open_dataset(bag)


def storage_file(bag: Path) -> Path:
    return bag if bag.is_file() else next(f for f in bag.iterdir() if f.suffix != '.yaml')


@pytest.mark.parametrize('kind', ['sqlite3', 'mcap', 'ros1'])
@pytest.mark.parametrize('fraction', [0.3, 0.95])
def test_a_truncated_bag_is_one_error_naming_it(
    tmp_path: Path, kind: str, fraction: float
) -> None:
    name = 'b.bag' if kind == 'ros1' else 'b'
    bag = write_bag(
        tmp_path / name,
        small_stream(),
        storage='mcap' if kind == 'mcap' else 'sqlite3',
        ros1=kind == 'ros1',
    )
    data_file = storage_file(bag)
    data = data_file.read_bytes()
    data_file.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(DataError, match=r'corrupt or truncated') as info:
        list(open_dataset(bag).stream())
    assert str(bag) in str(info.value)
    assert '\n' not in str(info.value)


@pytest.mark.parametrize('kind', ['sqlite3', 'mcap', 'ros1'])
def test_a_bag_with_a_corrupt_header_is_one_error(tmp_path: Path, kind: str) -> None:
    name = 'b.bag' if kind == 'ros1' else 'b'
    bag = write_bag(
        tmp_path / name,
        small_stream(),
        storage='mcap' if kind == 'mcap' else 'sqlite3',
        ros1=kind == 'ros1',
    )
    data_file = storage_file(bag)
    data = bytearray(data_file.read_bytes())
    data[:64] = b'\xa5' * 64
    data_file.write_bytes(bytes(data))
    with pytest.raises(DataError, match=r'b(\.bag)?: cannot open bag, it is corrupt or truncated'):
        open_dataset(bag)


def test_messages_a_corrupt_mcap_bag_loses_are_counted_not_dropped_silently(
    tmp_path: Path,
) -> None:
    bag = write_bag(tmp_path / 'b', small_stream(200), storage='mcap')
    data_file = storage_file(bag)
    data = bytearray(data_file.read_bytes())
    start = len(data) // 3
    for i in range(start, start + 2000):
        data[i] ^= 0x5A
    data_file.write_bytes(bytes(data))
    ds = open_dataset(bag)
    n = len(list(ds.stream()))
    assert n < 220
    assert ds.defects.counts.get('lost_messages', 0) >= 1
    assert 'only' in ds.defects.examples['lost_messages'][0]


def test_a_bag_without_the_expected_topics_lists_the_topics_it_has(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'b', small_stream(), imu_topic='/imu', left_topic='/left')
    with pytest.raises(DataError, match=r'b: topic\(s\) /imu0, /cam0/image_raw not found') as e:
        open_dataset(bag)
    assert '/imu (sensor_msgs/msg/Imu)' in str(e.value)
    assert '/left (sensor_msgs/msg/Image)' in str(e.value)
    assert '/cam1/image_raw (sensor_msgs/msg/Image)' in str(e.value)


def test_a_topic_with_the_wrong_type_is_an_error(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'b', small_stream())
    with pytest.raises(DataError, match=r'topic /cam0/image_raw has type sensor_msgs/msg/Image'):
        open_dataset(bag, imu_topic='/cam0/image_raw', left_topic='/cam1/image_raw',
                     right_topic='/imu0')  # fmt: skip
    with pytest.raises(DataError, match='topics must differ'):
        open_dataset(bag, imu_topic='/imu0', left_topic='/imu0')


def test_asl_rows_that_are_malformed_are_skipped_and_counted(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = write_asl(tmp_path / 'asl', small_stream())
    imu_csv = root / 'mav0' / 'imu0' / 'data.csv'
    lines = imu_csv.read_text().splitlines()
    lines[3] = lines[3].rsplit(',', 1)[0]  # 6 columns
    lines[4] = lines[4].replace(',', ',x', 1)  # not a number
    lines[5] = 'abc,' + lines[5].split(',', 1)[1]  # bad stamp
    lines[6] = lines[6].split(',')[0] + ',nan,0,0,0,0,9.8'  # non-finite value
    lines[8] = lines[7]  # duplicate stamp
    lines[10], lines[11] = lines[11], lines[10]  # out of order: line 11 then 10 -> 10 skipped
    imu_csv.write_text('\n'.join(lines) + '\n')
    cam_csv = root / 'mav0' / 'cam0' / 'data.csv'
    cam_csv.write_text(cam_csv.read_text() + 'garbage\n2000000000,\n')
    with caplog.at_level(logging.WARNING):
        ds = open_dataset(root)
        list(ds.stream())
    assert ds.defects.counts == {
        'malformed_row': 5,
        'non_finite_imu': 1,
        'duplicate_stamp': 1,
        'out_of_order_stamp': 1,
    }
    assert ds.counts.imu == 40 - 6  # 3 malformed, 1 non-finite, 1 duplicate, 1 out of order
    assert ds.counts.stereo == 4
    assert f'{imu_csv}:4: malformed row skipped' in caplog.text
    assert '8 defects' in caplog.text


def test_asl_frames_out_of_tolerance_are_unpaired_and_counted(tmp_path: Path) -> None:
    root = write_asl(tmp_path / 'asl', small_stream())
    cam_csv = root / 'mav0' / 'cam1' / 'data.csv'
    lines = cam_csv.read_text().splitlines()
    stamp, name = lines[2].split(',')
    lines[2] = f'{int(stamp) + 6_000_000},{name}'  # 6 ms > the 5 ms default tolerance
    cam_csv.write_text('\n'.join(lines) + '\n')
    ds = open_dataset(root)
    assert ds.counts.stereo == 3
    assert ds.defects.counts == {'unpaired_frame': 2}
    assert open_dataset(root, pair_tolerance_ns=7_000_000).counts.stereo == 4


def test_an_unreadable_asl_image_is_skipped_and_counted_while_streaming(tmp_path: Path) -> None:
    root = write_asl(tmp_path / 'asl', small_stream())
    images = sorted((root / 'mav0' / 'cam0' / 'data').iterdir())
    images[1].write_bytes(b'not a png')
    ds = open_dataset(root)
    frames = [x for x in ds.stream() if isinstance(x, StereoFrame)]
    assert len(frames) == 3
    assert ds.defects.counts == {'unreadable_image': 1}


def test_asl_images_of_different_sizes_are_skipped_and_counted(tmp_path: Path) -> None:
    root = write_asl(tmp_path / 'asl', small_stream())
    image = sorted((root / 'mav0' / 'cam1' / 'data').iterdir())[0]
    cv2.imwrite(str(image), np.zeros((10, 10), dtype=np.uint8))
    ds = open_dataset(root)
    assert sum(isinstance(x, StereoFrame) for x in ds.stream()) == 3
    assert ds.defects.counts == {'image_size_mismatch': 1}


def test_colour_and_16_bit_asl_images_are_read_as_mono8(tmp_path: Path) -> None:
    root = write_asl(tmp_path / 'asl', small_stream())
    left, right = (sorted((root / 'mav0' / c / 'data').iterdir())[0] for c in ('cam0', 'cam1'))
    bgr = np.zeros((24, 32, 3), dtype=np.uint8)
    bgr[..., 2] = 255  # pure red
    cv2.imwrite(str(left), bgr)
    cv2.imwrite(str(right), np.full((24, 32), 0x1234, dtype=np.uint16))
    frame = next(x for x in open_dataset(root).stream() if isinstance(x, StereoFrame))
    assert frame.left.dtype == np.uint8
    assert int(frame.left[0, 0]) == 76  # ITU-R BT.601 weight of red: 0.299 * 255
    assert int(frame.right[0, 0]) == 0x12


@pytest.mark.parametrize(
    ('remove', 'match'),
    [
        ('imu0/data.csv', r'imu0/data.csv: file not found'),
        ('cam1/data.csv', r'cam1/data.csv: file not found'),
        ('cam0/sensor.yaml', r'cam0/sensor.yaml: file not found'),
    ],
)
def test_an_asl_folder_missing_a_required_file_is_an_error(
    tmp_path: Path, remove: str, match: str
) -> None:
    root = write_asl(tmp_path / 'asl', small_stream())
    (root / 'mav0' / remove).unlink()
    with pytest.raises(DataError, match=match):
        open_dataset(root)


def test_an_asl_folder_without_any_valid_row_or_pair_is_an_error(tmp_path: Path) -> None:
    root = write_asl(tmp_path / 'asl', small_stream())
    imu_csv = root / 'mav0' / 'imu0' / 'data.csv'
    saved = imu_csv.read_text()
    imu_csv.write_text('#header\n1,2,3\n')
    with pytest.raises(DataError, match=r'imu0/data.csv: no valid IMU rows'):
        open_dataset(root)
    imu_csv.write_text(saved)
    cam_csv = root / 'mav0' / 'cam1' / 'data.csv'
    cam_csv.write_text('#header\n')
    with pytest.raises(DataError, match=r'cam1/data.csv: no valid image rows'):
        open_dataset(root)
    shutil.rmtree(root / 'mav0' / 'cam1' / 'data')
    cam_csv.write_text('#header\n5,5.png\n')
    with pytest.raises(DataError, match=r'mav0: no stereo pairs'):
        open_dataset(root)


def test_the_asl_writer_refuses_to_overwrite_and_checks_stamp_order(tmp_path: Path) -> None:
    write_asl(tmp_path / 'asl', small_stream())
    with pytest.raises(DataError, match='mav0: already exists'):
        write_asl(tmp_path / 'asl', small_stream())
    with AslWriter(tmp_path / 'asl', default_calibration(), overwrite=True) as w:
        w.write_imu(ImuSample(5, np.zeros(3), np.zeros(3)))
        with pytest.raises(DataError, match='imu0: stamp 5 not after 5'):
            w.write_imu(ImuSample(5, np.zeros(3), np.zeros(3)))
        img = np.zeros((4, 4), dtype=np.uint8)
        w.write_stereo(StereoFrame(9, img, img))
        with pytest.raises(DataError, match='cam0: stamp 8 not after 9'):
            w.write_stereo(StereoFrame(8, img, img))
    with pytest.raises(DataError, match='AslWriter is not open'):
        w.write_imu(ImuSample(10, np.zeros(3), np.zeros(3)))


def test_the_bag_writer_refuses_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="unknown bag storage 'zip'"):
        BagWriter(tmp_path / 'b', storage='zip')
    with pytest.raises(DataError, match=r'must end in \.bag'):
        BagWriter(tmp_path / 'b', ros1=True)
    write_bag(tmp_path / 'b', small_stream())
    with pytest.raises(DataError, match='already exists'):
        write_bag(tmp_path / 'b', small_stream())
    w = BagWriter(tmp_path / 'c')
    with pytest.raises(DataError, match='BagWriter is not open'):
        w.write_imu(ImuSample(1, np.zeros(3), np.zeros(3)))
    rgb = np.zeros((4, 4, 3), dtype=np.uint8)
    with BagWriter(tmp_path / 'd') as w, pytest.raises(DataError, match='must be 2-D mono8'):
        w.write_stereo(StereoFrame(1, rgb, rgb))


def test_bag_stamp_defects_unpaired_frames_and_bad_images_are_counted(tmp_path: Path) -> None:
    ms = 1_000_000
    msgs: list[tuple[str, int, Any]] = [
        ('/imu0', T0, imu_msg(T0)),
        ('/imu0', T0 + 5 * ms, imu_msg(T0 + 5 * ms)),
        ('/imu0', T0 + 6 * ms, imu_msg(T0 + 5 * ms)),  # duplicate stamp
        ('/imu0', T0 + 7 * ms, imu_msg(T0 + 4 * ms)),  # out of order
        ('/imu0', T0 + 8 * ms, imu_msg(T0 + 8 * ms, (float('nan'), 0.0, 0.0))),  # non-finite
        ('/cam0/image_raw', T0 + 10 * ms, mono(T0 + 10 * ms)),
        ('/cam1/image_raw', T0 + 10 * ms, mono(T0 + 11 * ms)),  # paired within 5 ms
        ('/cam0/image_raw', T0 + 60 * ms, mono(T0 + 60 * ms)),  # unpaired (no cam1)
        ('/cam0/image_raw', T0 + 110 * ms, mono(T0 + 110 * ms)),
        (
            '/cam1/image_raw',
            T0 + 110 * ms,
            image_msg(T0 + 110 * ms, np.zeros((4, 6), np.uint8), 'yuv422', 6),
        ),
        ('/imu0', T0 + 500 * ms, imu_msg(T0 + 500 * ms)),
        ('/imu0', T0 + 800 * ms, imu_msg(T0 + 800 * ms)),
        # a pair stamped 600 ms before it arrives: later than the reorder window allows
        ('/cam0/image_raw', T0 + 810 * ms, mono(T0 + 200 * ms)),
        ('/cam1/image_raw', T0 + 810 * ms, mono(T0 + 200 * ms)),
        ('/imu0', T0 + 950 * ms, imu_msg(T0 + 950 * ms)),
    ]
    bag = raw_bag(tmp_path / 'b', msgs)
    ds = open_dataset(bag, calibration=default_calibration())
    items = list(ds.stream())
    assert [x.stamp_ns - T0 for x in items] == [0, 5 * ms, 10 * ms, 500 * ms, 800 * ms, 950 * ms]
    assert isinstance(items[2], StereoFrame)
    assert ds.defects.counts == {
        'duplicate_stamp': 1,
        'out_of_order_stamp': 1,
        'non_finite_imu': 1,
        'unpaired_frame': 2,
        'bad_image': 1,
        'late_message': 1,
    }
    assert "unsupported image encoding 'yuv422'" in ds.defects.examples['bad_image'][0]


def test_bag_items_are_yielded_in_stamp_order_when_received_out_of_order(tmp_path: Path) -> None:
    ms = 1_000_000
    msgs: list[tuple[str, int, Any]] = []
    for k in range(20):
        msgs.append(('/imu0', T0 + k * 5 * ms, imu_msg(T0 + k * 5 * ms)))
    for k in range(0, 20, 10):  # images received 20 ms after their stamps
        for topic in ('/cam0/image_raw', '/cam1/image_raw'):
            msgs.append((topic, T0 + k * 5 * ms + 20 * ms, mono(T0 + k * 5 * ms)))
    bag = raw_bag(tmp_path / 'b', msgs, storage='mcap')
    ds = open_dataset(bag, calibration=default_calibration())
    items = list(ds.stream())
    stamps = [x.stamp_ns for x in items]
    assert stamps == sorted(stamps)
    assert len(items) == 22
    assert isinstance(items[1], StereoFrame)  # right after the IMU sample at the same stamp
    assert not ds.defects


def test_image_messages_of_every_supported_encoding_convert_to_mono8() -> None:
    rng = np.random.default_rng(0)
    gray = rng.integers(0, 256, (5, 7), dtype=np.uint8)
    padded = np.zeros((5, 8), dtype=np.uint8)
    padded[:, :7] = gray
    np.testing.assert_array_equal(image_msg_to_mono8(image_msg(0, padded, 'mono8', 8, width=7)),
                                  gray)  # fmt: skip
    g16 = gray.astype(np.uint16) << 8 | 0x7F
    np.testing.assert_array_equal(image_msg_to_mono8(image_msg(0, g16, 'mono16', 14)), gray)
    big = g16.astype('>u2')
    msg = image_msg(0, big, 'mono16', 14, is_bigendian=1)
    np.testing.assert_array_equal(image_msg_to_mono8(msg), gray)
    rgb = np.stack([gray, gray, gray], axis=2)
    for enc in ('rgb8', 'bgr8'):
        np.testing.assert_array_equal(image_msg_to_mono8(image_msg(0, rgb, enc, 21)), gray)
    red = np.zeros((5, 7, 3), dtype=np.uint8)
    red[..., 0] = 255
    assert int(image_msg_to_mono8(image_msg(0, red, 'rgb8', 21))[0, 0]) == 76
    assert int(image_msg_to_mono8(image_msg(0, red, 'bgr8', 21))[0, 0]) == 29


def test_image_messages_with_too_little_data_are_rejected() -> None:
    msg = image_msg(0, np.zeros((5, 7), dtype=np.uint8), 'mono8', 7, width=9)
    with pytest.raises(ValueError, match='does not fit 5x9 mono8 with step 7'):
        image_msg_to_mono8(msg)
