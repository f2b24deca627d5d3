"""Loading trajectories to evaluate: TUM files, EuRoC CSVs, ASL folders and bag topics.

Files and ASL folders go through :func:`adf_vio.io.trajectory.read_trajectory`. Bags (a ROS 1
``.bag`` file, a ROS 2 bag folder with ``metadata.yaml``, or its ``.db3`` / ``.mcap`` file) are
read with rosbags' ``AnyReader``; the topic holds ``nav_msgs/msg/Odometry``,
``geometry_msgs/msg/PoseStamped`` or ``geometry_msgs/msg/PoseWithCovarianceStamped``
messages, stamped by their header. A bag with exactly one such topic needs no topic name.

Poses that repeat the previous stamp are kept by default, as ``evo_ape`` keeps them (each is
associated and scored); :func:`repeated_stamps` counts them. ``keep_repeated=False`` skips
and counts them instead.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from adf_vio.errors import DataError
from adf_vio.io.defects import DefectReport
from adf_vio.io.types import Trajectory

_log = logging.getLogger(__name__)

#: Message types a trajectory topic may carry.
POSE_MSGTYPES: tuple[str, ...] = (
    'nav_msgs/msg/Odometry',
    'geometry_msgs/msg/PoseStamped',
    'geometry_msgs/msg/PoseWithCovarianceStamped',
)


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a ROS 1 bag file, a ROS 2 bag folder or a ROS 2 storage file."""
    if path.is_file():
        return path.suffix == '.bag' or (
            path.suffix in ('.db3', '.mcap') and (path.parent / 'metadata.yaml').is_file()
        )
    return path.is_dir() and (path / 'metadata.yaml').is_file()


def repeated_stamps(trajectory: Trajectory) -> int:
    """The number of poses whose stamp equals the previous pose's."""
    return int(np.count_nonzero(np.diff(trajectory.stamps_ns) == 0))


def read_bag_trajectory(
    path: str | Path,
    topic: str | None = None,
    defects: DefectReport | None = None,
    keep_repeated: bool = True,
) -> Trajectory:
    """Read the poses of one topic of a ROS 1 or ROS 2 bag.

    Args:
        path: The bag (``.bag`` file, ROS 2 folder, or its ``.db3`` / ``.mcap`` file).
        topic: The topic; None picks the bag's only pose topic (see :data:`POSE_MSGTYPES`).
        defects: Report to count skipped messages in (a new one when None).
        keep_repeated: Keep messages repeating the previous header stamp (evo does) instead
            of skipping and counting them.

    Returns:
        The trajectory, in header stamp order (bag order among equal stamps; no velocities).

    Raises:
        DataError: The bag cannot be read, the topic is missing or has another type, or it
            has no usable message.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if p.is_file() and p.suffix in ('.db3', '.mcap'):
        p = p.parent
    defects = defects if defects is not None else DefectReport(str(p))
    rows: list[tuple[int, list[float]]] = []
    try:
        with AnyReader([p], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            pose_topics = sorted(
                {c.topic for c in reader.connections if c.msgtype in POSE_MSGTYPES}
            )
            if topic is None:
                if len(pose_topics) != 1:
                    found = ', '.join(pose_topics) or 'none'
                    msg = f'{p}: give the trajectory topic; pose topics in the bag: {found}'
                    raise DataError(msg)
                topic = pose_topics[0]
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                found = ', '.join(sorted({c.topic for c in reader.connections})) or 'none'
                msg = f'{p}: no topic {topic}; topics in the bag: {found}'
                raise DataError(msg)
            msgtype = conns[0].msgtype
            if msgtype not in POSE_MSGTYPES:
                valid = ', '.join(POSE_MSGTYPES)
                msg = f'{p}: topic {topic} is {msgtype}, expected one of {valid}'
                raise DataError(msg)
            for conn, _, raw in reader.messages(connections=conns):
                try:
                    m: Any = reader.deserialize(raw, conn.msgtype)
                except Exception as err:  # rosbags raises several types
                    defects.add('bad_message', f'{topic}: undecodable message skipped ({err})')
                    continue
                pose = m.pose.pose if msgtype != 'geometry_msgs/msg/PoseStamped' else m.pose
                stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
                o = pose.orientation
                vals = [pose.position.x, pose.position.y, pose.position.z, o.w, o.x, o.y, o.z]
                rows.append((stamp, [float(v) for v in vals]))
    except DataError:
        raise
    except Exception as err:  # rosbags' reader errors share no base
        msg = f'{p}: cannot read the bag ({type(err).__name__}: {err})'
        raise DataError(msg) from None
    return _to_trajectory(p, topic, rows, defects, keep_repeated)


def _to_trajectory(
    path: Path,
    topic: str,
    rows: list[tuple[int, list[float]]],
    defects: DefectReport,
    keep_repeated: bool,
) -> Trajectory:
    rows.sort(key=lambda r: r[0])  # stable: equal stamps stay in bag order
    kept: list[tuple[int, list[float]]] = []
    for stamp, vals in rows:
        arr = np.asarray(vals)
        if not np.all(np.isfinite(arr)) or np.linalg.norm(arr[3:]) < 1e-6:
            defects.add('bad_pose', f'{topic}: non-finite pose or zero quaternion skipped')
        elif kept and stamp == kept[-1][0] and not keep_repeated:
            defects.add('duplicate_stamp', f'{topic}: second message at {stamp} ns skipped')
        else:
            kept.append((stamp, vals))
    if not kept:
        msg = f'{path}: topic {topic} has no usable pose message'
        raise DataError(msg)
    if defects:
        defects.log_summary()
    vals_arr = np.array([v for _, v in kept])
    q = vals_arr[:, 3:7] / np.linalg.norm(vals_arr[:, 3:7], axis=1, keepdims=True)
    return Trajectory(
        stamps_ns=np.array([s for s, _ in kept], dtype=np.int64),
        positions=vals_arr[:, :3].copy(),
        orientations_wxyz=q,
    )


def load_trajectory(
    path: str | Path, topic: str | None = None, keep_repeated: bool = True
) -> Trajectory:
    """Load a trajectory from a TUM file, a EuRoC CSV, an ASL folder or a bag topic.

    Args:
        path: The file, folder or bag.
        topic: For bags, the pose topic (None: the only one); must be None for files.
        keep_repeated: Keep poses repeating the previous stamp, as evo does (default); False
            skips and counts them.

    Returns:
        The trajectory.

    Raises:
        DataError: Missing or malformed input, or a topic given for a non-bag.
    """
    from adf_vio.io.trajectory import read_trajectory

    p = Path(path)
    if not p.exists():
        msg = f'{p}: no such file or folder'
        raise DataError(msg)
    if is_bag(p):
        return read_bag_trajectory(p, topic, keep_repeated=keep_repeated)
    if topic is not None:
        msg = f'{p}: a topic ({topic}) was given but this is not a bag'
        raise DataError(msg)
    return read_trajectory(p, keep_repeated=keep_repeated)
