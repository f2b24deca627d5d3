"""sensor_msgs/CompressedImage (PNG, JPEG) in the offline bag reader, decoded with OpenCV."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest

from adf_vio.io import open_dataset
from adf_vio.io.bag import BagWriter
from adf_vio.io.compressed import decode_compressed, encode_compressed
from adf_vio.io.types import StereoFrame


def compress_bag(src: Path, dst: Path, codec: str, corrupt_every: int = 0) -> Path:
    """Copy a ROS 2 bag, its images as CompressedImage on ``<topic>/compressed``.

    Written with rosbags, as ``image_transport`` would publish them (format
    ``mono8; <codec> compressed mono8``); the calibration file is copied along.
    ``corrupt_every`` > 0 truncates every n-th compressed payload to 10 bytes.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    compressed_type = ts.types['sensor_msgs/msg/CompressedImage']
    n = 0
    with AnyReader([src], default_typestore=ts) as reader, Writer(dst, version=9) as writer:
        conns = {}
        for c in reader.connections:
            if c.msgtype == 'sensor_msgs/msg/Image':
                conns[c.id] = writer.add_connection(
                    c.topic + '/compressed', 'sensor_msgs/msg/CompressedImage', typestore=ts
                )
            else:
                conns[c.id] = writer.add_connection(c.topic, c.msgtype, typestore=ts)
        for c, t, raw in reader.messages():
            if c.msgtype != 'sensor_msgs/msg/Image':
                writer.write(conns[c.id], t, raw)
                continue
            m = reader.deserialize(raw, c.msgtype)
            img = np.asarray(m.data, dtype=np.uint8).reshape(m.height, m.width)
            data = encode_compressed(img, codec)
            n += 1
            if corrupt_every and n % corrupt_every == 0:
                data = data[:10]
            msg = compressed_type(
                header=m.header,
                format=f'mono8; {codec} compressed mono8',
                data=np.frombuffer(data, dtype=np.uint8),
            )
            writer.write(conns[c.id], t, bytes(ts.serialize_cdr(msg, msg.__msgtype__)))
    calib = src / 'calibration.yaml'
    if calib.exists():
        (dst / 'calibration.yaml').write_text(calib.read_text())
    return dst


def _texture(seed: int, shape: tuple[int, int] = (48, 64)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (shape[0] // 4, shape[1] // 4), dtype=np.uint8)
    return np.kron(small, np.ones((4, 4), np.uint8))


def test_png_decodes_exactly_and_jpeg_closely() -> None:
    img = _texture(0)
    assert np.array_equal(decode_compressed(encode_compressed(img, 'png'), 'png'), img)
    jpeg = decode_compressed(encode_compressed(img, 'jpeg'), 'mono8; jpeg compressed mono8')
    assert jpeg.shape == img.shape
    assert 0 < np.abs(jpeg.astype(int) - img).mean() < 8
    # 16-bit PNG keeps its high byte; a colour PNG (BGR) becomes grey as a bgr8 Image would.
    wide = img.astype(np.uint16) * 257
    ok, buf = cv2.imencode('.png', wide)
    assert ok
    assert np.array_equal(decode_compressed(buf.tobytes(), 'mono16; png compressed mono16'), img)
    colour = np.dstack([img, np.roll(img, 3), 255 - img])
    ok, buf = cv2.imencode('.png', colour)
    grey = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
    assert np.array_equal(decode_compressed(buf.tobytes(), 'bgr8; png compressed bgr8'), grey)


def test_bad_compressed_data_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match='cannot decode 10 bytes'):
        decode_compressed(encode_compressed(_texture(1), 'png')[:10], 'png')
    with pytest.raises(ValueError, match='compressedDepth'):
        decode_compressed(b'xyz', '16UC1; compressedDepth')
    with pytest.raises(ValueError, match='expected png or jpeg'):
        decode_compressed(b'xyz', 'theora')
    with pytest.raises(ValueError, match='empty'):
        decode_compressed(b'', 'png')


@pytest.fixture(scope='module')
def raw_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 0.5 s stereo-inertial ROS 2 bag: 10 textured mono8 frames, IMU at 200 Hz."""
    from adf_vio.io.calibration import default_calibration
    from adf_vio.io.types import ImuSample

    bag = tmp_path_factory.mktemp('raw') / 'raw_bag'
    t0 = 1_000_000_000
    with BagWriter(bag, calibration=default_calibration()) as w:
        for k in range(100):
            stamp = t0 + k * 5_000_000
            w.write_imu(ImuSample(stamp, np.zeros(3), np.array([0.0, 0.0, 9.81])))
            if k % 10 == 0:
                w.write_stereo(StereoFrame(stamp, _texture(k), _texture(k + 1)))
    return bag


def _frames(path: Path) -> list[StereoFrame]:
    return [x for x in open_dataset(path).stream() if isinstance(x, StereoFrame)]


def test_a_bag_with_only_compressed_images_reads_through_the_default_topics(
    raw_bag: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    raw = _frames(raw_bag)
    png_bag = compress_bag(raw_bag, tmp_path / 'png_bag', 'png')
    with caplog.at_level(logging.INFO, logger='adf_vio.io.bag'):
        ds = open_dataset(png_bag)
    assert ds.topics['left'] == '/cam0/image_raw/compressed'
    assert 'no /cam0/image_raw; reading /cam0/image_raw/compressed' in caplog.text
    assert 'no /cam1/image_raw; reading /cam1/image_raw/compressed' in caplog.text
    png = [x for x in ds.stream() if isinstance(x, StereoFrame)]
    assert len(png) == len(raw) == 10
    assert ds.defects.total == 0
    for a, b in zip(raw, png, strict=True):
        assert a.stamp_ns == b.stamp_ns
        assert np.array_equal(a.left, b.left)
        assert np.array_equal(a.right, b.right)
    jpeg = _frames(compress_bag(raw_bag, tmp_path / 'jpeg_bag', 'jpeg'))
    diffs = [np.abs(a.left.astype(int) - b.left).mean() for a, b in zip(raw, jpeg, strict=True)]
    assert 0 < max(diffs) < 3


def test_undecodable_compressed_images_are_skipped_and_counted(
    raw_bag: Path, tmp_path: Path
) -> None:
    ds = open_dataset(compress_bag(raw_bag, tmp_path / 'bad_bag', 'png', corrupt_every=4))
    frames = [x for x in ds.stream() if isinstance(x, StereoFrame)]
    assert ds.defects.counts['bad_image'] == 5  # 20 images, every 4th truncated
    assert 0 < len(frames) < 10
    assert 'cannot decode 10 bytes of compressed image' in ds.defects.examples['bad_image'][0]
    assert '/cam' in ds.defects.examples['bad_image'][0]
