"""The start's velocity from stereo: the displacement measurement and what it does to a start."""

from __future__ import annotations

import numpy as np
from vio_minisim import calibration, run_minisim, trajectory

from adf_vio.geometry.quaternion import quat_exp, quat_to_rot
from adf_vio.vio.options import InitOptions, Options
from adf_vio.vio.state import FilterState
from adf_vio.vio.stereo_start import MIN_TRACKS, stereo_displacement, stereo_displacement_update
from adf_vio.vio.update import Rig, Track

RNG = np.random.default_rng(3)


def _views(rig: Rig, p: np.ndarray, q: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, ...]:
    Rb = quat_to_rot(q)
    out = []
    for cam in (0, 1):
        Xc = rig.R_BC[cam].T @ (Rb.T @ (X - p) - rig.p_BC[cam])
        out.append(Xc[:2] / Xc[2])
    return tuple(out)


def _two_frame_state(p_b_belief: np.ndarray) -> tuple[FilterState, np.ndarray, np.ndarray]:
    st = FilterState(2, 2)
    st.x[6] = 1.0
    qa, qb = quat_exp(np.array([0.0, 0.0, 0.1])), quat_exp(np.array([0.02, -0.01, 0.15]))
    for j, (p, q) in enumerate(((np.zeros(3), qa), (p_b_belief, qb))):
        idx = st.slot_index(j)
        st.x[idx[:3]], st.x[idx[3:]] = p, q
        st.slot_frame[j] = j + 1
    st.P = 1e-8 * np.eye(st.n)  # the attitudes known, the positions not
    for j in range(2):
        idx = st.slot_index(j)[:3]
        st.P[idx, idx] = 1e-2
    return st, qa, qb


def _tracks(rig: Rig, p_b_true: np.ndarray, qa: np.ndarray, qb: np.ndarray, n: int) -> dict:
    tracks = {}
    for i in range(n):
        X = np.array([4.0, 0.0, 0.0]) + RNG.uniform(-1.5, 1.5, 3)
        la, ra = _views(rig, np.zeros(3), qa, X)
        lb, rb = _views(rig, p_b_true, qb, X)
        tracks[i] = Track([1, 2], [la, lb], [ra, rb])
    return tracks


def test_exact_stereo_views_give_the_true_displacement_whatever_the_trail_believes() -> None:
    rig = Rig.from_calibration(calibration())
    truth = np.array([0.12, -0.05, 0.03])
    st, qa, qb = _two_frame_state(p_b_belief=np.array([0.3, 0.2, -0.1]))
    meas = stereo_displacement(_tracks(rig, truth, qa, qb, 30), 1, 2, st, rig, sigma=1e-3)
    assert meas is not None
    assert meas.n_tracks == 30
    assert np.allclose(meas.mean, quat_to_rot(qa).T @ truth, atol=1e-9)
    # the update pulls the believed displacement (0.38 m off, prior std 0.14 m per axis) to
    # the measured one: std MIN_STD = 1 cm, so 0.5 % of the error is left
    before = np.linalg.norm(st.slot_pose(1)[0] - st.slot_pose(0)[0] - truth)
    stereo_displacement_update(st, _tracks(rig, truth, qa, qb, 30), 1, 2, rig, sigma=1e-3)
    d = st.slot_pose(1)[0] - st.slot_pose(0)[0]
    assert np.linalg.norm(d - truth) < 0.01 * before


def test_an_outlier_track_is_dropped_and_too_few_tracks_give_no_measurement() -> None:
    rig = Rig.from_calibration(calibration())
    truth = np.array([0.1, 0.0, 0.0])
    st, qa, qb = _two_frame_state(p_b_belief=truth)
    tracks = _tracks(rig, truth, qa, qb, 20)
    tracks[0].left[1] = tracks[0].left[1] + 0.05  # a swapped match, 23 px off
    meas = stereo_displacement(tracks, 1, 2, st, rig, sigma=1e-3)
    assert meas is not None
    assert meas.n_tracks == 19
    assert np.allclose(meas.mean, quat_to_rot(qa).T @ truth, atol=1e-9)
    few = _tracks(rig, truth, qa, qb, MIN_TRACKS - 1)
    assert stereo_displacement(few, 1, 2, st, rig, sigma=1e-3) is None


def _start_run(stereo_velocity: bool) -> tuple[float, float, int]:
    """The mini simulation from a start velocity 2.5 m/s off with the default std (a
    restarted node that is told nothing): the body-frame velocity error at the first track
    updates (frame 3), the RMS ATE and the resets."""
    seq = trajectory(4.0)
    v_body = quat_to_rot(seq.q[19]).T @ seq.v[19] + np.array([1.5, -2.0, 0.0])
    init = InitOptions(
        velocity_body=tuple(v_body), gyro_bias_from_rest=False, stereo_velocity=stereo_velocity
    )
    run = run_minisim(Options(init=init), 4.0)
    o = run.outputs[2]
    k = round(o.stamp_ns / (seq.dt * 1e9))
    vb = quat_to_rot(o.orientation_wxyz).T @ o.velocity
    err = float(np.linalg.norm(vb - quat_to_rot(seq.q[k]).T @ seq.v[k]))
    return err, run.ate_rmse, run.estimator.reset_count


def test_the_stereo_displacement_fixes_a_start_velocity_two_and_a_half_metres_per_second_off() -> (
    None
):
    err_on, ate_on, resets_on = _start_run(True)
    err_off, _, _ = _start_run(False)
    assert err_on < 0.06  # measured 0.022 m/s
    assert err_off > 0.1  # measured 0.136 m/s: the first track updates alone
    assert resets_on == 0
    assert ate_on < 0.02
