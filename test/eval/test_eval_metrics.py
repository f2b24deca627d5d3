"""ATE, RPE and NEES on synthetic trajectories with known errors, and against evo in memory."""

from __future__ import annotations

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync as evo_sync
from evo.core.trajectory import PoseTrajectory3D
from scipy.spatial.transform import Rotation

from adf_vio.errors import ConfigError, DataError
from adf_vio.eval.metrics import ErrorStats, ate, nees, pose_nees, rpe, rpe_synced
from adf_vio.io.types import Trajectory

MS = 1_000_000


def _helix(n: int = 400, seed: int = 0) -> Trajectory:
    t = np.linspace(0.0, 20.0, n)
    pos = np.stack([3 * np.cos(0.5 * t), 2 * np.sin(0.5 * t), 0.1 * t], axis=1)
    rot = Rotation.from_euler('zyx', np.stack([0.5 * t, 0.1 * np.sin(t), 0.05 * t], 1))
    return Trajectory(
        stamps_ns=(1_000_000_000 + t * 1e9).astype(np.int64),
        positions=pos,
        orientations_wxyz=rot.as_quat(scalar_first=True),
    )


def _moved(traj: Trajectory, seed: int, noise: float = 0.0) -> Trajectory:
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed)
    t = rng.normal(size=3)
    pos = R.apply(traj.positions) + t + rng.normal(scale=noise, size=traj.positions.shape)
    q = (R * Rotation.from_quat(traj.orientations_wxyz, scalar_first=True)).as_quat(
        scalar_first=True
    )
    return Trajectory(traj.stamps_ns + 1 * MS, pos, q)


def _evo(traj: Trajectory) -> PoseTrajectory3D:
    return PoseTrajectory3D(
        positions_xyz=traj.positions.copy(),
        orientations_quat_wxyz=traj.orientations_wxyz.copy(),
        timestamps=traj.stamps_ns * 1e-9,
    )


def test_a_rigidly_moved_copy_has_zero_ate_after_se3_alignment() -> None:
    gt = _helix()
    result = ate(gt, _moved(gt, 1))
    assert result.stats.rmse < 1e-9
    assert result.stats.count == len(gt)


def test_without_alignment_the_ate_of_a_shifted_copy_is_the_shift() -> None:
    gt = _helix()
    est = Trajectory(gt.stamps_ns, gt.positions + np.array([0.3, 0.4, 0.0]), gt.orientations_wxyz)
    result = ate(gt, est, 'none')
    assert result.stats.rmse == pytest.approx(0.5)
    assert result.stats.std == pytest.approx(0.0, abs=1e-12)


def test_sim3_alignment_removes_a_scale_error_that_se3_cannot() -> None:
    gt = _helix()
    est = Trajectory(gt.stamps_ns, 1.2 * gt.positions, gt.orientations_wxyz)
    assert ate(gt, est, 'sim3').stats.rmse < 1e-9
    assert ate(gt, est, 'se3').stats.rmse > 0.1
    assert ate(gt, est, 'sim3').alignment.scale == pytest.approx(1 / 1.2)


def test_ate_of_isotropic_noise_is_near_its_standard_deviation() -> None:
    gt = _helix(4000)
    result = ate(gt, _moved(gt, 2, noise=0.01))
    assert result.stats.rmse == pytest.approx(0.01 * np.sqrt(3), rel=0.05)


def test_ate_and_rpe_agree_with_evo_on_a_noisy_subsampled_copy() -> None:
    gt = _helix(2000)
    est = _moved(gt, 3, noise=0.02)
    est = Trajectory(est.stamps_ns[::7], est.positions[::7], est.orientations_wxyz[::7])
    ours = ate(gt, est)
    ref_e, est_e = evo_sync.associate_trajectories(_evo(gt), _evo(est))
    est_e.align(ref_e)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref_e, est_e))
    stats = ape.get_all_statistics()
    for name in ('rmse', 'mean', 'median', 'std', 'min', 'max', 'sse'):
        assert getattr(ours.stats, name) == pytest.approx(stats[name], abs=1e-9), name
    ours_rpe = rpe(gt, est, delta_frames=3)
    for relation, got in (
        (evo_metrics.PoseRelation.translation_part, ours_rpe.translation),
        (evo_metrics.PoseRelation.rotation_angle_deg, ours_rpe.rotation_deg),
    ):
        metric = evo_metrics.RPE(relation, delta=3, delta_unit=evo_metrics.Unit.frames)
        metric.process_data((ref_e, est_e))
        assert got.rmse == pytest.approx(metric.get_statistic(evo_metrics.StatisticsType.rmse))
        assert got.count == len(metric.error)


