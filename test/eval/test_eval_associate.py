"""Timestamp association: nearest stamp within a tolerance, from the shorter trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from adf_vio.eval.associate import associate, associate_trajectories, matching_indices
from adf_vio.eval.errors import AssociationError
from adf_vio.io.types import Trajectory

MS = 1_000_000


def _traj(stamps_ns: list[int] | np.ndarray) -> Trajectory:
    s = np.asarray(stamps_ns, dtype=np.int64)
    n = s.size
    return Trajectory(
        stamps_ns=s,
        positions=np.arange(3 * n, dtype=np.float64).reshape(n, 3),
        orientations_wxyz=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
    )


def test_each_stamp_pairs_with_the_nearest_within_the_tolerance() -> None:
    i1, i2 = matching_indices(
        np.array([0, 12 * MS, 30 * MS, 100 * MS]), np.array([1 * MS, 11 * MS, 28 * MS, 50 * MS])
    )
    assert i1.tolist() == [0, 1, 2]
    assert i2.tolist() == [0, 1, 2]


def test_a_tie_goes_to_the_earlier_stamp() -> None:
    _, i2 = matching_indices(np.array([5 * MS]), np.array([0, 10 * MS]))
    assert i2.tolist() == [0]


def test_the_tolerance_is_inclusive() -> None:
    i1, _ = matching_indices(np.array([10 * MS, 21 * MS]), np.array([0]), max_diff_ns=10 * MS)
    assert i1.tolist() == [0]


def test_association_starts_from_the_shorter_trajectory() -> None:
    ref = _traj(np.arange(0, 1000 * MS, 5 * MS))
    est = _traj(np.arange(2 * MS, 1000 * MS, 50 * MS))
    assoc = associate(ref, est)
    assert len(assoc) == len(est)
    np.testing.assert_array_equal(assoc.est_indices, np.arange(len(est)))
    diffs = ref.stamps_ns[assoc.ref_indices] - est.stamps_ns[assoc.est_indices]
    assert np.all(np.abs(diffs) <= 3 * MS)


def test_associated_trajectories_have_equal_length() -> None:
    ref = _traj(np.arange(0, 100 * MS, 5 * MS))
    est = _traj(np.arange(50 * MS, 300 * MS, 25 * MS))
    r, e, assoc = associate_trajectories(ref, est)
    assert len(r) == len(e) == len(assoc) == 3  # 50, 75 and 100 ms (5 ms from 95 ms)


def test_trajectories_without_common_stamps_are_an_error() -> None:
    with pytest.raises(AssociationError, match=r'no matching time stamps .* within 10 ms'):
        associate(_traj([0, 1 * MS]), _traj([500 * MS, 600 * MS]))


def test_a_negative_tolerance_is_an_error() -> None:
    with pytest.raises(AssociationError, match='>= 0'):
        associate(_traj([0]), _traj([0]), max_diff_ns=-1)
