"""The HybVIO state layout, the filter belief N(x, P) and the pose trail with its slots.

State (METHOD.md §3), all in one vector::

    x = (p[3], v[3], q[4], T_a[3], b_a[3], b_w[3], c_a[3],  p_1[3], q_1[4], ..., p_S[3], q_S[4])

- ``p``, ``v``: body (IMU) position and velocity in the world frame (z up) [m], [m/s];
- ``q``: q_BtoW, 4 numbers (w, x, y, z) in the mean and in the covariance;
- ``T_a``: the diagonal of the multiplicative accelerometer correction [-];
- ``b_a``, ``b_w``: accelerometer [m/s^2] and gyroscope [rad/s] biases;
- ``c_a``: the slow, bounded accelerometer error (a Gauss-Markov process, see
  :mod:`adf_vio.vio.imu`) [m/s^2];
- ``(p_j, q_j)``: the trail, body poses at earlier frames (slot ``j``).

The first 22 entries are the IMU block, which the prediction changes; the trail is changed
only by the visual update and by :meth:`FilterState.augment`. The prediction defers the
cross-covariance ``P_it`` (IMU block x trail): it accumulates the linear map ``Phi`` with
``P_it <- Phi P_it`` over the frame interval and applies it once in
:meth:`FilterState.flush` (exact, see :mod:`adf_vio.vio.predict`).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from adf_vio.geometry.quaternion import quat_right

Array = npt.NDArray[np.float64]

P_ = slice(0, 3)
V_ = slice(3, 6)
Q_ = slice(6, 10)
TA_ = slice(10, 13)
BA_ = slice(13, 16)
BW_ = slice(16, 19)
CA_ = slice(19, 22)
PQ_ = slice(0, 10)  # p, v, q (the pose rows are P_ and Q_)
D_IMU = 22
D_SLOT = 7
#: Indices of the IMU pose (p, q) inside the IMU block.
POSE_IDX = np.r_[0:3, 6:10]


class FilterState:
    """The Gaussian belief over the VIO state and the trail bookkeeping.

    Attributes:
        x: Mean, shape (n,), n = 22 + 7 S.
        P: Covariance, shape (n, n).
        Phi: Deferred map on the IMU x trail cross-covariance, shape (22, 22).
        slot_frame: Frame index held in each trail slot, -1 when unused, shape (S,).
        slot_stamp: Stamp [ns] of each slot, shape (S,).
    """

    def __init__(self, n_slots: int, recent: int) -> None:
        self.n_slots = n_slots
        self.recent = recent
        self.n = D_IMU + D_SLOT * n_slots
        self.x = np.zeros(self.n)
        self.x[6] = 1.0
        self.x[TA_] = 1.0
        self.P = np.zeros((self.n, self.n))
        self.Phi = np.eye(D_IMU)
        self.phi_dirty = False
        self.slot_frame = np.full(n_slots, -1, dtype=np.int64)
        self.slot_stamp = np.zeros(n_slots, dtype=np.int64)
        self._lookup: dict[int, int] | None = None
        #: Index of the time offset ``td`` in the state, -1 when it is not estimated
        #: (:mod:`adf_vio.vio.calib`).
        self.td_index = -1

    def slot_lookup(self) -> dict[int, int]:
        """Frame index -> slot, for the slots in use (cached until the trail changes)."""
        if self._lookup is None:
            self._lookup = {int(f): j for j, f in enumerate(self.slot_frame) if f >= 0}
        return self._lookup

    def slot_index(self, j: int) -> npt.NDArray[np.intp]:
        """State indices of slot ``j``'s (p, q), shape (7,)."""
        s = D_IMU + D_SLOT * j
        return np.arange(s, s + D_SLOT)

    def slot_pose(self, j: int) -> tuple[Array, Array]:
        """Mean (p (3,), q (4,)) of slot ``j``."""
        s = D_IMU + D_SLOT * j
        return self.x[s : s + 3], self.x[s + 3 : s + 7]

    def flush(self) -> None:
        """Apply the deferred prediction map to the cross-covariance: ``P_it <- Phi P_it``."""
        if not self.phi_dirty:
            return
        cross = self.Phi @ self.P[:D_IMU, D_IMU:]
        self.P[:D_IMU, D_IMU:] = cross
        self.P[D_IMU:, :D_IMU] = cross.T
        self.Phi = np.eye(D_IMU)
        self.phi_dirty = False

    def choose_slot(self, frame: int) -> int:
        """The slot a new pose at ``frame`` replaces (HybVIO-like 'keep some older' slots).

        Unused slots first. Otherwise the newest ``recent`` poses are kept; among the older
        ones, the pose whose removal leaves the smallest gap relative to its age goes, so
        older poses thin out roughly geometrically (the effect of HybVIO's Hanoi slots).
        """
        free = np.flatnonzero(self.slot_frame < 0)
        if free.size:
            return int(free[0])
        order = np.argsort(-self.slot_frame)  # newest first
        old = order[self.recent :]
        if old.size <= 1:
            return int(order[-1])
        frames = self.slot_frame[old]  # descending
        best, best_cost = int(old[-1]), np.inf
        newest_old = int(self.slot_frame[order[self.recent - 1]]) if self.recent else frame
        for k, j in enumerate(old):
            newer = newest_old if k == 0 else int(frames[k - 1])
            older = int(frames[k + 1]) if k + 1 < frames.size else None
            age = frame - int(frames[k])
            if older is None:
                cost = (newer - int(frames[k])) / age * 0.999 if age > 4 * self.n_slots else np.inf
            else:
                cost = (newer - older) / age
            if cost < best_cost:
                best, best_cost = int(j), cost
        return best

    def augment(
        self,
        frame: int,
        stamp_ns: int,
        omega: Array | None = None,
        rest_s: float = 0.0,
        rest_rate: Array | None = None,
        *,
        td_observable: bool = True,
    ) -> int:
        """Copy the current pose (p, q) into a trail slot, mean and covariance; return it.

        With ``td`` in the state (``td_index >= 0``) and the body rate ``omega`` (3,) given,
        the slot is the pose at the IMU clock's time of the frame, ``rest_s`` after the
        current one (extrapolated with ``rest_rate``, default ``omega``), and depends on
        ``td`` (:meth:`_augment_td`), unless ``td_observable`` is False (at rest: then the
        slot carries no derivative in ``td`` and the update leaves ``td`` as it is).
        """
        if self.td_index >= 0 and omega is not None:
            rate = omega if rest_rate is None else rest_rate
            return self._augment_td(
                frame, stamp_ns, omega, rest_s, rate=rate, observable=td_observable
            )
        self.flush()
        j = self.choose_slot(frame)
        s = D_IMU + D_SLOT * j
        P = self.P
        # (slices, not index arrays: the same copies without the fancy-indexing cost)
        self.x[s : s + 3] = self.x[P_]
        self.x[s + 3 : s + 7] = self.x[Q_]
        pose = np.empty((D_SLOT, self.n))
        pose[:3] = P[P_]
        pose[3:] = P[Q_]
        block = np.empty((D_SLOT, D_SLOT))
        block[:, :3] = pose[:, P_]
        block[:, 3:] = pose[:, Q_]
        P[s : s + D_SLOT] = pose
        P[:, s : s + D_SLOT] = pose.T
        P[s : s + D_SLOT, s : s + D_SLOT] = block
        self.slot_frame[j] = frame
        self.slot_stamp[j] = stamp_ns
        self._lookup = None
        return j

    def _augment_td(
        self,
        frame: int,
        stamp_ns: int,
        omega: Array,
        rest_s: float,
        *,
        rate: Array,
        observable: bool = True,
    ) -> int:
        """The slot ``(p + v r, q * exp(rate r))`` at the rest ``r`` = ``rest_s`` (the
        frame's time, the stamp + ``td``, minus the current one) with its first-order
        covariance in ``td``: Jacobians ``I, r I, v`` on ``p, v, td`` and
        ``Omega(exp(rate r)), q_j (0, omega) / 2`` on ``q, td`` (:mod:`adf_vio.vio.calib`);
        not ``observable``: no ``td`` column (``v``, ``omega`` taken as 0 there)."""
        from adf_vio.geometry.quaternion import quat_exp

        self.flush()
        j = self.choose_slot(frame)
        s = D_IMU + D_SLOT * j
        P, x, k = self.P, self.x, self.td_index
        r = rest_s
        v = x[V_].copy()
        R = quat_right(quat_exp(rate * r))
        qj = R @ x[Q_]
        qj /= np.linalg.norm(qj)
        dq = 0.5 * quat_right(np.r_[0.0, omega]) @ qj
        vj = v
        if not observable:
            vj, dq = np.zeros(3), np.zeros(4)
        pose = np.empty((D_SLOT, self.n))
        pose[:3] = P[P_] + r * P[V_] + np.outer(vj, P[k])
        pose[3:] = R @ P[Q_] + np.outer(dq, P[k])
        block = np.empty((D_SLOT, D_SLOT))
        block[:, :3] = pose[:, P_] + r * pose[:, V_] + np.outer(pose[:, k], vj)
        block[:, 3:] = pose[:, Q_] @ R.T + np.outer(pose[:, k], dq)
        x[s : s + 3] = x[P_] + r * v
        x[s + 3 : s + 7] = qj
        P[s : s + D_SLOT] = pose
        P[:, s : s + D_SLOT] = pose.T
        P[s : s + D_SLOT, s : s + D_SLOT] = 0.5 * (block + block.T)
        self.slot_frame[j] = frame
        self.slot_stamp[j] = stamp_ns
        self._lookup = None
        return j

    def slot_pose_covariance(self, j: int) -> Array:
        """6x6 covariance of (position, orientation error) of slot ``j``'s pose, as
        :meth:`pose_covariance` (which is the current IMU pose's)."""
        idx = self.slot_index(j)
        q = self.x[idx[3:]]
        M = np.zeros((6, 7))
        M[:3, :3] = np.eye(3)
        M[3:, 3:] = 2.0 * quat_right(q)[:, 1:].T
        C = M @ self.P[np.ix_(idx, idx)] @ M.T
        return 0.5 * (C + C.T)

    def pose_covariance(self, flush: bool = True) -> Array:
        """6x6 covariance of (position, orientation error) of the current body pose.

        The orientation error is the world-frame rotation vector ``dtheta`` with
        ``q_true = exp(dtheta) * q_est``; ``dtheta = 2 Omega(q)[:, 1:]^T dq`` maps the
        4-number quaternion covariance to it (``Omega`` as in :func:`quat_right`).

        Args:
            flush: Apply the deferred prediction map first (:meth:`flush`). The block read
                here lies in the IMU block, which the map does not touch: False gives the same
                matrix and leaves the filter's arithmetic as it is (for IMU-rate outputs).
        """
        if flush:
            self.flush()
        q = self.x[Q_]
        M = np.zeros((6, 10))
        M[:3, :3] = np.eye(3)
        M[3:, 6:10] = 2.0 * quat_right(q)[:, 1:].T
        Ppq = self.P[:10, :10]
        C = M @ Ppq @ M.T
        return 0.5 * (C + C.T)
