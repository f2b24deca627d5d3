"""Online camera-IMU calibration: the time offset ``td`` and a correction of the extrinsics.

The states (``online_calibration`` options) sit in a block after the trail, which the IMU
prediction does not change (the deferred map ``FilterState.Phi`` covers it as it covers the
trail), in this order::

    x = (IMU block [22], trail [7 S], td [1]?, phi [3]?, t [3]?)

- ``td`` [s]: camera stamp + ``td`` = the IMU clock's time of the image. A trail pose is the
  IMU pose at the frame's stamp ``s`` extrapolated by ``td`` (OpenVINS' first-order rule)::

      p_j = p + v td,   q_j = q * exp(omega td)   (omega = gyro - b_w, body frame)

  with the Jacobian ``[v; q_j * (0, omega) / 2]`` on ``td`` given to the slot when it is
  added (:meth:`~adf_vio.vio.state.FilterState.augment`), so the visual update needs no
  velocity of old slots: a later correction of ``td`` reaches the slots through the
  cross-covariance.
- ``(phi, t)``: a body-frame correction ``D = (exp(phi), t)`` of the cameras' extrinsics,
  ``T_BS_c = D T_BS_c,calib`` for both cameras (the baseline stays the calibration's)::

      R_BC = exp(phi) R_BC0,   p_BC = exp(phi) p_BC0 + t

  so that ``X_c = R_BC^T (R(q_j)^T (X - p_j) - p_BC)`` depends on them with
  ``dX_c/dt = -R_BC^T`` and ``dX_c/dphi = R_BC^T [X_b - t]_x J_l(phi)`` (``X_b`` the point in
  the body, ``J_l`` the left Jacobian of SO(3)); the moment-matching update sees them as
  sigma-point coordinates (:func:`adf_vio.vio.update.ukf_update`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from adf_vio.geometry.quaternion import quat_to_rot, skew
from adf_vio.vio.options import OnlineCalibrationOptions
from adf_vio.vio.state import D_IMU, D_SLOT, FilterState
from adf_vio.vio.update import Rig, TrackMeasurement

Array = npt.NDArray[np.float64]

__all__ = [
    'CalibrationLayout',
    'add_calibration_states',
    'calibration_report',
    'effective_rig',
    'extrinsic_columns',
    'format_calibration',
    'left_jacobian',
    'rotvec_to_matrix',
]


@dataclass(frozen=True)
class CalibrationLayout:
    """Where the calibration states are (-1: not estimated).

    Attributes:
        td: Index of ``td``.
        ext: First index of ``(phi [3], t [3])``.
    """

    td: int = -1
    ext: int = -1

    @property
    def size(self) -> int:
        """Number of calibration states."""
        return (self.td >= 0) + 6 * (self.ext >= 0)

    def block(self, st: FilterState) -> tuple[Array, Array]:
        """Copies of the calibration states' mean and variances, each (size,)."""
        i = st.n - self.size
        return st.x[i:].copy(), np.diag(st.P)[i:].copy()


