"""Rendered stereo images: texture for corners and KLT, epipolar-consistent stereo matches."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from adf_vio.io import StereoFrame
from adf_vio.sim.render import Photometric
from adf_vio.sim.sequence import SimSequence, make_sequence

FEATURES = {'maxCorners': 300, 'qualityLevel': 0.01, 'minDistance': 10}
LK = {'winSize': (21, 21), 'maxLevel': 3}


@pytest.fixture(scope='module')
def seq() -> SimSequence:
    return make_sequence(None, duration=2.0, seed=0)


@pytest.fixture(scope='module')
def frames(seq: SimSequence) -> list[StereoFrame]:
    return [seq.render_frame(j) for j in (10, 11)]


def _stereo_matches(seq: SimSequence, frame: StereoFrame) -> tuple[np.ndarray, np.ndarray]:
    corners = cv2.goodFeaturesToTrack(frame.left, **FEATURES)
    right, status, _ = cv2.calcOpticalFlowPyrLK(frame.left, frame.right, corners, None, **LK)
    back, status_b, _ = cv2.calcOpticalFlowPyrLK(frame.right, frame.left, right, None, **LK)
    ok = (status.ravel() == 1) & (status_b.ravel() == 1)
    ok &= np.linalg.norm((back - corners).reshape(-1, 2), axis=1) < 0.5
    return corners.reshape(-1, 2)[ok], right.reshape(-1, 2)[ok]


def _epipolar_residual_px(seq: SimSequence, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Sampson distance of undistorted matches to the calibration's epipolar geometry [px]."""
    cal = seq.calibration
    T_C1C0 = np.linalg.inv(cal.cam1.T_BS) @ cal.cam0.T_BS
    R, t = T_C1C0[:3, :3], T_C1C0[:3, 3]
    E = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]) @ R
    x0 = cv2.undistortPoints(left.reshape(-1, 1, 2), cal.cam0.K, cal.cam0.distortion)
    x1 = cv2.undistortPoints(right.reshape(-1, 1, 2), cal.cam1.K, cal.cam1.distortion)
    x0 = np.c_[x0.reshape(-1, 2), np.ones(len(left))]
    x1 = np.c_[x1.reshape(-1, 2), np.ones(len(right))]
    Ex0 = x0 @ E.T
    Etx1 = x1 @ E
    num = np.einsum('ij,ij->i', x1, Ex0)
    den = np.sqrt(Ex0[:, 0] ** 2 + Ex0[:, 1] ** 2 + Etx1[:, 0] ** 2 + Etx1[:, 1] ** 2)
    return np.abs(num / den) * cal.cam0.intrinsics[0]


def test_rendered_frames_are_euroc_sized_mono8_and_well_exposed(frames: list[StereoFrame]):
    for img in (frames[0].left, frames[0].right):
        assert img.dtype == np.uint8
        assert img.shape == (480, 752)
        assert 70.0 < img.mean() < 180.0
        assert np.mean(img == 255) < 0.01
        assert np.mean(img == 0) < 0.01
        assert img.std() > 20.0


def test_stereo_klt_matches_are_epipolar_consistent_after_undistortion(
    seq: SimSequence, frames: list[StereoFrame]
):
    left, right = _stereo_matches(seq, frames[0])
    assert len(left) >= 150
    res = _epipolar_residual_px(seq, left, right)
    assert np.median(res) < 0.3
    assert np.mean(res < 1.0) > 0.9
    # The same matches against a wrong extrinsic (baseline flipped to vertical) are not.
    swapped = right[:, ::-1].copy()
    assert np.median(_epipolar_residual_px(seq, left, swapped)) > 5.0


def test_rendered_texture_gives_corners_and_klt_tracks_like_real_euroc_images(
    frames: list[StereoFrame], euroc_micro: Path
):
    real = sorted((euroc_micro / 'mav0' / 'cam0' / 'data').glob('*.png'))[:2]
    real_imgs = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in real]
    n_real = len(cv2.goodFeaturesToTrack(real_imgs[0], **FEATURES))
    pts = cv2.goodFeaturesToTrack(frames[0].left, **FEATURES)
    n_sim = len(pts)
    assert n_sim >= 0.6 * n_real
    assert n_sim >= 150
    _, status, _ = cv2.calcOpticalFlowPyrLK(frames[0].left, frames[1].left, pts, None, **LK)
    assert np.mean(status) > 0.8


def test_klt_between_frames_follows_the_true_motion(seq: SimSequence, frames: list[StereoFrame]):
    """A tracked corner moves as its true 3D point (from the ray-cast depth) projects."""
    pts = cv2.goodFeaturesToTrack(frames[0].left, **FEATURES).reshape(-1, 2)
    nxt, status, _ = cv2.calcOpticalFlowPyrLK(
        frames[0].left, frames[1].left, pts.reshape(-1, 1, 2), None, **LK
    )
    T0 = seq.camera_poses(0)[10]
    depth, _ = seq.renderer.depth(T0, 0)
    ij = np.rint(pts).astype(int)
    from adf_vio.sim.camera import pixel_rays

    rays = pixel_rays(seq.calibration.cam0)[ij[:, 1], ij[:, 0]]
    world = T0[:3, 3] + (rays * depth[ij[:, 1], ij[:, 0], None]) @ T0[:3, :3].T
    pred, visible = seq.project(world, 11, 0, occlusion=False)
    ok = (status.ravel() == 1) & visible
    err = np.linalg.norm(nxt.reshape(-1, 2)[ok] - pred[ok] - (pts[ok] - np.rint(pts[ok])), axis=1)
    assert ok.sum() > 100
    assert np.median(err) < 0.5


def test_photometric_flags_add_noise_change_exposure_and_blur(seq: SimSequence):
    clean = seq.render_frame(5).left.astype(float)
    seq.photometric = Photometric(noise=4.0)
    noisy = seq.render_frame(5).left.astype(float)
    seq.photometric = Photometric(exposure=0.4)
    gains = [seq.gain(t) for t in np.linspace(0.0, 10.0, 50)]
    seq.photometric = Photometric(blur=0.02)
    blurred = seq.render_frame(30).left.astype(float)
    seq.photometric = Photometric()
    sharp = seq.render_frame(30).left.astype(float)
    assert 3.5 < np.std(noisy - clean) < 4.5
    assert max(gains) > 1.3
    assert min(gains) < 0.7

    def energy(img: np.ndarray) -> float:
        return float(np.mean(np.abs(np.diff(img, axis=1))))

    assert energy(blurred) < 0.95 * energy(sharp)
