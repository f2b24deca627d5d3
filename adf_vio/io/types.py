"""Plain data types shared by the readers, the simulator, the estimator and the ROS adapter.

Conventions (converted once, at the IO boundary):
- stamps are integer nanoseconds (``stamp_ns``);
- quaternions are stored w, x, y, z (``*_wxyz``); ROS messages are x, y, z, w;
- ``T_BS`` is the 4x4 transform from sensor to body (IMU) frame, as in EuRoC sensor.yaml;
- poses are body (IMU) in world: ``p_BinW``, ``q_BtoW_wxyz``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ImuSample:
    """One IMU sample in the IMU (body) frame.

    Attributes:
        stamp_ns: Time stamp [ns].
        gyro: Angular rate, shape (3,) [rad/s].
        accel: Specific force, shape (3,) [m/s^2].
    """

    stamp_ns: int
    gyro: FloatArray
    accel: FloatArray


@dataclass(frozen=True)
class StereoFrame:
    """A time-paired stereo image pair.

    Attributes:
        stamp_ns: Left (cam0) image stamp [ns].
        left: cam0 image, shape (H, W), uint8.
        right: cam1 image, shape (H, W), uint8.
    """

    stamp_ns: int
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]


#: One element of a time-ordered input stream (the readers, the run loop, the node).
Item = ImuSample | StereoFrame


@dataclass(frozen=True)
class CameraCalibration:
    """A pinhole camera with radial-tangential distortion (EuRoC sensor.yaml).

    Attributes:
        width: Image width [px].
        height: Image height [px].
        intrinsics: fu, fv, cu, cv [px], shape (4,).
        distortion: k1, k2, p1, p2, shape (4,).
        T_BS: Sensor-to-body transform, shape (4, 4).
        rate_hz: Frame rate [Hz].
    """

    width: int
    height: int
    intrinsics: FloatArray
    distortion: FloatArray
    T_BS: FloatArray
    rate_hz: float = 20.0

    @property
    def K(self) -> FloatArray:
        """The 3x3 camera matrix."""
        fu, fv, cu, cv = (float(v) for v in self.intrinsics)
        return np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class ImuCalibration:
    """IMU noise model (EuRoC imu0/sensor.yaml), continuous-time densities.

    Attributes:
        gyro_noise_density: [rad/s/sqrt(Hz)].
        gyro_random_walk: [rad/s^2/sqrt(Hz)].
        accel_noise_density: [m/s^2/sqrt(Hz)].
        accel_random_walk: [m/s^3/sqrt(Hz)].
        rate_hz: Sample rate [Hz].
        T_BS: Sensor-to-body transform, shape (4, 4) (identity on EuRoC).
    """

    gyro_noise_density: float
    gyro_random_walk: float
    accel_noise_density: float
    accel_random_walk: float
    rate_hz: float = 200.0
    T_BS: FloatArray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class Calibration:
    """Stereo camera + IMU calibration."""

    cam0: CameraCalibration
    cam1: CameraCalibration
    imu: ImuCalibration


@dataclass(frozen=True)
class Trajectory:
    """A time-stamped trajectory of body poses in the world frame.

    Attributes:
        stamps_ns: shape (N,), int64 [ns], strictly increasing (non-decreasing where a
            reader was asked to keep repeated stamps, as evo keeps them).
        positions: p_BinW, shape (N, 3) [m].
        orientations_wxyz: q_BtoW, shape (N, 4), unit quaternions w, x, y, z.
        velocities: v_BinW, shape (N, 3) [m/s], or None when unknown.
    """

    stamps_ns: NDArray[np.int64]
    positions: FloatArray
    orientations_wxyz: FloatArray
    velocities: FloatArray | None = None

    def __len__(self) -> int:
        return int(self.stamps_ns.shape[0])
