"""Message conversions: images in every accepted encoding, IMU, odometry, stamps (no DDS)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip('rclpy')

from sensor_msgs.msg import Image

from adf_vio.io.types import ImuSample
from adf_vio.ros import convert

RNG = np.random.default_rng(7)


def _image(encoding: str, arr: np.ndarray, step_pad: int = 0, bigendian: int = 0) -> Image:
    msg = Image()
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = bigendian
    rows = arr.reshape(arr.shape[0], -1).view(np.uint8)
    if step_pad:
        rows = np.hstack([rows, np.zeros((rows.shape[0], step_pad), np.uint8)])
    msg.step = int(rows.shape[1])
    msg.data = rows.tobytes()
    return msg


def test_mono8_round_trips_through_an_image_message() -> None:
    img = RNG.integers(0, 256, (48, 64), dtype=np.uint8)
    msg = convert.mono8_to_image(img, 1_234_567_890_123, 'cam0')
    assert msg.header.frame_id == 'cam0'
    assert convert.stamp_to_ns(msg.header.stamp) == 1_234_567_890_123
    np.testing.assert_array_equal(convert.image_to_mono8(msg), img)


def test_padded_rows_are_cropped_to_the_width() -> None:
    img = RNG.integers(0, 256, (10, 13), dtype=np.uint8)
    np.testing.assert_array_equal(convert.image_to_mono8(_image('mono8', img, step_pad=3)), img)


def test_mono16_keeps_the_high_byte_in_both_endiannesses() -> None:
    img16 = RNG.integers(0, 65536, (8, 9), dtype=np.uint16)
    little = _image('mono16', img16.astype('<u2'))
    big = _image('mono16', img16.astype('>u2'), bigendian=1)
    expected = (img16 >> 8).astype(np.uint8)
    np.testing.assert_array_equal(convert.image_to_mono8(little), expected)
    np.testing.assert_array_equal(convert.image_to_mono8(big), expected)


def test_rgb8_and_bgr8_become_the_same_grey() -> None:
    rgb = RNG.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    grey_rgb = convert.image_to_mono8(_image('rgb8', rgb))
    grey_bgr = convert.image_to_mono8(_image('bgr8', rgb[:, :, ::-1].copy()))
    np.testing.assert_array_equal(grey_rgb, grey_bgr)
    expected = 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]
    assert np.max(np.abs(grey_rgb - expected)) <= 1.0


def test_an_unsupported_encoding_is_rejected_with_the_supported_list() -> None:
    msg = _image('mono8', np.zeros((4, 4), np.uint8))
    msg.encoding = 'yuv422'
    with pytest.raises(convert.EncodingError, match=r"'yuv422'.*mono8, mono16, rgb8, bgr8"):
        convert.image_to_mono8(msg)


def test_data_shorter_than_the_size_is_rejected() -> None:
    msg = _image('mono8', np.zeros((4, 4), np.uint8))
    msg.height = 40
    with pytest.raises(convert.EncodingError, match='does not fit its 16 data bytes'):
        convert.image_to_mono8(msg)


def test_imu_round_trips_and_non_finite_values_are_refused() -> None:
    sample = ImuSample(5_000_000_123, np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.1, 9.81]))
    back = convert.imu_to_sample(convert.sample_to_imu(sample))
    assert back.stamp_ns == sample.stamp_ns
    np.testing.assert_array_equal(back.gyro, sample.gyro)
    np.testing.assert_array_equal(back.accel, sample.accel)
    bad = convert.sample_to_imu(sample)
    bad.linear_acceleration.y = float('nan')
    with pytest.raises(convert.NonFiniteError, match='non-finite'):
        convert.imu_to_sample(bad)


def test_odometry_has_the_twist_in_the_child_frame_and_symmetric_covariances() -> None:
    yaw = np.pi / 2  # body x axis points along world y
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    A = RNG.normal(size=(6, 6))
    cov = A @ A.T
    vcov = np.diag([1.0, 2.0, 3.0])
    msg = convert.odometry_message(
        7,
        np.array([1.0, 2.0, 3.0]),
        q,
        velocity_world=np.array([0.0, 1.0, 0.0]),
        pose_covariance=cov,
        frame_id='odom',
        child_frame_id='base_link',
        velocity_covariance_world=vcov,
        angular_velocity_body=np.array([0.0, 0.0, 0.5]),
        angular_velocity_covariance=np.eye(3) * 1e-4,
    )
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    lin = msg.twist.twist.linear
    np.testing.assert_allclose([lin.x, lin.y, lin.z], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.reshape(msg.pose.covariance, (6, 6)), cov, atol=1e-12)
    tw = np.reshape(msg.twist.covariance, (6, 6))
    np.testing.assert_allclose(np.diag(tw)[:3], [2.0, 1.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(np.diag(tw)[3:], [1e-4] * 3)
    o = msg.pose.pose.orientation
    np.testing.assert_allclose([o.w, o.x, o.y, o.z], q)
    stamp, p, q_back = convert.odometry_to_arrays(msg)
    assert stamp == 7
    np.testing.assert_allclose(p, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(q_back, q)
    assert convert.odometry_is_finite(msg)
    msg.pose.pose.position.x = float('inf')
    assert not convert.odometry_is_finite(msg)


def test_rotation_and_quaternion_conversions_are_inverse() -> None:
    for _ in range(20):
        q = RNG.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        back = convert.rotation_to_quat_wxyz(convert.quat_wxyz_to_rotation(q))
        np.testing.assert_allclose(back, q, atol=1e-12)


def test_negative_and_large_stamps_round_trip() -> None:
    for ns in (0, 1, 999_999_999, 1_700_000_000_123_456_789, -1):
        assert convert.stamp_to_ns(convert.ns_to_stamp(ns)) == ns


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    encoding=st.sampled_from(['mono8', 'mono16', 'rgb8', 'bgr8', 'rgba8', '8UC1', '', 'MONO8']),
    height=st.integers(-1, 6),
    width=st.integers(-1, 6),
    step=st.integers(-1, 40),
    data=st.binary(max_size=200),
    bigendian=st.integers(0, 1),
)
def test_fuzzed_image_messages_convert_or_raise_an_encoding_error(
    *, encoding: str, height: int, width: int, step: int, data: bytes, bigendian: int
) -> None:
    msg = Image()
    msg.encoding = encoding
    msg.height, msg.width = max(height, 0), max(width, 0)
    msg.step = max(step, 0)
    msg.is_bigendian = bigendian
    msg.data = data
    try:
        out = convert.image_to_mono8(msg)
    except convert.EncodingError:
        return
    assert out.dtype == np.uint8
    assert out.shape == (msg.height, msg.width)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(values=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=6, max_size=6))
def test_fuzzed_imu_messages_convert_to_finite_samples_or_raise(values: list[float]) -> None:
    sample = ImuSample(1, np.zeros(3), np.zeros(3))
    msg = convert.sample_to_imu(sample)
    g, a = msg.angular_velocity, msg.linear_acceleration
    g.x, g.y, g.z, a.x, a.y, a.z = values
    try:
        out = convert.imu_to_sample(msg)
    except convert.NonFiniteError:
        assert not np.all(np.isfinite(values))
        return
    assert np.all(np.isfinite(out.gyro))
    assert np.all(np.isfinite(out.accel))


@pytest.mark.parametrize('frame_id', ['odom', 'o', 'map_frame', 'abcdefgh'])
def test_hand_serialised_path_deserialises_to_the_poses(frame_id: str) -> None:
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message

    n = 50
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 50_000_000
    positions = RNG.normal(size=(n, 3))
    q = RNG.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    msg = deserialize_message(
        convert.path_cdr(123_456_789_012, frame_id, stamps, positions, q), Path
    )
    assert msg.header.frame_id == frame_id
    assert convert.stamp_to_ns(msg.header.stamp) == 123_456_789_012
    assert len(msg.poses) == n
    for i in (0, 1, n - 1):
        ps = msg.poses[i]
        assert ps.header.frame_id == frame_id
        assert convert.stamp_to_ns(ps.header.stamp) == stamps[i]
        p, o = ps.pose.position, ps.pose.orientation
        np.testing.assert_array_equal([p.x, p.y, p.z], positions[i])
        np.testing.assert_array_equal([o.w, o.x, o.y, o.z], q[i])
    empty = deserialize_message(
        convert.path_cdr(0, frame_id, stamps[:0], positions[:0], q[:0]), Path
    )
    assert len(empty.poses) == 0


@pytest.mark.parametrize(('frame_id', 'child'), [('odom', 'base_link'), ('o', 'imu0_body')])
def test_hand_serialised_odometry_deserialises_to_the_message(frame_id: str, child: str) -> None:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    A, B, W = RNG.normal(size=(6, 6)), RNG.normal(size=(3, 3)), RNG.normal(size=(3, 3))
    kw = {
        'velocity_world': RNG.normal(size=3),
        'pose_covariance': A @ A.T + 1e-3 * RNG.normal(size=(6, 6)),  # not quite symmetric
        'velocity_covariance_world': B @ B.T,
        'angular_velocity_body': RNG.normal(size=3),
        'angular_velocity_covariance': W @ W.T,
    }
    p, q = RNG.normal(size=3), RNG.normal(size=4)
    stamp = 1_700_000_000_123_456_789
    values = convert.odometry_values(p, q, **kw)
    ours = deserialize_message(convert.odometry_cdr(stamp, frame_id, child, values), Odometry)
    ref = convert.odometry_message(stamp, p, q, frame_id=frame_id, child_frame_id=child, **kw)
    # equal field by field (rclpy's own bytes differ in the padding it leaves unset)
    assert ours == ref
    assert ours.child_frame_id == child
    assert convert.stamp_to_ns(ours.header.stamp) == stamp
    pos, o = ours.pose.pose.position, ours.pose.pose.orientation
    np.testing.assert_array_equal([pos.x, pos.y, pos.z], p)
    np.testing.assert_allclose([o.w, o.x, o.y, o.z], q / np.linalg.norm(q))
    cov = np.reshape(ours.pose.covariance, (6, 6))
    C = kw['pose_covariance']
    np.testing.assert_allclose(cov, 0.5 * (C + C.T))
    ang = ours.twist.twist.angular
    np.testing.assert_array_equal([ang.x, ang.y, ang.z], kw['angular_velocity_body'])
    R = convert.quat_wxyz_to_rotation(q)
    lin = ours.twist.twist.linear
    np.testing.assert_allclose([lin.x, lin.y, lin.z], R.T @ kw['velocity_world'])
    twist_cov = np.reshape(ours.twist.covariance, (6, 6))
    np.testing.assert_allclose(twist_cov[:3, :3], R.T @ kw['velocity_covariance_world'] @ R)
    np.testing.assert_allclose(twist_cov[3:, 3:], W @ W.T)
    np.testing.assert_array_equal(twist_cov[:3, 3:], 0.0)


def test_tiny_covariance_entries_are_published_as_zero() -> None:
    cov = np.eye(6) * 1e-4
    cov[0, 1] = cov[1, 0] = -4.4e-41  # a denormal, as seen on /vio/odometry
    cov[2, 3] = cov[3, 2] = 2e-30
    vcov = np.eye(3) * 1e-40
    values = convert.odometry_values(
        np.zeros(3), np.array([1.0, 0, 0, 0]), velocity_world=np.zeros(3),
        pose_covariance=cov, velocity_covariance_world=vcov,
    )  # fmt: skip
    pose = values[7:43].reshape(6, 6)
    assert pose[0, 1] == 0.0
    assert pose[2, 3] == 2e-30  # above the threshold: kept
    assert pose[0, 0] == 1e-4
    assert np.all(values[49:52] == 0.0)
