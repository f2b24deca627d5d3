"""Online IMU noise estimation: how noisy the IMU is, learned from its own samples while the
filter runs (docs/METHOD.md §6, "Adaptive IMU noise").

The IMU's own residual is the part of its signal that no smooth motion explains: the second
difference of consecutive samples, ``r_k = y_k - 2 y_(k-1) + y_(k-2)``. A body's rate and
specific force change smoothly at the IMU's rate (at 200 Hz a 10 rad/s^3 jerk moves ``r`` by
2.5e-4 rad/s, against 6e-3 rad/s of a datasheet gyro's white noise), so ``r`` is the noise's;
for a white noise of density ``sigma`` (samples of std ``sigma / sqrt(dt)``) ``E[r^2] =
6 sigma^2 / dt``. Per sensor and body axis, an exponentially weighted mean of ``r^2 dt / 6``
(time constant ``time_constant_s``; a sample counts at most ``CLIP`` times the mean, so a jolt
moves it by a bounded amount) estimates ``sigma^2``: the datasheet's white noise on a clean
IMU, the white noise plus the rotor vibration on a drone (whose fast part is what the second
difference sees). The estimate starts from the prior: the at-rest start-up window's spread
(``std sqrt(dt)``, the same quantity without motion) when there is one, else the configured
densities.

The filter's white densities are the configured ones (``noise``: the calibration's times
``noise_scale``, the vibration in quadrature) times the learned scale
``f = noise_scale sigma / configured``, bounded to ``[min_scale, max_scale]``; with
``scale_slow_terms`` the gyro random walk and the accelerometer's Gauss-Markov std take the
same factor, per axis: the vibrating-MAV defaults pair the vibration with a looser bias model
(random walk x20, the Gauss-Markov term), which on a datasheet-white IMU cost accuracy. For
the first ``warmup_s`` the factor's logarithm is ramped from 0 (the configured noise) to the
learned value, so the learning never makes the filter more confident at once while it starts.
The trace of the learned densities is kept once per frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from adf_vio.vio.options import AdaptiveNoiseOptions

Array = npt.NDArray[np.float64]

__all__ = ['CLIP', 'NoiseAdapter', 'NoiseTrace', 'format_noise', 'rest_densities']

#: A sample's squared residual counts at most this many times the current mean.
CLIP = 25.0
#: Consecutive intervals differing by more than this fraction are not differenced (a gap or
#: a dropped sample would put motion into the residual).
MAX_DT_CHANGE = 0.25


@dataclass
class NoiseTrace:
    """The applied densities over time (one row per frame).

    Attributes:
        t_s: Time since the start [s].
        gyro: Gyro density per body axis [rad/s/sqrt(Hz)], rows of 3.
        accel: Accelerometer density per body axis [m/s^2/sqrt(Hz)], rows of 3.
    """

    t_s: list[float] = field(default_factory=list)
    gyro: list[list[float]] = field(default_factory=list)
    accel: list[list[float]] = field(default_factory=list)


def rest_densities(samples: Array, dt: float) -> Array:
    """White-noise densities per axis of samples taken at rest: ``std * sqrt(dt)``.

    Args:
        samples: (N, 3) gyro [rad/s] or accelerometer [m/s^2] samples, N >= 2.
        dt: Mean sample interval [s].

    Returns:
        (3,) densities [unit/sqrt(Hz)] (a white noise's samples have the std of its density
        times ``sqrt(rate)``).
    """
    out: Array = np.std(samples, axis=0, ddof=1) * math.sqrt(dt)
    return out


class NoiseAdapter:
    """The learned noise of one run (module docstring).

    Args:
        options: The ``adaptive_noise`` options.
        configured: The configured white-plus-vibration densities, (2, 3): gyro
            [rad/s/sqrt(Hz)] and accelerometer [m/s^2/sqrt(Hz)] per body axis.
        noise_scale: The margin of the configured white noise over the sensor's (the
            ``noise.noise_scale`` factor): the learned densities are the measured ones times it.
        prior: The measured densities to start from (the at-rest window's), (2, 3); None: the
            configured ones divided by ``noise_scale``.
    """

    def __init__(
        self,
        options: AdaptiveNoiseOptions,
        configured: Array,
        noise_scale: float,
        prior: Array | None = None,
    ) -> None:
        self.options = options
        self.configured = np.asarray(configured, dtype=np.float64).reshape(2, 3)
        self.noise_scale = float(noise_scale)
        start = self.configured / self.noise_scale if prior is None else np.asarray(prior)
        #: The measured density squared per sensor and axis, (2, 3) [unit^2/Hz].
        self.var = np.asarray(start, dtype=np.float64).reshape(2, 3) ** 2
        self.t_s = 0.0
        self.samples = 0
        self._prev: tuple[Array, Array, float] | None = None  # y_(k-1), y_(k-1) - y_(k-2), dt
        self.trace = NoiseTrace()

    def add_imu(self, gyro: Array, accel: Array, dt: float) -> None:
        """One IMU sample, ``dt`` [s] after the previous one."""
        self.t_s += dt
        y = np.array([gyro, accel], dtype=np.float64)
        prev = self._prev
        if prev is None:
            self._prev = (y, np.zeros((2, 3)), -1.0)
            return
        y1, d1, dt1 = prev
        d = y - y1
        self._prev = (y, d, dt)
        if dt1 <= 0.0 or abs(dt - dt1) > MAX_DT_CHANGE * dt1:
            return
        r2 = (d - d1) ** 2 * (dt / 6.0)
        w = math.exp(-dt / self.options.time_constant_s)
        self.var = w * self.var + (1.0 - w) * np.minimum(r2, CLIP * self.var)
        self.samples += 1

    def factor(self) -> Array:
        """The applied factor on the configured densities, (2, 3): the learned one, bounded,
        its logarithm ramped from 0 over the warm-up."""
        o = self.options
        f = np.clip(
            self.noise_scale * np.sqrt(self.var) / self.configured, o.min_scale, o.max_scale
        )
        if self.t_s < o.warmup_s:
            log_f = np.log(f)
            out: Array = np.exp(np.maximum(log_f, log_f * (self.t_s / o.warmup_s)))
            return out
        return f

    def densities(self) -> Array:
        """The white-plus-vibration densities the filter uses now, (2, 3): gyro, accel."""
        out: Array = self.configured * self.factor()
        return out

    def end_frame(self) -> None:
        """Keep the applied densities in the trace."""
        d = self.densities()
        self.trace.t_s.append(self.t_s)
        self.trace.gyro.append(d[0].tolist())
        self.trace.accel.append(d[1].tolist())

    def report(self) -> dict[str, list[float]]:
        """The applied and the configured densities (for ``--stats`` and ``vio/status``)."""
        d = self.densities()
        f = self.factor()
        measured = np.sqrt(self.var)
        return {
            'gyro_measured': [float(v) for v in measured[0]],
            'accel_measured': [float(v) for v in measured[1]],
            'gyro_density': [float(v) for v in d[0]],
            'accel_density': [float(v) for v in d[1]],
            'gyro_factor': [float(v) for v in f[0]],
            'accel_factor': [float(v) for v in f[1]],
            'gyro_configured': [float(v) for v in self.configured[0]],
            'accel_configured': [float(v) for v in self.configured[1]],
        }

    def trace_every(self, step_s: float) -> dict[str, list[Any]]:
        """The trace thinned to about one row per ``step_s`` (and the last row)."""
        tr = self.trace
        keep: list[int] = []
        for i, t in enumerate(tr.t_s):
            if not keep or t - tr.t_s[keep[-1]] >= step_s or i == len(tr.t_s) - 1:
                keep.append(i)
        return {
            't_s': [round(tr.t_s[i], 3) for i in keep],
            'gyro': [tr.gyro[i] for i in keep],
            'accel': [tr.accel[i] for i in keep],
        }


def format_noise(report: dict[str, Any]) -> str:
    """One line of the learned densities: ``learned IMU noise (x y z): gyro ...``."""

    def fmt(v: list[float]) -> str:
        return ' '.join(f'{x:.2e}' for x in v)

    return (
        f'learned IMU noise (x y z): gyro {fmt(report["gyro_density"])} rad/s/sqrt(Hz) '
        f'(configured {fmt(report["gyro_configured"])}, measured '
        f'{fmt(report["gyro_measured"])}), accel {fmt(report["accel_density"])} m/s^2/sqrt(Hz) '
        f'(configured {fmt(report["accel_configured"])}, measured '
        f'{fmt(report["accel_measured"])})'
    )
