"""Synthetic IMU: exact angular rate and specific force from the motion, plus EuRoC's noise model.

Discrete-time model at rate ``f = 1 / dt`` (Kalibr / EuRoC IMU noise model, continuous
densities from imu0/sensor.yaml):

    gyro_k  = omega_B(t_k) + b_g,k + n_g,k,    n_g ~ N(0, (sigma_g * sqrt(f))^2 I)
    accel_k = f_B(t_k)     + b_a,k + n_a,k,    n_a ~ N(0, (sigma_a * sqrt(f))^2 I)
    b_k+1 = b_k + sigma_b * sqrt(dt) * w_k,    w_k ~ N(0, I)

with ``f_B = R_BtoW^T (a_W + g_up)``. The IMU frame is the body frame (EuRoC imu0 T_BS = I).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adf_vio.io.types import FloatArray, ImuCalibration
from adf_vio.sim.motion import SplineMotion


@dataclass(frozen=True)
class ImuData:
    """IMU samples with their true biases.

    Attributes:
        t: Sample times in the motion's window [s], shape (N,).
        gyro: Measured angular rate, shape (N, 3) [rad/s].
        accel: Measured specific force, shape (N, 3) [m/s^2].
        gyro_bias: True gyroscope bias, shape (N, 3) [rad/s].
        accel_bias: True accelerometer bias, shape (N, 3) [m/s^2].
        accel_markov: The slow, bounded accelerometer error in ``accel`` besides the bias
            (:func:`gauss_markov`), shape (N, 3) [m/s^2]; None when the sequence has none.
    """

    t: FloatArray
    gyro: FloatArray
    accel: FloatArray
    gyro_bias: FloatArray
    accel_bias: FloatArray
    accel_markov: FloatArray | None = None


def synthesize_imu(
    motion: SplineMotion,
    t: FloatArray,
    imu: ImuCalibration,
    rng: np.random.Generator | None = None,
    *,
    noise: bool = True,
    gyro_bias0: FloatArray | None = None,
    accel_bias0: FloatArray | None = None,
) -> ImuData:
    """Sample the IMU along the motion.

    Args:
        motion: The body motion.
        t: Sample times [s], shape (N,), uniformly spaced at ``1 / imu.rate_hz``.
        imu: Noise densities and random walks.
        rng: Noise generator (required when ``noise``).
        noise: Add white noise and bias random walks; False gives the exact values
            plus the constant initial biases.
        gyro_bias0: Initial gyroscope bias, shape (3,) [rad/s] (default zero).
        accel_bias0: Initial accelerometer bias, shape (3,) [m/s^2] (default zero).

    Returns:
        The samples and the true biases.

    Raises:
        ValueError: ``noise`` without a generator.
    """
    n = t.shape[0]
    bg0 = np.zeros(3) if gyro_bias0 is None else np.asarray(gyro_bias0, dtype=np.float64)
    ba0 = np.zeros(3) if accel_bias0 is None else np.asarray(accel_bias0, dtype=np.float64)
    omega = motion.angular_velocity(t)
    force = motion.specific_force(t)
    if not noise:
        return ImuData(t, omega + bg0, force + ba0, np.tile(bg0, (n, 1)), np.tile(ba0, (n, 1)))
    if rng is None:
        msg = 'synthesize_imu: a random generator is needed when noise=True'
        raise ValueError(msg)
    dt = 1.0 / imu.rate_hz
    steps_g = rng.normal(0.0, imu.gyro_random_walk * np.sqrt(dt), size=(n, 3))
    steps_a = rng.normal(0.0, imu.accel_random_walk * np.sqrt(dt), size=(n, 3))
    steps_g[0] = 0.0
    steps_a[0] = 0.0
    bg = bg0 + np.cumsum(steps_g, axis=0)
    ba = ba0 + np.cumsum(steps_a, axis=0)
    ng = rng.normal(0.0, imu.gyro_noise_density / np.sqrt(dt), size=(n, 3))
    na = rng.normal(0.0, imu.accel_noise_density / np.sqrt(dt), size=(n, 3))
    return ImuData(t, omega + bg + ng, force + ba + na, bg, ba)


def markov_parameters_ok(std: float, time_constant_s: float) -> bool:
    """Whether ``(std, tau)`` make a Gauss-Markov process: std >= 0 and tau > 0, both finite."""
    return bool(
        std >= 0.0 and time_constant_s > 0.0 and np.isfinite(std) and np.isfinite(time_constant_s)
    )


def gauss_markov(
    n: int, rate_hz: float, std: float, time_constant_s: float, rng: np.random.Generator
) -> FloatArray:
    """A stationary first-order Gauss-Markov process per axis, sampled exactly.

    ``c[k] = phi c[k-1] + e[k]`` with ``phi = exp(-dt / tau)`` and ``e ~ N(0, std^2 (1 -
    phi^2))``, started from ``N(0, std^2)``: the slow, bounded error the estimator models as
    its state ``c_a`` (``noise.accel_markov_std``, ``noise.accel_markov_time``).

    Args:
        n: Number of samples.
        rate_hz: Sample rate [Hz].
        std: Stationary standard deviation per axis.
        time_constant_s: Correlation time ``tau`` [s].
        rng: Random generator.

    Returns:
        The process, shape (n, 3).

    Raises:
        ValueError: ``std`` negative, ``tau`` / ``rate_hz`` not positive, or one not finite.
    """
    if not (markov_parameters_ok(std, time_constant_s) and rate_hz > 0.0):
        msg = (
            f'gauss_markov: needs std >= 0, tau > 0 and a positive rate, got {std}, '
            f'{time_constant_s}, {rate_hz}'
        )
        raise ValueError(msg)
    from scipy.signal import lfilter

    phi = float(np.exp(-1.0 / (rate_hz * time_constant_s)))
    e = rng.normal(0.0, std * np.sqrt(1.0 - phi * phi), size=(n, 3))
    if n > 0:
        e[0] = rng.normal(0.0, std, size=3)
    return np.asarray(lfilter([1.0], [1.0, -phi], e, axis=0), dtype=np.float64)
