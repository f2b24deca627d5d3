"""The pinhole camera with radial-tangential distortion (EuRoC / OpenCV ``radtan``), batched.

Conventions:
- ``points_C`` are 3D points in the camera frame, shape (N, 3) [m], z forward;
- ``normalized`` coordinates are (x/z, y/z), undistorted, shape (N, 2) [-];
- ``px`` are distorted image pixels (u, v), shape (N, 2) [px], origin at the centre of the
  top-left pixel (OpenCV convention, as the EuRoC calibration uses);
- ``T_C1C0`` maps cam0 coordinates to cam1: ``X_C1 = R_C1C0 @ X_C0 + t_C1C0``.

The distortion model (Bradski and Kaehler, OpenCV ``projectPoints``; Kalibr ``radtan``)::

    r^2 = x^2 + y^2,   d = 1 + k1 r^2 + k2 r^4
    x_d = x d + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y d + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fu x_d + cu,   v = fv y_d + cv
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from adf_vio.errors import DataError
from adf_vio.io.types import Calibration, CameraCalibration

FloatArray = NDArray[np.float64]

__all__ = [
    'PinholeRadtan',
    'StereoGeometry',
    'epipolar_distance',
    'essential_matrix',
    'relative_transform',
    'skew',
]


def _as_points(points: object, dim: int, name: str) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == dim:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != dim:
        msg = f'{name}: expected shape (N, {dim}), got {arr.shape}'
        raise ValueError(msg)
    return arr


def _project_normalized_with_jacobian(points_C: FloatArray) -> tuple[FloatArray, FloatArray]:
    z = points_C[:, 2]
    inv_z = 1.0 / z
    xy = points_C[:, :2] * inv_z[:, None]
    J = np.zeros((points_C.shape[0], 2, 3))
    J[:, 0, 0] = inv_z
    J[:, 1, 1] = inv_z
    J[:, 0, 2] = -xy[:, 0] * inv_z
    J[:, 1, 2] = -xy[:, 1] * inv_z
    return xy, J


@dataclass(frozen=True)
class PinholeRadtan:
    """A pinhole camera with radial-tangential distortion.

    Attributes:
        fu: Focal length along u [px].
        fv: Focal length along v [px].
        cu: Principal point u [px].
        cv: Principal point v [px].
        k1: First radial coefficient [-].
        k2: Second radial coefficient [-].
        p1: First tangential coefficient [-].
        p2: Second tangential coefficient [-].
        width: Image width [px].
        height: Image height [px].
    """

    fu: float
    fv: float
    cu: float
    cv: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    width: int = 0
    height: int = 0

    @classmethod
    def from_calibration(cls, calibration: CameraCalibration) -> PinholeRadtan:
        """Build the camera from a :class:`CameraCalibration`.

        Raises:
            DataError: If the intrinsics or distortion do not have 4 finite entries or the focal
                lengths are not positive.
        """
        intr = np.asarray(calibration.intrinsics, dtype=np.float64).ravel()
        dist = np.asarray(calibration.distortion, dtype=np.float64).ravel()
        if intr.shape != (4,) or not np.all(np.isfinite(intr)) or intr[0] <= 0 or intr[1] <= 0:
            msg = (
                'camera calibration: intrinsics must be 4 finite values fu>0, fv>0, cu, cv;'
                f' got {intr.tolist()}'
            )
            raise DataError(msg)
        if dist.shape != (4,) or not np.all(np.isfinite(dist)):
            msg = (
                'camera calibration: distortion must be 4 finite values k1 k2 p1 p2;'
                f' got {dist.tolist()}'
            )
            raise DataError(msg)
        return cls(
            fu=float(intr[0]),
            fv=float(intr[1]),
            cu=float(intr[2]),
            cv=float(intr[3]),
            k1=float(dist[0]),
            k2=float(dist[1]),
            p1=float(dist[2]),
            p2=float(dist[3]),
            width=int(calibration.width),
            height=int(calibration.height),
        )

    @property
    def K(self) -> FloatArray:
        """The 3x3 camera matrix."""
        return np.array([[self.fu, 0.0, self.cu], [0.0, self.fv, self.cv], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> FloatArray:
        """The distortion coefficients k1, k2, p1, p2, shape (4,) (OpenCV order)."""
        return np.array([self.k1, self.k2, self.p1, self.p2])

    # --- distortion on the normalized plane -------------------------------------------------

    def _distort(
        self, x: FloatArray, y: FloatArray
    ) -> tuple[FloatArray, FloatArray, tuple[FloatArray, FloatArray]]:
        """The distorted (x_d, y_d) of 1-D x, y, and (r^2, radial factor) for the Jacobian."""
        k1, k2, p1, p2 = self.k1, self.k2, self.p1, self.p2
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + k2 * r2)
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return xd, yd, (r2, radial)

    def _distort_jacobian(
        self, x: FloatArray, y: FloatArray, radial_terms: tuple[FloatArray, FloatArray]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """d(x_d, y_d)/d(x, y) of 1-D x, y as its entries ``(j00, j01 = j10, j11)``.

        ``radial_terms``: what :meth:`_distort` returned for the same x, y.
        """
        k1, k2, p1, p2 = self.k1, self.k2, self.p1, self.p2
        r2, radial = radial_terms
        dradial_dr2 = k1 + 2.0 * k2 * r2
        j00 = radial + 2.0 * x * x * dradial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x
        j01 = 2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y
        j11 = radial + 2.0 * y * y * dradial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x
        return j00, j01, j11

    def distort_normalized(self, normalized: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Apply the distortion on the normalized plane.

        Args:
            normalized: Undistorted normalized coordinates (x, y), shape (N, 2).

        Returns:
            The distorted normalized coordinates (x_d, y_d), shape (N, 2), and their Jacobian
            d(x_d, y_d)/d(x, y), shape (N, 2, 2).
        """
        xy = _as_points(normalized, 2, 'normalized')
        x = xy[:, 0]
        y = xy[:, 1]
        xd, yd, terms = self._distort(x, y)
        j00, j01, j11 = self._distort_jacobian(x, y, terms)
        J = np.empty((xy.shape[0], 2, 2))
        J[:, 0, 0] = j00
        J[:, 0, 1] = j01
        J[:, 1, 0] = j01
        J[:, 1, 1] = j11
        return np.stack([xd, yd], axis=1), J

    def normalized_to_pixels(self, normalized: FloatArray) -> FloatArray:
        """Distort undistorted normalized coordinates into pixels.

        Args:
            normalized: (x, y), shape (N, 2).

        Returns:
            Distorted pixels (u, v), shape (N, 2) [px].
        """
        xy = _as_points(normalized, 2, 'normalized')
        xd, yd, _ = self._distort(xy[:, 0], xy[:, 1])
        return np.stack([self.fu * xd + self.cu, self.fv * yd + self.cv], axis=1)

    # --- projection ----------------------------------------------------------------------------

    def project(self, points_C: FloatArray) -> FloatArray:
        """Project camera-frame points to distorted pixels.

        Args:
            points_C: Points in the camera frame, shape (N, 3) [m]; the caller keeps z > 0.

        Returns:
            Distorted pixels, shape (N, 2) [px] (inf/NaN where z == 0).
        """
        pts = _as_points(points_C, 3, 'points_C')
        with np.errstate(divide='ignore', invalid='ignore'):
            inv_z = 1.0 / pts[:, 2]
            return self.normalized_to_pixels(pts[:, :2] * inv_z[:, None])

    def project_with_jacobian(self, points_C: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Project camera-frame points to distorted pixels, with the analytic Jacobian.

        The chain rule J = diag(fu, fv) @ d(x_d)/d(x) @ d(x)/d(P_C) with x = (X/Z, Y/Z).

        Args:
            points_C: Points in the camera frame, shape (N, 3) [m]; the caller keeps z > 0.

        Returns:
            Pixels, shape (N, 2) [px], and d(px)/d(points_C), shape (N, 2, 3) [px/m].
        """
        pts = _as_points(points_C, 3, 'points_C')
        with np.errstate(divide='ignore', invalid='ignore'):
            xy, J_norm = _project_normalized_with_jacobian(pts)
            xyd, J_dist = self.distort_normalized(xy)
            px = np.stack([self.fu * xyd[:, 0] + self.cu, self.fv * xyd[:, 1] + self.cv], axis=1)
            J = np.einsum('nij,njk->nik', J_dist, J_norm)
        J[:, 0, :] *= self.fu
        J[:, 1, :] *= self.fv
        return px, J

    @staticmethod
    def project_normalized(points_C: FloatArray) -> FloatArray:
        """Project camera-frame points on the normalized plane (no distortion).

        Args:
            points_C: shape (N, 3) [m], z > 0.

        Returns:
            (X/Z, Y/Z), shape (N, 2).
        """
        pts = _as_points(points_C, 3, 'points_C')
        with np.errstate(divide='ignore', invalid='ignore'):
            return pts[:, :2] / pts[:, 2:3]

    @staticmethod
    def project_normalized_with_jacobian(points_C: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Project on the normalized plane, with d(x, y)/d(points_C).

        Args:
            points_C: shape (N, 3) [m], z > 0.

        Returns:
            (X/Z, Y/Z), shape (N, 2), and the Jacobian [[1/Z, 0, -X/Z^2], [0, 1/Z, -Y/Z^2]],
            shape (N, 2, 3) [1/m].
        """
        pts = _as_points(points_C, 3, 'points_C')
        with np.errstate(divide='ignore', invalid='ignore'):
            return _project_normalized_with_jacobian(pts)

    # --- undistortion -------------------------------------------------------------------------

    def undistort(self, px: FloatArray, iterations: int = 20, tol: float = 1e-12) -> FloatArray:
        """Map distorted pixels to undistorted normalized coordinates.

        Newton's method on ``distort(x) = x_d`` with the analytic 2x2 Jacobian (vectorised),
        started from 10 fixed-point steps of ``cv2.undistortPoints``; 1-2 Newton steps then
        reach 1e-12 inside the EuRoC image, corners included. Points that do not converge (far
        outside the image where the model folds
        over) are returned as NaN.

        Args:
            px: Distorted pixels, shape (N, 2) [px]; NaN rows stay NaN.
            iterations: Maximum Newton iterations.
            tol: Convergence tolerance on the normalized residual [-].

        Returns:
            Undistorted normalized coordinates (x, y), shape (N, 2).
        """
        pix = _as_points(px, 2, 'px')
        target = np.stack([(pix[:, 0] - self.cu) / self.fu, (pix[:, 1] - self.cv) / self.fv], 1)
        xy = target.copy()
        if pix.shape[0] == 0:
            return xy
        finite = np.all(np.isfinite(pix), axis=1)
        if np.any(finite):
            # start from OpenCV's fixed-point iteration (C++, ~2e-3 px after 10 steps)
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 10, 1e-12)
            start = cv2.undistortPoints(
                pix[finite].reshape(-1, 1, 2), self.K, self.distortion, None, None, None, crit
            )
            xy[finite] = np.asarray(start, dtype=np.float64).reshape(-1, 2)
        x, y = xy[:, 0].copy(), xy[:, 1].copy()
        tx, ty = target[:, 0], target[:, 1]
        with np.errstate(divide='ignore', invalid='ignore'):
            for _ in range(iterations):
                xd, yd, terms = self._distort(x, y)
                rx, ry = xd - tx, yd - ty
                res = np.maximum(np.abs(rx), np.abs(ry))
                if not np.any(res > tol):
                    break
                j00, j01, j11 = self._distort_jacobian(x, y, terms)
                det = j00 * j11 - j01 * j01
                x -= (j11 * rx - j01 * ry) / det
                y -= (-j01 * rx + j00 * ry) / det
            else:
                xd, yd, _ = self._distort(x, y)
                res = np.maximum(np.abs(xd - tx), np.abs(yd - ty))
        xy = np.stack([x, y], axis=1)
        bad = ~(res <= max(tol, 1e-9))
        xy[bad] = np.nan
        return xy

    # --- helpers --------------------------------------------------------------------------------

    def in_image(self, px: FloatArray, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether pixels lie inside the image with a margin.

        Args:
            px: shape (N, 2) [px].
            margin: Border kept free [px].

        Returns:
            shape (N,), False for NaN rows.
        """
        pix = _as_points(px, 2, 'px')
        with np.errstate(invalid='ignore'):
            return (
                (pix[:, 0] >= margin)
                & (pix[:, 1] >= margin)
                & (pix[:, 0] <= self.width - 1 - margin)
                & (pix[:, 1] <= self.height - 1 - margin)
            )


def skew(v: FloatArray) -> FloatArray:
    """The cross-product matrix [v]x, such that skew(a) @ b = a x b.

    Args:
        v: shape (3,).

    Returns:
        shape (3, 3).
    """
    a = np.asarray(v, dtype=np.float64).ravel()
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def relative_transform(T_BS0: FloatArray, T_BS1: FloatArray) -> FloatArray:
    """The cam0 -> cam1 transform T_C1C0 = inv(T_BS1) @ T_BS0.

    Args:
        T_BS0: cam0-to-body, shape (4, 4).
        T_BS1: cam1-to-body, shape (4, 4).

    Returns:
        T_C1C0, shape (4, 4): X_C1 = T_C1C0 @ X_C0 (homogeneous).
    """
    T0 = np.asarray(T_BS0, dtype=np.float64)
    T1 = np.asarray(T_BS1, dtype=np.float64)
    R1 = T1[:3, :3]
    inv1 = np.eye(4)
    inv1[:3, :3] = R1.T
    inv1[:3, 3] = -R1.T @ T1[:3, 3]
    return inv1 @ T0


def essential_matrix(T_C1C0: FloatArray) -> FloatArray:
    """The essential matrix E = [t]x R of the pair, with x1^T E x0 = 0.

    Hartley and Zisserman 2004, eq. 9.12 (normalized, undistorted homogeneous coordinates
    x0 in cam0 and x1 in cam1).

    Args:
        T_C1C0: cam0 -> cam1 transform, shape (4, 4).

    Returns:
        shape (3, 3).
    """
    T = np.asarray(T_C1C0, dtype=np.float64)
    return skew(T[:3, 3]) @ T[:3, :3]


def epipolar_distance(E: FloatArray, norm0: FloatArray, norm1: FloatArray) -> FloatArray:
    """Distance of each cam1 point to the epipolar line of its cam0 match.

    l1 = E x0;  d = |x1^T l1| / sqrt(l1_0^2 + l1_1^2), on cam1's normalized plane
    (multiply by the focal length for an error in pixels).

    Args:
        E: Essential matrix, shape (3, 3).
        norm0: Normalized cam0 coordinates, shape (N, 2).
        norm1: Normalized cam1 coordinates, shape (N, 2).

    Returns:
        shape (N,) [-] (normalized units).
    """
    n0 = _as_points(norm0, 2, 'norm0')
    n1 = _as_points(norm1, 2, 'norm1')
    x0 = np.hstack([n0, np.ones((n0.shape[0], 1))])
    x1 = np.hstack([n1, np.ones((n1.shape[0], 1))])
    lines = x0 @ np.asarray(E, dtype=np.float64).T
    num = np.abs(np.sum(x1 * lines, axis=1))
    with np.errstate(divide='ignore', invalid='ignore'):
        return num / np.hypot(lines[:, 0], lines[:, 1])  # type: ignore[no-any-return]


@dataclass(frozen=True)
class StereoGeometry:
    """The two cameras and their relative pose.

    Attributes:
        cam0: Left camera.
        cam1: Right camera.
        T_C1C0: cam0 -> cam1 transform, shape (4, 4).
        E: Essential matrix x1^T E x0 = 0, shape (3, 3).
        baseline: |t_C1C0| [m].
    """

    cam0: PinholeRadtan
    cam1: PinholeRadtan
    T_C1C0: FloatArray
    E: FloatArray
    baseline: float

    @classmethod
    def from_calibration(cls, calibration: Calibration) -> StereoGeometry:
        """Build from a stereo :class:`Calibration` (cam0 left, cam1 right).

        Raises:
            DataError: If a T_BS is not a finite 4x4 rigid transform or the baseline is zero.
        """
        for name, cam in (('cam0', calibration.cam0), ('cam1', calibration.cam1)):
            T = np.asarray(cam.T_BS, dtype=np.float64)
            ok = T.shape == (4, 4) and bool(np.all(np.isfinite(T)))
            if ok:
                R = T[:3, :3]
                ok = bool(np.allclose(R @ R.T, np.eye(3), atol=1e-4)) and np.linalg.det(R) > 0
            if not ok:
                msg = f'{name} calibration: T_BS is not a finite 4x4 rigid transform'
                raise DataError(msg)
        T_C1C0 = relative_transform(calibration.cam0.T_BS, calibration.cam1.T_BS)
        baseline = float(np.linalg.norm(T_C1C0[:3, 3]))
        if baseline < 1e-6:
            msg = 'stereo calibration: cam0 and cam1 have the same position (zero baseline)'
            raise DataError(msg)
        return cls(
            cam0=PinholeRadtan.from_calibration(calibration.cam0),
            cam1=PinholeRadtan.from_calibration(calibration.cam1),
            T_C1C0=T_C1C0,
            E=essential_matrix(T_C1C0),
            baseline=baseline,
        )
