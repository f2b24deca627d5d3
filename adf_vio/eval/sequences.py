"""The three standard synthetic sequences of the bench, generated through the simulator.

EuRoC-like stereo-inertial sequences that follow real EuRoC flights (the ground truths in
``../shared/data/euroc/groundtruth``, or any folder holding those files), 60 s each:
MH_01_easy from 20 s after its start (after take-off), V1_02_medium and V2_01_easy from 10 s.
They are written as ASL folders under ``DIR/sequences/<name>`` and reused when the folder was
made with the same parameters (``sim.json``).
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

from adf_vio.errors import ConfigError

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
    """

    name: str
    groundtruth_file: str
    start_s: float
    duration_s: float = 60.0
    seed: int = 0


#: The bench's default synthetic sequences.
STANDARD_SEQUENCES: tuple[StandardSequence, ...] = (
    StandardSequence('MH_01_easy', 'MH_01_easy.txt', 20.0),
    StandardSequence('V1_02_medium', 'V1_02_medium.csv', 10.0),
    StandardSequence('V2_01_easy', 'V2_01_easy.csv', 10.0),
)


def default_groundtruth_dir() -> Path:
    """``../shared/data/euroc/groundtruth`` next to the repository (dev and CI machines)."""
    return Path(__file__).resolve().parents[2].parent / 'shared' / 'data' / 'euroc' / 'groundtruth'


def generate(
    spec: StandardSequence, folder: Path, groundtruth_dir: Path, progress: bool | None = None
) -> Path:
    """Generate one sequence as an ASL folder (or reuse an identical cached one).

    Args:
        spec: What to generate.
        folder: The ASL folder to write (``folder/mav0``).
        groundtruth_dir: Folder holding ``spec.groundtruth_file``.
        progress: Show a tqdm bar over the rendered frames (None: only on a TTY).

    Returns:
        ``folder``.

    Raises:
        ConfigError: The trajectory file is missing.
        DataError: The simulator cannot follow the trajectory window.
    """
    from tqdm import tqdm

    from adf_vio.io.asl import AslWriter
    from adf_vio.io.types import StereoFrame
    from adf_vio.sim import make_sequence

    source = groundtruth_dir / spec.groundtruth_file
    if not source.is_file():
        msg = (
            f'{source}: trajectory to simulate not found; pass --sim-trajectories with the EuRoC '
            'ground-truth files (MH_01_easy.txt, V1_02_medium.csv, V2_01_easy.csv)'
        )
        raise ConfigError(msg)
    params = {**asdict(spec), 'source': str(source.resolve())}
    stamp = folder / 'sim.json'
    if stamp.is_file() and json.loads(stamp.read_text()) == params:
        _log.info('%s: reusing the cached sequence', folder)
        return folder
    seq = make_sequence(
        source, start=spec.start_s, duration=spec.duration_s, seed=spec.seed, name=spec.name
    )
    n_frames = int(seq.frame_stamps_ns.shape[0])
    disable = None if progress is None else not progress  # None: tqdm's own TTY check
    bar = tqdm(total=n_frames, desc=f'simulate {spec.name}', unit='frame', disable=disable)
    folder.mkdir(parents=True, exist_ok=True)
    stamp.unlink(missing_ok=True)
    with AslWriter(folder, seq.calibration, overwrite=True) as writer:
        for item in seq.stream():
            if isinstance(item, StereoFrame):
                writer.write_stereo(item)
                bar.update()
            else:
                writer.write_imu(item)
        writer.write_groundtruth(seq.groundtruth())
    bar.close()
    stamp.write_text(json.dumps(params, indent=1) + '\n')
    return folder
