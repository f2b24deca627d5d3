"""Standing still: the images' and the gyro's evidence, the zero-velocity update, and the
gyro-bias measurement of a start at rest.

A frame is still when the median motion of the tracks seen in it and in the previous frame
is below ``zupt.pixel_threshold`` (at least five tracks); the zero-velocity update also needs
the mean gyro norm (bias removed) over the frame interval below ``zupt.gyro_threshold``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from adf_vio.vio.state import BW_, V_, FilterState
from adf_vio.vio.update import SequentialEkf, ekf_update_linear

Array = npt.NDArray[np.float64]

__all__ = ['StillDetector', 'images_still', 'rest_gyro_update', 'zero_velocity_update']

#: Fewest tracks seen in two frames for their motion to tell whether the rig is still.
MIN_MOTION_TRACKS = 5


class StillDetector:
    """The tracks' image motion between frames and the gyro's mean rate since the last frame."""

    def __init__(self) -> None:
        self._prev_ids: npt.NDArray[np.int64] = np.zeros(0, np.int64)
        self._prev_px: Array = np.zeros((0, 2))
        self._gyro_sum = 0.0
        self._gyro_n = 0

    def add_gyro(self, rate_norm: float) -> None:
        """One IMU sample's gyro norm, bias removed [rad/s]."""
        self._gyro_sum += rate_norm
        self._gyro_n += 1

    def gyro_mean(self) -> float:
        """The mean gyro norm since :meth:`end_frame` [rad/s] (0 without samples)."""
        return self._gyro_sum / max(self._gyro_n, 1)

    def end_frame(self) -> None:
        """Start the next frame interval of the gyro mean."""
        self._gyro_sum = 0.0
        self._gyro_n = 0

    def image_motion(self, ids: npt.NDArray[np.int64], px: Array) -> Array:
        """The motion [px] of each track of this frame (``ids``, pixels (N, 2)) seen in the
        previous frame; this frame becomes the previous one."""
        _, i_now, i_prev = np.intersect1d(ids, self._prev_ids, return_indices=True)
        motion: Array = np.linalg.norm(px[i_now] - self._prev_px[i_prev], axis=1)
        self._prev_ids, self._prev_px = ids, px
        return motion


def images_still(motion: Array, pixel_threshold: float) -> bool:
    """Enough tracks and a median motion below ``pixel_threshold`` [px]."""
    return bool(motion.size >= MIN_MOTION_TRACKS and float(np.median(motion)) < pixel_threshold)


def rest_gyro_update(state: FilterState, rest_gyro: Array, sigma: float) -> None:
    """A start at rest confirmed by the images: the rest window's mean rate measures the gyro
    bias (std ``sigma`` [rad/s])."""
    cols = np.arange(16, 19, dtype=np.intp)
    r = rest_gyro - state.x[BW_]
    ekf_update_linear(state, r, np.eye(3), cols, sigma, prob=None)


def zero_velocity_update(state: FilterState, sigma: float, seq: SequentialEkf | None) -> None:
    """The velocity measured as zero (std ``sigma`` [m/s]); through ``seq`` when the frame's
    EKF updates are batched (their covariance is written once, after the last)."""
    H = np.eye(3)
    cols = np.arange(3, 6, dtype=np.intp)
    if seq is not None:
        seq.update(-state.x[V_], H, cols, sigma, prob=None)
    else:
        ekf_update_linear(state, -state.x[V_], H, cols, sigma, prob=None)
