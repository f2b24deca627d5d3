"""Shared fixtures: paths to the repo, the shared data, and per-test ROS domains."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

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
