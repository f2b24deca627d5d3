"""The start's velocity from stereo: the displacement between two early frames, measured.

A filter that starts in flight knows its velocity only as well as it is told (a restarted
node on a moving robot is told nothing: zero, with ``init.velocity_std``). The first track
updates are then linearised at trail poses that are off by the velocity error times the
frame interval, and from 2-3 m/s off they pushed the velocity further off and the gate
rejected every later track (docs/EXPERIMENTS.md).

Before those updates, every track seen in stereo at both the first frame ``a`` and the
current frame ``b`` gives the body displacement directly: its point triangulated from the
stereo pair in the body frame at each frame, ``B_a`` and ``B_b``, is one world point, so::

    p_b - p_a = R(q_a) B_a - R(q_b) B_b

with the attitudes from the trail (their relative rotation comes from the gyro; a common
attitude error rotates the small difference only). The tracks' values are combined robustly
(median, then the inliers within 3 scaled MADs, each weighted by the inverse of its
covariance from the image noise: lateral ``Z sigma``, depth ``Z^2 sqrt(2) sigma / b``, which
lets points in different directions pin each other's depth direction); the covariance of the
mean is widened by the tracks' scatter beyond that noise (the Birge ratio), and
``p_b - p_a`` is one linear measurement of the two trail positions: through the
prediction's cross-covariance it corrects the velocity. It is applied without a chi-square
gate, since the prior it corrects may be wrong by more than it says, and only with
``MIN_TRACKS`` inliers.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from adf_vio.gaussian.linalg import symmetrize
from adf_vio.geometry.quaternion import quat_to_rot
from adf_vio.vio.state import FilterState
from adf_vio.vio.triangulation import triangulate_one
from adf_vio.vio.update import Rig, Track, normalize_all_quaternions

Array = npt.NDArray[np.float64]

__all__ = ['MIN_TRACKS', 'StereoDisplacement', 'stereo_displacement', 'stereo_displacement_update']

log = logging.getLogger(__name__)

#: Inlier tracks needed for the measurement.
MIN_TRACKS = 8
#: Floor of the measurement's std per axis [m] (the mean of many tracks is not exact).
MIN_STD = 0.002


@dataclass(frozen=True)
class StereoDisplacement:
    """The measured ``p_b - p_a`` (world frame of the filter) [m], its covariance [m^2] and
    how many tracks made it."""

    mean: Array
    cov: Array
    n_tracks: int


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
    Ra = quat_to_rot(st.slot_pose(lookup[frame_a])[1])
    Rb = quat_to_rot(st.slot_pose(lookup[frame_b])[1])
    d, info = [], []
    for tr in tracks.values():
        if frame_a not in tr.frames or frame_b not in tr.frames:
            continue
        ia, ib = tr.frames.index(frame_a), tr.frames.index(frame_b)
        A = _body_point(rig, tr.left[ia], tr.right[ia], sigma)
        B = _body_point(rig, tr.left[ib], tr.right[ib], sigma)
        if A is None or B is None:
            continue
        d.append(Ra @ A[0] - Rb @ B[0])
        info.append(np.linalg.inv(Ra @ A[1] @ Ra.T + Rb @ B[1] @ Rb.T))
    if len(d) < MIN_TRACKS:
        return None
    D, W = np.array(d), np.array(info)
    dev = np.linalg.norm(D - np.median(D, axis=0), axis=1)
    keep = dev <= 3.0 * max(1.4826 * float(np.median(dev)), 1e-6)
    n = int(keep.sum())
    if n < MIN_TRACKS:
        return None
    D, W = D[keep], W[keep]
    cov = np.linalg.inv(W.sum(axis=0))
    mean = cov @ np.einsum('nij,nj->i', W, D)
    E = D - mean
    # the tracks' scatter beyond the image noise (drift, moving points) widens the covariance
    birge = float(np.einsum('ni,nij,nj->', E, W, E)) / (3 * (n - 1))
    cov = max(1.0, birge) * cov + MIN_STD**2 * np.eye(3)
    return StereoDisplacement(mean, cov, n)


def stereo_displacement_update(
    st: FilterState,
    tracks: dict[int, Track],
    frame_a: int,
    frame_b: int,
    rig: Rig,
    *,
    sigma: float,
) -> StereoDisplacement | None:
    """Measure ``p_b - p_a`` (:func:`stereo_displacement`) and apply it as a linear Kalman
    update of the two trail positions; the measurement, or None when there was none."""
    meas = stereo_displacement(tracks, frame_a, frame_b, st, rig, sigma=sigma)
    if meas is None:
        log.info('start-up: too few stereo tracks at frames %d and %d', frame_a, frame_b)
        return None
    st.flush()
    lookup = st.slot_lookup()
    ia, ib = st.slot_index(lookup[frame_a])[:3], st.slot_index(lookup[frame_b])[:3]
    cols = np.r_[ia, ib]
    H = np.hstack([-np.eye(3), np.eye(3)])
    PH = st.P[:, cols] @ H.T
    S = H @ PH[cols] + meas.cov
    K = np.linalg.solve(S, PH.T).T
    v = meas.mean - (st.x[ib] - st.x[ia])
    st.x = st.x + K @ v
    st.P = symmetrize(st.P - K @ S @ K.T)
    normalize_all_quaternions(st)
    log.info(
        'start-up: stereo displacement from %d tracks, %.3f m (std %.3f m) after %.3f m predicted',
        meas.n_tracks,
        float(np.linalg.norm(meas.mean)),
        float(np.sqrt(np.trace(meas.cov))),
        float(np.linalg.norm(meas.mean - v)),
    )
    return meas
