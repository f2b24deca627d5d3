"""Conversions between ROS 2 messages and adf_vio's plain types (the one place xyzw <-> wxyz).

Images: ``mono8`` is used as is; ``mono16`` is scaled to 8 bits (``>> 8``); ``rgb8`` and
``bgr8`` are converted to grey with OpenCV's BT.601 weights. Any other encoding raises
:class:`EncodingError`. The row stride (``step``) and ``is_bigendian`` are honoured.
``sensor_msgs/CompressedImage`` (PNG, JPEG) is decoded with OpenCV
(:mod:`adf_vio.io.compressed`).
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from sensor_msgs.msg import CompressedImage, Image, Imu

from adf_vio.errors import DataError
from adf_vio.io.compressed import decode_compressed, encode_compressed
from adf_vio.io.types import ImuSample

#: Encodings the node accepts.
ENCODINGS = ('mono8', 'mono16', 'rgb8', 'bgr8')
_CHANNELS = {'mono8': 1, 'mono16': 1, 'rgb8': 3, 'bgr8': 3}
_BYTES = {'mono8': 1, 'mono16': 2, 'rgb8': 1, 'bgr8': 1}


class EncodingError(DataError):
    """An image message cannot be converted (unsupported encoding or inconsistent size)."""


class TruncatedError(EncodingError):
    """An image whose data or step does not fit its size (a truncated or corrupt message)."""


class NonFiniteError(DataError):
    """A message holds NaN or Inf values."""


def stamp_to_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    """Integer nanoseconds as a ``builtin_interfaces/Time`` (floor division for negatives)."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def image_to_mono8(msg: Image) -> NDArray[np.uint8]:
    """Convert a ``sensor_msgs/Image`` to a grey uint8 array.

    Args:
        msg: The image message (mono8, mono16, rgb8 or bgr8).

    Returns:
        The image, shape (height, width), uint8 (a copy: it does not alias ``msg.data``).

    Raises:
        EncodingError: Unsupported encoding, or ``data``/``step`` inconsistent with the size.
    """
    enc = msg.encoding.lower()
    if enc not in _CHANNELS:
        msg_ = f'unsupported image encoding {msg.encoding!r} (supported: {", ".join(ENCODINGS)})'
        raise EncodingError(msg_)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    channels, nbytes = _CHANNELS[enc], _BYTES[enc]
    row = w * channels * nbytes
    if h <= 0 or w <= 0 or step < row or len(msg.data) < step * (h - 1) + row:
        msg_ = f'image {w}x{h} {enc} with step {step} does not fit its {len(msg.data)} data bytes'
        raise TruncatedError(msg_)
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if len(buf) < step * h:  # last row may be unpadded
        buf = np.concatenate([buf, np.zeros(step * h - len(buf), np.uint8)])
    rows = buf[: step * h].reshape(h, step)[:, :row]
    if enc == 'mono8':
        return np.ascontiguousarray(rows)
    if enc == 'mono16':
        dtype = '>u2' if msg.is_bigendian else '<u2'
        wide = np.ascontiguousarray(rows).view(dtype).reshape(h, w)
        return (wide >> 8).astype(np.uint8)
    import cv2

    code = cv2.COLOR_RGB2GRAY if enc == 'rgb8' else cv2.COLOR_BGR2GRAY
    colour = np.ascontiguousarray(rows).reshape(h, w, 3)
    return np.asarray(cv2.cvtColor(colour, code), dtype=np.uint8)


def compressed_to_mono8(msg: CompressedImage) -> NDArray[np.uint8]:
    """Decode a ``sensor_msgs/CompressedImage`` (png or jpeg) to a grey uint8 array.

    Raises:
        EncodingError: Unsupported format or undecodable data.
    """
    try:
        return decode_compressed(msg.data, str(msg.format))
    except ValueError as exc:
        raise EncodingError(str(exc)) from None


def mono8_to_compressed(
    img: NDArray[np.uint8], stamp_ns: int, frame_id: str = '', codec: str = 'png'
) -> CompressedImage:
    """A mono8 image as a ``sensor_msgs/CompressedImage`` (``png`` or ``jpeg``, quality 95)."""
    msg = CompressedImage()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.format = f'mono8; {codec} compressed mono8'
    msg.data = encode_compressed(img, codec)
    return msg


