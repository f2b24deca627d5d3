"""The simulator's camera: projection against OpenCV, rays, and the rendered geometry."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from adf_vio.io import default_calibration
from adf_vio.sim.camera import distort, pixel_rays, project_camera, undistort
from adf_vio.sim.sequence import SimSequence, make_sequence


@pytest.fixture(scope='module')
def seq() -> SimSequence:
    return make_sequence(None, duration=2.0, seed=0)


def _cv2_project(points_W: np.ndarray, T_WC: np.ndarray, K: np.ndarray, dist: np.ndarray):
    T_CW = np.linalg.inv(T_WC)
    rvec, _ = cv2.Rodrigues(T_CW[:3, :3])
    uv, _ = cv2.projectPoints(points_W.reshape(-1, 1, 3), rvec, T_CW[:3, 3], K, dist)
    return uv.reshape(-1, 2)


@pytest.mark.parametrize('cam_index', [0, 1])
def test_projection_matches_cv2_project_points_with_the_euroc_calibration(cam_index: int):
    cam = [default_calibration().cam0, default_calibration().cam1][cam_index]
    rng = np.random.default_rng(cam_index)
    pts = np.c_[rng.uniform(-1.0, 1.0, (500, 2)), np.ones(500)] * rng.uniform(0.5, 9.0, (500, 1))
    ours = project_camera(pts, cam)
    ref, _ = cv2.projectPoints(
        pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.distortion
    )
    assert np.max(np.abs(ours - ref.reshape(-1, 2))) < 1e-9


def test_undistortion_inverts_distortion_over_the_whole_image():
    cam = default_calibration().cam0
    rays = pixel_rays(cam)
    assert np.allclose(np.linalg.norm(rays, axis=2), 1.0)
    uv = project_camera(rays.reshape(-1, 3), cam).reshape(cam.height, cam.width, 2)
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    assert np.max(np.abs(uv[..., 0] - u)) < 1e-6
    assert np.max(np.abs(uv[..., 1] - v)) < 1e-6
    xy = np.random.default_rng(0).uniform(-0.9, 0.9, (1000, 2))
    assert np.max(np.abs(undistort(distort(xy, cam.distortion), cam.distortion) - xy)) < 1e-10


def test_known_scene_points_project_where_the_calibration_says_in_both_images(seq: SimSequence):
    pts = seq.landmarks(3000, seed=1)
    cal = seq.calibration
    for cam_index, cam in enumerate((cal.cam0, cal.cam1)):
        T = seq.camera_poses(cam_index)[10]
        uv, visible = seq.project(pts, 10, cam_index, occlusion=False)
        ref = _cv2_project(pts[visible], T, cam.K, cam.distortion)
        assert visible.sum() > 200
        assert np.max(np.abs(uv[visible] - ref)) < 1e-6


def test_the_renderer_sees_each_visible_landmark_at_its_projected_pixel(seq: SimSequence):
    """Ray-cast depth at the projected pixel lands on the landmark (occlusion + distortion)."""
    pts = seq.landmarks(4000, seed=2)
    for cam_index in (0, 1):
        T = seq.camera_poses(cam_index)[20]
        depth, _ = seq.renderer.depth(T, cam_index)
        uv, visible = seq.project(pts, 20, cam_index, occlusion=True)
        ij = np.rint(uv[visible]).astype(int)
        dist = np.linalg.norm(pts[visible] - T[:3, 3], axis=1)
        rendered = depth[ij[:, 1], ij[:, 0]]
        # A pixel is 1/458 rad wide; allow grazing angles and rounding to the pixel centre.
        rel = np.abs(rendered - dist) / dist
        assert visible.sum() > 300
        assert np.mean(rel < 0.02) > 0.95
        # Occluded points are behind what the renderer sees.
        uv_all, vis_all = seq.project(pts, 20, cam_index, occlusion=False)
        hidden = vis_all & ~visible
        assert hidden.sum() > 20
        ij_h = np.rint(uv_all[hidden]).astype(int)
        dist_h = np.linalg.norm(pts[hidden] - T[:3, 3], axis=1)
        assert np.mean(depth[ij_h[:, 1], ij_h[:, 0]] < dist_h - 0.01) > 0.95


def test_observations_without_rendering_list_stereo_visible_landmarks(seq: SimSequence):
    pts = seq.landmarks(2000, seed=3)
    obs = seq.observations(pts)
    assert len(obs) == seq.frame_stamps_ns.shape[0] == 40
    assert all(o.ids.size > 100 for o in obs)
    o = obs[5]
    uvl, _ = seq.project(pts[o.ids], 5, 0)
    assert np.allclose(uvl, o.left)
    # Far landmarks have a near-zero, near ones a large disparity (cu differs by 13 px).
    assert np.ptp(o.left[:, 0] - o.right[:, 0]) > 8.0
    noisy = seq.observations(pts, pixel_noise=1.0, rng=np.random.default_rng(0))
    diff = noisy[5].left - o.left
    assert 0.8 < np.std(diff) < 1.2
