"""Tests of the pinhole + radial-tangential camera and the stereo helpers."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from adf_vio.errors import DataError
from adf_vio.geometry.camera import (
    PinholeRadtan,
    StereoGeometry,
    epipolar_distance,
    essential_matrix,
    relative_transform,
    skew,
)
from adf_vio.io.types import Calibration, CameraCalibration, ImuCalibration

# EuRoC cam0 / cam1 (mav0/cam*/sensor.yaml of every EuRoC sequence).
CAM0 = CameraCalibration(
    width=752,
    height=480,
    intrinsics=np.array([458.654, 457.296, 367.215, 248.375]),
    distortion=np.array([-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]),
    T_BS=np.array(
        [
            [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
            [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
            [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949],
            [0.0, 0.0, 0.0, 1.0],
        ]
    ),
)
CAM1 = CameraCalibration(
    width=752,
    height=480,
    intrinsics=np.array([457.587, 456.134, 379.999, 255.238]),
    distortion=np.array([-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05]),
    T_BS=np.array(
        [
            [0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556],
            [0.999598781151, 0.0130119051815, 0.0251588363115, 0.0453689425024],
            [-0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038],
            [0.0, 0.0, 0.0, 1.0],
        ]
    ),
)
IMU = ImuCalibration(1.7e-4, 1.9e-5, 2.0e-3, 3.0e-3)


def _points_in_front(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform([-2.0, -1.5, 1.0], [2.0, 1.5, 6.0], size=(n, 3))


def test_projection_matches_opencv_project_points() -> None:
    cam = PinholeRadtan.from_calibration(CAM0)
    pts = _points_in_front(np.random.default_rng(0), 200)
    ours = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.distortion)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-8)


def test_projection_jacobian_matches_central_differences() -> None:
    cam = PinholeRadtan.from_calibration(CAM0)
    pts = _points_in_front(np.random.default_rng(1), 50)
    _, J = cam.project_with_jacobian(pts)
    h = 1e-6
    J_num = np.empty_like(J)
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        J_num[:, :, k] = (cam.project(pts + d) - cam.project(pts - d)) / (2 * h)
    np.testing.assert_allclose(J, J_num, rtol=1e-6, atol=1e-4)
    assert np.abs(J).max() > 10.0  # non-trivial [px/m]


def test_normalized_projection_jacobian_matches_central_differences() -> None:
    pts = _points_in_front(np.random.default_rng(2), 50)
    xy, J = PinholeRadtan.project_normalized_with_jacobian(pts)
    np.testing.assert_allclose(xy, pts[:, :2] / pts[:, 2:], atol=1e-15)
    np.testing.assert_allclose(PinholeRadtan.project_normalized(pts), xy)
    h = 1e-7
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        col = (
            PinholeRadtan.project_normalized(pts + d) - PinholeRadtan.project_normalized(pts - d)
        ) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], col, atol=1e-7)


def test_distortion_jacobian_matches_central_differences() -> None:
    cam = PinholeRadtan.from_calibration(CAM1)
    xy = np.random.default_rng(3).uniform(-0.9, 0.9, size=(40, 2))
    _, J = cam.distort_normalized(xy)
    h = 1e-7
    for k in range(2):
        d = np.zeros(2)
        d[k] = h
        col = (cam.distort_normalized(xy + d)[0] - cam.distort_normalized(xy - d)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], col, atol=1e-7)


@pytest.mark.parametrize('calib', [CAM0, CAM1], ids=['cam0', 'cam1'])
def test_undistort_round_trips_every_pixel_including_corners_below_a_thousandth_px(
    calib: CameraCalibration,
) -> None:
    cam = PinholeRadtan.from_calibration(calib)
    u, v = np.meshgrid(np.linspace(0, 751, 95), np.linspace(0, 479, 61))
    px = np.stack([u.ravel(), v.ravel()], axis=1)
    corners = np.array([[0.0, 0.0], [751.0, 0.0], [0.0, 479.0], [751.0, 479.0]])
    outside = corners + np.array([[-10, -10], [10, -10], [-10, 10], [10, 10]])
    px = np.vstack([px, corners, outside])
    norm = cam.undistort(px)
    assert np.all(np.isfinite(norm))
    back = cam.normalized_to_pixels(norm)
    assert np.abs(back - px).max() < 1e-3
    # and it agrees with OpenCV's iterative undistortion, given enough iterations
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    ref = cv2.undistortPoints(px.reshape(-1, 1, 2), cam.K, cam.distortion, None, None, None, crit)
    np.testing.assert_allclose(norm, ref.reshape(-1, 2), atol=1e-6)


def test_undistort_keeps_nan_rows_and_accepts_empty_input() -> None:
    cam = PinholeRadtan.from_calibration(CAM0)
    out = cam.undistort(np.array([[np.nan, np.nan], [367.215, 248.375]]))
    assert np.all(np.isnan(out[0]))
    np.testing.assert_allclose(out[1], [0.0, 0.0], atol=1e-12)
    assert cam.undistort(np.zeros((0, 2))).shape == (0, 2)


def test_wrong_input_shape_is_rejected() -> None:
    cam = PinholeRadtan.from_calibration(CAM0)
    with pytest.raises(ValueError, match=r'points_C: expected shape \(N, 3\)'):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r'px: expected shape \(N, 2\)'):
        cam.undistort(np.zeros((4, 3)))


def test_in_image_flags_the_border_and_nan() -> None:
    cam = PinholeRadtan.from_calibration(CAM0)
    px = np.array([[0.0, 0.0], [751.0, 479.0], [752.0, 10.0], [-0.5, 3.0], [np.nan, 1.0]])
    np.testing.assert_array_equal(cam.in_image(px), [True, True, False, False, False])
    np.testing.assert_array_equal(cam.in_image(px, margin=1.0), [False] * 5)


def test_bad_intrinsics_raise_data_error() -> None:
    bad = CameraCalibration(752, 480, np.array([0.0, 1.0, 2.0, 3.0]), np.zeros(4), np.eye(4))
    with pytest.raises(DataError, match='intrinsics must be 4 finite values'):
        PinholeRadtan.from_calibration(bad)
    bad = CameraCalibration(752, 480, np.array([1.0, 1.0, 2.0, 3.0]), np.zeros(3), np.eye(4))
    with pytest.raises(DataError, match='distortion must be 4 finite values'):
        PinholeRadtan.from_calibration(bad)


def test_stereo_transform_maps_body_points_and_satisfies_the_epipolar_constraint() -> None:
    rng = np.random.default_rng(4)
    T_C1C0 = relative_transform(CAM0.T_BS, CAM1.T_BS)
    pts_C0 = _points_in_front(rng, 30)
    pts_B = pts_C0 @ CAM0.T_BS[:3, :3].T + CAM0.T_BS[:3, 3]
    R1, t1 = CAM1.T_BS[:3, :3], CAM1.T_BS[:3, 3]
    pts_C1_ref = (pts_B - t1) @ R1
    pts_C1 = pts_C0 @ T_C1C0[:3, :3].T + T_C1C0[:3, 3]
    np.testing.assert_allclose(pts_C1, pts_C1_ref, atol=1e-12)
    E = essential_matrix(T_C1C0)
    n0 = pts_C0[:, :2] / pts_C0[:, 2:]
    n1 = pts_C1[:, :2] / pts_C1[:, 2:]
    assert epipolar_distance(E, n0, n1).max() < 1e-12
    # a vertical offset of 1 px in cam1 shows as ~1 px of epipolar error (horizontal baseline)
    off = n1 + np.array([0.0, 1.0 / 456.134])
    np.testing.assert_allclose(epipolar_distance(E, n0, off) * 456.134, 1.0, atol=0.05)


def test_stereo_geometry_of_euroc_has_an_eleven_centimetre_baseline_along_x() -> None:
    stereo = StereoGeometry.from_calibration(Calibration(CAM0, CAM1, IMU))
    assert stereo.baseline == pytest.approx(0.110, abs=0.002)
    t = stereo.T_C1C0[:3, 3]
    assert t[0] < -0.10  # cam1 is to the right of cam0: X_C1 = X_C0 - b
    np.testing.assert_allclose(stereo.E, skew(t) @ stereo.T_C1C0[:3, :3])


def test_stereo_geometry_rejects_a_zero_baseline_and_a_non_rigid_transform() -> None:
    with pytest.raises(DataError, match='zero baseline'):
        StereoGeometry.from_calibration(Calibration(CAM0, CAM0, IMU))
    sheared = CAM1.T_BS.copy()
    sheared[0, 1] += 0.1
    bad = CameraCalibration(752, 480, CAM1.intrinsics, CAM1.distortion, sheared)
    with pytest.raises(DataError, match='cam1 calibration: T_BS is not a finite 4x4 rigid'):
        StereoGeometry.from_calibration(Calibration(CAM0, bad, IMU))


def test_constants_equal_the_shared_euroc_sensor_yaml(euroc_micro: Path) -> None:
    for name, ref in (('cam0', CAM0), ('cam1', CAM1)):
        text = (euroc_micro / 'mav0' / name / 'sensor.yaml').read_text()
        data = yaml.safe_load(text.split('\n', 1)[1])
        np.testing.assert_allclose(data['intrinsics'], ref.intrinsics)
        np.testing.assert_allclose(data['distortion_coefficients'], ref.distortion)
        np.testing.assert_allclose(np.reshape(data['T_BS']['data'], (4, 4)), ref.T_BS)
