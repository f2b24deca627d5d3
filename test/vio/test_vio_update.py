"""Triangulation and the visual update (null space, EKF and moment matching)."""

from __future__ import annotations

import numpy as np
from vio_minisim import calibration

from adf_vio.gaussian import ekf_update_block
from adf_vio.geometry.quaternion import quat_exp, quat_to_rot
from adf_vio.vio.options import VisualOptions
from adf_vio.vio.state import D_IMU, FilterState
from adf_vio.vio.triangulation import triangulate
from adf_vio.vio.update import (
    Rig,
    SequentialEkf,
    Track,
    ekf_update_linear,
    gate_threshold,
    linearize_track,
    normalize_all_quaternions,
)

RNG = np.random.default_rng(11)


def test_triangulation_recovers_a_point_from_noiseless_views() -> None:
    X = np.array([0.5, -0.3, 4.0])
    K = 5
    R = quat_to_rot(quat_exp(0.05 * RNG.standard_normal((K, 3))))
    c = np.column_stack([np.linspace(-0.5, 0.5, K), 0.1 * RNG.standard_normal(K), np.zeros(K)])
    Xc = np.einsum('kji,kj->ki', R, X - c)
    y = Xc[:, :2] / Xc[:, 2:]
    tri = triangulate(R[None], c[None], y, iterations=3)
    assert np.allclose(tri.point[0], X, atol=1e-8)
    assert tri.rms[0] < 1e-10
    assert np.all(tri.depths[0] > 3.0)
    assert tri.parallax[0] > 0.1


def _state_with_trail(calib_rig: Rig, n_slots: int = 5) -> tuple[FilterState, np.ndarray]:
    st = FilterState(n_slots, n_slots)
    P = np.zeros((st.n, st.n))
    A = RNG.standard_normal((st.n, st.n)) * 1e-3
    P[:] = A @ A.T + 1e-6 * np.eye(st.n)
    st.P = P
    for j in range(n_slots):
        idx = st.slot_index(j)
        st.x[idx[:3]] = [0.2 * j, 0.05 * j, 0.0]
        st.x[idx[3:]] = quat_exp(np.array([0.0, 0.0, 0.02 * j]))
        st.slot_frame[j] = j + 1
    st.x[6] = 1.0
    return st, np.array([4.0, 0.5, 0.3])


def _track(st: FilterState, rig: Rig, X: np.ndarray, noise: float = 0.0) -> Track:
    tr = Track([], [], [])
    for j in range(st.n_slots):
        p, q = st.slot_pose(j)
        Rb = quat_to_rot(q)
        ys = []
        for cam in (0, 1):
            Xc = rig.R_BC[cam].T @ (Rb.T @ (X - p) - rig.p_BC[cam])
            ys.append(Xc[:2] / Xc[2] + noise * RNG.standard_normal(2))
        tr.frames.append(int(st.slot_frame[j]))
        tr.left.append(ys[0])
        tr.right.append(ys[1])
    return tr


def test_null_space_measurement_removes_the_point_and_has_zero_residual_at_the_truth() -> None:
    rig = Rig.from_calibration(calibration())
    st, X = _state_with_trail(rig)
    meas = linearize_track(_track(st, rig, X), st, rig, VisualOptions(max_frames_per_track=0))
    assert not isinstance(meas, str)
    assert np.allclose(meas.point, X, atol=1e-8)
    assert np.allclose(meas.r0, 0.0, atol=1e-10)
    K = meas.y.shape[0]
    assert meas.H0.shape == (2 * K - 3, 7 * st.n_slots)
    assert np.allclose(meas.A.T @ meas.A, np.eye(2 * K - 3), atol=1e-12)


