"""The three standard synthetic sequences of the bench, generated through the simulator.

EuRoC-like stereo-inertial sequences that follow real EuRoC flights (the ground truths in
``../shared/data/euroc/groundtruth``, or any folder holding those files), 60 s each:
MH_01_easy from 20 s after its start (after take-off), V1_02_medium and V2_01_easy from 10 s.
They are written as ASL folders under ``DIR/sequences/<name>`` and reused when the folder was
made with the same parameters (``sim.json``). The synthetic IMU carries the rotor vibration
of a real MAV (:mod:`adf_vio.sim.vibration`).

- :data:`HARD_SEQUENCES`: the same flights with EuRoC-like image defects
  (:meth:`adf_vio.sim.render.Photometric.hard`: noise 3 grey levels, exposure drift and steps
  differing between the cameras, vignetting, 5 ms motion blur); derived from the plain
  sequence's images when it is cached (:meth:`adf_vio.sim.SimSequence.harden_frame`, a few
  percent of the rendering cost).
- :data:`SEMI_REAL_SEQUENCES`: the real EuRoC V1_01_easy IMU (``../shared/data/euroc/
  V1_01_easy_imu``) with images rendered along its ground truth, two 60 s windows (from
  0 s: at rest, then taking off; from 60 s: in flight).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from adf_vio.errors import ConfigError

if TYPE_CHECKING:
    from adf_vio.io.types import ImuSample, StereoFrame

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StandardSequence:
    """A synthetic sequence to generate.

    Attributes:
        name: Folder and table column name.
        groundtruth_file: File name of the trajectory to follow.
        start_s: Window start after the trajectory's first pose [s].
        duration_s: Window length [s].
        seed: Simulator seed.
        imu_file: A recorded IMU of the flight (relative to the same folder as
            ``groundtruth_file``): a semi-real sequence; None: the synthetic IMU.
        hard: EuRoC-like image defects (:meth:`~adf_vio.sim.render.Photometric.hard`).
        vibration: Rotor vibration on the synthetic IMU.
        imu_seed: Another draw of the synthetic IMU's error (white noise, biases, vibration)
            along the same flight and images (None: the one of ``seed``).
        accel_markov: ``(std [m/s^2], tau [s])`` of a slow accelerometer error on the
            synthetic IMU (:func:`~adf_vio.sim.make_sequence`); None: none.
        time_offset_s: Camera stamps this much before the images' time (``td``,
            :func:`~adf_vio.sim.make_sequence`'s ``time_offset``) [s].
        extrinsic_error: ``(rx, ry, rz [deg], tx, ty, tz [m])`` written into the sensor
            files' ``T_BS`` (:func:`~adf_vio.sim.make_sequence`); None: none.
    """

    name: str
    groundtruth_file: str
    start_s: float
    duration_s: float = 60.0
    seed: int = 0
    imu_file: str | None = None
    hard: bool = False
    vibration: bool = True
    imu_seed: int | None = None
    accel_markov: tuple[float, float] | None = None
    time_offset_s: float = 0.0
    extrinsic_error: tuple[float, ...] | None = None


#: The bench's default synthetic sequences.
STANDARD_SEQUENCES: tuple[StandardSequence, ...] = (
    StandardSequence('MH_01_easy', 'MH_01_easy.txt', 20.0),
    StandardSequence('V1_02_medium', 'V1_02_medium.csv', 10.0),
    StandardSequence('V2_01_easy', 'V2_01_easy.csv', 10.0),
)


#: The hard variants of the standard sequences.
HARD_SEQUENCES: tuple[StandardSequence, ...] = tuple(
    StandardSequence(f'{s.name}_hard', s.groundtruth_file, s.start_s, hard=True)
    for s in STANDARD_SEQUENCES
)

#: The semi-real sequences (relative to ``../shared/data/euroc``).
SEMI_REAL_SEQUENCES: tuple[StandardSequence, ...] = tuple(
    StandardSequence(
        f'V1_01_real_imu_{int(start)}',
        'V1_01_easy_imu/groundtruth.txt',
        start,
        imu_file='V1_01_easy_imu/imu0/data.csv',
    )
    for start in (0.0, 60.0)
)


def default_groundtruth_dir() -> Path:
    """``../shared/data/euroc/groundtruth`` next to the repository (dev and CI machines)."""
    return Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'euroc' / 'groundtruth'


def generate(
    spec: StandardSequence,
    folder: Path,
    groundtruth_dir: Path,
    progress: bool | None = None,
    plain: Path | None = None,
) -> Path:
    """Generate one sequence as an ASL folder (or reuse an identical cached one).

    Args:
        spec: What to generate.
        folder: The ASL folder to write (``folder/mav0``).
        groundtruth_dir: Folder holding ``spec.groundtruth_file`` (and ``spec.imu_file``).
        progress: Show a tqdm bar over the rendered frames (None: only on a TTY).
        plain: For a hard spec or one with an ``imu_seed`` or ``accel_markov``, the folder
            of the same spec without them: when it holds that sequence (its ``sim.json``),
            its images are taken (and hardened for a hard spec) instead of rendered.

    Returns:
        ``folder``.

    Raises:
        ConfigError: The trajectory file is missing.
        DataError: The simulator cannot follow the trajectory window.
    """
    from tqdm import tqdm

    from adf_vio.io import open_dataset
    from adf_vio.io.asl import AslWriter
    from adf_vio.io.types import StereoFrame
    from adf_vio.sim import Photometric, make_sequence

    source = groundtruth_dir / spec.groundtruth_file
    if not source.is_file():
        msg = (
            f'{source}: trajectory to simulate not found; pass --sim-trajectories with the EuRoC '
            'ground-truth files (MH_01_easy.txt, V1_02_medium.csv, V2_01_easy.csv)'
        )
        raise ConfigError(msg)
    params = _params(spec, source)
    stamp = folder / 'sim.json'
    if stamp.is_file() and json.loads(stamp.read_text()) == params:
        _log.info('%s: reusing the cached sequence', folder)
        return folder
    imu = None
    if spec.imu_file is not None:
        imu = groundtruth_dir / spec.imu_file
        if not imu.is_file():
            msg = f'{imu}: recorded IMU of the semi-real sequence {spec.name} not found'
            raise ConfigError(msg)
    seq = make_sequence(
        source,
        start=spec.start_s,
        duration=spec.duration_s,
        seed=spec.seed,
        name=spec.name,
        imu=imu,
        vibration=spec.vibration,
        photometric=Photometric.hard() if spec.hard else None,
        imu_seed=spec.imu_seed,
        accel_markov=spec.accel_markov,
        time_offset=spec.time_offset_s,
        extrinsic_error=spec.extrinsic_error,
    )
    stream: Iterator[ImuSample | StereoFrame] = seq.stream()
    derived = (
        spec.hard
        or spec.imu_seed is not None
        or spec.accel_markov is not None
        or spec.time_offset_s != 0.0
        or spec.extrinsic_error is not None
    )
    if derived and plain is not None and _same_plain(spec, plain, source):
        _log.info(
            '%s: %s the images of %s', spec.name, 'hardening' if spec.hard else 'taking', plain
        )
        stream = _with_frames_of(seq, open_dataset(plain), harden=spec.hard)
    n_frames = int(seq.frame_stamps_ns.shape[0])
    disable = None if progress is None else not progress  # None: tqdm's own TTY check
    bar = tqdm(total=n_frames, desc=f'simulate {spec.name}', unit='frame', disable=disable)
    folder.mkdir(parents=True, exist_ok=True)
    stamp.unlink(missing_ok=True)
    with AslWriter(folder, seq.sensor_calibration, overwrite=True) as writer:
        for item in stream:
            if isinstance(item, StereoFrame):
                writer.write_stereo(item)
                bar.update()
            else:
                writer.write_imu(item)
        writer.write_groundtruth(seq.groundtruth())
    bar.close()
    stamp.write_text(json.dumps(params, indent=1) + '\n')
    return folder


def _params(spec: StandardSequence, source: Path) -> dict[str, Any]:
    """What ``sim.json`` records of a spec (no ``imu_seed`` or ``accel_markov`` key without
    one, as before they existed, so that the sequences cached then are still found)."""
    params = {**asdict(spec), 'source': str(source.resolve())}
    for key in ('imu_seed', 'accel_markov', 'extrinsic_error'):
        if params[key] is None:
            del params[key]
    if params['time_offset_s'] == 0.0:
        del params['time_offset_s']
    if spec.extrinsic_error is not None:
        params['extrinsic_error'] = [float(v) for v in spec.extrinsic_error]
    if spec.accel_markov is not None:
        params['accel_markov'] = [float(v) for v in spec.accel_markov]  # as JSON reads it back
    return params


def _same_plain(spec: StandardSequence, plain: Path, source: Path) -> bool:
    """Whether ``plain`` holds ``spec`` without the hard effects and the IMU seed (its
    sim.json)."""
    stamp = plain / 'sim.json'
    if not stamp.is_file():
        return False
    want = _params(spec, source)
    got = json.loads(stamp.read_text())
    want.pop('name'), got.pop('name', None)
    if got.pop('hard', False):  # a hard folder is no plain one (its images are hardened)
        return False
    want.pop('hard')
    # the IMU comes from the new sequence
    want.pop('vibration'), got.pop('vibration', None)
    for key in ('imu_seed', 'accel_markov', 'time_offset_s', 'extrinsic_error'):
        want.pop(key, None), got.pop(key, None)
    return bool(got == want)


def _with_frames_of(seq: Any, plain: Any, harden: bool) -> Iterator[ImuSample | StereoFrame]:
    """The sequence's IMU with the plain sequence's frames (hardened if ``harden``), in time
    order."""
    from adf_vio.io.types import StereoFrame

    # the plain frames' stamps are the images' times: with a time offset, restamped earlier
    shift = round(seq.time_offset_s * 1e9)
    stamps = seq.frame_stamps_ns
    index = {int(s) + shift: j for j, s in enumerate(stamps)}
    frames = (
        StereoFrame(int(stamps[index[f.stamp_ns]]), f.left, f.right)
        for f in plain.stream()
        if isinstance(f, StereoFrame)
    )

    def frame(f: StereoFrame) -> StereoFrame:
        return seq.harden_frame(f, index[f.stamp_ns + shift]) if harden else f

    pending = next(frames, None)
    for sample in seq.imu_samples():
        while pending is not None and pending.stamp_ns < sample.stamp_ns:
            yield frame(pending)
            pending = next(frames, None)
        yield sample
    while pending is not None:
        yield frame(pending)
        pending = next(frames, None)
