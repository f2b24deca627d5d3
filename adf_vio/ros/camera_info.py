"""Camera intrinsics from ``sensor_msgs/CameraInfo`` and their comparison with a calibration.

Camera drivers publish ``camera_info`` beside each image topic (``/cam0/image_raw`` ->
``/cam0/camera_info``, also for ``/cam0/image_raw/compressed``). Its ``k`` (3x3 row major)
gives fu, fv, cu, cv; ``d`` with ``distortion_model`` ``plumb_bob`` (k1, k2, p1, p2, k3) or
``radtan`` (k1, k2, p1, p2; Kalibr's name) gives the radial-tangential distortion the
estimator models (so ``k3`` must be 0). The camera-IMU extrinsics (``T_BS``) are not in
CameraInfo: they stay those of the calibration file or the ``calib.*`` parameters.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from adf_vio.errors import DataError
from adf_vio.io.types import CameraCalibration

#: Differences up to these are a match: intrinsics [px], distortion coefficients [-].
INTRINSICS_TOLERANCE_PX = 1e-3
DISTORTION_TOLERANCE = 1e-6


def info_topic(image_topic: str) -> str:
    """The CameraInfo topic beside an image topic (image_transport's convention)."""
    topic = image_topic.removesuffix('/compressed')
    head, sep, _ = topic.rpartition('/')
    return f'{head}{sep}camera_info' if sep else 'camera_info'


def camera_from_info(msg: Any, base: CameraCalibration) -> CameraCalibration:
    """``base`` with size, intrinsics and distortion from a CameraInfo message.

    Args:
        msg: sensor_msgs/CameraInfo (``width``, ``height``, ``k``, ``d``,
            ``distortion_model``).
        base: Supplies what CameraInfo lacks: ``T_BS`` and ``rate_hz``.

    Raises:
        DataError: A distortion model or coefficient the estimator cannot use, or an
            unusable size or camera matrix.
    """
    model = str(msg.distortion_model).lower()
    d = [float(v) for v in msg.d]
    if model not in ('plumb_bob', 'radtan', ''):
        msg_ = f'distortion model {msg.distortion_model!r} not supported (plumb_bob, radtan)'
        raise DataError(msg_)
    if len(d) > 5 or (len(d) == 5 and d[4] != 0.0):
        msg_ = f'distortion {d}: only k1, k2, p1, p2 are modelled (k3 must be 0)'
        raise DataError(msg_)
    if len(d) not in (0, 4, 5):
        msg_ = f'distortion {d}: expected 4 or 5 coefficients ({model})'
        raise DataError(msg_)
    k = [float(v) for v in msg.k]
    if not np.all(np.isfinite(k + d)):
        msg_ = f'camera matrix K {k} or distortion {d} is not finite'
        raise DataError(msg_)
    width, height = int(msg.width), int(msg.height)
    if width <= 0 or height <= 0 or len(k) != 9 or k[0] <= 0 or k[4] <= 0:
        msg_ = f'unusable camera: {width}x{height}, K {k}'
        raise DataError(msg_)
    return dataclasses.replace(
        base,
        width=width,
        height=height,
        intrinsics=np.array([k[0], k[4], k[2], k[5]]),
        distortion=np.array((d + [0.0] * 4)[:4]),
    )


def differences(info: CameraCalibration, given: CameraCalibration) -> list[str]:
    """What differs between two cameras' size, intrinsics and distortion (empty: a match)."""
    out = []
    if (info.width, info.height) != (given.width, given.height):
        out.append(f'size {info.width}x{info.height} vs {given.width}x{given.height}')
    for name, a, b in zip(
        ('fu', 'fv', 'cu', 'cv'), info.intrinsics, given.intrinsics, strict=True
    ):
        if abs(float(a) - float(b)) > INTRINSICS_TOLERANCE_PX:
            out.append(f'{name} {float(a):.6g} vs {float(b):.6g}')
    for name, a, b in zip(
        ('k1', 'k2', 'p1', 'p2'), info.distortion, given.distortion, strict=True
    ):
        if abs(float(a) - float(b)) > DISTORTION_TOLERANCE:
            out.append(f'{name} {float(a):.6g} vs {float(b):.6g}')
    return out


def describe(cam: CameraCalibration) -> str:
    """``752x480 fu 458.654 fv 457.296 cu 367.215 cv 248.375 d [k1, k2, p1, p2]``."""
    fu, fv, cu, cv = (float(v) for v in cam.intrinsics)
    d = ', '.join(f'{float(v):.6g}' for v in cam.distortion)
    return f'{cam.width}x{cam.height} fu {fu:.6g} fv {fv:.6g} cu {cu:.6g} cv {cv:.6g} d [{d}]'
