"""A synthetic EuRoC-like stereo-inertial sequence in memory: :func:`make_sequence`.

The sequence holds the motion (splines), the scene (room + boxes), the calibration, the IMU
samples at 200 Hz with their true biases, the 20 Hz camera stamps, and renders the stereo
images lazily. Tests can also get true 3D landmarks and their projections without rendering
(:meth:`SimSequence.observations`).

Stamps: IMU sample k at ``t0_ns + k * 5_000_000`` ns, frame j at ``t0_ns + j * 50_000_000`` ns
(every 10th IMU stamp, as on EuRoC); ``t = 0`` is the window start.

Semi-real sequences (``make_sequence(imu=...)``: a recorded IMU of the trajectory's flight,
e.g. EuRoC's ``imu0/data.csv``): the recorded samples are kept as
they are (stamps and values) over the window, the frames are at every 10th of their stamps (as
on EuRoC), the motion is the trajectory fitted with 25 ms knots
(:data:`~adf_vio.sim.realimu.REAL_KNOT_SPACING`) after expressing it in the IMU frame and on
the IMU clock (:func:`~adf_vio.sim.realimu.estimate_alignment`, reported in ``alignment`` and
logged), and the ground truth is the given trajectory over the window in the IMU frame
(:func:`~adf_vio.sim.realimu.to_imu_frame`; velocities from the spline when the file has none).
The true biases are unknown then: ``imu`` holds the alignment's constant gyro bias and the
window's mean accelerometer residual.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from adf_vio.errors import ConfigError, DataError
from adf_vio.io.types import Calibration, CameraCalibration, FloatArray, ImuSample, StereoFrame
from adf_vio.io.types import Trajectory as TrajectoryT
from adf_vio.sim.camera import T_WC, project_camera, world_to_camera
from adf_vio.sim.imu import ImuData, synthesize_imu
from adf_vio.sim.motion import SplineMotion, procedural_room_bounds
from adf_vio.sim.realimu import REAL_KNOT_SPACING, ImuAlignment, RecordedImu
from adf_vio.sim.render import (
    Photometric,
    StereoRenderer,
    finish,
    rotation_blur,
    vignette_map,
)
from adf_vio.sim.scene import Scene

logger = logging.getLogger(__name__)

GYRO_BIAS_SIGMA = 0.003
"""Standard deviation of the random initial gyroscope bias per axis [rad/s]."""
ACCEL_BIAS_SIGMA = 0.03
"""Standard deviation of the random initial accelerometer bias per axis [m/s^2]."""
PROCEDURAL_T0_NS = 1_700_000_000_000_000_000
"""First stamp of a procedural sequence [ns] (2023-11-14, a plausible recording time)."""


@dataclass(frozen=True)
class FrameObservations:
    """Landmarks seen in one stereo frame (true, or with added pixel noise).

    Attributes:
        frame_index: Index of the frame in the sequence.
        stamp_ns: Frame stamp [ns].
        ids: Landmark indices seen in both images and not occluded, shape (n,).
        left: Their cam0 pixels, shape (n, 2) [px].
        right: Their cam1 pixels, shape (n, 2) [px].
    """

    frame_index: int
    stamp_ns: int
    ids: NDArray[np.int64]
    left: FloatArray
    right: FloatArray


@dataclass
class SimSequence:
    """A generated sequence; see :func:`make_sequence`.

    Attributes:
        motion: Body motion over ``[0, duration]`` s.
        scene: The room and its boxes.
        calibration: Stereo + IMU calibration used.
        imu: IMU samples and true biases at ``imu_stamps_ns``.
        imu_stamps_ns: shape (N,) [ns].
        frame_times: Frame times in the window, shape (M,) [s].
        frame_stamps_ns: shape (M,) [ns].
        photometric: Photometric effects of the rendered images.
        seed: The seed.
        render: Whether :meth:`stream` yields stereo frames.
        name: A short name (used for the bag folder).
        truth: The ground truth to report instead of the motion's samples (a semi-real
            sequence: the given trajectory in the IMU frame), or None.
        alignment: A semi-real sequence's IMU against the given ground truth, or None.
        time_offset_s: The camera stamps are this much before the true (IMU clock) time of
            the images [s]: ``td = +time_offset_s`` (``make_sequence(time_offset=...)``).
        written_calibration: The calibration the sensor files get (with an extrinsic error,
            ``make_sequence(extrinsic_error=...)``), or None: ``calibration``.
    """

    motion: SplineMotion
    scene: Scene
    calibration: Calibration
    imu: ImuData
    imu_stamps_ns: NDArray[np.int64]
    frame_times: FloatArray
    frame_stamps_ns: NDArray[np.int64]
    photometric: Photometric = field(default_factory=Photometric)
    seed: int = 0
    render: bool = True
    name: str = 'sim'
    truth: TrajectoryT | None = None
    alignment: ImuAlignment | None = None
    time_offset_s: float = 0.0
    written_calibration: Calibration | None = None
    _renderer: StereoRenderer | None = field(default=None, repr=False)
    _steps: dict[int, tuple[FloatArray, FloatArray]] = field(default_factory=dict, repr=False)

    @property
    def duration(self) -> float:
        """Window length [s]."""
        return self.motion.duration

    @property
    def renderer(self) -> StereoRenderer:
        """The (lazily built) renderer."""
        if self._renderer is None:
            self._renderer = StereoRenderer(self.scene, self.calibration)
        return self._renderer

    @property
    def sensor_calibration(self) -> Calibration:
        """The calibration to write to the sensor files (``written_calibration`` or the true
        one); the images are rendered with ``calibration``."""
        return self.calibration if self.written_calibration is None else self.written_calibration

    @property
    def semi_real(self) -> bool:
        """True when the IMU is a recorded one (``make_sequence(imu=...)``)."""
        return self.alignment is not None

    def groundtruth(self) -> TrajectoryT:
        """Body poses and velocities at the IMU stamps (EuRoC's 200 Hz ground truth); for a
        semi-real sequence the given trajectory over the window, in the IMU frame."""
        if self.truth is not None:
            return self.truth
        return dataclasses.replace(
            self.motion.trajectory(self.imu.t), stamps_ns=self.imu_stamps_ns
        )

    def imu_samples(self) -> Iterator[ImuSample]:
        """The IMU samples in time order."""
        for k in range(self.imu_stamps_ns.shape[0]):
            yield ImuSample(int(self.imu_stamps_ns[k]), self.imu.gyro[k], self.imu.accel[k])

    def camera(self, cam_index: int) -> CameraCalibration:
        """cam0 (0) or cam1 (1)."""
        return self.calibration.cam0 if cam_index == 0 else self.calibration.cam1

    def camera_poses(self, cam_index: int, t: FloatArray | None = None) -> FloatArray:
        """``T_WC`` (camera to world) at frame times (or times ``t`` [s]), shape (M, 4, 4)."""
        times = self.frame_times if t is None else np.atleast_1d(t)
        return T_WC(self.motion.pose_matrix(times), self.camera(cam_index))

    def gain(self, t: float, cam: int = 0) -> float:
        """Exposure gain of a camera at time ``t`` [s] (1 without the exposure effects).

        Slow changes (``exposure``): two sinusoids, out of phase between the cameras when
        ``exposure_steps`` is on; auto-exposure steps (``exposure_steps``): a new level
        ``exp(N(0, steps^2))`` per camera at random instants (every 2 s on average).
        """
        ph = self.photometric
        g = 1.0
        if ph.exposure != 0.0:
            phase = (self.seed % 97) * 0.37 + (1.3 * cam if ph.exposure_steps > 0 else 0.0)
            slow = phase if cam and ph.exposure_steps > 0 else 0.0
            g = float(
                1.0
                + ph.exposure
                * (
                    0.7 * np.sin(2 * np.pi * t / 7.0 + phase)
                    + 0.3 * np.sin(2 * np.pi * t / 2.3 + slow)
                )
            )
        if ph.exposure_steps > 0.0:
            times, levels = self._exposure_steps(cam)
            k = int(np.searchsorted(times, t, side='right')) - 1
            g *= float(np.exp(levels[k])) if k >= 0 else 1.0
        return g

    def _exposure_steps(self, cam: int) -> tuple[FloatArray, FloatArray]:
        """Step instants [s] and log-gain levels of one camera (seeded, cached)."""
        if cam not in self._steps:
            rng = np.random.default_rng([self.seed, 31, cam])
            n = max(int(self.duration / 2.0 * 3) + 5, 5)
            times = np.cumsum(rng.exponential(2.0, n))
            times = times[times < self.duration + 1.0]
            levels = rng.normal(0.0, self.photometric.exposure_steps, times.shape[0])
            self._steps[cam] = (times, np.clip(levels, -0.5, 0.5))
        return self._steps[cam]

    def _blur_rotations(self, t: float, cam: int) -> FloatArray:
        """Camera rotations at 5 instants over the exposure relative to the one at ``t``."""
        b = self.photometric.blur
        ts = t + np.linspace(-0.5 * b, 0.5 * b, 5)
        R = self.camera_poses(cam, np.r_[t, ts])[:, :3, :3]
        return np.asarray(np.einsum('ji,kjl->kil', R[0], R[1:]), dtype=np.float64)

    def _effects(self, rad: NDArray[np.float32], t: float, cam: int) -> NDArray[np.float32]:
        """Rotation blur and extra vignetting on a rendered (radiance) image."""
        ph = self.photometric
        if ph.blur > 0.0 and ph.blur_method == 'rotation':
            rad = rotation_blur(rad, self.camera(cam), self._blur_rotations(t, cam))
        if ph.vignetting > 0.0:
            rad = rad * vignette_map(self.camera(cam), ph.vignetting)
        return rad

    def render_frame(self, index: int) -> StereoFrame:
        """Render stereo frame ``index`` (with the photometric effects).

        Args:
            index: Frame index, 0 .. M-1.

        Returns:
            The stereo frame, stamp ``frame_stamps_ns[index]``.
        """
        t = float(self.frame_times[index])
        rng = np.random.default_rng([self.seed, index, 7])
        ph = self.photometric
        blur = ph.blur if ph.blur_method == 'subframes' else 0.0
        sub = [t] if blur <= 0.0 else list(t + np.linspace(-0.5 * blur, 0.5 * blur, 5))
        images = []
        for cam in (0, 1):
            poses = self.camera_poses(cam, np.array(sub))
            total = sum(self.renderer.render_radiance(T, cam) for T in poses) / len(sub)
            rad = self._effects(np.asarray(total, np.float32), t, cam)
            images.append(finish(rad, self.gain(t, cam), ph.noise, rng))
        return StereoFrame(int(self.frame_stamps_ns[index]), images[0], images[1])

    def harden_frame(self, frame: StereoFrame, index: int) -> StereoFrame:
        """This sequence's photometric effects applied to a plain rendered frame.

        ``frame`` is frame ``index`` rendered without effects (``Photometric()``, e.g. a
        cached plain sequence); the result equals :meth:`render_frame` with the effects
        (``blur_method`` 'rotation') up to the order of the lens blur and the input's 8-bit
        rounding, at a few percent of the rendering cost.
        """
        t = float(self.frame_times[index])
        rng = np.random.default_rng([self.seed, index, 7])
        images = []
        for cam, img in enumerate((frame.left, frame.right)):
            rad = (np.asarray(img, np.float32) - np.float32(20.0)) / np.float32(300.0)
            rad = self._effects(rad, t, cam)
            images.append(
                finish(rad, self.gain(t, cam), self.photometric.noise, rng, optics=False)
            )
        return StereoFrame(frame.stamp_ns, images[0], images[1])

    def frames(self) -> Iterator[StereoFrame]:
        """Rendered stereo frames in time order."""
        for j in range(self.frame_stamps_ns.shape[0]):
            yield self.render_frame(j)

    def stream(self) -> Iterator[ImuSample | StereoFrame]:
        """The merged time-ordered stream (IMU first at equal stamps), as the dataset readers
        give it; without stereo frames when ``render`` is False."""
        j, m = 0, self.frame_stamps_ns.shape[0] if self.render else 0
        for sample in self.imu_samples():
            while j < m and self.frame_stamps_ns[j] < sample.stamp_ns:
                yield self.render_frame(j)
                j += 1
            yield sample
        while j < m:
            yield self.render_frame(j)
            j += 1

    def project(
        self, points_W: FloatArray, frame_index: int, cam_index: int, *, occlusion: bool = True
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Project world points into one image of one frame.

        Args:
            points_W: World points, shape (n, 3) [m].
            frame_index: Frame index.
            cam_index: 0 (cam0, left) or 1 (cam1, right).
            occlusion: Also require that no surface is in front of the point.

        Returns:
            (pixels (u, v), shape (n, 2) [px]; visible: in front (z > 0.1 m), inside the image,
            and unoccluded when asked, shape (n,)).
        """
        cam = self.camera(cam_index)
        T = self.camera_poses(cam_index, self.frame_times[frame_index : frame_index + 1])[0]
        pc = world_to_camera(np.asarray(points_W, dtype=np.float64), T)
        front = pc[:, 2] > 0.1
        uv = np.full((pc.shape[0], 2), np.nan)
        uv[front] = project_camera(pc[front], cam)
        inside = (
            front
            & (uv[:, 0] >= 0.0)
            & (uv[:, 0] <= cam.width - 1.0)
            & (uv[:, 1] >= 0.0)
            & (uv[:, 1] <= cam.height - 1.0)
        )
        if occlusion and np.any(inside):
            idx = np.flatnonzero(inside)
            rel = points_W[idx] - T[:3, 3]
            dist = np.linalg.norm(rel, axis=1)
            t_hit, _ = self.scene.intersect(T[:3, 3], rel / dist[:, None])
            inside[idx] = t_hit >= dist - 1e-4 - 1e-4 * dist
        return uv, inside

    def landmarks(self, n: int, seed: int = 0) -> FloatArray:
        """True 3D points on the scene's surfaces, shape (n, 3) [m]."""
        return self.scene.sample_surface_points(n, seed)

    def observations(
        self,
        points_W: FloatArray,
        *,
        pixel_noise: float = 0.0,
        rng: np.random.Generator | None = None,
        correlation: float = 0.0,
    ) -> list[FrameObservations]:
        """Stereo observations of known landmarks in every frame, without rendering.

        Args:
            points_W: Landmarks, shape (L, 3) [m] (e.g. from :meth:`landmarks`).
            pixel_noise: Standard deviation of Gaussian noise added to the pixels [px].
            rng: Generator for the noise (default: seeded from the sequence seed).
            correlation: Lag-1 correlation of each landmark's pixel error from frame to frame
                (a stationary AR(1) per landmark, camera and axis, std ``pixel_noise``) [-];
                0: independent errors. A KLT front end's errors have about 0.88.

        Returns:
            One entry per frame.
        """
        if not 0.0 <= correlation < 1.0:
            msg = f'observations: correlation must be in [0, 1), got {correlation:g}'
            raise ValueError(msg)
        rng = np.random.default_rng([self.seed, 11]) if rng is None else rng
        n = np.asarray(points_W).shape[0]
        err = np.zeros((2, n, 2))
        if pixel_noise > 0.0 and correlation > 0.0:
            err = rng.normal(0.0, pixel_noise, size=(2, n, 2))
        innov = pixel_noise * np.sqrt(1.0 - correlation**2)
        out = []
        for j in range(self.frame_stamps_ns.shape[0]):
            uvl, vl = self.project(points_W, j, 0)
            uvr, vr = self.project(points_W, j, 1)
            ids = np.flatnonzero(vl & vr)
            left, right = uvl[ids], uvr[ids]
            if pixel_noise > 0.0 and correlation > 0.0:
                if j > 0:
                    err = correlation * err + rng.normal(0.0, innov, size=err.shape)
                left = left + err[0, ids]
                right = right + err[1, ids]
            elif pixel_noise > 0.0:
                left = left + rng.normal(0.0, pixel_noise, size=left.shape)
                right = right + rng.normal(0.0, pixel_noise, size=right.shape)
            out.append(FrameObservations(j, int(self.frame_stamps_ns[j]), ids, left, right))
        return out

    def save_truth(self, path: str | Path) -> None:
        """Write the true scene, camera poses and IMU biases to an ``.npz`` file.

        Arrays: room_lo, room_hi, box_centers, box_half, box_yaw, seed (the :class:`Scene`);
        frame_stamps_ns (M,), T_WC0 and T_WC1 (M, 4, 4) camera-to-world poses;
        imu_stamps_ns (N,), gyro_bias and accel_bias (N, 3) (semi-real: the estimated
        constants), accel_markov (N, 3) when the IMU has that slow error; semi-real also
        imu_rotation_IB (3, 3) and imu_time_offset_s, the IMU against the given ground truth.
        """
        extra: dict[str, Any] = {}
        if self.imu.accel_markov is not None:
            extra['accel_markov'] = self.imu.accel_markov
        if self.alignment is not None:
            extra |= {
                'imu_rotation_IB': self.alignment.rotation_IB,
                'imu_time_offset_s': np.array(self.alignment.time_offset_s),
            }
        np.savez_compressed(
            path,
            **extra,
            **self.scene.arrays(),
            frame_stamps_ns=self.frame_stamps_ns,
            T_WC0=self.camera_poses(0),
            T_WC1=self.camera_poses(1),
            imu_stamps_ns=self.imu_stamps_ns,
            gyro_bias=self.imu.gyro_bias,
            accel_bias=self.imu.accel_bias,
        )


def make_sequence(
    trajectory: TrajectoryT | str | Path | None = None,
    *,
    start: float = 0.0,
    duration: float = 10.0,
    seed: int = 0,
    calibration: Calibration | None = None,
    imu_noise: bool = True,
    initial_bias: bool = True,
    photometric: Photometric | None = None,
    render: bool = True,
    name: str | None = None,
    imu: RecordedImu | str | Path | None = None,
    vibration: bool = True,
    imu_seed: int | None = None,
    accel_markov: tuple[float, float] | None = None,
    time_offset: float = 0.0,
    extrinsic_error: tuple[float, ...] | None = None,
) -> SimSequence:
    """Generate a synthetic EuRoC-like sequence in memory (nothing is written).

    With ``imu`` the sequence is semi-real (the module docstring says how it is made).

    Args:
        trajectory: A ground-truth trajectory (or a TUM / EuRoC state CSV file) to follow; None:
            the built-in procedural flight (:meth:`SplineMotion.procedural`).
        start: Window start after the trajectory's first pose [s] (ignored when procedural).
        duration: Window length [s].
        seed: Seed of the IMU noise, biases, scene layout, textures and the procedural flight.
        calibration: Camera + IMU calibration; default the packaged EuRoC calibration.
        imu_noise: Add EuRoC's white noise and bias random walks (and the vibration); an
            ``accel_markov`` error is added either way.
        initial_bias: Start from random biases (sigma ``GYRO_BIAS_SIGMA``,
            ``ACCEL_BIAS_SIGMA``); False: zero initial biases.
        photometric: Image noise, exposure changes, motion blur (default none).
        render: Whether :meth:`SimSequence.stream` includes rendered stereo frames.
        name: Short name; default the trajectory file's stem or ``procedural``.
        imu: A recorded IMU (:class:`~adf_vio.sim.realimu.RecordedImu`, an ``imu0/data.csv``
            or an ASL folder) to use instead of the synthetic one; needs ``trajectory``.
        vibration: Add the rotor vibration of a real MAV IMU to the synthetic one (with
            ``imu_noise``; :mod:`adf_vio.sim.vibration`, from its own generator).
        imu_seed: Seed of the synthetic IMU's white noise, biases and vibration instead of
            ``seed`` (None: ``seed``); the scene, textures, images and ground truth stay those
            of ``seed``: another draw of the IMU error along the same flight and images.
        accel_markov: ``(std [m/s^2], tau [s])`` of a slow, bounded accelerometer error
            (:func:`~adf_vio.sim.imu.gauss_markov`, from its own generator), the process the
            estimator models as ``c_a``; None (the default): none.
        time_offset, extrinsic_error: A rig's clock and extrinsic errors (:func:`_rig_errors`).

    Returns:
        The sequence.

    Raises:
        DataError: the trajectory file is unreadable or the window lies outside it (or, with
            ``imu``, outside the recording).
        ConfigError: the calibration's IMU is not the body frame, ``imu`` without a
            trajectory, or ``accel_markov`` with ``imu`` or with a negative std, a time that
            is not positive, or either not finite.
    """
    calibration = calibration if calibration is not None else _default_calibration()
    _check_arguments(calibration, duration, imu, imu_seed, accel_markov, trajectory)
    written = _rig_errors(calibration, time_offset, extrinsic_error)
    source = str(trajectory) if isinstance(trajectory, (str, Path)) else 'trajectory'
    if isinstance(trajectory, (str, Path)):
        name = name or Path(trajectory).stem
        trajectory = _read_trajectory(trajectory)
    room: tuple[FloatArray, FloatArray] | None = None
    truth: TrajectoryT | None = None
    alignment: ImuAlignment | None = None
    if trajectory is not None and imu is not None:
        motion, imu_data, imu_stamps_abs, truth, alignment = _semi_real(
            trajectory, imu, start, duration, source
        )
        frame_offsets = _frames_at_imu_stamps(motion, imu_stamps_abs, calibration)
    else:
        motion, room = _synthetic_motion(trajectory, start, duration, seed, source)
        errors = _ImuErrors(imu_noise, initial_bias, vibration, accel_markov)
        imu_data, imu_stamps_abs, frame_offsets = _synthetic_imu(
            motion, duration, calibration, seed if imu_seed is None else imu_seed, errors
        )
    name = name or ('procedural' if trajectory is None else 'sim')
    scene = _scene(motion, calibration, duration, seed, room)
    _log_summary(name, duration, imu_stamps_abs, frame_offsets, scene, recorded=imu is not None)
    return SimSequence(
        motion=motion,
        scene=scene,
        calibration=calibration,
        imu=imu_data,
        imu_stamps_ns=imu_stamps_abs,
        frame_times=np.asarray(frame_offsets * 1e-9, dtype=np.float64),
        frame_stamps_ns=motion.t0_ns + frame_offsets - round(time_offset * 1e9),
        photometric=photometric or Photometric(),
        seed=seed,
        render=render,
        name=name,
        truth=truth,
        alignment=alignment,
        time_offset_s=float(time_offset),
        written_calibration=written,
    )


def _default_calibration() -> Calibration:
    from adf_vio.io.calibration import default_calibration

    return default_calibration()


def _rig_errors(
    calibration: Calibration, time_offset: float, error: tuple[float, ...] | None
) -> Calibration | None:
    """Check the time offset (finite, at most 1 s: the camera stamps are ``time_offset``
    before the images' time, ``td = +time_offset`` on the IMU clock, the images and the IMU
    stay true); the calibration to write with the extrinsic error (or None without one).

    ``error`` is ``(rx, ry, rz [deg], tx, ty, tz [m])``, a body-frame error ``E`` (rotation
    ``from_euler('xyz', (rx, ry, rz), degrees=True)``): the sensor files get
    ``T_BS = E T_BS_true`` for both cameras, the images are rendered with the true ``T_BS``.
    """
    if not (np.isfinite(time_offset) and abs(time_offset) <= 1.0):
        msg = f'simulate: the time offset must be finite and at most 1 s, got {time_offset:g}'
        raise ConfigError(msg)
    return _with_extrinsic_error(calibration, error)


def extrinsic_error_matrix(error: tuple[float, ...]) -> FloatArray:
    """The 4x4 body-frame error ``E`` of ``(rx, ry, rz [deg], tx, ty, tz [m])``."""
    from scipy.spatial.transform import Rotation

    e = np.asarray(error, dtype=np.float64)
    if e.shape != (6,) or not np.all(np.isfinite(e)) or np.abs(e[:3]).max() > 45.0:
        msg = (
            'simulate: the extrinsic error is 6 finite numbers RX RY RZ [deg] (at most 45) '
            f'TX TY TZ [m], got {list(error)}'
        )
        raise ConfigError(msg)
    E = np.eye(4)
    E[:3, :3] = Rotation.from_euler('xyz', e[:3], degrees=True).as_matrix()
    E[:3, 3] = e[3:]
    return E


def _with_extrinsic_error(
    calibration: Calibration, error: tuple[float, ...] | None
) -> Calibration | None:
    """The calibration with ``T_BS = E T_BS`` for both cameras, or None without an error."""
    if error is None:
        return None
    E = extrinsic_error_matrix(error)
    return dataclasses.replace(
        calibration,
        cam0=dataclasses.replace(calibration.cam0, T_BS=E @ calibration.cam0.T_BS),
        cam1=dataclasses.replace(calibration.cam1, T_BS=E @ calibration.cam1.T_BS),
    )


def _read_trajectory(path: str | Path) -> TrajectoryT:
    from adf_vio.io.trajectory import read_trajectory

    return read_trajectory(path)


def _synthetic_motion(
    trajectory: TrajectoryT | None, start: float, duration: float, seed: int, source: str
) -> tuple[SplineMotion, tuple[FloatArray, FloatArray] | None]:
    """The motion of a synthetic-IMU sequence, and the room's bounds for the procedural one."""
    if trajectory is None:
        motion = SplineMotion.procedural(duration, seed, t0_ns=PROCEDURAL_T0_NS)
        return motion, procedural_room_bounds()
    return SplineMotion.from_trajectory(trajectory, start, duration, source=source), None


def _frames_at_imu_stamps(
    motion: SplineMotion, imu_stamps_ns: NDArray[np.int64], calibration: Calibration
) -> NDArray[np.int64]:
    """A recorded IMU's frames: at every n-th of its stamps (the camera rate), as offsets from
    the window start [ns]."""
    step = round(calibration.imu.rate_hz / calibration.cam0.rate_hz)
    offsets: NDArray[np.int64] = imu_stamps_ns[::step] - motion.t0_ns
    return offsets


def _log_summary(
    name: str,
    duration: float,
    imu_stamps_ns: NDArray[np.int64],
    frame_offsets: NDArray[np.int64],
    scene: Scene,
    *,
    recorded: bool,
) -> None:
    logger.info(
        'simulated %s: %.1f s, %d IMU samples%s, %d stereo frames, %d boxes in a %.1f x %.1f x '
        '%.1f m room',
        name,
        duration,
        imu_stamps_ns.shape[0],
        ' (recorded)' if recorded else '',
        frame_offsets.shape[0],
        scene.n_boxes,
        *(scene.room_hi - scene.room_lo),
    )


def _check_arguments(  # noqa: PLR0917 (make_sequence's arguments, in its order)
    calibration: Calibration,
    duration: float,
    imu: Any,
    imu_seed: int | None,
    accel_markov: tuple[float, float] | None,
    trajectory: Any,
) -> None:
    """Refuse the arguments of :func:`make_sequence` that cannot make a sequence."""
    if duration <= 0.0:
        msg = f'simulate: duration must be positive, got {duration:g} s'
        raise DataError(msg)
    if not np.allclose(calibration.imu.T_BS, np.eye(4)):
        msg = 'simulate: the IMU must be the body frame (imu0 T_BS = identity, as on EuRoC)'
        raise ConfigError(msg)
    if imu is not None and imu_seed is not None:
        msg = 'simulate: an IMU seed draws a synthetic IMU; a recorded IMU (--imu) has its own'
        raise ConfigError(msg)
    if accel_markov is not None:
        if imu is not None:
            msg = 'simulate: a slow accelerometer error is for a synthetic IMU, not a recorded one'
            raise ConfigError(msg)
        from adf_vio.sim.imu import markov_parameters_ok

        std, tau = (float(v) for v in accel_markov)
        if not markov_parameters_ok(std, tau):
            msg = (
                'simulate: the slow accelerometer error needs std >= 0 and tau > 0, got '
                f'{std:g} and {tau:g}'
            )
            raise ConfigError(msg)
    if imu is not None and trajectory is None:
        msg = 'simulate: a recorded IMU (--imu) needs the trajectory of its flight (--trajectory)'
        raise ConfigError(msg)


@dataclass(frozen=True)
class _ImuErrors:
    """Which errors the synthetic IMU gets (the arguments of :func:`make_sequence`)."""

    noise: bool
    initial_bias: bool
    vibration: bool
    accel_markov: tuple[float, float] | None


def _synthetic_imu(
    motion: SplineMotion,
    duration: float,
    calibration: Calibration,
    rng_seed: int,
    errors: _ImuErrors,
) -> tuple[ImuData, NDArray[np.int64], NDArray[np.int64]]:
    """The synthetic IMU along ``motion``: its data, absolute stamps [ns], and the frames'
    offsets from the window start [ns]."""
    imu_cal = calibration.imu
    cam_dt_ns = round(1e9 / calibration.cam0.rate_hz)
    dt_ns = round(1e9 / imu_cal.rate_hz)
    n_imu = round(duration * 1e9 / dt_ns)
    imu_stamps = np.arange(n_imu, dtype=np.int64) * dt_ns
    n_frames = int(np.floor(duration * 1e9 / cam_dt_ns + 1e-6))
    frame_offsets = np.arange(n_frames, dtype=np.int64) * cam_dt_ns
    rng = np.random.default_rng(rng_seed)
    bg0 = rng.normal(0.0, GYRO_BIAS_SIGMA, 3) if errors.initial_bias else np.zeros(3)
    ba0 = rng.normal(0.0, ACCEL_BIAS_SIGMA, 3) if errors.initial_bias else np.zeros(3)
    imu_data = synthesize_imu(
        motion,
        np.asarray(imu_stamps * 1e-9, dtype=np.float64),
        imu_cal,
        rng,
        noise=errors.noise,
        gyro_bias0=bg0,
        accel_bias0=ba0,
    )
    if errors.noise and errors.vibration:
        from adf_vio.sim.vibration import default_vibration, vibration_noise

        vg, va = vibration_noise(
            default_vibration(), n_imu, imu_cal.rate_hz, np.random.default_rng([rng_seed, 23])
        )
        imu_data = dataclasses.replace(
            imu_data, gyro=imu_data.gyro + vg, accel=imu_data.accel + va
        )
    if errors.accel_markov is not None:
        from adf_vio.sim.imu import gauss_markov

        std, tau = errors.accel_markov
        c = gauss_markov(
            n_imu, imu_cal.rate_hz, float(std), float(tau), np.random.default_rng([rng_seed, 29])
        )
        imu_data = dataclasses.replace(imu_data, accel=imu_data.accel + c, accel_markov=c)
    return imu_data, motion.t0_ns + imu_stamps, frame_offsets


def _scene(
    motion: SplineMotion,
    calibration: Calibration,
    duration: float,
    seed: int,
    room: tuple[FloatArray, FloatArray] | None,
) -> Scene:
    """The room and boxes around the body's and both cameras' paths (0.1 s beyond the window)."""
    t_path = np.arange(-0.1, duration + 0.1, 0.01)
    body = motion.pose_matrix(t_path)
    path_pts = [body[:, :3, 3]]
    for cam in (calibration.cam0, calibration.cam1):
        path_pts.append(T_WC(body, cam)[:, :3, 3])
    return Scene.around_path(np.concatenate(path_pts), seed, room=room)


def _semi_real(
    trajectory: TrajectoryT,
    imu: RecordedImu | str | Path,
    start: float,
    duration: float,
    source: str,
) -> tuple[SplineMotion, ImuData, NDArray[np.int64], TrajectoryT, ImuAlignment]:
    """The motion, IMU data, stamps, ground truth and alignment of a semi-real window."""
    from adf_vio.sim.realimu import estimate_alignment, to_imu_frame

    rec = imu if isinstance(imu, RecordedImu) else RecordedImu.load(imu)
    total = (int(trajectory.stamps_ns[-1]) - int(trajectory.stamps_ns[0])) * 1e-9
    if start < 0.0 or start + duration > total + 1e-6:
        msg = (
            f'{source}: window start={start:g} s duration={duration:g} s is outside the '
            f'trajectory (0 to {total:.3f} s)'
        )
        raise DataError(msg)
    alignment = estimate_alignment(rec, trajectory, source=source)
    logger.info('%s: %s', rec.source, alignment.summary())
    gt = to_imu_frame(trajectory, alignment)
    t_lo = int(gt.stamps_ns[0]) + round(start * 1e9)
    window = rec.between(t_lo, t_lo + round(duration * 1e9))
    if len(window) < 20:
        msg = (
            f'{rec.source}: the window {start:g} s + {duration:g} s after the first pose of '
            f'{source} holds {len(window)} IMU samples; the recording and the trajectory do '
            'not overlap there'
        )
        raise DataError(msg)
    t0_ns = int(window.stamps_ns[0])
    last_ns = int(window.stamps_ns[-1])
    span = (last_ns - t0_ns) * 1e-9
    if t0_ns < gt.stamps_ns[0] or last_ns > gt.stamps_ns[-1]:
        msg = (
            f'{source}: the ground truth does not cover the window {start:g} s + {duration:g} s '
            f'of {rec.source}'
        )
        raise DataError(msg)
    # the motion's t = 0 is the window's first IMU stamp (exact in ns)
    motion = SplineMotion.from_trajectory(
        gt,
        (t0_ns - int(gt.stamps_ns[0])) * 1e-9,
        min(span + 1e-6, (int(gt.stamps_ns[-1]) - t0_ns) * 1e-9),
        knot_spacing=REAL_KNOT_SPACING,
        source=source,
    )
    motion = dataclasses.replace(motion, t0_ns=t0_ns)
    t = np.asarray((window.stamps_ns - t0_ns) * 1e-9, dtype=np.float64)
    n = t.shape[0]
    accel_bias = np.mean(window.accel - motion.specific_force(t), axis=0)
    data = ImuData(
        t,
        window.gyro,
        window.accel,
        np.tile(alignment.gyro_bias, (n, 1)),
        np.tile(accel_bias, (n, 1)),
    )
    keep = (gt.stamps_ns >= t0_ns) & (gt.stamps_ns <= last_ns)
    stamps = gt.stamps_ns[keep]
    # TUM files have no velocities: the spline's
    t_gt = np.asarray((stamps - t0_ns) * 1e-9, dtype=np.float64)
    vel = motion.velocity(t_gt) if gt.velocities is None else gt.velocities[keep]
    truth = TrajectoryT(stamps, gt.positions[keep], gt.orientations_wxyz[keep], vel)
    return motion, data, window.stamps_ns, truth, alignment
