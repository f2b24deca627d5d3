"""Corruptions for the robustness study (the paper's Sec. IV-A, carried over to the VIO).

- **Track swaps**: in each frame, a proportion of the features exchange their track ids with
  their nearest neighbour in the image (the paper swaps feature observations "between nearby
  feature points"). Pixels stay with their stereo matches; only the frame-to-frame
  association is wrong, so each swapped track carries one outlier observation.
- **IMU noise inflation**: white noise added to every IMU sample so that the total noise
  density is ``factor`` times the calibrated one (extra std
  ``sqrt(factor^2 - 1) * density * sqrt(rate)`` per axis); the filter keeps its noise model.

For the stress study (:mod:`adf_vio.experiments.study`) three more act on a time-ordered stream of
IMU samples and frames (anything else with a ``stamp_ns``):

- **camera outage** (:func:`drop_frames`): every frame in a time window is dropped;
- **IMU rate** (:func:`decimate_imu`): the mean of each block of ``factor`` samples, stamped at
  the block's mean stamp (an IMU at a lower output rate with its averaging filter; the white
  noise density stays the calibrated one);
- **wrong start attitude** (:func:`tilted_start`): the accelerometer of the start-up window
  reads gravity tilted by a given angle, so the estimator's gravity initialisation starts with
  exactly that roll/pitch error.

Both act on the plain types at the estimator's inputs (:class:`FrameFeatures`,
:class:`ImuSample`) through thin wrappers, so the estimator code is unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from adf_vio.errors import ConfigError
from adf_vio.io.dataset import ForwardingDataset
from adf_vio.io.types import ImuCalibration, ImuSample, StereoFrame
from adf_vio.vio.frontend import FrameFeatures


def swap_tracks(
    features: FrameFeatures,
    proportion: float,
    rng: np.random.Generator,
    max_distance_px: float = 50.0,
) -> tuple[FrameFeatures, int]:
    """Exchange the ids of about ``proportion`` of the features with a nearby feature's.

    Features are visited in random order; each unpaired one is paired with its nearest unpaired
    neighbour (cam0 pixels) within ``max_distance_px`` and the two ids are swapped, until
    ``round(proportion * M / 2)`` pairs are made (M features). Ids stay unique.

    Args:
        features: One frame's features (M of them).
        proportion: Fraction of features to corrupt, in [0, 1].
        rng: Random generator (seeded by the caller).
        max_distance_px: Largest distance of a swap partner [px].

    Returns:
        ``(corrupted features, number of features whose id changed)``.

    Raises:
        ConfigError: ``proportion`` outside [0, 1].
    """
    if not 0.0 <= proportion <= 1.0:
        msg = f'track swap proportion must be in [0, 1], got {proportion:g}'
        raise ConfigError(msg)
    m = len(features)
    n_pairs = round(proportion * m / 2)
    if n_pairs == 0 or m < 2:
        return features, 0
    px = np.asarray(features.left_px, dtype=np.float64)
    d2 = np.sum((px[:, None, :] - px[None, :, :]) ** 2, axis=2)
    np.fill_diagonal(d2, np.inf)
    d2[d2 > max_distance_px**2] = np.inf
    ids = features.ids.copy()
    used = np.zeros(m, dtype=bool)
    made = 0
    for i in rng.permutation(m):
        if made >= n_pairs:
            break
        if used[i]:
            continue
        cand = np.where(used, np.inf, d2[i])
        j = int(np.argmin(cand))
        if not math.isfinite(float(cand[j])):
            continue
        ids[i], ids[j] = ids[j], ids[i]
        used[i] = used[j] = True
        made += 1
    return dataclasses.replace(features, ids=ids), 2 * made


def imu_noise_std(imu: ImuCalibration, factor: float) -> tuple[float, float]:
    """Extra discrete-time white-noise std for a total density of ``factor`` x nominal.

    Returns:
        ``(gyro std [rad/s], accel std [m/s^2])`` per axis and sample.

    Raises:
        ConfigError: ``factor`` < 1.
    """
    if factor < 1.0:
        msg = f'IMU noise inflation factor must be >= 1, got {factor:g}'
        raise ConfigError(msg)
    extra = math.sqrt(factor**2 - 1.0) * math.sqrt(imu.rate_hz)
    return extra * imu.gyro_noise_density, extra * imu.accel_noise_density


def inflate_imu(
    sample: ImuSample, gyro_std: float, accel_std: float, rng: np.random.Generator
) -> ImuSample:
    """The sample with extra white noise (stds from :func:`imu_noise_std`)."""
    return ImuSample(
        sample.stamp_ns,
        sample.gyro + rng.normal(scale=gyro_std, size=3),
        sample.accel + rng.normal(scale=accel_std, size=3),
    )


class CorruptedDataset(ForwardingDataset):
    """A dataset whose IMU samples carry inflated noise; everything else is the dataset's.

    Args:
        dataset: An opened :class:`adf_vio.io.dataset.Dataset`.
        imu_factor: Total / nominal IMU noise density (1: unchanged).
        seed: Seed of the added noise.
    """

    def __init__(self, dataset: Any, imu_factor: float, seed: int = 0) -> None:
        super().__init__(dataset)
        self._std = imu_noise_std(dataset.calibration.imu, imu_factor)
        self._seed = seed
        self.imu_factor = imu_factor

    def stream(self, prepare: Callable[[StereoFrame], StereoFrame] | None = None) -> Iterator[Any]:
        """The dataset's stream with noisier IMU samples (same seed: same noise)."""
        rng = np.random.default_rng(self._seed)
        for item in self._inner_stream(prepare):
            if isinstance(item, ImuSample) and self.imu_factor > 1.0:
                yield inflate_imu(item, *self._std, rng)
            else:
                yield item


