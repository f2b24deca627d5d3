"""Online camera-IMU calibration: the time offset and the extrinsic correction (issue #34).

The filter on the simulator's landmark projections along the shared V1_02_medium flight,
with the errors ``adf-vio simulate --time-offset`` / ``--extrinsic-error`` make: the
Jacobians against finite differences of the moment-matching update's measurement, the
convergence of both estimates, and a prior 30 ms and 3 deg off that must not diverge.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from adf_vio.experiments.simrun import SimRun, run_projections
from adf_vio.geometry.quaternion import quat_exp, quat_mul
from adf_vio.io.calibration import default_calibration
from adf_vio.sim import make_sequence
from adf_vio.vio.calib import add_calibration_states, effective_rig, extrinsic_columns
from adf_vio.vio.options import OnlineCalibrationOptions, Options, VisualOptions
from adf_vio.vio.state import D_IMU, P_, Q_, V_, FilterState
from adf_vio.vio.update import Rig, Track, _camera_poses_corrected, linearize_track

ERROR = (1.5, -1.0, 2.0, 0.02, -0.01, 0.015)


def _run(
    groundtruth_dir: Path,
    duration: float,
    *,
    time_offset: float = 0.0,
    error: tuple[float, ...] | None = None,
    prediction: str = 'ukf',
    update: str = 'ekf',
    **calib: float | bool,
) -> SimRun:
    seq = make_sequence(
        groundtruth_dir / 'V1_02_medium.csv',
        start=10.0,
        duration=duration,
        seed=1,
        render=False,
        time_offset=time_offset,
        extrinsic_error=error,
    )
    opts = Options(
        prediction=prediction,
        update=update,
        online_calibration=OnlineCalibrationOptions(**calib),  # type: ignore[arg-type]
    )
    return run_projections(None, 0.0, 0.0, opts, sequence=seq)


def _extrinsic_errors(run: SimRun) -> tuple[float, float]:
    """Rotation [deg] and camera position [m] errors of the estimated cam0 T_BS."""
    est = np.array(run.estimator.calibration_estimates()['T_BS_cam0']).reshape(4, 4)
    true = run.sequence.calibration.cam0.T_BS
    dR = est[:3, :3] @ true[:3, :3].T
    angle = math.degrees(math.acos(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0)))
    return angle, float(np.linalg.norm(est[:3, 3] - true[:3, 3]))


def _state_with_trail(rng: np.random.Generator) -> FilterState:
    st = FilterState(6, 3)
    st.P = np.eye(st.n) * 1e-4
    for j in range(3):
        s = D_IMU + 7 * j
        st.x[s : s + 3] = [0.3 * j, 0.1 * j, 0.0]
        st.x[s + 3 : s + 7] = quat_exp(np.array([0.0, 0.0, 0.1 * j]) + rng.normal(0, 0.02, 3))
        st.slot_frame[j] = j + 1
    return st


def test_the_extrinsic_jacobian_matches_the_moment_matching_measurement() -> None:
    """The EKF's columns on (phi, t) are the derivative of the function the moment-matching
    update evaluates at its sigma points (_camera_poses_corrected)."""
    rng = np.random.default_rng(0)
    st = _state_with_trail(rng)
    layout = add_calibration_states(st, OnlineCalibrationOptions(estimate_extrinsics=True))
    st.x[layout.ext : layout.ext + 6] = [0.02, -0.01, 0.03, 0.01, -0.02, 0.005]
    rig = Rig.from_calibration(default_calibration())
    # a point 3 m in front of the first slot's cam0
    rig_e = effective_rig(st, layout, rig)
    R0 = rig_e.R_BC[0]
    X = st.x[D_IMU : D_IMU + 3] + R0 @ np.array([0.1, -0.05, 3.0]) + rig_e.p_BC[0]
    obs_l, obs_r = [], []
    for j in range(3):
        p, q = st.slot_pose(j)
        for cam, out in ((0, obs_l), (1, obs_r)):
            R, c = _camera_poses_corrected(
                p[None, None], q[None, None], np.array([cam]), rig, st.x[None, layout.ext :]
            )
            Xc = R[0, 0].T @ (X - c[0, 0])
            out.append(Xc[:2] / Xc[2] + rng.normal(0, 1e-3, 2))
    track = Track([1, 2, 3], obs_l, obs_r)
    vo = VisualOptions(max_reprojection_px=1e9, min_parallax=0.0)
    meas = linearize_track(track, st, rig_e, vo)
    assert not isinstance(meas, str)
    meas = extrinsic_columns(meas, st, layout, rig_e)
    n_pose = 7 * meas.slots.size
    assert meas.H0.shape[1] == n_pose + 6

    def h(e: np.ndarray) -> np.ndarray:
        blk = st.x[meas.cols[:n_pose]].reshape(-1, 7)
        local = {int(j): i for i, j in enumerate(meas.slots)}
        b = blk[[local[int(j)] for j in meas.obs_slot]]
        R, c = _camera_poses_corrected(b[None, :, :3], b[None, :, 3:], meas.obs_cam, rig, e[None])
        Xc = np.einsum('kji,kj->ki', R[0], meas.point - c[0])
        return (Xc[:, :2] / Xc[:, 2:]).reshape(-1) @ meas.A

    e0 = st.x[layout.ext : layout.ext + 6].copy()
    num = np.empty((meas.A.shape[1], 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = 1e-6
        num[:, i] = (h(e0 + d) - h(e0 - d)) / 2e-6
    # H0 is the Jacobian of h (as on the poses: r0 = A^T (y - h) = H0 dx + noise)
    assert np.abs(num).max() > 0.05
    assert np.allclose(num, meas.H0[:, n_pose:], rtol=1e-4, atol=1e-7)


def test_the_time_offset_slot_is_the_extrapolated_pose_with_its_jacobian() -> None:
    rng = np.random.default_rng(1)
    st = FilterState(4, 2)
    A = rng.normal(size=(st.n, st.n)) * 0.01
    st.P = A @ A.T + 1e-6 * np.eye(st.n)
    st.x[V_] = [1.0, -0.5, 0.2]
    st.x[Q_] = quat_exp(np.array([0.1, 0.2, -0.3]))
    add_calibration_states(
        st, OnlineCalibrationOptions(estimate_time_offset=True, time_offset_s=0.02)
    )
    omega = np.array([0.3, -0.2, 0.5])
    j = st.augment(1, 0, omega, 0.02)
    p, q = st.slot_pose(j)
    assert np.allclose(p, st.x[P_] + 0.02 * st.x[V_])
    assert np.allclose(q, quat_mul(st.x[Q_], quat_exp(omega * 0.02)))
    idx = st.slot_index(j)
    # the slot's cross-covariance with td is v var(td) (position), q (0, w)/2 var(td) (attitude)
    var = st.P[st.td_index, st.td_index]
    assert np.allclose(st.P[idx[:3], st.td_index], st.x[V_] * var + 0.02 * st.P[V_, st.td_index])
    dq = 0.5 * quat_mul(q, np.r_[0.0, omega])
    assert np.allclose(st.P[idx[3:], st.td_index], dq * var, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(st.P) > -1e-12)


def test_estimation_off_leaves_the_state_as_it_was() -> None:
    st = FilterState(5, 2)
    n = st.n
    off = OnlineCalibrationOptions(estimate_time_offset=False, estimate_extrinsics=False)
    layout = add_calibration_states(st, off)
    assert layout.size == 0
    assert st.n == n
    assert st.td_index == -1


@pytest.mark.parametrize('prediction', ['ekf', 'ukf'])
def test_a_15_ms_offset_is_estimated_within_1_ms(groundtruth_dir: Path, prediction: str) -> None:
    run = _run(
        groundtruth_dir, 15.0, time_offset=0.015, prediction=prediction, estimate_time_offset=True
    )
    est = run.estimator.calibration_estimates()
    # 14.50 ms (ekf, ukf): the frames are fed in the IMU clock's order and the slot's
    # derivative in td takes the gyro mean over +-25 ms around the frame's time; 13.9 ms with
    # the slot extrapolated by td with a mean over past samples (docs/REAL_SENSORS.md)
    assert abs(est['time_offset_s'] - 0.015) < 0.001
    assert est['time_offset_std_s'] < 0.001
    assert run.estimator.reset_count == 0
    assert run.ate_rmse < 0.02  # 0.042 m without the estimation (20 s)
    # the output is stamped at the IMU clock's time of the frame
    # (at the estimate of that frame's start, within 0.1 ms of the final one)
    assert run.outputs[-1].stamp_ns - run.sequence.frame_stamps_ns[-1] == pytest.approx(
        est['time_offset_s'] * 1e9, abs=1e5
    )


def test_a_negative_offset_is_estimated_within_1_ms(groundtruth_dir: Path) -> None:
    """Camera stamps 15 ms late: the IMU samples wait for the frames that belong before them
    (adf_vio.run.order); measured -14.57 ms."""
    run = _run(groundtruth_dir, 15.0, time_offset=-0.015, estimate_time_offset=True)
    est = run.estimator.calibration_estimates()
    assert abs(est['time_offset_s'] + 0.015) < 0.001
    assert run.estimator.reset_count == 0
    assert run.ate_rmse < 0.025  # measured 0.0159


def test_at_rest_the_time_offset_keeps_its_prior(groundtruth_dir: Path) -> None:
    """MH_01_easy's first 8 s from its window's start sit on the ground: the offset is not
    observable there and is left alone (without the gate: 8.5 +- 5.3 ms from noise)."""
    seq = make_sequence(
        groundtruth_dir / 'MH_01_easy.txt',
        start=20.0,
        duration=8.0,
        seed=1,
        render=False,
        time_offset=0.015,
    )
    opts = Options(online_calibration=OnlineCalibrationOptions(estimate_time_offset=True))
    run = run_projections(None, 0.0, 0.0, opts, sequence=seq)
    est = run.estimator.calibration_estimates()
    assert est['time_offset_s'] == 0.0
    assert est['time_offset_std_s'] == pytest.approx(0.02)
    assert run.ate_rmse < 0.01


@pytest.mark.slow
@pytest.mark.parametrize(('prediction', 'update'), [('ekf', 'ekf'), ('ukf', 'ukf')])
def test_the_extrinsic_error_is_estimated(
    groundtruth_dir: Path, prediction: str, update: str
) -> None:
    run = _run(
        groundtruth_dir,
        20.0,
        error=ERROR,
        prediction=prediction,
        update=update,
        estimate_extrinsics=True,
    )
    angle, dist = _extrinsic_errors(run)
    assert angle < 0.3  # the error is 2.7 deg
    assert dist < 0.01  # and 2.7 cm
    assert run.ate_rmse < 0.025  # 0.041 m without the estimation (30 s)
    assert run.estimator.reset_count == 0


@pytest.mark.slow
def test_a_prior_30_ms_and_3_deg_off_does_not_diverge(groundtruth_dir: Path) -> None:
    """The priors at their defaults (td 0 +- 20 ms, rotation 0 +- 2 deg): the truth is 1.5
    prior stds away in td and in the rotation."""
    error = (3.0 / math.sqrt(3),) * 3 + (0.0, 0.0, 0.0)
    run = _run(
        groundtruth_dir,
        20.0,
        time_offset=0.03,
        error=error,
        estimate_time_offset=True,
        estimate_extrinsics=True,
    )
    assert run.estimator.reset_count == 0
    est = run.estimator.calibration_estimates()
    assert abs(est['time_offset_s'] - 0.03) < 0.002
    angle, _ = _extrinsic_errors(run)
    assert angle < 0.5
    # measured 0.047 m, td 29.5 ms, 0.09 deg (0.071 m before the IMU clock's order, the
    # camera translation taking up the first-order model's error at 30 ms: see
    # docs/REAL_SENSORS.md); 0.106 m with the estimation off
    assert run.ate_rmse < 0.065
    # measured 13.9 (26.5 when the first output was the first slot instead of the anchor)
    assert run.nees_position < 20.0


def test_options_are_range_checked() -> None:
    from adf_vio.errors import ConfigError

    with pytest.raises(ConfigError, match=r'online_calibration\.time_offset_std_s'):
        OnlineCalibrationOptions(time_offset_std_s=0.0)
    base = OnlineCalibrationOptions()
    assert dataclasses.replace(base, rotation_std_deg=5.0).rotation_std_deg == 5.0