def test_track_with_too_few_observations_or_behind_the_camera_is_rejected() -> None:
    rig = Rig.from_calibration(calibration())
    st, X = _state_with_trail(rig)
    tr = _track(st, rig, X)
    short = Track(tr.frames[:1], tr.left[:1], [np.full(2, np.nan)])
    assert linearize_track(short, st, rig, VisualOptions()) == 'few'
    far = _track(st, rig, np.array([400.0, 0.0, 0.0]))
    assert linearize_track(far, st, rig, VisualOptions()) == 'depth'


def test_in_place_ekf_update_equals_the_gaussian_library_block_update() -> None:
    rig = Rig.from_calibration(calibration())
    st, X = _state_with_trail(rig)
    meas = linearize_track(_track(st, rig, X, noise=1e-3), st, rig, VisualOptions())
    assert not isinstance(meas, str)
    sigma = 1e-3
    m0, P0 = st.x.copy(), st.P.copy()

    def h(Xb: np.ndarray) -> np.ndarray:
        return (Xb - m0[meas.cols]) @ meas.H0.T

    ref = ekf_update_block(
        h, lambda _x: meas.H0, m0, P0, meas.r0, sigma**2 * np.eye(meas.r0.size), meas.cols
    )
    nis = ekf_update_linear(st, meas.r0, meas.H0, meas.cols, sigma, prob=None)
    assert abs(nis - ref.nis) < 1e-9 * max(1.0, ref.nis)
    assert np.allclose(st.P, ref.cov, atol=1e-14)
    # the library does not renormalise quaternions: do it on its result, then compare
    ref_state = FilterState(st.n_slots, st.n_slots)
    ref_state.x = ref.mean.copy()
    normalize_all_quaternions(ref_state)
    assert np.allclose(st.x, ref_state.x, atol=1e-12)
    assert np.abs(st.x[:D_IMU] - m0[:D_IMU]).max() > 1e-6  # the update did move the IMU block


def test_gate_rejects_a_grossly_wrong_track_and_leaves_the_state_unchanged() -> None:
    rig = Rig.from_calibration(calibration())
    st, X = _state_with_trail(rig)
    tr = _track(st, rig, X)
    tr.left[2] = tr.left[2] + 0.05
    meas = linearize_track(
        tr, st, rig, VisualOptions(max_reprojection_px=1e9, max_frames_per_track=0)
    )
    assert not isinstance(meas, str)
    x0 = st.x.copy()
    nis = ekf_update_linear(st, meas.r0, meas.H0, meas.cols, 1e-3, prob=0.95)
    assert nis > 100.0
    assert np.array_equal(st.x, x0)


def test_projected_jacobian_predicts_the_residual_change_of_a_small_pose_perturbation() -> None:
    rig = Rig.from_calibration(calibration())
    st, X = _state_with_trail(rig)
    meas = linearize_track(_track(st, rig, X, noise=1e-3), st, rig, VisualOptions())
    assert not isinstance(meas, str)

    def residual(x: np.ndarray) -> np.ndarray:
        out = []
        for k in range(meas.y.shape[0]):
            j, cam = int(meas.obs_slot[k]), int(meas.obs_cam[k])
            idx = st.slot_index(j)
            p, q = x[idx[:3]], x[idx[3:]] / np.linalg.norm(x[idx[3:]])
            Xc = rig.R_BC[cam].T @ (quat_to_rot(q).T @ (meas.point - p) - rig.p_BC[cam])
            out.append(meas.y[k] - Xc[:2] / Xc[2])
        return meas.A.T @ np.concatenate(out)

    assert np.allclose(residual(st.x), meas.r0, atol=1e-12)
    d = np.zeros(st.n)
    d[meas.cols] = 1e-5 * RNG.standard_normal(meas.cols.size)
    pred = meas.r0 - meas.H0 @ d[meas.cols]
    assert np.abs(residual(st.x + d) - pred).max() < 1e-8
    assert np.abs(residual(st.x + d) - meas.r0).max() > 1e-6


