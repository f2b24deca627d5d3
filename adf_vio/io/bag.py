"""ROS 1 and ROS 2 bags (sqlite3, mcap) through rosbags, without rclpy.

Reading (:class:`BagDataset`, usually through :func:`adf_vio.io.open_dataset`) uses
``rosbags.highlevel.AnyReader``, which reads ROS 1 ``.bag`` files and ROS 2 bag folders and
deserialises with the message definitions stored in the bag (so bags converted from ROS 1 by
``rosbags-convert`` read too). Images are sensor_msgs/Image or CompressedImage (PNG, JPEG;
:mod:`adf_vio.io.compressed`); an image topic missing from the bag is looked up as
``<topic>/compressed``. Writing (:class:`BagWriter`) produces sensor_msgs/Image
(mono8), sensor_msgs/Imu and nav_msgs/Odometry ground truth with header stamps and frame ids;
ROS 2 bags use the Jazzy types and CDR, ROS 1 bags the Noetic types and ROS 1 serialisation.

Message conversion (xyzw quaternions in ROS, wxyz here) happens only in this module:
:func:`image_msg_to_mono8`, :func:`imu_msg_to_sample`, :func:`odometry_msgs_to_trajectory`.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import struct
from collections.abc import Generator, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from adf_vio.errors import DataError
from adf_vio.io.asl import to_mono8
from adf_vio.io.calibration import save_calibration_yaml
from adf_vio.io.compressed import (
    COMPRESSED_IMAGE_TYPE,
    COMPRESSED_SUFFIX,
    compressed_msg_to_mono8,
)
from adf_vio.io.dataset import (
    DEFAULT_GROUNDTRUTH_TOPIC,
    DEFAULT_IMU_TOPIC,
    DEFAULT_LEFT_TOPIC,
    DEFAULT_PAIR_TOLERANCE_NS,
    DEFAULT_RIGHT_TOPIC,
    Counts,
    Dataset,
    StampPairer,
    resolve_calibration,
)
from adf_vio.io.types import Calibration, FloatArray, ImuSample, Item, StereoFrame, Trajectory

_log = logging.getLogger(__name__)

IMAGE_TYPE = 'sensor_msgs/msg/Image'
IMU_TYPE = 'sensor_msgs/msg/Imu'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'

#: How far (in sensor time) the bag stream may look ahead to restore stamp order [ns].
#: Bags are ordered by receive time; header stamps may lag it (images by a few ms).
REORDER_WINDOW_NS = 200_000_000

_NS = 1_000_000_000


def _typestore(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` (``sec``, ``nanosec``) to integer nanoseconds."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def _rot_wxyz(q: FloatArray) -> FloatArray:
    """Rotation matrix, shape (3, 3), of a unit quaternion w, x, y, z."""
    w, x, y, z = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def image_msg_to_mono8(msg: Any) -> NDArray[np.uint8]:
    """Convert a sensor_msgs/Image (rosbags or rclpy object) to a uint8 mono image.

    Supports ``mono8``/``8UC1``, ``mono16``/``16UC1`` (high byte kept), ``rgb8``, ``bgr8``,
    ``rgba8``, ``bgra8``; honours ``step`` (row padding) and ``is_bigendian``.

    Args:
        msg: Has ``height``, ``width``, ``encoding``, ``is_bigendian``, ``step``, ``data``.

    Returns:
        Shape (height, width), uint8.

    Raises:
        ValueError: Unsupported encoding, or ``data`` too short for height x step.
    """
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    enc = str(msg.encoding).lower()
    channels = {'mono8': 1, '8uc1': 1, 'mono16': 1, '16uc1': 1}
    channels.update({'rgb8': 3, 'bgr8': 3, 'rgba8': 4, 'bgra8': 4})
    if enc not in channels:
        msg_ = f'unsupported image encoding {msg.encoding!r} (expected one of {sorted(channels)})'
        raise ValueError(msg_)
    depth = 2 if '16' in enc else 1
    row = w * channels[enc] * depth
    data = np.frombuffer(memoryview(msg.data).cast('B'), dtype=np.uint8)
    if h <= 0 or w <= 0 or step < row or data.size < h * step:
        msg_ = f'image data of {data.size} bytes does not fit {h}x{w} {enc} with step {step}'
        raise ValueError(msg_)
    rows = data[: h * step].reshape(h, step)[:, :row]
    if depth == 2:
        dtype = '>u2' if int(msg.is_bigendian) else '<u2'
        img16 = np.ascontiguousarray(rows).view(dtype).reshape(h, w).astype(np.uint16)
        return to_mono8(img16)
    if channels[enc] == 1:
        return np.array(rows, dtype=np.uint8)
    img = np.ascontiguousarray(rows).reshape(h, w, channels[enc])
    if enc.startswith('rgb'):
        img = img[:, :, [2, 1, 0]] if channels[enc] == 3 else img[:, :, [2, 1, 0, 3]]
    return to_mono8(img)


def imu_msg_to_sample(msg: Any) -> ImuSample:
    """Convert a sensor_msgs/Imu to an :class:`ImuSample` (header stamp, no orientation)."""
    g, a = msg.angular_velocity, msg.linear_acceleration
    return ImuSample(
        stamp_ns=stamp_to_ns(msg.header.stamp),
        gyro=np.array([g.x, g.y, g.z], dtype=np.float64),
        accel=np.array([a.x, a.y, a.z], dtype=np.float64),
    )


def imu_sample_from_cdr(raw: Any) -> ImuSample | None:
    """An :class:`ImuSample` read straight from a sensor_msgs/Imu in little-endian CDR.

    The same numbers as ``imu_msg_to_sample(deserialize(raw))`` (a test checks it) for about a
    tenth of the cost: the header stamp, then the angular velocity and the linear acceleration
    at their fixed offsets after the frame id (doubles, 8-aligned from the end of the 4-byte
    encapsulation header). None for any other encapsulation (big endian, ROS 1).

    Raises:
        ValueError: The bytes are too short for an Imu message.
    """
    if len(raw) < 16 or raw[0] != 0 or raw[1] != 1:
        return None
    sec, nsec, n = struct.unpack_from('<iII', raw, 4)
    start = 4 + ((12 + n + 7) & ~7)  # the orientation's first double
    if len(raw) < start + 37 * 8:
        msg = f'{len(raw)} bytes are too short for a sensor_msgs/Imu'
        raise ValueError(msg)
    return ImuSample(
        stamp_ns=sec * _NS + nsec,
        gyro=np.array(struct.unpack_from('<3d', raw, start + 13 * 8), dtype=np.float64),
        accel=np.array(struct.unpack_from('<3d', raw, start + 25 * 8), dtype=np.float64),
    )


def odometry_msgs_to_trajectory(msgs: Sequence[Any]) -> Trajectory:
    """Convert nav_msgs/Odometry messages (pose in world, twist in body) to a trajectory.

    Messages must be in increasing stamp order; the twist's linear velocity (child frame, as
    ROS defines it) is rotated into the world frame.
    """
    return _odometry_rows_to_trajectory([_odometry_row(m) for m in msgs])


#: One Odometry message as (stamp [ns], position xyz, orientation wxyz, body velocity xyz).
OdometryRow = tuple[int, tuple[float, ...]]


def _odometry_row(m: Any) -> OdometryRow:
    p, q, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist.linear
    return stamp_to_ns(m.header.stamp), (p.x, p.y, p.z, q.w, q.x, q.y, q.z, v.x, v.y, v.z)


def _odometry_rows_to_trajectory(rows: Sequence[OdometryRow]) -> Trajectory:
    stamps = np.array([s for s, _ in rows], dtype=np.int64)
    values = np.array([r for _, r in rows], dtype=np.float64).reshape(-1, 10)
    pos, quat, v_body = values[:, :3], values[:, 3:7], values[:, 7:]
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    vel = np.array([_rot_wxyz(q) @ v for q, v in zip(quat, v_body, strict=True)]).reshape(-1, 3)
    return Trajectory(stamps_ns=stamps, positions=pos, orientations_wxyz=quat, velocities=vel)


def _open_reader(path: Path) -> Any:
    from rosbags.highlevel import AnyReader

    reader = AnyReader([path], default_typestore=_typestore(ros1=False))
    try:
        reader.open()
    except Exception as err:  # rosbags raises several types for corrupt files
        detail = str(err).splitlines()[0] if str(err) else type(err).__name__
        msg = f'{path}: cannot open bag, it is corrupt or truncated ({detail})'
        raise DataError(msg) from None
    return reader


class BagDataset(Dataset):
    """A ROS 1 ``.bag`` or ROS 2 bag folder (see :func:`adf_vio.io.open_dataset`)."""

    #: Read a ROS 2 bag's IMU messages with :func:`imu_sample_from_cdr` (False: through
    #: rosbags' deserialiser, the same samples; the tests compare the two).
    fast_imu: bool = True

    def __init__(
        self,
        path: Path,
        *,
        imu_topic: str = DEFAULT_IMU_TOPIC,
        left_topic: str = DEFAULT_LEFT_TOPIC,
        right_topic: str = DEFAULT_RIGHT_TOPIC,
        groundtruth_topic: str | None = DEFAULT_GROUNDTRUTH_TOPIC,
        calibration: Calibration | str | Path | None = None,
        pair_tolerance_ns: int = DEFAULT_PAIR_TOLERANCE_NS,
    ) -> None:
        """Open the bag, check its topics and read the ground truth (if any; None: none).

        Raises:
            DataError: The bag cannot be opened, or lacks a topic or has it with another type
                (the message lists the topics the bag has).
        """
        if len({imu_topic, left_topic, right_topic}) != 3:
            msg = f'{path}: imu, left and right topics must differ'
            raise DataError(msg)
        self.topics = {'imu': imu_topic, 'left': left_topic, 'right': right_topic}
        self.groundtruth_topic = groundtruth_topic
        self.pair_tolerance_ns = int(pair_tolerance_ns)
        reader = _open_reader(path)
        try:
            info = reader.topics
            have = {t: i.msgtype for t, i in info.items()}
            listing = ', '.join(f'{t} ({m})' for t, m in sorted(have.items())) or 'none'
            for key in ('left', 'right'):
                self.topics[key] = self._image_topic(path, self.topics[key], have)
            imu_topic, left_topic, right_topic = (self.topics[k] for k in ('imu', 'left', 'right'))
            want = {imu_topic: IMU_TYPE, left_topic: IMAGE_TYPE, right_topic: IMAGE_TYPE}
            missing = [t for t in want if t not in have]
            if missing:
                msg = f'{path}: topic(s) {", ".join(missing)} not found; the bag has: {listing}'
                raise DataError(msg)
            for topic, msgtype in want.items():
                ok = (msgtype,) if msgtype == IMU_TYPE else (IMAGE_TYPE, COMPRESSED_IMAGE_TYPE)
                if have[topic] not in ok:
                    msg = f'{path}: topic {topic} has type {have[topic]}, expected {msgtype}'
                    if msgtype == IMAGE_TYPE:
                        msg += f' or {COMPRESSED_IMAGE_TYPE}'
                    raise DataError(msg)
            self._msgcounts = {t: int(info[t].msgcount) for t in want}
            self._counts = Counts(
                imu=int(info[imu_topic].msgcount),
                stereo=min(int(info[left_topic].msgcount), int(info[right_topic].msgcount)),
            )
            self._duration_s = reader.duration * 1e-9 if reader.message_count else 0.0
            gt_rows: list[OdometryRow] = []
            gt_ok = groundtruth_topic in have and have[groundtruth_topic] == ODOMETRY_TYPE
            if groundtruth_topic in have and not gt_ok:
                _log.warning(
                    '%s: %s has type %s, not %s; no ground truth',
                    path, groundtruth_topic, have[groundtruth_topic], ODOMETRY_TYPE,
                )  # fmt: skip
            if gt_ok:
                conns = [c for c in reader.connections if c.topic == groundtruth_topic]
                gt_rows = self._read_groundtruth(reader, conns, path)
        finally:
            reader.close()
        sidecar = path.parent / f'{path.stem if path.is_file() else path.name}.calibration.yaml'
        candidates = [path, sidecar, path.parent] if path.is_dir() else [sidecar, path.parent]
        cal = resolve_calibration(calibration, candidates, path)
        super().__init__(path, path.stem if path.is_file() else path.name, cal)
        self._gt = self._gt_from_rows(gt_rows, path)
        self._opened()

    @staticmethod
    def _image_topic(path: Path, topic: str, have: dict[str, str]) -> str:
        """``topic``, or ``topic/compressed`` when the bag has only the compressed one."""
        compressed = topic + COMPRESSED_SUFFIX
        if topic not in have and have.get(compressed) == COMPRESSED_IMAGE_TYPE:
            _log.info('%s: no %s; reading %s (%s)', path, topic, compressed, have[compressed])
            return compressed
        return topic

    @staticmethod
    def _read_groundtruth(reader: Any, conns: list[Any], path: Path) -> list[OdometryRow]:
        out = []  # rows, not messages: 12000 Odometry messages held 47 MB at their peak
        try:
            for conn, _, raw in reader.messages(connections=conns):
                out.append(_odometry_row(reader.deserialize(raw, conn.msgtype)))
        except Exception as err:  # corrupt bag data
            msg = f'{path}: bag is corrupt or truncated (reading ground truth: {err})'
            raise DataError(msg) from None
        return out

    def _gt_from_rows(self, rows: list[OdometryRow], path: Path) -> Trajectory | None:
        kept: list[OdometryRow] = []
        for row in rows:
            if kept and row[0] <= kept[-1][0]:
                self.defects.add(
                    'out_of_order_stamp',
                    f'{path}:{self.groundtruth_topic}: stamp {row[0]} not after the previous; '
                    'skipped',
                )
                continue
            kept.append(row)
        return _odometry_rows_to_trajectory(kept) if kept else None

    @property
    def counts(self) -> Counts:
        """Messages on the IMU topic; the smaller image topic count (an upper bound)."""
        return self._counts

    @property
    def duration_s(self) -> float:
        """From the first to the last message in the bag (receive time) [s]."""
        return self._duration_s

    @property
    def groundtruth(self) -> Trajectory | None:
        """Ground truth from the nav_msgs/Odometry topic, or None when absent."""
        return self._gt

    def _items(self) -> Iterator[Item]:
        reader = _open_reader(self.path)
        try:
            yield from self._iterate(reader)
        finally:
            reader.close()

    def _iterate(self, reader: Any) -> Iterator[Item]:
        imu_t, left_t, right_t = self.topics['imu'], self.topics['left'], self.topics['right']
        conns = [c for c in reader.connections if c.topic in (imu_t, left_t, right_t)]
        src = str(self.path)
        pairer: StampPairer[NDArray[np.uint8]] = StampPairer(
            self.pair_tolerance_ns, self.defects, f'{src}:{left_t}+{right_t}'
        )
        heap: list[tuple[int, int, int, Item]] = []
        counter = itertools.count()
        last: dict[str, int] = {}
        newest = -(2**63)
        emitted = -(2**63)
        # ROS 2 bags hold each message's CDR bytes: the IMU is read without rosbags' deserialiser
        fast_imu = bool(getattr(reader, 'is2', False)) and self.fast_imu
        messages = reader.messages(connections=conns)
        n = 0
        read = dict.fromkeys((imu_t, left_t, right_t), 0)
        while True:
            try:
                conn, _, raw = next(messages)
            except StopIteration:
                break
            except Exception as err:  # truncated chunk, corrupt index, ...
                msg = f'{src}: bag is corrupt or truncated after {n} messages ({err})'
                raise DataError(msg) from None
            n += 1
            topic = conn.topic
            read[topic] += 1
            try:
                sample = imu_sample_from_cdr(raw) if topic == imu_t and fast_imu else None
                if sample is None:
                    m = reader.deserialize(raw, conn.msgtype)
                    stamp = stamp_to_ns(m.header.stamp)
                else:
                    stamp = sample.stamp_ns
            except Exception as err:  # undecodable message bytes
                self.defects.add('corrupt_message', f'{src}:{topic}: message {n} ({err}); skipped')
                continue
            prev = last.get(topic)
            if prev is not None and stamp <= prev:
                kind = 'duplicate_stamp' if stamp == prev else 'out_of_order_stamp'
                self.defects.add(kind, f'{src}:{topic}: stamp {stamp} not after {prev}; skipped')
                continue
            last[topic] = stamp
            if topic == imu_t:
                if sample is None:
                    sample = imu_msg_to_sample(m)
                if not (np.all(np.isfinite(sample.gyro)) and np.all(np.isfinite(sample.accel))):
                    self.defects.add(
                        'non_finite_imu', f'{src}:{topic}: non-finite value at {stamp}; skipped'
                    )
                    continue
                heapq.heappush(heap, (stamp, 0, next(counter), sample))
            else:
                try:
                    if conn.msgtype == COMPRESSED_IMAGE_TYPE:
                        image = compressed_msg_to_mono8(m)
                    else:
                        image = image_msg_to_mono8(m)
                except ValueError as err:
                    self.defects.add('bad_image', f'{src}:{topic}: {err} at {stamp}; skipped')
                    continue
                for ts, left, right in pairer.push(0 if topic == left_t else 1, stamp, image):
                    if left.shape != right.shape:
                        self.defects.add(
                            'image_size_mismatch',
                            f'{src}: left {left.shape} and right {right.shape} at {ts}; skipped',
                        )
                        continue
                    frame = StereoFrame(stamp_ns=ts, left=left, right=right)
                    heapq.heappush(heap, (ts, 1, next(counter), frame))
            newest = max(newest, stamp)
            while heap and heap[0][0] <= newest - REORDER_WINDOW_NS:
                emitted = yield from self._emit(heapq.heappop(heap), emitted)
        for topic, count in read.items():
            if count < self._msgcounts[topic]:
                self.defects.add(
                    'lost_messages',
                    f'{src}:{topic}: the bag index lists {self._msgcounts[topic]} messages but '
                    f'only {count} could be read (corrupt or truncated bag)',
                )
        pairer.finish()
        while heap:
            emitted = yield from self._emit(heapq.heappop(heap), emitted)

    def _emit(self, entry: tuple[int, int, int, Item], emitted: int) -> Generator[Item, None, int]:
        """Yield the entry unless it is older than what was already yielded; return the mark."""
        stamp, _, _, item = entry
        if stamp < emitted:
            self.defects.add(
                'late_message',
                f'{self.path}: item at {stamp} arrived more than {REORDER_WINDOW_NS} ns late; '
                'skipped',
            )
            return emitted
        yield item
        return stamp


class BagWriter:
    """Stream a sequence into a ROS 2 bag (sqlite3 or mcap) or a ROS 1 bag (a context manager).

    Images go out as sensor_msgs/Image ``mono8`` with frame ids ``cam0`` / ``cam1``, the IMU
    as sensor_msgs/Imu with frame id ``imu0`` (orientation unknown: covariance[0] = -1;
    angular velocity and acceleration covariances from the calibration's discrete-time noise,
    ``sigma^2 = density^2 * rate_hz``), the ground truth as nav_msgs/Odometry (frame
    ``world``, child ``body``, twist in the body frame). The receive time of each message is
    its header stamp. When a calibration is given, it is saved next to the bag
    (``<bag>/calibration.yaml`` for ROS 2, ``<name>.calibration.yaml`` beside a ROS 1
    ``<name>.bag``, which also serves the ``<name>/`` folder that ``rosbags-convert --src
    <name>.bag --dst <name>`` makes), where :func:`adf_vio.io.open_dataset` finds it.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        storage: str = 'sqlite3',
        ros1: bool = False,
        calibration: Calibration | None = None,
        imu_topic: str = DEFAULT_IMU_TOPIC,
        left_topic: str = DEFAULT_LEFT_TOPIC,
        right_topic: str = DEFAULT_RIGHT_TOPIC,
        groundtruth_topic: str = DEFAULT_GROUNDTRUTH_TOPIC,
    ) -> None:
        """Prepare the writer; :meth:`open` (or ``with``) creates the bag.

        Args:
            path: ROS 2: the bag folder to create; ROS 1: the ``.bag`` file.
            storage: ROS 2 storage plugin, ``'sqlite3'`` or ``'mcap'`` (ignored for ROS 1).
            ros1: Write a ROS 1 bag (Noetic message types) instead of a ROS 2 bag.
            calibration: Used for the IMU covariances and saved beside the bag (optional).
            imu_topic: sensor_msgs/Imu topic.
            left_topic: cam0 sensor_msgs/Image topic.
            right_topic: cam1 sensor_msgs/Image topic.
            groundtruth_topic: nav_msgs/Odometry topic.

        Raises:
            DataError: Unknown storage, or a ROS 1 path without the ``.bag`` suffix.
        """
        self.path = Path(path)
        self.ros1 = ros1
        if storage not in ('sqlite3', 'mcap'):
            msg = f'{self.path}: unknown bag storage {storage!r} (expected sqlite3 or mcap)'
            raise DataError(msg)
        if ros1 and self.path.suffix != '.bag':
            msg = f'{self.path}: a ROS 1 bag file name must end in .bag'
            raise DataError(msg)
        self.storage = storage
        self.calibration = calibration
        self.topics = {
            'imu': imu_topic,
            'left': left_topic,
            'right': right_topic,
            'groundtruth': groundtruth_topic,
        }
        self._ts = _typestore(ros1)
        self._writer: Any = None
        self._conns: dict[str, Any] = {}
        self._seq: dict[str, int] = {}
        self._imu_cov = [0.0] * 9, [0.0] * 9
        if calibration is not None:
            imu = calibration.imu
            g = imu.gyro_noise_density**2 * imu.rate_hz
            a = imu.accel_noise_density**2 * imu.rate_hz
            self._imu_cov = [g, 0, 0, 0, g, 0, 0, 0, g], [a, 0, 0, 0, a, 0, 0, 0, a]
        self.imu_count = 0
        self.stereo_count = 0

    def open(self) -> None:
        """Create the bag and its connections.

        Raises:
            DataError: The destination exists or cannot be created.
        """
        if self.path.exists():
            msg = f'{self.path}: already exists; bags are never overwritten'
            raise DataError(msg)
        try:
            if self.ros1:
                from rosbags.rosbag1 import Writer as Writer1

                self.path.parent.mkdir(parents=True, exist_ok=True)
                writer: Any = Writer1(self.path)
                writer.open()
                add = writer.add_connection
                self._conns = {
                    key: add(self.topics[key], typ, typestore=self._ts)
                    for key, typ in self._types().items()
                }
            else:
                from rosbags.rosbag2 import StoragePlugin, Writer

                plugin = StoragePlugin.MCAP if self.storage == 'mcap' else StoragePlugin.SQLITE3
                self.path.parent.mkdir(parents=True, exist_ok=True)
                writer = Writer(self.path, version=9, storage_plugin=plugin)
                writer.open()
                self._conns = {
                    key: writer.add_connection(self.topics[key], typ, typestore=self._ts)
                    for key, typ in self._types().items()
                }
        except DataError:
            raise
        except Exception as err:  # rosbags WriterError, OSError
            msg = f'{self.path}: cannot create bag ({err})'
            raise DataError(msg) from None
        self._writer = writer

    @staticmethod
    def _types() -> dict[str, str]:
        return {
            'imu': IMU_TYPE,
            'left': IMAGE_TYPE,
            'right': IMAGE_TYPE,
            'groundtruth': ODOMETRY_TYPE,
        }

    def _header(self, key: str, stamp_ns: int, frame_id: str) -> Any:
        t = self._ts.types
        sec, nsec = divmod(int(stamp_ns), _NS)
        stamp = t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)
        if self.ros1:
            seq = self._seq.get(key, 0)
            self._seq[key] = seq + 1
            return t['std_msgs/msg/Header'](seq=seq, stamp=stamp, frame_id=frame_id)
        return t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)

    def _write(self, key: str, stamp_ns: int, msg: Any, msgtype: str) -> None:
        if self._writer is None:
            msg_ = f'{self.path}: BagWriter is not open (use it as a context manager)'
            raise DataError(msg_)
        if self.ros1:
            data = bytes(self._ts.serialize_ros1(msg, msgtype))
        else:
            data = bytes(self._ts.serialize_cdr(msg, msgtype))
        self._writer.write(self._conns[key], int(stamp_ns), data)

    def _vector3(self, v: FloatArray) -> Any:
        x, y, z = (float(c) for c in v)
        return self._ts.types['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)

    def write_imu(self, sample: ImuSample) -> None:
        """Write one sensor_msgs/Imu (frame ``imu0``)."""
        t = self._ts.types
        msg = t[IMU_TYPE](
            header=self._header('imu', sample.stamp_ns, 'imu0'),
            orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.array([-1.0] + [0.0] * 8),
            angular_velocity=self._vector3(sample.gyro),
            angular_velocity_covariance=np.array(self._imu_cov[0], dtype=np.float64),
            linear_acceleration=self._vector3(sample.accel),
            linear_acceleration_covariance=np.array(self._imu_cov[1], dtype=np.float64),
        )
        self._write('imu', sample.stamp_ns, msg, IMU_TYPE)
        self.imu_count += 1

    def _image(self, key: str, stamp_ns: int, frame_id: str, image: NDArray[np.uint8]) -> Any:
        img = np.ascontiguousarray(image, dtype=np.uint8)
        if img.ndim != 2:
            msg = f'{self.path}: {frame_id} image must be 2-D mono8, got shape {img.shape}'
            raise DataError(msg)
        h, w = img.shape
        return self._ts.types[IMAGE_TYPE](
            header=self._header(key, stamp_ns, frame_id),
            height=h,
            width=w,
            encoding='mono8',
            is_bigendian=0,
            step=w,
            data=img.reshape(-1),
        )

    def write_stereo(self, frame: StereoFrame) -> None:
        """Write the two sensor_msgs/Image mono8 messages (frames ``cam0``, ``cam1``)."""
        for key, frame_id, image in (('left', 'cam0', frame.left), ('right', 'cam1', frame.right)):
            msg = self._image(key, frame.stamp_ns, frame_id, image)
            self._write(key, frame.stamp_ns, msg, IMAGE_TYPE)
        self.stereo_count += 1

    def write_groundtruth(self, trajectory: Trajectory) -> None:
        """Write every pose as nav_msgs/Odometry (frame ``world``, child ``body``).

        The twist carries the velocity in the body frame (zero when unknown); covariances are
        zero (exact ground truth).
        """
        t = self._ts.types
        n = len(trajectory)
        vel = trajectory.velocities if trajectory.velocities is not None else np.zeros((n, 3))
        for i in range(n):
            stamp = int(trajectory.stamps_ns[i])
            q = np.asarray(trajectory.orientations_wxyz[i], dtype=np.float64)
            p = np.asarray(trajectory.positions[i], dtype=np.float64)
            v_body = _rot_wxyz(q).T @ np.asarray(vel[i], dtype=np.float64)
            pose = t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=p[0], y=p[1], z=p[2]),
                orientation=t['geometry_msgs/msg/Quaternion'](
                    x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])
                ),
            )
            twist = t['geometry_msgs/msg/Twist'](
                linear=self._vector3(v_body), angular=self._vector3(np.zeros(3))
            )
            msg = t[ODOMETRY_TYPE](
                header=self._header('groundtruth', stamp, 'world'),
                child_frame_id='body',
                pose=t['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
                twist=t['geometry_msgs/msg/TwistWithCovariance'](
                    twist=twist, covariance=np.zeros(36)
                ),
            )
            self._write('groundtruth', stamp, msg, ODOMETRY_TYPE)

    def close(self) -> None:
        """Finish the bag (writes the ROS 2 metadata.yaml / ROS 1 index) and the calibration."""
        if self._writer is None:
            return
        self._writer.close()
        self._writer = None
        if self.calibration is not None:
            dst = (
                self.path.with_suffix('.calibration.yaml')
                if self.ros1
                else self.path / 'calibration.yaml'
            )
            save_calibration_yaml(dst, self.calibration)

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
