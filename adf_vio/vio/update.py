"""Visual update of one track: triangulation from the trail, MSCKF null space, EKF or ADF.

A track has observations ``y_k`` (normalised image points, left and, where matched, right
camera) at frames held in trail slots ``j_k``. With the body pose of slot ``j``
``(p_j, q_j)`` and the camera extrinsics ``(R_BC, p_BC)`` (cam-to-body)::

    X_c = R_BC^T (R(q_j)^T (X - p_j) - p_BC),   y_k = pi(X_c) + r_k,   r_k ~ N(0, s^2 I)

``X`` is triangulated (Gauss-Newton, :mod:`adf_vio.vio.triangulation`) from the trail means.
Linearising, ``y - pi(X^, x^) = H_x dx + H_f dX + r``; the point is removed by projecting
on the left null space ``A`` of ``H_f`` (``A^T H_f = 0``, ``A^T A = I``; Mourikis and
Roumeliotis 2007, eqs. 23-24)::

    r_0 = A^T (y - pi(X^, x^)) = A^T H_x dx + A^T r,    dim 2K - 3

To first order this is the same measurement as HybVIO/PIVO's, where ``X(x)`` is the
triangulation as a function of the poses (Solin et al. 2018): differentiating the
Gauss-Newton optimality condition gives ``dX/dx = -(H_f^T H_f)^-1 H_f^T H_x``, so PIVO's
residual Jacobian is ``(I - H_f (H_f^T H_f)^-1 H_f^T) H_x = A A^T H_x``, the same subspace,
with the innovation ``r`` already lying in it. The null-space form is chosen for its exact
dof (2K - 3) in the chi-square gate and its smaller measurement.

- ``ekf``: ``h(x) = A^T pi(X^; poses(x))`` linearised (the EKF update, METHOD.md §2).
- ``ukf``: moment matching of ``h(x) = A^T pi(X^; poses(x))`` over the marginal of the
  involved slots, with exact cross terms (:func:`adf_vio.gaussian.ukf_update_block`). With
  ``ukf_retriangulate`` the point is re-triangulated at every sigma point instead
  (``X(x)``, PIVO's measurement function); measured worse on the mini simulation (4 s,
  two seeds: RMS ATE 0.030 / 0.022 m against 0.012 / 0.012 m with the fixed point, which
  equals the EKF update there), so it is off by default.

Each track is one update, gated by the chi-square test on its NIS (``chi2_prob``).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg
from scipy.linalg.lapack import dtrtrs as _trtrs

from adf_vio.errors import NumericalError
from adf_vio.gaussian import (
    chi2_threshold,
    cho_solve,
    cholesky_psd,
    moment_match,
    ukf_update_block,
)
from adf_vio.gaussian.linalg import symmetrize
from adf_vio.geometry.quaternion import (
    d_rotate_inv_dq,
    quat_exp,
    quat_mul,
    quat_right,
    quat_to_rot,
)
from adf_vio.io.types import Calibration
from adf_vio.vio.options import VisualOptions
from adf_vio.vio.state import D_IMU, D_SLOT, FilterState
from adf_vio.vio.triangulation import triangulate, triangulate_one

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Rig:
    """Stereo extrinsics: cam-to-body rotations (2, 3, 3) and positions (2, 3) [m]."""

    R_BC: Array
    p_BC: Array
    focal: float

    @staticmethod
    def from_calibration(calib: Calibration) -> Rig:
        """Extrinsics from ``T_BS`` of cam0 and cam1, and the mean focal length [px]."""
        R = np.stack([calib.cam0.T_BS[:3, :3], calib.cam1.T_BS[:3, :3]])
        p = np.stack([calib.cam0.T_BS[:3, 3], calib.cam1.T_BS[:3, 3]])
        f = float(np.mean(calib.cam0.intrinsics[:2]))
        return Rig(R.astype(np.float64), p.astype(np.float64), f)


@dataclass
class Track:
    """A feature track: per observation the frame index and the left / right points."""

    frames: list[int]
    left: list[Array]
    right: list[Array]


@dataclass(frozen=True)
class TrackMeasurement:
    """A linearised, null-space-projected track measurement.

    Attributes:
        slots: Trail slots observing it, shape (J,).
        obs_slot: Slot of each observation, shape (K,); obs_cam: camera 0/1, shape (K,).
        y: Observations, shape (K, 2).
        point: Triangulated point, shape (3,) [m].
        A: Null-space basis, shape (2K, 2K - 3).
        r0: Projected residual, shape (2K - 3,).
        H0: Projected Jacobian on the slots' state indices ``cols``, shape (2K - 3, 7J).
        cols: State indices of the slots, shape (7J,).
    """

    slots: npt.NDArray[np.intp]
    obs_slot: npt.NDArray[np.intp]
    obs_cam: npt.NDArray[np.intp]
    y: Array
    point: Array
    A: Array
    r0: Array
    H0: Array
    cols: npt.NDArray[np.intp]


def _camera_poses(p: Array, q: Array, cams: npt.NDArray[np.intp], rig: Rig) -> tuple[Array, Array]:
    """Camera-to-world rotations (..., K, 3, 3) and centres (..., K, 3) of body poses."""
    Rb = quat_to_rot(q) / np.sum(q * q, axis=-1)[..., None, None]
    R = Rb @ rig.R_BC[cams]
    c = p + np.einsum('...ij,...j->...i', Rb, rig.p_BC[cams])
    return R, c


def _camera_poses_corrected(
    p: Array, q: Array, cams: npt.NDArray[np.intp], rig: Rig, ext: Array
) -> tuple[Array, Array]:
    """:func:`_camera_poses` with the extrinsics corrected by ``ext`` (B, 6), the rotation
    vector ``phi`` and translation ``t`` of :mod:`adf_vio.vio.calib`; p (B, K, 3), q (B, K, 4)."""
    Rb = quat_to_rot(q) / np.sum(q * q, axis=-1)[..., None, None]
    E = quat_to_rot(quat_exp(ext[:, :3]))  # (B, 3, 3)
    R_BC = E[:, None] @ rig.R_BC[cams][None]
    p_BC = np.einsum('bij,kj->bki', E, rig.p_BC[cams]) + ext[:, None, 3:]
    return Rb @ R_BC, p + np.einsum('bkij,bkj->bki', Rb, p_BC)


def observation_table(
    track: Track, state: FilterState, use_right: bool, max_frames: int = 0
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], Array] | None:
    """The (slot, camera, point) of each observation of ``track`` still in the trail.

    With ``max_frames > 0`` at most that many frames are used, evenly spaced.
    """
    slot_of = state.slot_lookup()
    js = np.array([slot_of.get(f, -1) for f in track.frames], dtype=np.intp)
    keep = js >= 0
    n_keep = int(keep.sum())
    if max_frames and n_keep > max_frames:
        # evenly spaced frames, always the first and the last (the longest baseline)
        idx = np.flatnonzero(keep)
        chosen = idx[np.round(np.linspace(0, n_keep - 1, max_frames)).astype(np.intp)]
        keep = np.zeros_like(keep)
        keep[chosen] = True
    if not np.any(keep):
        return None
    left = np.array(track.left)
    right = np.array(track.right)
    stereo = keep & np.isfinite(right).all(axis=1) if use_right else np.zeros_like(keep)
    slots = np.concatenate([js[keep], js[stereo]])
    if slots.size < 3:
        return None
    cams = np.concatenate(
        [np.zeros(int(keep.sum()), np.intp), np.ones(int(stereo.sum()), np.intp)]
    )
    return slots, cams, np.concatenate([left[keep], right[stereo]])


def linearize_track(
    track: Track, state: FilterState, rig: Rig, opts: VisualOptions
) -> TrackMeasurement | str:
    """Triangulate a track and build its null-space-projected measurement.

    Returns:
        The :class:`TrackMeasurement`, or a short reason string when the track is unusable
        (too few observations, bad depth, parallax or reprojection).
    """
    table = observation_table(track, state, opts.use_right, opts.max_frames_per_track)
    if table is None:
        return 'few'
    obs_slot, obs_cam, y = table
    if np.unique(obs_slot).size < min(2, opts.min_observations) and not np.any(obs_cam == 1):
        return 'few'
    x = state.x
    base = D_IMU + D_SLOT * obs_slot
    p = x[base[:, None] + np.arange(3)]
    q = x[base[:, None] + np.arange(3, 7)]
    Rb = quat_to_rot(q)  # unit quaternions (the update renormalises)
    R_BC = rig.R_BC[obs_cam]
    R = Rb @ R_BC
    c = p + np.einsum('kij,kj->ki', Rb, rig.p_BC[obs_cam])
    X, depths, rms, parallax = triangulate_one(R, c, y, opts.triangulation_iterations)
    if (
        not np.all(np.isfinite(X))
        or depths.min() < opts.min_depth
        or depths.max() > opts.max_depth
    ):
        return 'depth'
    if parallax < opts.min_parallax:
        return 'parallax'
    if rms * rig.focal > opts.max_reprojection_px:
        return 'reprojection'
    K = y.shape[0]
    Rt = np.swapaxes(R, 1, 2)  # world -> camera
    Xc = np.einsum('kij,kj->ki', Rt, X - c)
    zi = 1.0 / Xc[:, 2]
    proj = Xc[:, :2] * zi[:, None]
    res = (y - proj).reshape(-1)
    Jp = np.zeros((K, 2, 3))
    Jp[:, 0, 0] = zi
    Jp[:, 1, 1] = zi
    Jp[:, :, 2] = -proj * zi[:, None]
    JpRc = Jp @ np.swapaxes(R_BC, 1, 2)  # Jp R_BC^T, (K, 2, 3)
    Hf = Jp @ Rt  # d/dX = Jp R_BC^T R_j^T
    dq = d_rotate_inv_dq(q, X - p)  # (K, 3, 4)
    proj_t = np.eye(4)[None] - q[:, :, None] * q[:, None, :]  # tangent projection
    Hq = JpRc @ (dq @ proj_t)
    slots, local = np.unique(obs_slot, return_inverse=True)
    Hx = np.zeros((2 * K, slots.size, D_SLOT))
    rows = np.arange(K)
    Hx3 = Hx.reshape(K, 2, slots.size, D_SLOT)
    Hx3[rows, :, local, 0:3] = -Hf
    Hx3[rows, :, local, 3:7] = Hq
    Hx = Hx.reshape(2 * K, D_SLOT * slots.size)
    Hf2 = Hf.reshape(2 * K, 3)
    Qf, _ = np.linalg.qr(Hf2, mode='complete')
    A = Qf[:, 3:]
    cols = (D_IMU + D_SLOT * slots[:, None] + np.arange(D_SLOT)).reshape(-1)
    return TrackMeasurement(
        slots, obs_slot, obs_cam, y, X, A, A.T @ res, A.T @ Hx, cols.astype(np.intp)
    )


def _solve_batch(A: Array, b: Array) -> Array:
    """Solve ``A[i] x[i] = b[i]`` for a batch, shapes (B, 3, 3) and (B, 3) -> (B, 3).

    A singular system (a degenerate track, e.g. all rays parallel, or a non-finite entry)
    gives NaN for that track only, which the caller rejects; the others are unaffected.
    """
    try:
        x: Array = np.asarray(np.linalg.solve(A, b[..., None])[..., 0], dtype=np.float64)
        return x
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.nan)
        for i in range(b.shape[0]):
            try:
                out[i] = np.linalg.solve(A[i], b[i])
            except np.linalg.LinAlgError:
                continue
        return out


def _observation_tables(
    tracks: list[Track], state: FilterState, use_right: bool, max_frames: int
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], npt.NDArray[np.intp], Array]:
    """:func:`observation_table` of many tracks at once (the same observations, vectorised).

    Returns:
        ``(track, slot, cam, y)`` of every used observation, shapes (N,), (N,), (N,), (N, 2),
        ordered by track, then camera (all left, then all right), then frame; tracks that
        :func:`observation_table` rejects (None) have no rows.
    """
    lens = np.array([len(tr.frames) for tr in tracks], dtype=np.intp)
    T = len(tracks)
    trk = np.repeat(np.arange(T, dtype=np.intp), lens)
    frames = np.fromiter(
        itertools.chain.from_iterable(tr.frames for tr in tracks), np.int64, int(lens.sum())
    )
    sf = state.slot_frame
    order = np.argsort(sf)
    sorted_f = sf[order]
    pos = np.minimum(np.searchsorted(sorted_f, frames), sf.size - 1)
    js = np.where(sorted_f[pos] == frames, order[pos], -1)
    keep = js >= 0
    n_keep = np.bincount(trk[keep], minlength=T)
    if max_frames and np.any(n_keep > max_frames):
        # evenly spaced frames, always the first and the last (as np.linspace + np.round)
        first_kept = np.cumsum(n_keep) - n_keep
        rank = np.cumsum(keep) - 1 - first_kept[trk]
        n = n_keep[trk]
        if max_frames == 1:
            chosen = rank == 0
        else:
            t = np.arange(max_frames - 1, dtype=np.float64)
            picks = np.round(t[None, :] * ((n[:, None] - 1) / (max_frames - 1)))
            chosen = np.any(rank[:, None] == picks, axis=1) | (rank == n - 1)
        keep &= (n <= max_frames) | chosen
        n_keep = np.bincount(trk[keep], minlength=T)
    # only the kept observations' points are gathered (the lists hold (2,) arrays)
    ik = np.flatnonzero(keep)
    if ik.size == 0:
        empty = np.zeros(0, np.intp)
        return empty, empty, empty, np.zeros((0, 2))
    sel = keep.tolist()
    left = np.concatenate(
        list(itertools.compress(itertools.chain.from_iterable(tr.left for tr in tracks), sel))
    ).reshape(-1, 2)
    right = np.concatenate(
        list(itertools.compress(itertools.chain.from_iterable(tr.right for tr in tracks), sel))
    ).reshape(-1, 2)
    tk = trk[ik]
    stereo = np.isfinite(right).all(axis=1) if use_right else np.zeros(ik.size, dtype=bool)
    n_obs = n_keep + np.bincount(tk[stereo], minlength=T)
    valid = (n_keep > 0) & (n_obs >= 3)
    kl = valid[tk]
    kr = kl & stereo
    il, ir = np.flatnonzero(kl), np.flatnonzero(kr)
    idx = np.concatenate([il, ir])  # into the kept observations
    cam = np.concatenate([np.zeros(il.size, np.intp), np.ones(ir.size, np.intp)])
    srt = np.lexsort((cam, tk[idx]))
    idx, cam = idx[srt], cam[srt]
    y = np.where(cam[:, None] == 1, right[idx], left[idx])
    return tk[idx], js[ik[idx]].astype(np.intp), cam, y


def _null_space_group(
    g: npt.NDArray[np.intp],
    K: int,
    Jg: int,
    *,
    slot: npt.NDArray[np.intp],
    cam: npt.NDArray[np.intp],
    y: Array,
    X: Array,
    Hf: Array,
    Hq: Array,
    res: Array,
) -> list[TrackMeasurement]:
    """The measurements of the batch's tracks ``g``, which all have K observations on Jg
    slots: the Jacobian on the slots' poses, projected on the left null space of the point's
    Jacobian (one QR for the group), and the projected residual."""
    G = g.size
    sl = slot[g, :K]
    slots = np.sort(sl[:, :Jg], axis=1)  # the left observations' slots are distinct
    local = np.argmax(sl[:, :, None] == slots[:, None, :], axis=2)  # (G, K)
    Hx5 = np.zeros((G, K, 2, Jg, D_SLOT))
    gi, kk = np.divmod(np.arange(G * K), K)  # (track, observation) of each row
    lj = local.reshape(-1)
    Hx5[gi, kk, :, lj, 0:3] = -Hf[g, :K].reshape(G * K, 2, 3)
    Hx5[gi, kk, :, lj, 3:7] = Hq[g, :K].reshape(G * K, 2, 4)
    Hx = Hx5.reshape(G, 2 * K, D_SLOT * Jg)
    Qf, _ = np.linalg.qr(Hf[g, :K].reshape(G, 2 * K, 3), mode='complete')
    A = Qf[:, :, 3:]
    At = np.swapaxes(A, 1, 2)
    r0 = np.einsum('gji,gj->gi', A, res[g, :K].reshape(G, 2 * K))
    H0 = At @ Hx
    cols = (D_IMU + D_SLOT * slots[:, :, None] + np.arange(D_SLOT)).reshape(G, -1)
    return [
        TrackMeasurement(
            slots[j],
            sl[j],
            cam[b, :K],
            y[b, :K],
            X[b],
            A[j],
            r0[j],
            H0[j],
            cols[j].astype(np.intp),
        )
        for j, b in enumerate(g)
    ]


def linearize_tracks(
    tracks: list[Track], state: FilterState, rig: Rig, opts: VisualOptions
) -> list[TrackMeasurement | str]:
    """:func:`linearize_track` for many tracks at once (the same results, one batch).

    The observations are padded to the longest track with a mask; the triangulation (midpoint
    start, Gauss-Newton), the checks and the Jacobians are computed for all tracks in a few
    vectorised calls, and the null-space QR and the assembly for each group of tracks with the
    same numbers of observations and slots.
    """
    out: list[TrackMeasurement | str] = ['few'] * len(tracks)
    if not tracks:
        return out
    otrk, oslot, ocam, oy = _observation_tables(
        tracks, state, opts.use_right, opts.max_frames_per_track
    )
    if otrk.size == 0:
        return out
    used, first, Kn = np.unique(otrk, return_index=True, return_counts=True)
    B = used.size
    Km = int(Kn.max())
    bi = np.repeat(np.arange(B), Kn)
    ki = np.arange(otrk.size) - first[bi]
    mask = np.zeros((B, Km), dtype=bool)
    mask[bi, ki] = True
    slot = np.zeros((B, Km), np.intp)
    cam = np.zeros((B, Km), np.intp)
    y = np.zeros((B, Km, 2))
    slot[bi, ki], cam[bi, ki], y[bi, ki] = oslot, ocam, oy
    x = state.x
    base = D_IMU + D_SLOT * slot
    p = x[base[..., None] + np.arange(3)]
    q = x[base[..., None] + np.arange(3, 7)]
    Rb = quat_to_rot(q)
    R_BC = rig.R_BC[cam]
    R = Rb @ R_BC
    c = p + np.einsum('bkij,bkj->bki', Rb, rig.p_BC[cam])
    Rt = np.swapaxes(R, -1, -2)
    m = mask.astype(np.float64)
    # midpoint start: sum_k (I - b b^T)(X - c_k) = 0 over the valid observations
    ray = np.concatenate([y, np.ones((B, Km, 1))], axis=-1)
    bw = np.einsum('bkij,bkj->bki', R, ray)
    bw /= np.linalg.norm(bw, axis=-1, keepdims=True)
    bm = bw * m[..., None]
    lhs = Kn[:, None, None] * np.eye(3) - np.einsum('bki,bkj->bij', bm, bw) + 1e-9 * np.eye(3)
    rhs = np.einsum('bki->bi', c * m[..., None]) - np.einsum(
        'bki,bk->bi', bm, np.einsum('bki,bki->bk', bw, c)
    )
    X = _solve_batch(lhs, rhs)
    for _ in range(opts.triangulation_iterations):
        Xc = np.einsum('bkij,bkj->bki', Rt, X[:, None, :] - c)
        zi = m / np.where(np.abs(Xc[..., 2]) < 1e-9, 1e-9, Xc[..., 2])
        u = Xc[..., :2] * zi[..., None]
        r = (y - u) * m[..., None]
        J = (Rt[..., :2, :] - u[..., :, None] * Rt[..., 2:3, :]) * zi[..., None, None]
        H = np.einsum('bkia,bkic->bac', J, J) + 1e-9 * np.eye(3)
        g = np.einsum('bkia,bki->ba', J, r)
        X = X + _solve_batch(H, g)
    Xc = np.einsum('bkij,bkj->bki', Rt, X[:, None, :] - c)
    z = np.where(mask, Xc[..., 2], 1.0)
    zi = 1.0 / np.where(np.abs(z) < 1e-9, 1e-9, z)
    proj = Xc[..., :2] * zi[..., None]
    res = (y - proj) * m[..., None]
    rms = np.sqrt(np.einsum('bki,bki->b', res, res) / Kn)
    cosang = np.einsum('bki,bli->bkl', bw, bw)
    cosang = np.where(mask[:, :, None] & mask[:, None, :], cosang, 1.0)
    parallax = np.arccos(np.clip(cosang.min(axis=(1, 2)), -1.0, 1.0))
    zmin = np.where(mask, z, np.inf).min(axis=1)
    zmax = np.where(mask, z, -np.inf).max(axis=1)
    Jp = np.zeros((B, Km, 2, 3))
    Jp[..., 0, 0] = zi
    Jp[..., 1, 1] = zi
    Jp[..., :, 2] = -proj * zi[..., None]
    JpRc = Jp @ np.swapaxes(R_BC, -1, -2)
    Hf = Jp @ Rt
    dq = d_rotate_inv_dq(q, X[:, None, :] - p)
    proj_t = np.eye(4) - q[..., :, None] * q[..., None, :]
    Hq = JpRc @ (dq @ proj_t)
    # the checks, in linearize_track's order
    Jn = (mask & (cam == 0)).sum(axis=1)  # distinct slots = left observations
    few = (Jn < min(2, opts.min_observations)) & ~np.any(mask & (cam == 1), axis=1)
    depth = ~np.all(np.isfinite(X), axis=1) | (zmin < opts.min_depth) | (zmax > opts.max_depth)
    low_parallax = parallax < opts.min_parallax
    reproj = rms * rig.focal > opts.max_reprojection_px
    reason = np.select(
        [few, depth, low_parallax, reproj], ['few', 'depth', 'parallax', 'reprojection'], ''
    )
    for b in np.flatnonzero(reason != ''):
        out[int(used[b])] = str(reason[b])
    good = np.flatnonzero(reason == '')
    # null space and assembly per group of equal (observations K, slots J)
    for K, Jg in {(int(Kn[b]), int(Jn[b])) for b in good}:
        g = good[(Kn[good] == K) & (Jn[good] == Jg)]
        group = _null_space_group(g, K, Jg, slot=slot, cam=cam, y=y, X=X, Hf=Hf, Hq=Hq, res=res)
        for b, meas in zip(g, group, strict=True):
            out[int(used[b])] = meas
    return out


@functools.lru_cache(maxsize=512)
def gate_threshold(dof: int, prob: float) -> float:
    """Cached :func:`adf_vio.gaussian.chi2_threshold` (scipy's ppf costs ~0.2 ms a call)."""
    return chi2_threshold(dof, prob)


@functools.lru_cache(maxsize=8)
def _quaternion_index(n_slots: int) -> npt.NDArray[np.intp]:
    """State indices of the IMU block's quaternion and of every slot's, shape (n_slots + 1, 4)."""
    slots = D_IMU + D_SLOT * np.arange(n_slots)[:, None] + np.arange(3, 7)
    return np.concatenate([np.arange(6, 10)[None, :], slots]).astype(np.intp)


def normalize_all_quaternions(state: FilterState) -> None:
    """Renormalise the mean quaternion of the IMU block and of every slot.

    The update's correction of a quaternion is tangential (the Jacobians are projected on the
    tangent space), so the norm changes at second order only and the covariance is kept.
    """
    idx = _quaternion_index(state.n_slots)
    q = state.x[idx]
    state.x[idx] = q / np.sqrt(np.einsum('ij,ij->i', q, q))[:, None]


def drift_noise(
    meas: TrackMeasurement, slot_frame: npt.NDArray[np.int64], sigma: float, drift: float
) -> Array:
    """Covariance of a track's projected measurement ``A^T y`` with a drift term.

    The observation errors are white (``sigma``) plus a random walk along the track, the KLT
    drift: the tracked point slides over the texture by ``drift`` per frame, and the stereo
    match follows it, so the walk is common to both cameras::

        Cov(y) = sigma^2 I + drift^2 min(k_i, k_j) (x) I_2,   R_0 = A^T Cov(y) A

    with ``k`` the observation's frame counted from the track's first used one.

    Args:
        meas: The linearised track.
        slot_frame: Frame number of each trail slot (``FilterState.slot_frame``).
        sigma: White observation noise std (normalised image units).
        drift: Random-walk std per frame (normalised image units).

    Returns:
        ``R_0``, shape (2K - 3, 2K - 3).
    """
    f = slot_frame[meas.obs_slot].astype(np.float64)
    k = f - f.min()
    M = np.minimum(k[:, None], k[None, :]) * (drift * drift)
    C = np.kron(M, np.eye(2)) + (sigma * sigma) * np.eye(2 * k.shape[0])
    R0: Array = meas.A.T @ C @ meas.A
    return 0.5 * (R0 + R0.T)


def _gated_innovation(
    H: Array,
    PHt: Array,
    cols: npt.NDArray[np.intp],
    r: Array,
    *,
    sigma: float,
    prob: float | None,
    noise: Array | None,
) -> tuple[Array, Array, float] | float:
    """The innovation step shared by the EKF updates: ``S``, its Cholesky factor, the gate.

    ``S = H (P H^T)[cols] + R`` with ``R = sigma^2 I`` or ``noise``; ``L L^T = S`` through
    :func:`~adf_vio.gaussian.cholesky_psd` (plain LAPACK first, the jitter ladder on failure);
    ``v = S^-1 r`` and the NIS ``r^T v``.

    Returns:
        ``(L, v, nis)`` when the update is to be applied; the NIS alone when the gate rejects
        it (``NIS > chi2_k(prob)``), ``inf`` when ``S`` is not PD.
    """
    S = H @ PHt[cols]
    if noise is None:
        S.flat[:: S.shape[0] + 1] += sigma * sigma
    else:
        S += noise
    try:
        L = cholesky_psd(S, 'innovation covariance')
    except NumericalError:
        return float('inf')
    v = cho_solve(L, r)
    nis = float(r @ v)
    if prob is not None and nis > gate_threshold(r.shape[0], prob):
        return nis
    return L, v, nis


def ekf_update_linear(
    state: FilterState,
    r: Array,
    H: Array,
    cols: npt.NDArray[np.intp],
    sigma: float,
    *,
    prob: float | None,
    noise: Array | None = None,
) -> float:
    """EKF update with a linearised measurement ``r = H dx_cols + N(0, sigma^2 I)``.

    ``S = H P H^T + s^2 I``, ``K = P H^T S^-1``, ``x += K r``, ``P -= K S K^T`` (METHOD.md §2),
    written with ``P H^T`` over the involved columns only; equal to
    :func:`adf_vio.gaussian.ekf_update_block` (the tests check it).

    Args:
        state: The belief (changed in place when accepted).
        r: Innovation, shape (k,).
        H: Jacobian on ``cols``, shape (k, c).
        cols: State indices, shape (c,).
        sigma: Measurement noise std.
        prob: Chi-square gate probability, or None for no gate.
        noise: A full measurement covariance, shape (k, k), instead of ``sigma^2 I``.

    Returns:
        The NIS ``r^T S^-1 r``; ``inf`` (nothing changed) when ``S`` is not PD. The update is
        applied only when ``NIS <= chi2_k(prob)``.
    """
    state.flush()
    PHt = state.P[:, cols] @ H.T
    gated = _gated_innovation(H, PHt, cols, r, sigma=sigma, prob=prob, noise=noise)
    if isinstance(gated, float):
        return gated
    L, v, nis = gated
    state.x += PHt @ v
    W = scipy.linalg.solve_triangular(L, PHt.T, lower=True, check_finite=False)
    state.P -= W.T @ W
    state.P = 0.5 * (state.P + state.P.T)
    normalize_all_quaternions(state)
    return nis


class SequentialEkf:
    """A run of EKF updates (:func:`ekf_update_linear`) with one full covariance write.

    The updates of a frame change ``P`` by ``P_k = P_{k-1} - W_k^T W_k`` with
    ``W_k = L_k^-1 H_k P_{k-1}[cols_k, :]`` (``L_k L_k^T = S_k``). Keeping the prior ``P_0``
    and the stacked rows ``W = [W_1; ...; W_k]``, every later update needs only
    ``P_k[:, cols] = P_0[:, cols] - W^T W[:, cols]``, and :meth:`finish` writes
    ``P_0 - W^T W`` (symmetrised) once. The same algebra as one :func:`ekf_update_linear` per
    measurement, without rewriting the (n, n) covariance per track.

    Args:
        state: The belief; its mean changes at each accepted update, its covariance at
            :meth:`finish` (read nothing of ``state.P`` in between).
    """

    def __init__(self, state: FilterState) -> None:
        state.flush()
        self.state = state
        self._P0 = state.P
        self._W = np.empty((64, state.n))
        self._m = 0

    def cov_times(self, cols: npt.NDArray[np.intp], H: Array) -> Array:
        """The current ``P[:, cols] H^T``, shape (n, k)."""
        PHt: Array = self._P0[:, cols] @ H.T
        if self._m:
            W = self._W[: self._m]
            PHt -= W.T @ (W[:, cols] @ H.T)
        return PHt

    def update(
        self,
        r: Array,
        H: Array,
        cols: npt.NDArray[np.intp],
        sigma: float,
        *,
        prob: float | None,
        noise: Array | None = None,
    ) -> float:
        """One update, as :func:`ekf_update_linear` (same arguments and return value)."""
        PHt = self.cov_times(cols, H)
        gated = _gated_innovation(H, PHt, cols, r, sigma=sigma, prob=prob, noise=noise)
        if isinstance(gated, float):
            return gated
        L, v, nis = gated
        self.state.x += PHt @ v
        Wk, _ = _trtrs(L, PHt.T, lower=1)
        k = Wk.shape[0]
        if self._m + k > self._W.shape[0]:
            grown = np.empty((2 * (self._m + k), self.state.n))
            grown[: self._m] = self._W[: self._m]
            self._W = grown
        self._W[self._m : self._m + k] = Wk
        self._m += k
        normalize_all_quaternions(self.state)
        return nis

    def finish(self) -> None:
        """Write the covariance ``P_0 - W^T W`` (symmetrised) into the state."""
        if self._m:
            W = self._W[: self._m]
            P = self._P0 - W.T @ W
            self.state.P = 0.5 * (P + P.T)
        self._m = 0
        self._P0 = self.state.P


def ekf_update(state: FilterState, meas: TrackMeasurement, sigma: float, prob: float) -> float:
    """EKF update with one track's null-space measurement if it passes the gate; its NIS."""
    return ekf_update_linear(state, meas.r0, meas.H0, meas.cols, sigma, prob=prob)


def ukf_update(
    state: FilterState,
    meas: TrackMeasurement,
    rig: Rig,
    opts: VisualOptions,
    sigma: float,
    *,
    noise: Array | None = None,
) -> float:
    """Moment-matching update with one track (see the module docstring); returns its NIS.

    The measurement ``A^T y`` is compared with ``h(x_b) = A^T pi(X; poses(x_b))`` where
    ``x_b`` are the involved slots and ``X`` the triangulated point (or, with
    ``opts.ukf_retriangulate``, ``X(x_b)`` re-triangulated at every sigma point). Applied
    only if the NIS passes the gate.
    """
    state.flush()
    obs_cam, y, A = meas.obs_cam, meas.y, meas.A
    slot_pos = {int(j): i for i, j in enumerate(meas.slots)}
    obs_local = np.array([slot_pos[int(j)] for j in meas.obs_slot], dtype=np.intp)
    iters = opts.triangulation_iterations
    n_pose = D_SLOT * meas.slots.size  # then the extrinsic correction's 6, when estimated
    anchor = int(obs_local[0])  # the first observing slot, in the block's slot order
    mean_blk = state.x[meas.cols[:n_pose]].reshape(-1, D_SLOT)[anchor]
    point_in_anchor = quat_to_rot(mean_blk[3:]).T @ (meas.point - mean_blk[:3])

    def h(Xb: Array) -> Array:
        B = Xb.shape[0]
        blk = Xb[:, :n_pose].reshape(B, -1, D_SLOT)[:, obs_local]  # (B, K, 7)
        p, q = blk[..., :3], blk[..., 3:]
        if Xb.shape[1] > n_pose:
            R, c = _camera_poses_corrected(p, q, obs_cam, rig, Xb[:, n_pose:])
        else:
            R, c = _camera_poses(p, q, obs_cam, rig)
        if opts.ukf_retriangulate:
            X = triangulate(R, c, y, iters).point
        elif opts.ukf_anchor:
            a = Xb[:, :n_pose].reshape(B, -1, D_SLOT)[:, anchor]
            Ra = quat_to_rot(a[:, 3:]) / np.sum(a[:, 3:] ** 2, axis=1)[:, None, None]
            X = np.einsum('bij,j->bi', Ra, point_in_anchor) + a[:, :3]
        else:
            X = np.repeat(meas.point[None, :], B, axis=0)
        Xc = np.einsum('bkji,bkj->bki', R, X[:, None, :] - c)
        proj = Xc[..., :2] / Xc[..., 2:3]
        out: Array = proj.reshape(B, -1) @ A
        return out

    Rn = (sigma * sigma) * np.eye(A.shape[1]) if noise is None else noise
    y_t = A.T @ y.reshape(-1)
    if opts.ukf_tangent and meas.cols.size == n_pose:  # (not with the extrinsics' columns)
        return _ukf_update_tangent(state, meas, h, y_t, Rn, opts)
    # floor the radial quaternion directions (zero variance) for the Cholesky factor
    jitter = np.zeros(meas.cols.size)
    jitter[
        np.tile(np.arange(3, 7), meas.slots.size)
        + np.repeat(D_SLOT * np.arange(meas.slots.size), 4)
    ] = 1e-14
    P = state.P.copy()
    P[meas.cols, meas.cols] += jitter
    try:
        res = ukf_update_block(h, state.x, P, y_t, Rn, meas.cols, spread=opts.ukf_spread)
    except NumericalError:
        return float('inf')
    if not np.isfinite(res.nis) or res.nis > gate_threshold(A.shape[1], opts.chi2_prob):
        return float(res.nis)
    state.x = res.mean
    state.P = res.cov
    normalize_all_quaternions(state)
    return float(res.nis)


def _slot_tangent_map(x_blk: Array) -> Array:
    """``K`` (6 S, 7 S): a deviation of the slots' 7 numbers each to tangent coordinates
    (position, world-frame rotation vector ``theta`` with ``q = exp(theta) * q_m``, so
    ``theta = 4 G^T dq``, ``G = quat_right(q_m)[:, 1:] / 2``)."""
    n_slots = x_blk.size // D_SLOT
    K = np.zeros((6 * n_slots, D_SLOT * n_slots))
    for j in range(n_slots):
        q = x_blk[D_SLOT * j + 3 : D_SLOT * j + 7]
        K[6 * j : 6 * j + 3, D_SLOT * j : D_SLOT * j + 3] = np.eye(3)
        K[6 * j + 3 : 6 * j + 6, D_SLOT * j + 3 : D_SLOT * j + 7] = 2.0 * quat_right(q)[:, 1:].T
    return K


def _ukf_update_tangent(  # noqa: PLR0917 (the update's inputs, in the textbook order)
    state: FilterState,
    meas: TrackMeasurement,
    h: Callable[[Array], Array],
    y: Array,
    Rn: Array,
    opts: VisualOptions,
) -> float:
    """The moment-matching update with the slots' sigma points in their tangent space.

    The cubature rule runs over the slots' 6 S tangent coordinates ``t = K (x_b - m_b)``
    (:func:`_slot_tangent_map`): each point's attitude is the mean rotated by a rotation
    vector, ``exp(theta) * q_m``, a unit quaternion however large the covariance, instead of
    the 4 numbers moved additively (at ``sqrt(7 S)`` standard deviations, up to 12 with 20
    slots: a 20 deg attitude std put the additive points several radians away, and their
    normalised rotations no longer moved the slots together). Since ``t`` is linear in
    ``x_b``, the cross-covariance with the whole state is ``P[:, b] K^T P_t^-1 C_t``, as in
    :func:`adf_vio.gaussian.ukf_update_block`. Applied only if the NIS passes the gate.
    """
    cols = meas.cols
    m_b = state.x[cols]
    K = _slot_tangent_map(m_b)
    P_b = state.P[:, cols] @ K.T
    P_t = symmetrize(K @ P_b[cols]) + 1e-14 * np.eye(K.shape[0])
    n_slots = m_b.size // D_SLOT
    m_p = m_b.reshape(n_slots, D_SLOT)[:, :3]
    m_q = m_b.reshape(n_slots, D_SLOT)[:, 3:]

    def h_t(T: Array) -> Array:
        Tb = T.reshape(T.shape[0], n_slots, 6)
        X = np.empty((T.shape[0], n_slots, D_SLOT))
        X[..., :3] = m_p + Tb[..., :3]
        X[..., 3:] = quat_mul(quat_exp(Tb[..., 3:]), m_q)
        return h(X.reshape(T.shape[0], -1))

    try:
        L = cholesky_psd(P_t, 'ukf update: P_t')
        mu, S_h, C_t = moment_match(
            h_t, np.zeros(K.shape[0]), P_t, 'ukf update: P_t', chol=L, spread=opts.ukf_spread
        )
        S = symmetrize(S_h + Rn)
        C = P_b @ cho_solve(L, C_t)
        Ls = cholesky_psd(S, 'ukf update: S')
    except NumericalError:
        return float('inf')
    v = y - mu
    nis = float(v @ cho_solve(Ls, v))
    if not np.isfinite(nis) or nis > gate_threshold(y.size, opts.chi2_prob):
        return nis
    gain = cho_solve(Ls, C.T).T
    state.x = state.x + gain @ v
    state.P = symmetrize(state.P - gain @ S @ gain.T)
    normalize_all_quaternions(state)
    return nis