def test_unbatched_triangulation_equals_the_batched_one() -> None:
    from adf_vio.vio.triangulation import triangulate_one

    K = 6
    R = quat_to_rot(quat_exp(0.1 * RNG.standard_normal((K, 3))))
    c = RNG.standard_normal((K, 3)) * 0.3
    y = 0.2 * RNG.standard_normal((K, 2))
    tri = triangulate(R[None], c[None], y, iterations=3)
    X, z, rms, par = triangulate_one(R, c, y, iterations=3)
    assert np.allclose(X, tri.point[0], atol=1e-9)
    assert np.allclose(z, tri.depths[0], atol=1e-9)
    assert abs(rms - tri.rms[0]) < 1e-9
    assert abs(par - tri.parallax[0]) < 1e-9


def test_batched_linearisation_equals_one_track_at_a_time() -> None:
    from adf_vio.vio.update import linearize_tracks

    rig = Rig.from_calibration(calibration())
    st, X = _state_with_trail(rig, 6)
    tracks = [_track(st, rig, X + RNG.standard_normal(3), noise=1e-3) for _ in range(4)]
    tracks[1] = Track(tracks[1].frames[2:], tracks[1].left[2:], [np.full(2, np.nan)] * 4)
    tracks.append(_track(st, rig, np.array([400.0, 0.0, 0.0])))
    tracks.append(Track(tracks[0].frames[:1], tracks[0].left[:1], [np.full(2, np.nan)]))
    opts = VisualOptions()
    batch = linearize_tracks(tracks, st, rig, opts)
    for tr, mb in zip(tracks, batch, strict=True):
        ms = linearize_track(tr, st, rig, opts)
        if isinstance(ms, str):
            assert mb == ms
            continue
        assert not isinstance(mb, str)
        assert np.allclose(mb.point, ms.point, atol=1e-9)
        assert np.allclose(mb.r0, ms.r0, atol=1e-10)
        assert np.allclose(np.abs(mb.H0), np.abs(ms.H0), atol=1e-9)
        assert np.array_equal(mb.cols, ms.cols)
    assert sum(isinstance(m, str) for m in batch) == 2


def test_a_singular_triangulation_system_gives_nan_for_that_track_only() -> None:
    from adf_vio.vio.update import _solve_batch

    A = np.stack([np.eye(3), np.zeros((3, 3)), 2.0 * np.eye(3)])
    b = np.ones((3, 3))
    x = _solve_batch(A, b)
    np.testing.assert_allclose(x[0], 1.0)
    assert np.all(np.isnan(x[1]))
    np.testing.assert_allclose(x[2], 0.5)


def test_sequential_updates_with_one_covariance_write_equal_one_update_at_a_time() -> None:
    rig = Rig.from_calibration(calibration())
    st, X = _state_with_trail(rig, 6)
    tracks = [_track(st, rig, X + RNG.standard_normal(3), noise=1e-3) for _ in range(5)]
    tracks[2].left[3] = tracks[2].left[3] + 0.05  # an outlier the gate rejects
    opts = VisualOptions(max_reprojection_px=1e9)
    meas = [linearize_track(tr, st, rig, opts) for tr in tracks]
    ref = FilterState(st.n_slots, st.n_slots)
    ref.x, ref.P = st.x.copy(), st.P.copy()
    seq = SequentialEkf(st)
    rejected = 0
    for m in meas:
        assert not isinstance(m, str)
        nis_ref = ekf_update_linear(ref, m.r0, m.H0, m.cols, 1e-3, prob=0.95)
        nis = seq.update(m.r0, m.H0, m.cols, 1e-3, prob=0.95)
        assert abs(nis - nis_ref) < 1e-9 * max(1.0, nis_ref)
        rejected += nis > gate_threshold(m.r0.size, 0.95)
    seq.finish()
    assert rejected == 1
    assert np.allclose(st.x, ref.x, atol=1e-12)
    assert np.allclose(st.P, ref.P, atol=1e-14)
    assert np.array_equal(st.P, st.P.T)
