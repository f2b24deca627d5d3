"""Start-up: the first filter state from the first accelerometer and gyro samples.

Gravity's direction is the mean of the first ``init.gravity_samples`` accelerometer samples
(docs/METHOD.md §4, start-up). A start is 'at rest' when the accelerometer's and gyro's spread
and the gyro's mean norm are small: the attitude prior is then tighter, and the window's mean
rate becomes a gyro-bias measurement once the images confirm the rest (the IMU alone cannot
tell rest from a slow, steady turn).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from adf_vio.geometry.quaternion import quat_between, quat_right, rotate
from adf_vio.vio.options import Options
from adf_vio.vio.state import BA_, BW_, CA_, D_IMU, P_, Q_, TA_, V_, FilterState

Array = npt.NDArray[np.float64]

#: The start position's variance [m^2] (the world origin is where the body starts: known).
START_POSITION_VAR = 1e-8

__all__ = ['START_POSITION_VAR', 'Start', 'anchor_position', 'initial_state', 'window_complete']


@dataclass(frozen=True)
class Start:
    """The first state and what the start-up window showed.

    Attributes:
        state: The first filter state (trail slots hold copies of the current pose).
        static: The window looked like rest.
        gravity_body: The mean accelerometer direction (unit, body frame).
        rest_gyro: The window's mean rate for the gyro-bias measurement, or None.
    """

    state: FilterState
    static: bool
    gravity_body: Array
    rest_gyro: Array | None


def window_complete(options: Options, n_samples: int, span_ns: int) -> bool:
    """The start-up window is complete: ``init.gravity_samples`` samples, or at least two
    spanning ``init.gravity_window`` (first to last stamp)."""
    o = options.init
    return n_samples >= o.gravity_samples or (
        n_samples >= 2 and span_ns >= round(o.gravity_window * 1e9)
    )


def _imu_covariance(options: Options, q: Array, static: bool) -> Array:
    """The IMU block's prior covariance (D_IMU, D_IMU) at attitude ``q``."""
    o = options.init
    P = np.zeros((D_IMU, D_IMU))
    P[P_, P_] = START_POSITION_VAR * np.eye(3)
    P[V_, V_] = o.velocity_std**2 * np.eye(3)
    G = 0.5 * quat_right(q)[:, 1:]  # dq / dtheta (world frame)
    qvar = o.orientation_var if static else o.orientation_var_moving
    rp = 4.0 * qvar  # quaternion-component variance -> angle variance
    Ptheta = np.diag([rp, rp, 4.0 * o.yaw_var])
    P[Q_, Q_] = G @ Ptheta @ G.T
    P[TA_, TA_] = o.accel_scale_std**2 * np.eye(3)
    P[BA_, BA_] = o.accel_bias_std**2 * np.eye(3)
    P[BW_, BW_] = o.gyro_bias_std**2 * np.eye(3)
    P[CA_, CA_] = options.noise.accel_markov_std**2 * np.eye(3)
    return P


def anchor_position(st: FilterState) -> None:
    """The first frame fixes the world origin: its position is known.

    The state starts at the start-up window's last IMU sample, and the first frame comes up
    to one IMU period later (40 ms at 25 Hz), by when the position has taken the velocity's
    uncertainty (40 mm at 1 m/s). The estimate starts at the first frame's pose, so the
    origin is that pose's position: its covariance rows are set back to the start's (a
    choice of gauge; the absolute position is not observable).
    """
    st.flush()
    st.P[P_, :] = 0.0
    st.P[:, P_] = 0.0
    st.P[P_, P_] = START_POSITION_VAR * np.eye(3)


def _fill_trail(st: FilterState, P: Array) -> None:
    """Unused trail slots hold copies of the current pose (a valid, consistent state)."""
    pose = np.r_[0:3, 6:10]
    for j in range(st.n_slots):
        idx = st.slot_index(j)
        st.x[idx] = st.x[pose]
        st.P[np.ix_(idx, idx)] = P[np.ix_(pose, pose)]
        st.P[idx, :D_IMU] = P[pose, :]
        st.P[:D_IMU, idx] = P[:, pose]
        for k in range(j):
            idk = st.slot_index(k)
            st.P[np.ix_(idx, idk)] = P[np.ix_(pose, pose)]
            st.P[np.ix_(idk, idx)] = P[np.ix_(pose, pose)]


def initial_state(options: Options, gyro: Array, accel: Array) -> Start:
    """The first state from the start-up window's samples (each (N, 3), body frame)."""
    o = options.init
    a_mean = accel.mean(axis=0)
    static = bool(
        accel.std(axis=0).max() < o.static_accel_std
        and gyro.std(axis=0).max() < o.static_gyro_std
        and float(np.linalg.norm(gyro.mean(axis=0))) < o.static_gyro_norm
    )
    st = FilterState(options.trail.size, options.trail.recent)
    q = quat_between(a_mean, np.array([0.0, 0.0, 1.0]))
    st.x[Q_] = q
    st.x[V_] = rotate(q, np.asarray(o.velocity_body, dtype=np.float64))
    P = _imu_covariance(options, q, static)
    rest_gyro = gyro.mean(axis=0) if static and o.gyro_bias_from_rest else None
    st.P[:D_IMU, :D_IMU] = P
    _fill_trail(st, P)
    return Start(st, static, a_mean / np.linalg.norm(a_mean), rest_gyro)