def rotvec_to_matrix(phi: Array) -> Array:
    """Rotation matrices of rotation vectors (Rodrigues), (..., 3) -> (..., 3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    a = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = skew(phi)
    small = a < 1e-8
    safe = np.where(small, 1.0, a)
    s = np.where(small, 1.0, np.sin(safe) / safe)
    c = np.where(small, 0.5, (1.0 - np.cos(safe)) / (safe * safe))
    out: Array = np.eye(3) + s * K + c * (K @ K)
    return out


def left_jacobian(phi: Array) -> Array:
    """The left Jacobian of SO(3): ``exp(phi + d) = exp(J_l(phi) d) exp(phi)`` to first order."""
    a = float(np.linalg.norm(phi))
    K = skew(np.asarray(phi, dtype=np.float64))
    if a < 1e-6:
        out: Array = np.eye(3) + 0.5 * K
        return out
    return np.asarray(
        np.eye(3) + (1.0 - math.cos(a)) / a**2 * K + (a - math.sin(a)) / a**3 * (K @ K),
        dtype=np.float64,
    )


def add_calibration_states(st: FilterState, opts: OnlineCalibrationOptions) -> CalibrationLayout:
    """Append the calibration block with its prior (uncorrelated with the rest) to ``st``."""
    n0 = st.n
    td = n0 if opts.estimate_time_offset else -1
    ext = n0 + (td >= 0) if opts.estimate_extrinsics else -1
    layout = CalibrationLayout(td, ext)
    m = layout.size
    if m == 0:
        return layout
    x = np.zeros(n0 + m)
    x[:n0] = st.x
    P = np.zeros((n0 + m, n0 + m))
    P[:n0, :n0] = st.P
    if td >= 0:
        x[td] = opts.time_offset_s
        P[td, td] = opts.time_offset_std_s**2
    if ext >= 0:
        r = math.radians(opts.rotation_std_deg) ** 2
        P[ext : ext + 6, ext : ext + 6] = np.diag([r, r, r, *[opts.translation_std_m**2] * 3])
    st.x, st.P, st.n = x, P, n0 + m
    st.td_index = td
    return layout


def effective_rig(st: FilterState, layout: CalibrationLayout, rig: Rig) -> Rig:
    """The rig ``rig`` (an :class:`~adf_vio.vio.update.Rig`) with the estimated correction."""
    if layout.ext < 0:
        return rig
    phi = st.x[layout.ext : layout.ext + 3]
    t = st.x[layout.ext + 3 : layout.ext + 6]
    R = rotvec_to_matrix(phi)
    R_BC = np.einsum('ij,cjk->cik', R, rig.R_BC)
    p_BC = np.einsum('ij,cj->ci', R, rig.p_BC) + t
    return dataclasses.replace(rig, R_BC=R_BC, p_BC=p_BC)


def extrinsic_columns(
    m: TrackMeasurement, st: FilterState, layout: CalibrationLayout, rig: Rig
) -> TrackMeasurement:
    """A track measurement with the extrinsic correction's 6 columns appended.

    ``m`` is linearised with :func:`effective_rig`'s ``rig``; its projected Jacobian gets
    ``A^T dpi/d(phi, t)``.
    """
    ext = layout.ext
    phi = st.x[ext : ext + 3]
    t = st.x[ext + 3 : ext + 6]
    base = D_IMU + D_SLOT * m.obs_slot
    p = st.x[base[:, None] + np.arange(3)]
    Rb = quat_to_rot(st.x[base[:, None] + np.arange(3, 7)])
    R_BC = rig.R_BC[m.obs_cam]
    p_BC = rig.p_BC[m.obs_cam]
    Xb = np.einsum('kji,kj->ki', Rb, m.point - p)
    Xc = np.einsum('kji,kj->ki', R_BC, Xb - p_BC)
    zi = 1.0 / Xc[:, 2]
    proj = Xc[:, :2] * zi[:, None]
    K = Xc.shape[0]
    Jp = np.zeros((K, 2, 3))
    Jp[:, 0, 0] = zi
    Jp[:, 1, 1] = zi
    Jp[:, :, 2] = -proj * zi[:, None]
    JpRc = Jp @ np.swapaxes(R_BC, 1, 2)
    H = np.empty((K, 2, 6))
    H[:, :, :3] = JpRc @ skew(Xb - t) @ left_jacobian(phi)
    H[:, :, 3:] = -JpRc
    H0 = np.concatenate([m.H0, m.A.T @ H.reshape(2 * K, 6)], axis=1)
    cols = np.concatenate([m.cols, np.arange(ext, ext + 6)]).astype(np.intp)
    return dataclasses.replace(m, H0=H0, cols=cols)


def calibration_report(
    st: FilterState, layout: CalibrationLayout, T_BS_cam0: Array
) -> dict[str, Any]:
    """The estimates and their stds (the ``--stats`` keys, ``vio/status``, the logs).

    Keys: ``time_offset_s``, ``time_offset_std_s`` (when estimated); ``T_BS_cam0`` (the
    estimated 4x4, row major, a list of 16), ``rotation_correction_deg``,
    ``translation_correction_m`` (norms of the correction) and their stds
    ``rotation_std_deg``, ``translation_std_m`` (when estimated).
    """
    out: dict[str, Any] = {}
    if layout.td >= 0:
        out['time_offset_s'] = float(st.x[layout.td])
        out['time_offset_std_s'] = float(math.sqrt(max(st.P[layout.td, layout.td], 0.0)))
    if layout.ext >= 0:
        e = layout.ext
        phi, t = st.x[e : e + 3], st.x[e + 3 : e + 6]
        D = np.eye(4)
        D[:3, :3] = rotvec_to_matrix(phi)
        D[:3, 3] = t
        T = D @ np.asarray(T_BS_cam0, dtype=np.float64)
        var = np.clip(np.diag(st.P)[e : e + 6], 0.0, None)
        out['T_BS_cam0'] = [float(v) for v in T.reshape(-1)]
        out['rotation_correction_deg'] = math.degrees(float(np.linalg.norm(phi)))
        out['translation_correction_m'] = float(np.linalg.norm(t))
        out['rotation_std_deg'] = math.degrees(math.sqrt(float(var[:3].max())))
        out['translation_std_m'] = math.sqrt(float(var[3:].max()))
    return out


def format_calibration(report: dict[str, Any]) -> str:
    """One line of :func:`calibration_report`'s estimates with their stds."""
    parts = []
    if 'time_offset_s' in report:
        td, sd = report['time_offset_s'], report['time_offset_std_s']
        parts.append(f'time offset {float(td) * 1e3:.2f} +- {float(sd) * 1e3:.2f} ms')
    if 'rotation_correction_deg' in report:
        r = report
        parts.append(
            f'extrinsic correction {float(r["rotation_correction_deg"]):.2f} deg '
            f'(+- {float(r["rotation_std_deg"]):.2f}), '
            f'{float(r["translation_correction_m"]) * 100:.2f} cm '
            f'(+- {float(r["translation_std_m"]) * 100:.2f})'
        )
    return 'online calibration: ' + '; '.join(parts)