def mono8_to_image(
    img: NDArray[np.uint8], stamp_ns: int, frame_id: str = '', encoding: str = 'mono8'
) -> Image:
    """A grey (H, W) or colour (H, W, 3) uint8 array as a ``sensor_msgs/Image``.

    Args:
        img: The image, uint8, shape (H, W) for mono8 or (H, W, 3) for rgb8/bgr8.
        stamp_ns: Header stamp [ns].
        frame_id: Header frame id.
        encoding: mono8, rgb8 or bgr8.

    Returns:
        The message (``data`` assigned from bytes: fast).
    """
    msg = Image()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(img.shape[1]) * (int(img.shape[2]) if img.ndim == 3 else 1)
    msg.data = np.ascontiguousarray(img, dtype=np.uint8).tobytes()
    return msg


def imu_to_sample(msg: Imu) -> ImuSample:
    """Convert a ``sensor_msgs/Imu`` to an :class:`ImuSample` (gyro rad/s, accel m/s^2).

    Raises:
        NonFiniteError: A NaN or Inf in the angular rate or the acceleration.
    """
    g, a = msg.angular_velocity, msg.linear_acceleration
    gyro = np.array([g.x, g.y, g.z], dtype=np.float64)
    accel = np.array([a.x, a.y, a.z], dtype=np.float64)
    if not (np.all(np.isfinite(gyro)) and np.all(np.isfinite(accel))):
        msg_ = 'IMU message with non-finite angular velocity or acceleration'
        raise NonFiniteError(msg_)
    return ImuSample(stamp_ns=stamp_to_ns(msg.header.stamp), gyro=gyro, accel=accel)


def sample_to_imu(sample: ImuSample, frame_id: str = 'imu0') -> Imu:
    """An :class:`ImuSample` as a ``sensor_msgs/Imu`` (orientation unknown: cov[0] = -1)."""
    msg = Imu()
    msg.header.stamp = ns_to_stamp(sample.stamp_ns)
    msg.header.frame_id = frame_id
    msg.orientation_covariance[0] = -1.0
    g, a = sample.gyro, sample.accel
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in g)
    a_ = msg.linear_acceleration
    a_.x, a_.y, a_.z = (float(v) for v in a)
    return msg


