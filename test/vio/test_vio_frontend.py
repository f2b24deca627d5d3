"""Tests of the visual front end on the real EuRoC snippet, synthetic shifts and bad images."""

from __future__ import annotations

import functools
import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adf_vio.errors import ConfigError, DataError
from adf_vio.geometry.camera import StereoGeometry, epipolar_distance
from adf_vio.io.calibration import load_calibration_dir
from adf_vio.io.types import Calibration, CameraCalibration, ImuCalibration, StereoFrame
from adf_vio.run.ahead import prepare_ahead
from adf_vio.vio.frontend import (
    FrameFeatures,
    FrontEnd,
    PreparedFrame,
    _corners,
    draw_tracks,
    remove_shading,
)
from adf_vio.vio.options import FrontEndOptions

F = 450.0
W, H = 752, 480
BASELINE = 0.11


def _pinhole_stereo() -> Calibration:
    """A distortion-free stereo pair, cam1 BASELINE m to the right of cam0 (x axis)."""
    intr = np.array([F, F, (W - 1) / 2, (H - 1) / 2])
    T1 = np.eye(4)
    T1[0, 3] = BASELINE
    cam0 = CameraCalibration(W, H, intr, np.zeros(4), np.eye(4))
    cam1 = CameraCalibration(W, H, intr, np.zeros(4), T1)
    return Calibration(cam0, cam1, ImuCalibration(1e-4, 1e-5, 1e-3, 1e-3))


