"""Rotor vibration of a real MAV IMU: a spectral model fitted to EuRoC V1_01_easy, and its sampler.

A real drone's IMU is not the datasheet's white noise: against the ground truth, the EuRoC
V1_01_easy ADIS16448 residual (the recorded samples minus the ground truth's rate and specific
force, a spline with 25 ms knots in the IMU frame, minus constant biases) is 0.018 / 0.043 /
0.024 rad/s per sample on the gyro axes and 1.07 / 0.52 / 0.86 m/s^2 on the accelerometer's,
8-40x the datasheet, and 0.005 rad/s and 0.09 m/s^2 averaged over a 50 ms frame interval,
6-10x. The model is the residual's one-sided power spectral density per axis (Welch, 1024-sample
segments, averaged into bands of 0.2 Hz below 3 Hz, 0.8 Hz to 12.5 Hz, 3.1 Hz above), so it
has both the size and the spectrum: the rotor peaks that average out within a frame and the
slow part that does not (which includes the ground truth's own error, as a semi-real sequence
has it too).

:func:`vibration_noise` draws a stationary Gaussian process with that PSD (white noise shaped
in the frequency domain). The fitted table ships in ``adf_vio/data/imu_vibration_v1_01.json``;
:mod:`adf_vio.sim.fit_vibration` recomputes it::

    python -m adf_vio.sim.fit_vibration IMU_CSV GT --out adf_vio/data/imu_vibration_v1_01.json
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from importlib import resources

import numpy as np

from adf_vio.errors import DataError
from adf_vio.io.types import FloatArray

#: Welch segment length of the fit [samples] (0.2 Hz bins at 200 Hz), averaged into bands
#: that widen with frequency (:func:`_bands`): the slow part sets the error over a frame.
SEGMENT = 1024


@dataclass(frozen=True)
class VibrationModel:
    """One-sided PSDs of the gyro and accelerometer vibration per axis.

    Attributes:
        rate_hz: Sample rate the PSDs belong to [Hz].
        freqs_hz: Bin frequencies, shape (F,) [Hz], 0 to rate / 2.
        gyro_psd: Gyro PSD per axis, shape (F, 3) [(rad/s)^2 / Hz].
        accel_psd: Accelerometer PSD per axis, shape (F, 3) [(m/s^2)^2 / Hz].
        source: Where it was fitted (provenance).
    """

    rate_hz: float
    freqs_hz: FloatArray
    gyro_psd: FloatArray
    accel_psd: FloatArray
    source: str = ''

    def std(self, average: int = 1) -> tuple[FloatArray, FloatArray]:
        """Standard deviation per axis of the samples, or of means over ``average`` samples.

        Returns:
            (gyro [rad/s], accel [m/s^2]), shapes (3,).
        """
        f = self.freqs_hz
        n = max(int(average), 1)
        x = np.pi * f / self.rate_hz
        with np.errstate(invalid='ignore', divide='ignore'):
            gain = np.where(x > 0, (np.sin(n * x) / (n * np.sin(x))) ** 2, 1.0)
        gain = np.nan_to_num(gain, nan=1.0)
        out = []
        for psd in (self.gyro_psd, self.accel_psd):
            out.append(np.sqrt(np.trapezoid(psd * gain[:, None], f, axis=0)))
        return out[0], out[1]

    def equivalent_density(
        self, band_hz: tuple[float, float] = (0.5, 10.0)
    ) -> tuple[float, float]:
        """White-noise densities with the model's mean PSD over ``band_hz`` (worst axis).

        A white density ``s`` has the one-sided PSD ``2 s^2``; below the frame rate the filter
        sees the vibration as such a white noise.

        Returns:
            (gyro [rad/s/sqrt(Hz)], accel [m/s^2/sqrt(Hz)]).
        """
        k = (self.freqs_hz >= band_hz[0]) & (self.freqs_hz <= band_hz[1])
        g = float(np.sqrt(self.gyro_psd[k].mean(axis=0).max() / 2.0))
        a = float(np.sqrt(self.accel_psd[k].mean(axis=0).max() / 2.0))
        return g, a

    def to_json(self) -> str:
        """The table as JSON."""
        return json.dumps(
            {
                'source': self.source,
                'rate_hz': self.rate_hz,
                'freqs_hz': [round(float(f), 4) for f in self.freqs_hz],
                'gyro_psd': [[float(f'{v:.4e}') for v in row] for row in self.gyro_psd],
                'accel_psd': [[float(f'{v:.4e}') for v in row] for row in self.accel_psd],
            },
            indent=1,
        )

    @classmethod
    def from_json(cls, text: str, where: str = 'vibration model') -> VibrationModel:
        """Parse :meth:`to_json`'s output.

        Raises:
            DataError: Not such a table.
        """
        try:
            d = json.loads(text)
            model = cls(
                float(d['rate_hz']),
                np.asarray(d['freqs_hz'], dtype=np.float64),
                np.asarray(d['gyro_psd'], dtype=np.float64),
                np.asarray(d['accel_psd'], dtype=np.float64),
                str(d.get('source', '')),
            )
        except (ValueError, KeyError, TypeError) as err:
            msg = f'{where}: not a vibration table ({err})'
            raise DataError(msg) from None
        n = model.freqs_hz.shape[0]
        if model.gyro_psd.shape != (n, 3) or model.accel_psd.shape != (n, 3):
            msg = f'{where}: PSD tables must have one row of 3 axes per frequency'
            raise DataError(msg)
        return model


@functools.lru_cache(maxsize=1)
def default_vibration() -> VibrationModel:
    """The packaged model fitted to EuRoC V1_01_easy."""
    text = resources.files('adf_vio.data').joinpath('imu_vibration_v1_01.json').read_text()
    return VibrationModel.from_json(text, 'adf_vio/data/imu_vibration_v1_01.json')


def vibration_noise(
    model: VibrationModel, n: int, rate_hz: float, rng: np.random.Generator, scale: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """Draw ``n`` samples of the vibration (a Gaussian process with the model's PSDs).

    White noise is shaped in the frequency domain by ``sqrt(PSD(f) rate / 2)`` (unit-variance
    white noise has the one-sided PSD ``2 / rate``), the PSD interpolated linearly between the
    model's bins.

    Args:
        model: The PSDs.
        n: Number of samples.
        rate_hz: Sample rate [Hz] (should be the model's: the spectrum is in Hz).
        rng: Generator.
        scale: Factor on the amplitude [-].

    Returns:
        (gyro, accel) vibration, shapes (n, 3) [rad/s], [m/s^2].
    """
    if n <= 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    m = max(n, 2 * SEGMENT)
    f = np.fft.rfftfreq(m, 1.0 / rate_hz)
    out = []
    for psd in (model.gyro_psd, model.accel_psd):
        white = rng.normal(0.0, 1.0, size=(m, 3))
        spec = np.fft.rfft(white, axis=0)
        amp = np.stack(
            [np.sqrt(np.interp(f, model.freqs_hz, psd[:, i]) * rate_hz / 2.0) for i in range(3)],
            axis=1,
        )
        out.append(scale * np.fft.irfft(spec * amp, n=m, axis=0)[:n])
    return out[0], out[1]
