"""The estimator on the real EuRoC V1_01_easy snippet (start from rest, gravity, drift)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adf_vio.geometry.quaternion import rotate
from adf_vio.io import open_dataset
from adf_vio.run.runner import groundtruth_of, run_dataset
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.options import Options


@pytest.mark.slow
def test_real_snippet_starts_at_rest_with_gravity_within_a_degree_and_little_drift(
    euroc_micro: Path,
) -> None:
    ds = open_dataset(euroc_micro)
    est = Estimator(Options(), ds.calibration)
    res = run_dataset(ds, est.options, progress=False, estimator=est)
    assert est.start_static
    assert res.resets == []
    assert len(res.trajectory) >= 90
    assert res.status_counts.get('tracking', 0) >= 90
    gt = groundtruth_of(ds)
    assert gt is not None
    # gravity direction in the body frame, estimate vs ground truth, at every frame
    up = np.array([0.0, 0.0, 1.0])
    idx = np.searchsorted(gt.stamps_ns, res.trajectory.stamps_ns).clip(0, len(gt) - 1)
    angles = []
    for q_est, q_gt in zip(
        res.trajectory.orientations_wxyz, gt.orientations_wxyz[idx], strict=True
    ):
        g_est = rotate(q_est * np.array([1, -1, -1, -1]), up)
        g_gt = rotate(q_gt * np.array([1, -1, -1, -1]), up)
        angles.append(np.degrees(np.arccos(np.clip(g_est @ g_gt, -1.0, 1.0))))
    assert max(angles) < 1.0
    # drift: displacement from the first pose, estimate against ground truth
    p = res.trajectory.positions
    d_est = np.linalg.norm(p - p[0], axis=1)
    d_gt = np.linalg.norm(gt.positions[idx] - gt.positions[idx[0]], axis=1)
    assert np.max(np.abs(d_est - d_gt)) < 0.05
    assert np.all(np.isfinite(res.covariances))
    assert np.all(np.linalg.eigvalsh(res.covariances) > 0)