def test_rpe_of_a_constant_offset_is_zero_and_of_a_yaw_drift_is_its_rate() -> None:
    gt = _helix()
    est = Trajectory(gt.stamps_ns, gt.positions + 1.0, gt.orientations_wxyz)
    assert rpe_synced(gt, est, 5).translation.max < 1e-12
    drift = Rotation.from_euler('z', np.arange(len(gt))[:, None] * 1e-3)
    q = (drift * Rotation.from_quat(gt.orientations_wxyz, scalar_first=True)).as_quat(
        scalar_first=True
    )
    result = rpe_synced(gt, Trajectory(gt.stamps_ns, gt.positions, q), 10)
    assert result.rotation_deg.median == pytest.approx(np.rad2deg(1e-2), rel=1e-6)


def test_rpe_rejects_a_bad_delta_and_too_short_trajectories() -> None:
    gt = _helix(5)
    with pytest.raises(ConfigError, match='>= 1 frame'):
        rpe_synced(gt, gt, 0)
    with pytest.raises(DataError, match='too short'):
        rpe_synced(gt, gt, 10)
    half = Trajectory(gt.stamps_ns[:3], gt.positions[:3], gt.orientations_wxyz[:3])
    with pytest.raises(DataError, match='equal length'):
        rpe_synced(gt, half, 1)


def test_nees_of_errors_drawn_from_their_covariance_is_near_the_dimension() -> None:
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 3))
    P = A @ A.T + 0.1 * np.eye(3)
    e = rng.multivariate_normal(np.zeros(3), P, size=5000)
    result = nees(e, np.tile(P, (5000, 1, 1)))
    assert result.mean == pytest.approx(3.0, rel=0.05)
    assert result.consistent
    assert result.fraction_in_95 == pytest.approx(0.95, abs=0.01)
    over = nees(e, np.tile(P / 4, (5000, 1, 1)))
    assert over.mean == pytest.approx(12.0, rel=0.05)
    assert not over.consistent


def test_pose_nees_rotates_the_covariance_with_the_alignment() -> None:
    gt = _helix(3000)
    rng = np.random.default_rng(5)
    sd = np.array([0.5, 0.01, 0.01])  # anisotropic: alignment must rotate it
    noisy = gt.positions + rng.normal(size=gt.positions.shape) * sd
    rotvec = rng.normal(size=(len(gt), 3)) * 0.01
    q = (
        Rotation.from_rotvec(rotvec).inv()
        * Rotation.from_quat(gt.orientations_wxyz, scalar_first=True)
    ).as_quat(scalar_first=True)
    cov = np.zeros((len(gt), 6, 6))
    cov[:, :3, :3] = np.diag(sd**2)
    cov[:, 3:, 3:] = np.eye(3) * 1e-4
    est = _moved(Trajectory(gt.stamps_ns, noisy, q), 6)
    R = Rotation.random(random_state=6).as_matrix()
    cov_est = cov.copy()
    cov_est[:, :3, :3] = R @ cov[:, :3, :3] @ R.T
    cov_est[:, 3:, 3:] = R @ cov[:, 3:, 3:] @ R.T
    result = ate(gt, est)
    est_raw = Trajectory(result.ref.stamps_ns, est.positions, est.orientations_wxyz)
    pos, ori = pose_nees(result.ref, est_raw, cov_est, result.alignment)
    assert pos.mean == pytest.approx(3.0, rel=0.1)
    assert ori.mean == pytest.approx(3.0, rel=0.1)


def test_nees_rejects_bad_shapes_and_indefinite_covariances() -> None:
    with pytest.raises(DataError, match=r'\(N, d, d\)'):
        nees(np.zeros((4, 3)), np.zeros((4, 2, 2)))
    with pytest.raises(DataError, match='not positive definite'):
        nees(np.zeros((1, 2)), -np.eye(2)[None])
    with pytest.raises(DataError, match='non-finite'):
        nees(np.full((1, 2), np.nan), np.eye(2)[None])
    gt = _helix(4)
    with pytest.raises(DataError, match='6x6'):
        pose_nees(gt, gt, np.zeros((4, 3, 3)))


def test_statistics_of_no_errors_are_an_error() -> None:
    with pytest.raises(DataError, match='no errors'):
        ErrorStats.of(np.zeros(0))
