"""A recorded (real) IMU stream for semi-real sequences, and its alignment to a ground truth.

A semi-real sequence keeps a real IMU as it is (stamps and values) and renders the images
along the flight's ground truth (:func:`adf_vio.sim.make_sequence` with ``imu=``). The
ground truth's body frame and clock need not be the IMU's: on EuRoC V1_01_easy the
ground-truth body is rotated by 1.0 deg from the IMU. :func:`estimate_alignment` finds the
rotation ``R_IB`` (IMU from ground-truth body), the time offset and the gyro bias from the gyro
against the ground truth's angular rate (a spline fit with 25 ms knots, fine enough to follow
the real motion)::

    gyro(t) = R_IB omega_B(t + dt) + b_g + n(t)

solved in closed form (orthogonal Procrustes on the centred rates, bias from the means) for
each candidate ``dt`` on a 4 ms grid within ``+-max_offset_s``, then a 1 ms grid around the
best, refined by a parabola through the best three. :func:`to_imu_frame` then expresses the
ground truth in the IMU frame and on the IMU clock (positions as given: the lever arm
between the two origins is not observable from the gyro and is taken as zero).

Python API (also used by :func:`adf_vio.experiments.simrun.run_projections`)::

    imu = RecordedImu.load('V1_01_easy_imu/imu0/data.csv')   # or an ASL folder with imu0/
    gt = read_trajectory('V1_01_easy_imu/groundtruth.txt')
    al = estimate_alignment(imu, gt)       # al.angle_deg ~ 1.0, al.time_offset_s ~ 0
    gt_imu = to_imu_frame(gt, al)          # IMU-frame poses on the IMU clock
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from adf_vio.errors import DataError
from adf_vio.io.types import FloatArray, Trajectory

#: Estimated time offsets below this are taken as zero (the clocks are shared) [s]: the
#: estimate scatters by a fraction of a millisecond (V1_01_easy: -0.1 ms).
MIN_TIME_OFFSET_S = 0.001
#: Knot spacing of the ground-truth spline the rates are taken from [s]. 0.1 s (the
#: synthetic sequences' smoothing) does not follow a real flight: it leaves 0.01-0.02 rad/s of
#: frame-averaged rate error on V1_01_easy.
REAL_KNOT_SPACING = 0.025


@dataclass(frozen=True)
class RecordedImu:
    """A recorded IMU stream, as it is.

    Attributes:
        stamps_ns: Sample stamps, shape (N,), strictly increasing [ns].
        gyro: Angular rate, shape (N, 3) [rad/s].
        accel: Specific force, shape (N, 3) [m/s^2].
        source: Where it was read from (for messages).
        skipped: Rows of the file skipped as malformed (counted, reported by the caller).
    """

    stamps_ns: NDArray[np.int64]
    gyro: FloatArray
    accel: FloatArray
    source: str = 'imu'
    skipped: int = 0

    def __len__(self) -> int:
        return int(self.stamps_ns.shape[0])

    @classmethod
    def load(cls, path: str | Path) -> RecordedImu:
        """Read an EuRoC ``imu0/data.csv`` (or the ``imu0`` of an ASL / ``mav0`` folder).

        Malformed rows, non-finite values and non-increasing stamps are skipped and counted
        (``skipped``).

        Raises:
            DataError: No such file, or no valid row.
        """
        from adf_vio.io.asl import find_mav0, read_imu_csv
        from adf_vio.io.defects import DefectReport

        p = Path(path)
        if p.is_dir():
            mav0 = find_mav0(p)
            p = (mav0 if mav0 is not None else p) / 'imu0' / 'data.csv'
        defects = DefectReport()
        stamps, values = read_imu_csv(p, defects)
        if stamps.shape[0] < 100:
            msg = f'{p}: only {stamps.shape[0]} IMU samples, a semi-real sequence needs more'
            raise DataError(msg)
        return cls(
            stamps,
            np.ascontiguousarray(values[:, :3]),
            np.ascontiguousarray(values[:, 3:]),
            str(p),
            sum(defects.counts.values()),
        )

    def between(self, t0_ns: int, t1_ns: int) -> RecordedImu:
        """The samples with ``t0_ns <= stamp < t1_ns``."""
        k = (self.stamps_ns >= t0_ns) & (self.stamps_ns < t1_ns)
        return RecordedImu(
            self.stamps_ns[k], self.gyro[k], self.accel[k], self.source, self.skipped
        )


@dataclass(frozen=True)
class ImuAlignment:
    """The IMU against a ground truth (see the module docstring).

    Attributes:
        rotation_IB: IMU from ground-truth body rotation, shape (3, 3).
        time_offset_s: ``dt`` with ``gyro(t) ~ R_IB omega_B(t + dt)`` [s]: the ground truth's
            stamps are ``dt`` late on the IMU clock (0 when both share the clock).
        gyro_bias: Constant gyro bias over the fitted samples, shape (3,) [rad/s].
        gyro_residual_rms: RMS of the gyro residual per axis, shape (3,) [rad/s] (vibration,
            noise, and the ground truth's own error).
        n_samples: Samples used.
    """

    rotation_IB: FloatArray
    time_offset_s: float
    gyro_bias: FloatArray
    gyro_residual_rms: FloatArray
    n_samples: int

    @property
    def rotvec(self) -> FloatArray:
        """``R_IB`` as a rotation vector, shape (3,) [rad]."""
        return np.asarray(Rotation.from_matrix(self.rotation_IB).as_rotvec(), dtype=np.float64)

    @property
    def angle_deg(self) -> float:
        """Rotation angle between the frames [deg]."""
        return float(np.degrees(np.linalg.norm(self.rotvec)))

    def summary(self) -> str:
        """One line for the user."""
        rv = self.rotvec
        return (
            f'IMU vs ground-truth body: rotation {self.angle_deg:.2f} deg (rotation vector '
            f'{rv[0]:.4f} {rv[1]:.4f} {rv[2]:.4f} rad, IMU from body), time offset '
            f'{1e3 * self.time_offset_s:+.1f} ms, gyro bias {self.gyro_bias[0]:.4f} '
            f'{self.gyro_bias[1]:.4f} {self.gyro_bias[2]:.4f} rad/s, gyro residual rms '
            f'{self.gyro_residual_rms[0]:.3f} {self.gyro_residual_rms[1]:.3f} '
            f'{self.gyro_residual_rms[2]:.3f} rad/s ({self.n_samples} samples)'
        )


def _procrustes(w: FloatArray, g: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``g ~ R w + b``: rotation (3, 3), bias (3,), residual (N, 3)."""
    wm, gm = w.mean(axis=0), g.mean(axis=0)
    U, _, Vt = np.linalg.svd((g - gm).T @ (w - wm))
    D = np.diag([1.0, 1.0, float(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    b = gm - R @ wm
    return R, b, g - (w @ R.T + b)


def estimate_alignment(
    imu: RecordedImu,
    trajectory: Trajectory,
    *,
    max_offset_s: float = 0.05,
    knot_spacing: float = REAL_KNOT_SPACING,
    source: str = 'trajectory',
) -> ImuAlignment:
    """Rotation, time offset and gyro bias between the ground truth's body and the IMU.

    Args:
        imu: The recorded IMU.
        trajectory: The ground truth (body poses in the world, e.g. 200 Hz).
        max_offset_s: Time offsets searched, ``+-`` this [s] (a 4 ms grid, then 1 ms around
            the best, then a parabola).
        knot_spacing: Spline knot spacing of the ground-truth rates [s].
        source: Name of the trajectory for messages.

    Returns:
        The alignment (a constant bias over the whole overlap).

    Raises:
        DataError: The IMU and the trajectory overlap by less than 5 s.
    """
    from adf_vio.sim.motion import SplineMotion

    ts = trajectory.stamps_ns
    lo = int(ts[0]) + round((max_offset_s + 0.2) * 1e9)
    hi = int(ts[-1]) - round((max_offset_s + 0.2) * 1e9)
    k = (imu.stamps_ns >= lo) & (imu.stamps_ns <= hi)
    if int(k.sum()) < 1000 or (hi - lo) * 1e-9 < 5.0:
        msg = (
            f'{imu.source} and {source} overlap by less than 5 s: cannot align the IMU with the '
            'ground truth (are they the same flight, on the same clock?)'
        )
        raise DataError(msg)
    motion = SplineMotion.from_trajectory(
        trajectory, 0.0, None, knot_spacing=knot_spacing, margin=0.0, source=source
    )
    t = np.asarray((imu.stamps_ns[k] - motion.t0_ns) * 1e-9, dtype=np.float64)
    g = imu.gyro[k]

    def cost(dt: float) -> float:
        return float(np.sum(_procrustes(motion.angular_velocity(t + dt), g)[2] ** 2))

    # coarse (4 ms) then fine (1 ms) grid, then a parabola through the best three
    coarse = np.arange(-max_offset_s, max_offset_s + 1e-9, 0.004)
    best = float(coarse[int(np.argmin([cost(dt) for dt in coarse]))])
    fine = best + 0.001 * np.arange(-4, 5)
    fine = fine[np.abs(fine) <= max_offset_s + 1e-9]
    costs = np.array([cost(dt) for dt in fine])
    i = int(np.argmin(costs))
    dt = float(fine[i])
    if 0 < i < fine.size - 1:
        c0, c1, c2 = costs[i - 1 : i + 2]
        den = c0 - 2.0 * c1 + c2
        if den > 0:
            dt += 0.001 * 0.5 * (c0 - c2) / den
    R, b, res = _procrustes(motion.angular_velocity(t + dt), g)
    return ImuAlignment(R, dt, b, np.sqrt(np.mean(res**2, axis=0)), int(k.sum()))


def to_imu_frame(trajectory: Trajectory, alignment: ImuAlignment) -> Trajectory:
    """The ground truth as IMU poses on the IMU clock.

    Stamps move by ``-time_offset_s`` (offsets below :data:`MIN_TIME_OFFSET_S` count as 0);
    orientations become ``R_WI = R_WB R_IB^T``; positions and velocities are kept (zero lever
    arm).
    """
    q = trajectory.orientations_wxyz
    r_wb = Rotation.from_quat(q[:, [1, 2, 3, 0]] / np.linalg.norm(q, axis=1, keepdims=True))
    xyzw = (r_wb * Rotation.from_matrix(alignment.rotation_IB.T)).as_quat()
    wxyz = xyzw[:, [3, 0, 1, 2]] * np.where(xyzw[:, 3:] < 0.0, -1.0, 1.0)
    shift = alignment.time_offset_s if abs(alignment.time_offset_s) >= MIN_TIME_OFFSET_S else 0.0
    return Trajectory(
        stamps_ns=trajectory.stamps_ns - round(shift * 1e9),
        positions=trajectory.positions,
        orientations_wxyz=np.asarray(wxyz, dtype=np.float64),
        velocities=trajectory.velocities,
    )
