"""Simulation: trajectories, synthetic IMU, the stereo renderer, the paper's 2D SLAM study.

The synthetic EuRoC-like sequence API (imported lazily, so ``import adf_vio.sim`` stays light):

- :func:`make_sequence` -> :class:`SimSequence`: motion, scene, calibration, IMU, lazy stereo
  rendering, the merged stream, ground truth, landmark projections without rendering;
- :class:`SplineMotion`: smooth body motion fitted to a trajectory, or the procedural flight;
- :class:`Scene`, :class:`StereoRenderer`, :class:`Photometric`;
- :func:`synthesize_imu`, :func:`project_camera`, :func:`distort`, :func:`undistort`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from adf_vio.sim.camera import distort as distort
    from adf_vio.sim.camera import project_camera as project_camera
    from adf_vio.sim.camera import undistort as undistort
    from adf_vio.sim.imu import ImuData as ImuData
    from adf_vio.sim.imu import synthesize_imu as synthesize_imu
    from adf_vio.sim.motion import G_UP as G_UP
    from adf_vio.sim.motion import SplineMotion as SplineMotion
    from adf_vio.sim.render import Photometric as Photometric
    from adf_vio.sim.render import StereoRenderer as StereoRenderer
    from adf_vio.sim.scene import Scene as Scene
    from adf_vio.sim.sequence import FrameObservations as FrameObservations
    from adf_vio.sim.sequence import SimSequence as SimSequence
    from adf_vio.sim.sequence import make_sequence as make_sequence

_LAZY = {
    'distort': 'camera',
    'project_camera': 'camera',
    'undistort': 'camera',
    'ImuData': 'imu',
    'synthesize_imu': 'imu',
    'G_UP': 'motion',
    'SplineMotion': 'motion',
    'Photometric': 'render',
    'StereoRenderer': 'render',
    'Scene': 'scene',
    'FrameObservations': 'sequence',
    'SimSequence': 'sequence',
    'make_sequence': 'sequence',
}

__all__ = [
    'G_UP',
    'FrameObservations',
    'ImuData',
    'Photometric',
    'Scene',
    'SimSequence',
    'SplineMotion',
    'StereoRenderer',
    'distort',
    'make_sequence',
    'project_camera',
    'synthesize_imu',
    'undistort',
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f'adf_vio.sim.{_LAZY[name]}'), name)
    msg = f'module {__name__!r} has no attribute {name!r}'
    raise AttributeError(msg)
