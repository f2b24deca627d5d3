"""The start's velocity from stereo: the displacement between two early frames, measured.

A filter that starts in flight knows its velocity only as well as it is told (a restarted
node on a moving robot is told nothing: zero, with ``init.velocity_std``). The first track
updates are then linearised at trail poses that are off by the velocity error times the
frame interval, and from 2-3 m/s off they pushed the velocity further off and the gate
rejected every later track (docs/EXPERIMENTS.md).

Before those updates, every track seen in stereo at both the first frame ``a`` and the
current frame ``b`` gives the body displacement directly: its point triangulated from the
stereo pair in the body frame at each frame, ``B_a`` and ``B_b``, is one world point, so in
the body frame of ``a``::

    R(q_a)^T (p_b - p_a) = B_a - R_ab B_b,    R_ab = R(q_a)^T R(q_b)

with the relative rotation ``R_ab`` from the trail (it comes from the gyro over a few frames).
Written in frame ``a``, the measurement does not depend on the absolute attitude, which may be
off by 20 deg at a start in flight (in the world frame, such an error would rotate the
measured displacement by as much, unmodelled). The tracks' values are combined robustly
(median, then the inliers within 3 scaled MADs, each weighted by the inverse of its
covariance from the image noise: lateral ``Z sigma``, depth ``Z^2 sqrt(2) sigma / b``, which
lets points in different directions pin each other's depth direction); the covariance of the
mean is widened by the tracks' scatter beyond that noise (the Birge ratio). The update is
the EKF's, linearised in ``q_a`` and ``q_b`` (the relative rotation's uncertainty through the
tracks' mean point at ``b``): through the prediction's cross-covariance it corrects the
velocity. It is applied without a chi-square gate, since the prior it corrects may be wrong
by more than it says, and only with ``MIN_TRACKS`` inliers.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from adf_vio.geometry.quaternion import d_rotate_dq, d_rotate_inv_dq, quat_to_rot
from adf_vio.vio.state import FilterState
from adf_vio.vio.triangulation import triangulate_one
from adf_vio.vio.update import Rig, Track, ekf_update_linear

Array = npt.NDArray[np.float64]

__all__ = ['MIN_TRACKS', 'StereoDisplacement', 'stereo_displacement', 'stereo_displacement_update']

log = logging.getLogger(__name__)

#: Inlier tracks needed for the measurement.
MIN_TRACKS = 8
#: Floor of the measurement's std per axis [m]: the mean of a hundred tracks is not exact
#: (moving points, drift). With 2 mm the tilted start (20 deg, V1_02_medium projections, 3
#: seeds) got worse, 0.0163 -> 0.0214 m RMS ATE (ekf-ekf), the tight displacement pulling the
#: velocity against the tilt's gravity error; with 1 cm it did not (0.0158 m), and from 2-3 m/s
#: off no start diverged with either.
MIN_STD = 0.01


@dataclass(frozen=True)
class StereoDisplacement:
    """The measured ``R(q_a)^T (p_b - p_a)`` (body frame of ``a``) [m], its covariance
    [m^2] and how many tracks made it."""

    mean: Array
    cov: Array
    n_tracks: int
    #: The tracks' points at frame ``b`` (body frame), combined with the same weights: the
    #: measurement's dependence on the relative rotation goes through it.
    point_b: Array


def _body_point(rig: Rig, left: Array, right: Array, sigma: float) -> tuple[Array, Array] | None:
    """A stereo pair's point in the body frame and its covariance from the image noise
    ``sigma`` (normalised units): lateral ``Z sigma``, depth ``Z^2 sqrt(2) sigma / b`` in cam0;
    None without a match, behind the rig or beyond 30 m."""
    if not (np.all(np.isfinite(left)) and np.all(np.isfinite(right))):
        return None
    point, depths, _, _ = triangulate_one(rig.R_BC, rig.p_BC, np.stack([left, right]))
    if not (np.all(depths > 0.2) and np.all(depths < 30.0)):
        return None
    z = float(depths[0])
    baseline = float(np.linalg.norm(rig.p_BC[1] - rig.p_BC[0]))
    u, v = float(left[0]), float(left[1])
    J = np.array([[z, 0.0, u], [0.0, z, v], [0.0, 0.0, 1.0]])  # (u, v, Z) -> X_c
    s_z = z * z * math.sqrt(2.0) * sigma / baseline
    C_cam = (J * np.array([sigma**2, sigma**2, s_z**2])) @ J.T
    return point, rig.R_BC[0] @ C_cam @ rig.R_BC[0].T


def stereo_displacement(
    tracks: dict[int, Track],
    frame_a: int,
    frame_b: int,
    st: FilterState,
    rig: Rig,
    *,
    sigma: float,
) -> StereoDisplacement | None:
    """The displacement between the trail poses of frames ``a`` and ``b`` from the tracks seen
    in stereo at both (module docstring), ``sigma`` the image noise (normalised units); None
    with fewer than ``MIN_TRACKS`` inliers."""
    lookup = st.slot_lookup()
    if frame_a not in lookup or frame_b not in lookup:
        return None
    R_ab = quat_to_rot(st.slot_pose(lookup[frame_a])[1]).T @ quat_to_rot(
        st.slot_pose(lookup[frame_b])[1]
    )
    d: list[Array] = []
    pts: list[Array] = []
    info: list[Array] = []
    for tr in tracks.values():
        if frame_a not in tr.frames or frame_b not in tr.frames:
            continue
        ia, ib = tr.frames.index(frame_a), tr.frames.index(frame_b)
        A = _body_point(rig, tr.left[ia], tr.right[ia], sigma)
        B = _body_point(rig, tr.left[ib], tr.right[ib], sigma)
        if A is None or B is None:
            continue
        d.append(A[0] - R_ab @ B[0])
        pts.append(B[0])
        info.append(np.asarray(np.linalg.inv(A[1] + R_ab @ B[1] @ R_ab.T), dtype=np.float64))
    if len(d) < MIN_TRACKS:
        return None
    D, W, Pb = np.array(d), np.array(info), np.array(pts)
    dev = np.linalg.norm(D - np.median(D, axis=0), axis=1)
    keep = dev <= 3.0 * max(1.4826 * float(np.median(dev)), 1e-6)
    n = int(keep.sum())
    if n < MIN_TRACKS:
        return None
    D, W, Pb = D[keep], W[keep], Pb[keep]
    cov = np.linalg.inv(W.sum(axis=0))
    mean = cov @ np.einsum('nij,nj->i', W, D)
    point_b = cov @ np.einsum('nij,nj->i', W, Pb)
    E = D - mean
    # the tracks' scatter beyond the image noise (drift, moving points) widens the covariance
    birge = float(np.einsum('ni,nij,nj->', E, W, E)) / (3 * (n - 1))
    cov = max(1.0, birge) * cov + MIN_STD**2 * np.eye(3)
    return StereoDisplacement(mean, cov, n, point_b)


def stereo_displacement_update(
    st: FilterState,
    tracks: dict[int, Track],
    frame_a: int,
    frame_b: int,
    rig: Rig,
    *,
    sigma: float,
) -> StereoDisplacement | None:
    """Measure ``R(q_a)^T (p_b - p_a)`` (:func:`stereo_displacement`) and apply it as an EKF
    update of the two trail poses; the measurement, or None when there was
    none."""
    meas = stereo_displacement(tracks, frame_a, frame_b, st, rig, sigma=sigma)
    if meas is None:
        log.info('start-up: too few stereo tracks at frames %d and %d', frame_a, frame_b)
        return None
    lookup = st.slot_lookup()
    slot_a, slot_b = st.slot_index(lookup[frame_a]), st.slot_index(lookup[frame_b])
    ia, iqa, ib, iqb = slot_a[:3], slot_a[3:], slot_b[:3], slot_b[3:]
    qa, qb = st.x[iqa], st.x[iqb]
    Rt = quat_to_rot(qa).T
    dp = st.x[ib] - st.x[ia]
    # h(x) = R_a^T (p_b - p_a) + (R_a^T R_b - R_ab) B_b: the measured mean was formed with the
    # trail's R_ab, so the relative rotation's uncertainty (the gyro bias over the interval:
    # 3 mrad moves a point 4 m away by 12 mm) enters through its Jacobian
    Rb_pt = quat_to_rot(qb) @ meas.point_b
    cols = np.r_[ia, ib, iqa, iqb]
    H = np.hstack([-Rt, Rt, d_rotate_inv_dq(qa, dp + Rb_pt), Rt @ d_rotate_dq(qb, meas.point_b)])
    v = meas.mean - Rt @ dp
    nis = ekf_update_linear(st, v, H, cols, 0.0, prob=None, noise=meas.cov)
    if not np.isfinite(nis):
        log.info('start-up: stereo displacement not applied (innovation covariance not PD)')
        return None
    log.info(
        'start-up: stereo displacement from %d tracks, %.3f m (std %.3f m) after %.3f m predicted',
        meas.n_tracks,
        float(np.linalg.norm(meas.mean)),
        float(np.sqrt(np.trace(meas.cov))),
        float(np.linalg.norm(meas.mean - v)),
    )
    return meas
