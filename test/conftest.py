"""Shared fixtures: paths to the repo, the shared data, and per-test ROS domains."""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / 'shared' / 'data'
EUROC_MICRO = SHARED_DATA / 'euroc' / 'V1_01_easy_micro'
GROUNDTRUTH = SHARED_DATA / 'euroc' / 'groundtruth'

# ADF_VIO_TEST_DOMAIN_BASE gives concurrent pytest runs on one machine (several checkouts)
# disjoint domain ranges; by default the range follows the process id.
_domains = itertools.count(
    int(os.environ.get('ADF_VIO_TEST_DOMAIN_BASE', 10 + (os.getpid() % 50) * 3))
)


@pytest.fixture
def euroc_micro() -> Path:
    """The real EuRoC V1_01_easy snippet; skips when ../shared/data is absent."""
    if not EUROC_MICRO.is_dir():
        pytest.skip(f'shared EuRoC snippet not found at {EUROC_MICRO} (only on dev/CI machines)')
    return EUROC_MICRO


@pytest.fixture
def groundtruth_dir() -> Path:
    """The real EuRoC ground-truth trajectories; skips when ../shared/data is absent."""
    if not GROUNDTRUTH.is_dir():
        pytest.skip(f'shared EuRoC ground truth not found at {GROUNDTRUTH}')
    return GROUNDTRUTH


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A ROS_DOMAIN_ID of this test's own, set in the environment (inherited by children)."""
    domain = next(_domains) % 200 + 1
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    return domain


@pytest.fixture(scope='session')
def sim_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s synthetic stereo-inertial ROS 2 bag (procedural flight, seed 3), mono8 images.

    Session-scoped: rendering it takes tens of seconds on a loaded machine.
    """
    from adf_vio.io.bag import BagWriter
    from adf_vio.sim.sequence import make_sequence

    seq = make_sequence(duration=1.0, seed=3)
    bag = tmp_path_factory.mktemp('sim') / 'seq_bag'
    with BagWriter(bag, calibration=seq.calibration) as w:
        _write_items(w, seq.stream())
    return bag


def _write_items(writer: Any, items: Any) -> None:
    """Each item through a bag or ASL writer: stereo frames and IMU samples."""
    from adf_vio.io.types import StereoFrame

    for item in items:
        if isinstance(item, StereoFrame):
            writer.write_stereo(item)
        else:
            writer.write_imu(item)


@pytest.fixture
def sim_asl(sim_bag: Path, tmp_path: Path) -> Path:
    """:func:`sim_bag` written as an ASL folder of this test's own (PNG images; a test may
    damage them)."""
    from adf_vio.io import open_dataset
    from adf_vio.io.asl import AslWriter

    src = open_dataset(sim_bag)
    root = tmp_path / 'asl'
    with AslWriter(root, src.calibration) as w:
        _write_items(w, src.stream())
    return root


@pytest.fixture
def plain_sim_flight(tmp_path: Path) -> tuple[object, Path]:
    """A 0.5 s bench sequence of a procedural flight written as a trajectory file, and its
    generated folder (``tmp_path / 'flight'``): the plain images that IMU draws and variants
    take."""
    from adf_vio.experiments.sequences import StandardSequence, generate
    from adf_vio.io import write_tum
    from adf_vio.sim import make_sequence

    flight = make_sequence(None, duration=3.0, render=False).groundtruth()
    write_tum(tmp_path / 'flight.txt', flight)
    spec = StandardSequence('flight', 'flight.txt', 0.5, duration_s=0.5)
    return spec, generate(spec, tmp_path / 'flight', tmp_path, progress=False)
