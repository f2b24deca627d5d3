"""Fit the rotor vibration model (:mod:`adf_vio.sim.vibration`) to a recorded flight.

The recorded IMU minus its ground truth's rate and specific force (a semi-real sequence over
the whole flight), Welch PSDs per axis, averaged into bands::

    python -m adf_vio.sim.fit_vibration IMU_CSV GT --out adf_vio/data/imu_vibration_v1_01.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from adf_vio.io.types import FloatArray
from adf_vio.sim.vibration import SEGMENT, VibrationModel


def imu_residuals(
    imu_csv: str | Path, groundtruth: str | Path, start: float = 0.5, duration: float = 142.0
) -> tuple[FloatArray, FloatArray, float]:
    """The recorded IMU minus the ground truth's rate and specific force (IMU frame), minus
    the means: (gyro (N, 3) [rad/s], accel (N, 3) [m/s^2], rate [Hz])."""
    from adf_vio.sim.sequence import make_sequence

    seq = make_sequence(groundtruth, start=start, duration=duration, imu=imu_csv, render=False)
    t = seq.imu.t
    rg = seq.imu.gyro - seq.motion.angular_velocity(t)
    ra = seq.imu.accel - seq.motion.specific_force(t)
    rate = 1.0 / float(np.median(np.diff(t)))
    return rg - rg.mean(axis=0), ra - ra.mean(axis=0), rate


def fit_vibration(imu_csv: str | Path, groundtruth: str | Path) -> VibrationModel:
    """Fit the model to a recorded flight (Welch PSDs of :func:`imu_residuals`)."""
    from scipy.signal import welch

    rg, ra, rate = imu_residuals(imu_csv, groundtruth)
    f, pg = welch(rg, fs=rate, nperseg=SEGMENT, axis=0)
    _, pa = welch(ra, fs=rate, nperseg=SEGMENT, axis=0)
    bands = _bands(f.shape[0])
    fb = np.array([f[a:b].mean() for a, b in bands])
    fb[0], fb[-1] = f[0], f[-1]
    pgb = np.array([pg[a:b].mean(axis=0) for a, b in bands])
    pab = np.array([pa[a:b].mean(axis=0) for a, b in bands])
    src = (
        f'residuals of {Path(imu_csv).parent.parent.name}/{Path(imu_csv).name} against '
        f'{Path(groundtruth).name} (Welch, {SEGMENT} samples, banded)'
    )
    return VibrationModel(rate, fb, pgb, pab, src)


def _bands(n_bins: int) -> list[tuple[int, int]]:
    """Bin ranges of the bands: 1 bin each first (0 Hz alone), then 4, then 16 bins."""
    out = [(0, 1)]
    i = 1
    while i < n_bins:
        width = 1 if i < 16 else 4 if i < 64 else 16
        out.append((i, min(i + width, n_bins)))
        i += width
    return out


def main(argv: list[str] | None = None) -> int:
    """Fit and write the table; print its per-sample and per-frame sizes."""
    parser = argparse.ArgumentParser(description='fit the IMU vibration model to a flight')
    parser.add_argument('imu_csv')
    parser.add_argument('groundtruth')
    parser.add_argument('--out', required=True)
    args = parser.parse_args(argv)
    model = fit_vibration(args.imu_csv, args.groundtruth)
    Path(args.out).write_text(model.to_json() + '\n')
    g1, a1 = model.std()
    g10, a10 = model.std(10)
    print(f'per sample: gyro {np.round(g1, 4)} rad/s, accel {np.round(a1, 3)} m/s^2')
    print(f'over 10 samples: gyro {np.round(g10, 4)} rad/s, accel {np.round(a10, 3)} m/s^2')
    gd, ad = model.equivalent_density()
    print(f'equivalent densities (0.5-10 Hz): gyro {gd:.2e}, accel {ad:.2e}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
