"""The pinhole + radial-tangential camera as the simulator uses it: projection and pixel rays.

Radial-tangential (OpenCV / EuRoC ``radial-tangential``) distortion of normalised coordinates
``(x, y)``, ``r^2 = x^2 + y^2`` (Brown-Conrady; OpenCV ``projectPoints`` with k1, k2, p1, p2):

    x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fu x_d + cu,   v = fv y_d + cv
"""

from __future__ import annotations

import numpy as np

from adf_vio.io.types import CameraCalibration, FloatArray


def distort(xy: FloatArray, distortion: FloatArray) -> FloatArray:
    """Apply radial-tangential distortion to normalised coordinates.

    Args:
        xy: Undistorted normalised coordinates, shape (N, 2).
        distortion: k1, k2, p1, p2, shape (4,).

    Returns:
        Distorted normalised coordinates, shape (N, 2).
    """
    k1, k2, p1, p2 = (float(v) for v in distortion)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def undistort(xy_d: FloatArray, distortion: FloatArray, iterations: int = 8) -> FloatArray:
    """Invert :func:`distort` by Newton iteration (vectorised; on EuRoC's cameras the
    reprojection error is below 1e-9 px after 6 iterations over the whole image).

    Args:
        xy_d: Distorted normalised coordinates, shape (N, 2).
        distortion: k1, k2, p1, p2, shape (4,).
        iterations: Newton iterations.

    Returns:
        Undistorted normalised coordinates, shape (N, 2).
    """
    k1, k2, p1, p2 = (float(v) for v in distortion)
    xy = xy_d.astype(np.float64).copy()
    for _ in range(iterations):
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + k1 * r2 + k2 * r2 * r2
        dradial = 2.0 * k1 + 4.0 * k2 * r2  # d radial / d (r^2) * 2
        err = distort(xy, distortion) - xy_d
        j11 = radial + x * dradial * x + 2.0 * p1 * y + 6.0 * p2 * x
        j12 = x * dradial * y + 2.0 * p1 * x + 2.0 * p2 * y
        j21 = y * dradial * x + 2.0 * p1 * x + 2.0 * p2 * y
        j22 = radial + y * dradial * y + 6.0 * p1 * y + 2.0 * p2 * x
        det = j11 * j22 - j12 * j21
        xy[:, 0] -= (j22 * err[:, 0] - j12 * err[:, 1]) / det
        xy[:, 1] -= (-j21 * err[:, 0] + j11 * err[:, 1]) / det
    return xy


def project_camera(points_C: FloatArray, camera: CameraCalibration) -> FloatArray:
    """Project camera-frame points to distorted pixels.

    Args:
        points_C: Points in the camera frame, shape (N, 3) [m], z > 0.
        camera: The camera.

    Returns:
        Pixel coordinates (u, v), shape (N, 2) [px] (pixel centres at integers, as OpenCV).
    """
    z = points_C[:, 2:3]
    xy_d = distort(points_C[:, :2] / z, camera.distortion)
    fu, fv, cu, cv = (float(v) for v in camera.intrinsics)
    return np.stack([fu * xy_d[:, 0] + cu, fv * xy_d[:, 1] + cv], axis=1)


def pixel_rays(camera: CameraCalibration) -> FloatArray:
    """The undistorted unit ray of every pixel centre, in the camera frame.

    Args:
        camera: The camera.

    Returns:
        Unit directions, shape (height, width, 3), row-major over (v, u).
    """
    fu, fv, cu, cv = (float(v) for v in camera.intrinsics)
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    xy_d = np.stack([(u.ravel() - cu) / fu, (v.ravel() - cv) / fv], axis=1)
    xy = undistort(xy_d, camera.distortion)
    rays = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    return rays.reshape(camera.height, camera.width, 3)


def T_WC(T_WB: FloatArray, camera: CameraCalibration) -> FloatArray:
    """Camera-to-world poses from body-to-world poses: ``T_WC = T_WB T_BS``, shape (N, 4, 4)."""
    return np.asarray(np.atleast_3d(T_WB).reshape(-1, 4, 4) @ camera.T_BS, dtype=np.float64)


def world_to_camera(points_W: FloatArray, T_WC_: FloatArray) -> FloatArray:
    """Transform world points into a camera frame: ``p_C = R_WC^T (p_W - t_WC)``, (N, 3)."""
    return np.asarray((points_W - T_WC_[:3, 3]) @ T_WC_[:3, :3], dtype=np.float64)