class SwappingFrontEnd:
    """A front end whose output has a proportion of its track ids swapped per frame.

    Args:
        frontend: The real front end (anything with ``process(frame) -> FrameFeatures``).
        proportion: Fraction of features to corrupt per frame.
        seed: Seed of the swaps.
    """

    def __init__(self, frontend: Any, proportion: float, seed: int = 0) -> None:
        if not 0.0 <= proportion <= 1.0:
            msg = f'track swap proportion must be in [0, 1], got {proportion:g}'
            raise ConfigError(msg)
        self._frontend = frontend
        self._rng = np.random.default_rng(seed)
        self.proportion = proportion
        self.swapped = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._frontend, name)

    def process(self, frame: Any) -> FrameFeatures:
        """The real front end's features with swapped ids (counted in :attr:`swapped`)."""
        features: FrameFeatures = self._frontend.process(frame)
        out, n = swap_tracks(features, self.proportion, self._rng)
        self.swapped += n
        return out


def drop_frames(items: Iterable[Any], start_ns: int, end_ns: int) -> Iterator[Any]:
    """The stream without its frames (non-IMU items) stamped in ``[start_ns, end_ns)``."""
    for item in items:
        if isinstance(item, ImuSample) or not start_ns <= item.stamp_ns < end_ns:
            yield item


def decimate_imu(items: Iterable[Any], factor: int) -> Iterator[Any]:
    """The stream with each block of ``factor`` IMU samples replaced by its mean.

    The mean sample is stamped at the block's mean stamp; frames keep their place in stamp
    order (a frame inside a block waits for the block's sample when it is stamped later). An
    incomplete last block is dropped.

    Raises:
        ConfigError: ``factor`` < 1.
    """
    if factor < 1:
        msg = f'IMU decimation factor must be >= 1, got {factor}'
        raise ConfigError(msg)
    block: list[ImuSample] = []
    waiting: list[Any] = []
    for item in items:
        if not isinstance(item, ImuSample):
            waiting.append(item)
            continue
        if factor == 1:
            yield from waiting
            waiting.clear()
            yield item
            continue
        block.append(item)
        if len(block) < factor:
            continue
        stamp = round(sum(s.stamp_ns for s in block) / factor)
        sample = ImuSample(
            stamp,
            np.mean([s.gyro for s in block], axis=0),
            np.mean([s.accel for s in block], axis=0),
        )
        block.clear()
        yield from (f for f in waiting if f.stamp_ns <= stamp)
        waiting = [f for f in waiting if f.stamp_ns > stamp]
        yield sample
    yield from waiting


def tilted_gravity(gravity_body: Any, tilt_rad: float, rng: np.random.Generator) -> Any:
    """The unit gravity direction ``gravity_body`` (3,) tilted by ``tilt_rad`` about a random
    axis perpendicular to it (drawn from ``rng``)."""
    from adf_vio.geometry.quaternion import quat_exp, rotate

    g = np.asarray(gravity_body, dtype=np.float64)
    g = g / np.linalg.norm(g)
    axis = np.cross(g, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    return rotate(quat_exp(tilt_rad * axis), g)


def tilted_start(
    items: Iterable[Any], n_samples: int, gravity_body: Any, magnitude: float
) -> Iterator[Any]:
    """The stream with the first ``n_samples`` accelerometer readings replaced by
    ``magnitude * gravity_body`` (a body at rest whose 'up' is ``gravity_body``, unit, e.g.
    from :func:`tilted_gravity`); gyro samples and frames unchanged."""
    up = np.asarray(gravity_body, dtype=np.float64) * magnitude
    k = 0
    for item in items:
        if isinstance(item, ImuSample) and k < n_samples:
            k += 1
            yield ImuSample(item.stamp_ns, item.gyro, up.copy())
        else:
            yield item