def quat_wxyz_to_rotation(q_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 3x3 rotation matrix of a unit quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64) / np.linalg.norm(q_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_to_quat_wxyz(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """A unit quaternion (w, x, y, z, w >= 0) from a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=np.float64)
    tr = float(np.trace(m))
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    out = np.array(q)
    out /= np.linalg.norm(out)
    return out if out[0] >= 0 else -out


#: Covariance entries smaller than this in magnitude are published as 0.
COVARIANCE_FLUSH = 1e-30


def odometry_values(
    position: NDArray[np.float64],
    orientation_wxyz: NDArray[np.float64],
    *,
    velocity_world: NDArray[np.float64] | None,
    pose_covariance: NDArray[np.float64] | None,
    velocity_covariance_world: NDArray[np.float64] | None = None,
    angular_velocity_body: NDArray[np.float64] | None = None,
    angular_velocity_covariance: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The 85 numbers of a ``nav_msgs/Odometry`` after its header, in message order.

    Position (3), orientation x y z w (4, normalised), pose covariance (36, symmetrised), linear
    and angular twist (3 + 3, in the body frame: v_B = R_BtoW^T v_W), twist covariance (36: the
    velocity block R^T P_vv R, the angular-rate block as given); what is None stays zero.
    Covariance entries below :data:`COVARIANCE_FLUSH` in magnitude are 0.
    Arguments as :func:`odometry_message`.
    """
    out = np.zeros(85)
    q = np.asarray(orientation_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q)
    out[:3] = position
    out[3:6], out[6] = q[1:], q[0]
    if pose_covariance is not None:
        c = np.asarray(pose_covariance, dtype=np.float64)
        if c.shape != (6, 6):
            msg = f'expected a 6x6 covariance, got shape {c.shape}'
            raise ValueError(msg)
        out[7:43] = (0.5 * (c + c.T)).reshape(-1)
    twist_cov = out[49:85].reshape(6, 6)
    if velocity_world is not None:
        R = quat_wxyz_to_rotation(q)
        out[43:46] = R.T @ np.asarray(velocity_world, dtype=np.float64)
        if velocity_covariance_world is not None:
            twist_cov[:3, :3] = R.T @ np.asarray(velocity_covariance_world) @ R
    if angular_velocity_body is not None:
        out[46:49] = angular_velocity_body
        if angular_velocity_covariance is not None:
            twist_cov[3:, 3:] = np.asarray(angular_velocity_covariance)
    twist_cov[:] = 0.5 * (twist_cov + twist_cov.T)
    for block in (out[7:43], out[49:85]):  # denormals such as -4.4e-41 read as noise
        block[np.abs(block) < COVARIANCE_FLUSH] = 0.0
    return out


def odometry_message(
    stamp_ns: int,
    position: NDArray[np.float64],
    orientation_wxyz: NDArray[np.float64],
    *,
    velocity_world: NDArray[np.float64] | None,
    pose_covariance: NDArray[np.float64] | None,
    frame_id: str,
    child_frame_id: str,
    velocity_covariance_world: NDArray[np.float64] | None = None,
    angular_velocity_body: NDArray[np.float64] | None = None,
    angular_velocity_covariance: NDArray[np.float64] | None = None,
) -> Odometry:
    """Build a ``nav_msgs/Odometry`` from a filter output.

    The pose (p_BinW, q_BtoW) is in ``frame_id``; the twist is in ``child_frame_id`` as ROS
    requires: v_B = R_BtoW^T v_W, and its 3x3 covariance R^T P_vv R.

    Args:
        stamp_ns: Stamp [ns].
        position: p_BinW, shape (3,) [m].
        orientation_wxyz: q_BtoW, shape (4,), w x y z.
        velocity_world: v_BinW, shape (3,) [m/s], or None (twist left zero).
        pose_covariance: shape (6, 6), order (x, y, z, rot x, rot y, rot z) [m^2, rad^2].
        frame_id: Parent (odometry) frame.
        child_frame_id: Body frame.
        velocity_covariance_world: Covariance of v_BinW, shape (3, 3) [m^2/s^2], or None.
        angular_velocity_body: Body angular rate, shape (3,) [rad/s], or None.
        angular_velocity_covariance: shape (3, 3) [rad^2/s^2], or None.

    Returns:
        The message.
    """
    values = odometry_values(
        position,
        orientation_wxyz,
        velocity_world=velocity_world,
        pose_covariance=pose_covariance,
        velocity_covariance_world=velocity_covariance_world,
        angular_velocity_body=angular_velocity_body,
        angular_velocity_covariance=angular_velocity_covariance,
    )
    return odometry_from_values(stamp_ns, frame_id, child_frame_id, values)


def odometry_from_values(
    stamp_ns: int, frame_id: str, child_frame_id: str, values: NDArray[np.float64]
) -> Odometry:
    """The ``nav_msgs/Odometry`` of :func:`odometry_values`' 85 numbers."""
    v = np.asarray(values, dtype=np.float64).reshape(85)
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(x) for x in v[:7])
    msg.pose.covariance = v[7:43].copy()  # the message keeps the array it is given
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = (float(x) for x in v[43:49])
    msg.twist.covariance = v[49:85].copy()
    return msg


def odometry_cdr(
    stamp_ns: int, frame_id: str, child_frame_id: str, values: NDArray[np.float64]
) -> bytes:
    """A ``nav_msgs/Odometry`` serialised to CDR (little endian) directly, for ``publish(bytes)``.

    ``values`` are :func:`odometry_values`' 85 numbers; rclpy reads it back as
    :func:`odometry_from_values` (a test checks it), at a fraction of the cost of building and
    serialising the message.
    """
    buf = bytearray(b'\x00\x01\x00\x00')
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    buf += struct.pack('<iI', sec, nsec)
    _cdr_string(buf, frame_id)
    _cdr_string(buf, child_frame_id)
    _align(buf, 8)
    buf += np.asarray(values, dtype='<f8').reshape(85).tobytes()
    return bytes(buf)


def odometry_to_arrays(msg: Odometry) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    """Stamp [ns], position (3,) [m] and orientation (4,) w x y z of an Odometry message."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    return (
        stamp_to_ns(msg.header.stamp),
        np.array([p.x, p.y, p.z]),
        np.array([o.w, o.x, o.y, o.z]),
    )


def pose_stamped(odom: Odometry) -> PoseStamped:
    """The pose of an Odometry message as a ``geometry_msgs/PoseStamped`` (for Path)."""
    ps = PoseStamped()
    ps.header = odom.header
    ps.pose = odom.pose.pose
    return ps


def transform_stamped(
    stamp_ns: int,
    parent: str,
    child: str,
    translation: NDArray[np.float64],
    rotation_wxyz: NDArray[np.float64],
) -> TransformStamped:
    """A ``geometry_msgs/TransformStamped`` parent -> child (the child's pose in the parent)."""
    tf = TransformStamped()
    tf.header.stamp = ns_to_stamp(stamp_ns)
    tf.header.frame_id = parent
    tf.child_frame_id = child
    t = tf.transform.translation
    t.x, t.y, t.z = (float(v) for v in translation)
    q = np.asarray(rotation_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q)
    r = tf.transform.rotation
    r.w, r.x, r.y, r.z = (float(v) for v in q)
    return tf


def odometry_is_finite(msg: Odometry) -> bool:
    """Whether every number in an Odometry message is finite."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    values = [p.x, p.y, p.z, o.w, o.x, o.y, o.z, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]
    return bool(
        np.all(np.isfinite(values))
        and np.all(np.isfinite(np.asarray(msg.pose.covariance)))
        and np.all(np.isfinite(np.asarray(msg.twist.covariance)))
    )


def _cdr_string(buf: bytearray, text: str) -> None:
    data = text.encode() + b'\x00'
    _align(buf, 4)
    buf += struct.pack('<I', len(data))
    buf += data


def _align(buf: bytearray, n: int) -> None:
    # CDR alignment counts from the end of the 4-byte encapsulation header.
    pad = (-(len(buf) - 4)) % n
    buf += b'\x00' * pad


def path_cdr(
    stamp_ns: int,
    frame_id: str,
    stamps_ns: NDArray[np.int64],
    positions: NDArray[np.float64],
    orientations_wxyz: NDArray[np.float64],
) -> bytes:
    """A ``nav_msgs/Path`` serialised to CDR (little endian) directly, for ``publish(bytes)``.

    rclpy converts a Path of 2000 PoseStamped in about 100 ms; this takes about 0.1 ms.

    Args:
        stamp_ns: Header stamp of the path [ns].
        frame_id: Frame of the path and of every pose.
        stamps_ns: Pose stamps, shape (N,) [ns].
        positions: shape (N, 3) [m].
        orientations_wxyz: shape (N, 4), w x y z.

    Returns:
        The serialised message (with its encapsulation header).
    """
    buf = bytearray(b'\x00\x01\x00\x00')
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    buf += struct.pack('<iI', sec, nsec)
    _cdr_string(buf, frame_id)
    n = len(stamps_ns)
    _align(buf, 4)
    buf += struct.pack('<I', n)
    q = np.asarray(orientations_wxyz, dtype=np.float64).reshape(n, 4)
    poses = np.hstack([np.asarray(positions, dtype=np.float64).reshape(n, 3), q[:, 1:], q[:, :1]])
    fid = frame_id.encode() + b'\x00'
    secs, nsecs = np.divmod(np.asarray(stamps_ns, dtype=np.int64).reshape(n), 1_000_000_000)
    # The first pose starts 4-aligned; it ends with 7 doubles, so every later pose starts
    # 8-aligned and has one layout: those are written as one structured array.
    for i in range(min(n, 1)):
        _align(buf, 4)
        buf += struct.pack('<iII', int(secs[i]), int(nsecs[i]), len(fid))
        buf += fid
        _align(buf, 8)
        buf += poses[i].tobytes()
    if n > 1:
        head = 12 + len(fid)
        pad = (-head) % 8
        layout = np.dtype({
            'names': ['sec', 'nsec', 'len', 'fid', 'pose'],
            'formats': ['<i4', '<u4', '<u4', (np.uint8, len(fid)), ('<f8', 7)],
            'offsets': [0, 4, 8, 12, head + pad],
            'itemsize': head + pad + 56,
        })  # fmt: skip
        rest = np.zeros(n - 1, dtype=layout)
        rest['sec'], rest['nsec'], rest['len'] = secs[1:], nsecs[1:], len(fid)
        rest['fid'] = np.frombuffer(fid, dtype=np.uint8)
        rest['pose'] = poses[1:]
        buf += rest.tobytes()
    return bytes(buf)