def _texture(seed: int, h: int = H + 64, w: int = W + 64) -> np.ndarray:
    """A corner-rich random texture (blurred noise plus rectangles), uint8."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), 2.0)
    img = (img - img.mean()) * 4.0 + 128.0
    for _ in range(120):
        x, y = rng.integers(0, w - 20), rng.integers(0, h - 20)
        sx, sy = rng.integers(6, 30, size=2)
        cv2.rectangle(
            img, (int(x), int(y)), (int(x + sx), int(y + sy)), float(rng.uniform(0, 255)), -1
        )
    return np.clip(img, 0, 255).astype(np.uint8)


def _crop(tex: np.ndarray, dx: int = 0, dy: int = 0) -> np.ndarray:
    """The W x H window of tex with its content moved by (dx, dy) px: image(x) = tex(x - d)."""
    return np.ascontiguousarray(tex[32 - dy : 32 - dy + H, 32 - dx : 32 - dx + W])


@functools.cache
def _load_snippet(root: Path) -> tuple[Calibration, list[StereoFrame]]:
    mav0 = root / 'mav0'
    calibration = load_calibration_dir(mav0)
    frames = []
    for line in (mav0 / 'cam0' / 'data.csv').read_text().splitlines():
        if line.startswith('#') or not line.strip():
            continue
        stamp, name = (s.strip() for s in line.split(','))
        left, right = mav0 / 'cam0' / 'data' / name, mav0 / 'cam1' / 'data' / name
        if left.is_file() and right.is_file():
            frames.append(
                StereoFrame(
                    int(stamp),
                    cv2.imread(str(left), cv2.IMREAD_GRAYSCALE),
                    cv2.imread(str(right), cv2.IMREAD_GRAYSCALE),
                )
            )
    return calibration, frames


@functools.cache
def _snippet_run(root: Path) -> tuple[Calibration, list[FrameFeatures]]:
    calibration, frames = _load_snippet(root)
    front = FrontEnd(calibration)
    return calibration, [front.process(f) for f in frames]


# --- the real EuRoC snippet (static, motors running) --------------------------------------


@pytest.mark.slow
def test_real_snippet_keeps_about_180_spread_tracks_that_live_through_the_whole_window(
    euroc_micro: Path,
) -> None:
    _, feats = _snippet_run(euroc_micro)
    assert len(feats) == 95
    counts = np.array([len(f) for f in feats])
    assert counts.min() >= 150
    first = set(feats[0].ids.tolist())
    last = set(feats[-1].ids.tolist())
    assert len(first & last) >= 0.8 * len(first)  # the scene is static: tracks persist
    assert np.mean([f.stats['mean_track_length'] for f in feats[-10:]]) > 70
    # spread: every cell of a 4x3 grid holds some tracks
    px = feats[-1].left_px
    cells = np.floor(px[:, 0] / (W / 4)) + 4 * np.floor(px[:, 1] / (H / 3))
    assert np.unique(cells).shape[0] >= 11
    for f in feats:
        assert np.unique(f.ids).shape[0] == len(f)
        assert f.left_px.shape == f.left_norm.shape == f.right_px.shape == (len(f), 2)
        assert np.all(np.isfinite(f.left_px))
        assert np.all(np.isfinite(f.left_norm))


def test_real_snippet_tracks_have_near_zero_parallax_and_follow_the_image_motion(
    euroc_micro: Path,
) -> None:
    _, feats = _snippet_run(euroc_micro)
    _, frames = _load_snippet(euroc_micro)
    parallax = np.array([f.stats['parallax_px'] for f in feats[1:]])
    assert np.median(parallax) < 0.3
    # The drone sways by ~2 px over the window; phase correlation of the image centre measures
    # that shift independently of the tracker (the ground truth is not that precise).
    rows, cols = slice(100, 400), slice(100, 650)
    first = frames[0].left.astype(np.float32)
    for k in (60, 94):
        (sx, sy), _ = cv2.phaseCorrelate(
            first[rows, cols], frames[k].left.astype(np.float32)[rows, cols]
        )
        common, i0, ik = np.intersect1d(feats[0].ids, feats[k].ids, return_indices=True)
        assert common.shape[0] >= 0.8 * len(feats[0])
        p0 = feats[0].left_px[i0]
        centre = (p0[:, 0] > 100) & (p0[:, 0] < 650) & (p0[:, 1] > 100) & (p0[:, 1] < 400)
        assert centre.sum() >= 40
        moved = feats[k].left_px[ik][centre] - p0[centre]
        err = np.linalg.norm(moved - [sx, sy], axis=1)
        assert np.median(err) < 0.3
        assert np.percentile(err, 90) < 0.6
    assert np.hypot(sx, sy) > 1.0  # the last comparison is not trivial


def test_real_snippet_stereo_matches_are_epipolar_consistent_with_positive_disparity(
    euroc_micro: Path,
) -> None:
    calibration, feats = _snippet_run(euroc_micro)
    stereo = StereoGeometry.from_calibration(calibration)
    R_C0C1 = stereo.T_C1C0[:3, :3].T
    n_stereo = []
    for f in feats:
        has = np.all(np.isfinite(f.right_px), axis=1)
        n_stereo.append(int(has.sum()))
        assert f.stats['n_stereo'] == has.sum()
        assert np.all(np.isnan(f.right_norm[~has]))
        # independent of the front end: undistort here and use the calibrated E
        n1 = stereo.cam1.undistort(f.right_px[has])
        np.testing.assert_allclose(n1, f.right_norm[has], atol=1e-9)
        epi = (
            epipolar_distance(stereo.E, stereo.cam0.undistort(f.left_px[has]), n1) * stereo.cam1.fu
        )
        assert np.all(epi < 1.5)
        assert np.median(epi) < 0.5
        # disparity after rotating cam1's rays into cam0's orientation: cam1 is on the right
        rays1 = np.hstack([n1, np.ones((n1.shape[0], 1))]) @ R_C0C1.T
        disparity = (f.left_norm[has, 0] - rays1[:, 0] / rays1[:, 2]) * stereo.cam0.fu
        assert np.all(disparity > 0)
    assert min(n_stereo) >= 60  # the drone's frame hides the lower right of cam1


def test_real_snippet_debug_image_is_bgr_of_the_image_size(euroc_micro: Path) -> None:
    calibration, frames = _load_snippet(euroc_micro)
    front = FrontEnd(calibration)
    a = front.process(frames[0])
    b = front.process(frames[1])
    img = draw_tracks(frames[1], b, previous=a)
    assert img.shape == (H, W, 3)
    assert img.dtype == np.uint8
    gray = cv2.cvtColor(frames[1].left, cv2.COLOR_GRAY2BGR)
    assert np.count_nonzero(np.any(img != gray, axis=2)) > 1000  # the tracks are drawn


# --- synthetic images with known motion ---------------------------------------------------


def test_tracks_follow_a_known_image_shift_to_a_tenth_of_a_pixel() -> None:
    tex = _texture(1)
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(stereo=False))
    a = front.process(StereoFrame(0, _crop(tex), _crop(tex)))
    b = front.process(StereoFrame(1, _crop(tex, 3, -2), _crop(tex, 3, -2)))
    assert len(a) >= 150
    common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
    assert common.shape[0] >= 0.9 * len(a)
    err = b.left_px[ib] - a.left_px[ia] - np.array([3.0, -2.0])
    assert np.median(np.linalg.norm(err, axis=1)) < 0.05
    assert np.percentile(np.linalg.norm(err, axis=1), 95) < 0.1
    np.testing.assert_allclose(b.stats['parallax_px'], np.hypot(3, 2), atol=0.05)
    assert np.all(np.isnan(b.right_px))


def test_grid_bucketing_spreads_the_corners_into_a_low_contrast_half() -> None:
    tex = _crop(_texture(13)).astype(np.float32)
    tex[:, W // 2 :] = 128 + (tex[:, W // 2 :] - 128) * 0.25
    img = np.clip(tex, 0, 255).astype(np.uint8)
    frame = StereoFrame(0, img, img)
    spread = FrontEnd(_pinhole_stereo(), FrontEndOptions(stereo=False)).process(frame)
    assert len(spread) == 180
    assert np.mean(spread.left_px[:, 0] >= W // 2) > 0.35
    # without the grid, the strongest corners (all in the left half) win
    one_cell = FrontEndOptions(stereo=False, grid_cols=1, grid_rows=1)
    greedy = FrontEnd(_pinhole_stereo(), one_cell).process(frame)
    assert np.mean(greedy.left_px[:, 0] >= W // 2) < 0.05


def test_stereo_disparity_of_a_fronto_parallel_plane_matches_its_depth() -> None:
    tex = _texture(2)
    depth = 2.5
    disparity = F * BASELINE / depth  # 19.8 px
    d = round(disparity)
    front = FrontEnd(_pinhole_stereo())
    # cam1 is to the right: the plane appears shifted left by the disparity
    feats = front.process(StereoFrame(0, _crop(tex), _crop(tex, -d, 0)))
    has = np.all(np.isfinite(feats.right_px), axis=1)
    assert has.sum() >= 0.8 * len(feats)
    np.testing.assert_allclose(feats.left_px[has, 0] - feats.right_px[has, 0], d, atol=0.1)
    np.testing.assert_allclose(feats.left_px[has, 1], feats.right_px[has, 1], atol=0.1)
    np.testing.assert_allclose(
        feats.left_norm[has, 0] - feats.right_norm[has, 0], d / F, atol=1e-3
    )


@pytest.mark.parametrize('theta', [0.06, 0.2])
def test_a_rotation_prior_keeps_the_tracks_under_fast_rotation(theta: float) -> None:
    calibration = _pinhole_stereo()
    K = calibration.cam0.K
    R = Rotation.from_rotvec([0.3 * theta, theta, 0.1 * theta]).as_matrix()
    H_k = K @ R @ np.linalg.inv(K)  # the image of a rotating camera (plane at infinity)
    img0 = _crop(_texture(14))
    img1 = cv2.warpPerspective(img0, H_k, (W, H), flags=cv2.INTER_LINEAR)
    counts = {}
    for name, prior in (('none', None), ('gyro', R)):
        front = FrontEnd(calibration, FrontEndOptions(stereo=False))
        a = front.process(StereoFrame(0, img0, img0))
        b = front.process(StereoFrame(1, img1, img1), rotation_prior=prior)
        true = np.hstack([a.left_px, np.ones((len(a), 1))]) @ H_k.T
        true = true[:, :2] / true[:, 2:]
        visible = np.all((true > 20) & (true < [W - 20, H - 20]), axis=1)
        common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
        counts[name] = common.shape[0] / visible.sum()
        if name == 'gyro':
            assert counts[name] > 0.8
            err = np.linalg.norm(b.left_px[ib] - true[ia], axis=1)
            assert np.median(err) < 0.25
            assert err.max() < 1.0
    # 33 px (0.06 rad) of image motion: the pyramid alone copes; 112 px (0.2 rad) it does not
    assert counts['none'] > 0.85 if theta < 0.1 else counts['none'] < 0.3


def test_a_malformed_rotation_prior_is_ignored_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    tex = _texture(15)
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(stereo=False))
    a = front.process(StereoFrame(0, _crop(tex), _crop(tex)))
    with caplog.at_level(logging.WARNING, logger='adf_vio.vio.frontend'):
        b = front.process(StereoFrame(1, _crop(tex, 2, 0), _crop(tex, 2, 0)), np.eye(2))
    assert 'rotation prior of shape (2, 2) ignored' in caplog.text
    assert b.stats['n_tracked'] >= 0.9 * len(a)


_FG_BOX = (slice(250, 420), slice(60, 300))  # rows, cols of a nearer plane
_BAD_BOX = (slice(60, 220), slice(420, 700))  # an independently moving object


def _two_planes_and_an_object(shift_bg: int, shift_fg: int, shift_bad: int) -> np.ndarray:
    """A sideways-translating camera sees two planes move horizontally, an object vertically."""
    img = _crop(_texture(3), shift_bg, 0).copy()
    img[_FG_BOX] = _crop(_texture(4), shift_fg, 0)[_FG_BOX]
    img[_BAD_BOX] = _crop(_texture(5), 0, shift_bad)[_BAD_BOX]
    return img


def _in_bad(p: np.ndarray, margin: int) -> np.ndarray:
    return (
        (p[:, 1] >= 60 + margin)
        & (p[:, 1] < 220 - margin)
        & (p[:, 0] >= 420 + margin)
        & (p[:, 0] < 700 - margin)
    )


@pytest.mark.parametrize(
    ('shifts', 'prior'),
    [
        # with flows of ~4 px and no prior, a forward-motion geometry fits the object within the
        # 1 px threshold: the 5-point RANSAC needs 6 px here; the gyro's 2-point does with 4
        ((6, 12, 6), None),
        ((4, 9, 5), np.eye(3)),
    ],
    ids=['five-point', 'two-point-with-rotation-prior'],
)
def test_ransac_rejects_a_patch_moving_against_the_epipolar_geometry(
    shifts: tuple[int, int, int], prior: np.ndarray | None
) -> None:
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(stereo=False, max_features=250))
    img0, img1 = _two_planes_and_an_object(0, 0, 0), _two_planes_and_an_object(*shifts)
    a = front.process(StereoFrame(0, img0, img0))
    b = front.process(StereoFrame(1, img1, img1), rotation_prior=prior)
    inside = _in_bad(a.left_px, 12)
    outside = ~_in_bad(a.left_px, -12)
    assert inside.sum() >= 15
    survived = np.isin(a.ids, b.ids)
    assert b.stats['n_ransac_rejected'] >= 0.9 * inside.sum()
    assert survived[inside].mean() <= 0.1
    assert survived[outside].mean() >= 0.9
    assert b.stats['ransac_two_point'] == (prior is not None)


def test_a_wrong_rotation_prior_falls_back_to_the_five_point_ransac() -> None:
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(stereo=False, max_features=250))
    img0, img1 = _two_planes_and_an_object(0, 0, 0), _two_planes_and_an_object(6, 12, 6)
    a = front.process(StereoFrame(0, img0, img0))
    wrong = Rotation.from_rotvec([0.0, 0.0, 0.05]).as_matrix()  # 3 deg of roll that was not
    b = front.process(StereoFrame(1, img1, img1), rotation_prior=wrong)
    assert b.stats['ransac_two_point'] == 0.0
    survived = np.isin(a.ids, b.ids)
    assert survived[~_in_bad(a.left_px, -12)].mean() >= 0.9
    assert survived[_in_bad(a.left_px, 12)].mean() <= 0.1


def test_rendered_scene_tracks_and_stereo_matches_agree_with_the_true_projections() -> None:
    sim = pytest.importorskip('adf_vio.sim.sequence')
    seq = sim.make_sequence(None, duration=4.0, seed=3)
    front = FrontEnd(seq.calibration)
    frames = range(60, 63)  # 3.0-3.1 s of the procedural flight: 0.8 m/s and 0.6 rad/s
    feats = [front.process(seq.render_frame(j)) for j in frames]
    T0 = seq.camera_poses(0)[frames[0]]
    f0 = feats[0]
    # the 3D point of each first-frame track: cast its ray into the true scene
    rays = np.hstack([f0.left_norm, np.ones((len(f0), 1))]) @ T0[:3, :3].T
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    dist, _ = seq.scene.intersect(T0[:3, 3], rays)
    points = T0[:3, 3] + rays * dist[:, None]
    # KLT drifts like a random walk of ~0.1 px per frame here (10 px of flow per frame)
    for k, (median, p90) in ((1, (0.3, 0.8)), (2, (0.4, 1.2))):
        f = feats[k]
        assert f.stats['parallax_px'] > 5.0
        common, i0, ik = np.intersect1d(f0.ids, f.ids, return_indices=True)
        assert common.shape[0] >= 0.85 * len(f0)
        uv0, vis0 = seq.project(points[i0], frames[k], 0)
        uv1, vis1 = seq.project(points[i0], frames[k], 1)
        err = np.linalg.norm(f.left_px[ik] - uv0, axis=1)[vis0]
        assert vis0.mean() > 0.9
        assert np.median(err) < median
        assert np.percentile(err, 90) < p90
        # the stereo match, relative to the left track's own error
        both = vis0 & vis1
        has = both & np.all(np.isfinite(f.right_px[ik]), axis=1)
        assert has.sum() >= 0.85 * both.sum()
        rel = (f.right_px[ik] - uv1) - (f.left_px[ik] - uv0)
        rel_err = np.linalg.norm(rel[has], axis=1)
        assert np.median(rel_err) < 0.3
        assert np.percentile(rel_err, 90) < 1.0


# --- bad input ---------------------------------------------------------------------------


def test_black_and_blank_frames_give_no_features_and_say_why() -> None:
    front = FrontEnd(_pinhole_stereo())
    tex = _texture(6)
    assert len(front.process(StereoFrame(0, _crop(tex), _crop(tex)))) > 100
    black = np.zeros((H, W), np.uint8)
    out = front.process(StereoFrame(1, black, black))
    assert len(out) == 0
    assert out.stats['low_texture'] == 1.0
    grey = np.full((H, W), 200, np.uint8)
    out = front.process(StereoFrame(2, grey, grey))
    assert len(out) == 0
    assert out.stats['low_texture'] == 1.0
    # and it recovers with fresh ids
    back = front.process(StereoFrame(3, _crop(tex), _crop(tex)))
    assert len(back) > 100
    assert back.ids.min() > 0


def test_a_frozen_frame_gives_no_features_and_the_continuing_tracks_get_new_ids() -> None:
    front = FrontEnd(_pinhole_stereo())
    tex = _texture(7)
    a = front.process(StereoFrame(0, _crop(tex), _crop(tex, -10, 0)))
    frozen = front.process(StereoFrame(1, _crop(tex), _crop(tex, -10, 0)))
    assert len(frozen) == 0
    assert frozen.stats['frozen'] == 1.0
    b = front.process(StereoFrame(2, _crop(tex, 1, 0), _crop(tex, -9, 0)))
    assert len(b) >= 0.9 * len(a)
    assert np.intersect1d(a.ids, b.ids).shape[0] == 0
    assert b.stats['n_tracked'] >= 0.9 * len(a)
    # or, on request, a repeated image is tracked like any other (zero flow)
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(drop_frozen=False))
    a = front.process(StereoFrame(0, _crop(tex), _crop(tex, -10, 0)))
    again = front.process(StereoFrame(1, _crop(tex), _crop(tex, -10, 0)))
    assert again.stats['frozen'] == 0.0
    np.testing.assert_array_equal(again.ids, a.ids)
    np.testing.assert_allclose(again.left_px, a.left_px, atol=0.01)


def test_heavy_blur_gives_few_features_without_crashing() -> None:
    front = FrontEnd(_pinhole_stereo())
    tex = _texture(8)
    sharp = front.process(StereoFrame(0, _crop(tex), _crop(tex)))
    blurred = cv2.GaussianBlur(_crop(tex, 2, 0), (0, 0), 25.0)
    out = front.process(StereoFrame(1, blurred, blurred))
    assert len(out) < 0.5 * len(sharp)
    assert out.stats['n_lost_flow'] + out.stats['n_lost_fb'] > 0.5 * len(sharp)
    noise = np.random.default_rng(0).integers(0, 256, (H, W), dtype=np.uint8)
    out = front.process(StereoFrame(2, noise, noise))
    assert out.stats['n_tracked'] < 0.2 * len(sharp)


def test_an_image_of_the_wrong_size_raises_data_error_naming_the_frame() -> None:
    front = FrontEnd(_pinhole_stereo())
    small = np.zeros((240, 376), np.uint8)
    good = np.zeros((H, W), np.uint8)
    with pytest.raises(
        DataError,
        match=r'stereo frame 5: left image has shape \(240, 376\), the calibration says 752x480',
    ):
        front.process(StereoFrame(5, small, good))
    with pytest.raises(DataError, match='stereo frame 6: right image has shape'):
        front.process(StereoFrame(6, good, small))
    with pytest.raises(
        DataError, match='stereo frame 7: left image has dtype float32, expected uint8'
    ):
        front.process(StereoFrame(7, good.astype(np.float32), good))
    with pytest.raises(DataError, match='stereo frame 8: right image has dtype float64'):
        front.process(StereoFrame(8, good, np.zeros((H, W, 3))))


def test_a_black_right_image_gives_mono_tracks_only() -> None:
    front = FrontEnd(_pinhole_stereo())
    tex = _texture(12)
    out = front.process(StereoFrame(0, _crop(tex), np.zeros((H, W), np.uint8)))
    assert len(out) > 100
    assert out.stats['n_stereo'] == 0
    assert np.all(np.isnan(out.right_px))
    assert np.all(np.isfinite(out.left_norm))


def test_colour_and_16_bit_images_are_converted_with_a_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    front = FrontEnd(_pinhole_stereo())
    tex = _texture(9)
    colour = cv2.cvtColor(_crop(tex), cv2.COLOR_GRAY2BGR)
    wide = _crop(tex, 1, 0).astype(np.uint16) << 8
    with caplog.at_level(logging.WARNING, logger='adf_vio.vio.frontend'):
        a = front.process(StereoFrame(0, colour, colour))
        b = front.process(StereoFrame(1, wide, wide))
    assert len(a) > 100
    assert b.stats['n_tracked'] >= 0.9 * len(a)
    assert 'is colour, using gray' in caplog.text
    assert 'is 16 bit' in caplog.text


def test_reset_drops_the_tracks_and_never_reuses_an_id() -> None:
    front = FrontEnd(_pinhole_stereo())
    tex = _texture(10)
    a = front.process(StereoFrame(0, _crop(tex), _crop(tex)))
    front.reset()
    b = front.process(StereoFrame(1, _crop(tex), _crop(tex)))
    assert b.stats['n_tracked'] == 0
    assert b.ids.min() > a.ids.max()


@pytest.mark.parametrize(
    ('field', 'value', 'match'),
    [
        ('max_features', 0, 'max_features=0 is out of range'),
        ('lk_window_px', 20, 'lk_window_px=20 is out of range'),
        ('equalize', 'gamma', r"equalize='gamma' is out of range \(one of none, hist, clahe\)"),
        ('stereo_depth_hypotheses_m', (1.0, -2.0), 'stereo_depth_hypotheses_m'),
    ],
)
def test_out_of_range_options_raise_config_error(field: str, value: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        FrontEndOptions(**{field: value})  # type: ignore[arg-type]


@pytest.mark.parametrize('equalize', ['hist', 'clahe'])
def test_equalisation_options_track_a_dark_image(equalize: str) -> None:
    tex = (_texture(11) // 8).astype(np.uint8)  # a dark, low-contrast scene
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(equalize=equalize))
    a = front.process(StereoFrame(0, _crop(tex), _crop(tex, -8, 0)))
    b = front.process(StereoFrame(1, _crop(tex, 2, 1), _crop(tex, -6, 1)))
    assert len(a) > 100
    assert b.stats['n_tracked'] >= 0.8 * len(a)
    assert b.stats['n_stereo'] >= 0.5 * len(b)


def _vignette(img: np.ndarray, strength: float = 0.6) -> np.ndarray:
    """``img`` darkened by ``strength`` r^2 towards the corners (fixed in the image)."""
    u = np.arange(W) - (W - 1) / 2
    v = np.arange(H) - (H - 1) / 2
    r2 = u[None, :] ** 2 + v[:, None] ** 2
    return np.clip(img * (1.0 - strength * r2 / r2.max()), 0, 255).astype(np.uint8)


def test_shading_removal_divides_out_a_vignette() -> None:
    flat = np.full((H, W), 120, dtype=np.uint8)
    out = remove_shading(_vignette(flat), 30.0)
    assert _vignette(flat)[0, 0] < 0.45 * 120
    # the same level everywhere but within one smoothing scale of the border
    inner = out[40:-40, 40:-40].astype(float)
    assert abs(inner.mean() - 128) < 2
    assert inner.std() < 1.5
    assert out.dtype == np.uint8
    assert out.shape == (H, W)
    for bad in (-1.0, 5.0, float('inf')):  # 5 px: narrower than half an LK window
        with pytest.raises(ConfigError, match='shading_sigma_px'):
            FrontEndOptions(shading_sigma_px=bad)


def test_shading_removal_alone_is_still_done_ahead() -> None:
    tex = _vignette(_crop(_texture(3)))
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(equalize='none'))
    (got,) = prepare_ahead(front, [StereoFrame(0, tex, tex)], depth=2)
    assert isinstance(got, PreparedFrame)
    np.testing.assert_array_equal(got.left_eq, remove_shading(tex, 30.0))


def _tracking_error_under_a_vignette(sigma_px: float) -> np.ndarray:
    """Track a low-contrast scene moving 3x1 px a frame through a fixed vignette for 4 frames;
    each track's error against the true 12x4 px motion, shape (M, 2) [px]."""
    tex = (_texture(5) // 4 + 64).astype(np.uint8)
    front = FrontEnd(_pinhole_stereo(), FrontEndOptions(shading_sigma_px=sigma_px))
    first = front.process(StereoFrame(0, _vignette(_crop(tex)), _vignette(_crop(tex, -8, 0))))
    for k in range(1, 5):
        frame = StereoFrame(
            k, _vignette(_crop(tex, 3 * k, k)), _vignette(_crop(tex, 3 * k - 8, k))
        )
        last = front.process(frame)
    start = {int(i): j for j, i in enumerate(first.ids)}
    both = [(j, start[int(i)]) for j, i in enumerate(last.ids) if int(i) in start]
    assert len(both) > 150
    return np.array([last.left_px[j] - first.left_px[k] - (12, 4) for j, k in both])


def test_shading_removal_keeps_tracks_from_sliding_through_a_vignette() -> None:
    # Lucas-Kanade has no gain in its model: a patch darkening as it moves towards a corner
    # pulls the track (measured: RMS 0.085 px after 4 frames, 0.020 without the vignette)
    off = _tracking_error_under_a_vignette(0.0)
    on = _tracking_error_under_a_vignette(30.0)
    rms_off, rms_on = np.sqrt((off**2).mean()), np.sqrt((on**2).mean())
    assert rms_on < 0.7 * rms_off, (rms_on, rms_off)
    assert np.percentile(np.hypot(*on.T), 90) < 0.08


def test_corner_scores_equal_a_second_min_eigenvalue_pass_on_an_opencv_without_them() -> None:
    img = cv2.pyrDown(_texture(11)[:H, :W])
    mask = np.full(img.shape, 255, dtype=np.uint8)
    cv2.circle(mask, (100, 100), 40, 0, -1)
    kw = {
        'max_corners': 400,
        'quality_level': 0.001,
        'min_distance': 10.0,
        'mask': mask,
        'block_size': 3,
    }
    fast, q_fast = _corners(img, **kw, with_quality=True)
    slow, q_slow = _corners(img, **kw, with_quality=False)
    assert fast.shape[0] > 100
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_array_equal(q_fast, q_slow)
    # the mask is honoured: no corner inside the cleared disk
    assert np.all(np.hypot(fast[:, 0] - 100, fast[:, 1] - 100) > 39)
