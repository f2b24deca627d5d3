"""The visual front end: KLT tracks on cam0, RANSAC on the tracks, left->right stereo matches.

METHOD.md §4 "Front end". Per stereo frame:

1. the smooth shading (vignetting) divided out of both images, then optional histogram
   equalisation / CLAHE;
2. pyramidal Lucas-Kanade (Bouguet 2001; ``cv2.calcOpticalFlowPyrLK``) of the live cam0 tracks
   from the previous cam0 image, seeded at the previous position or, when the caller passes a
   rotation prior (the gyro), at the rotated bearing as HybVIO does; then a forward-backward
   check (Kalal et al. 2010);
3. RANSAC on the temporal tracks: the 5-point essential-matrix solver (Nistér 2004;
   ``cv2.findEssentialMat``) on undistorted normalized coordinates, threshold in pixels
   divided by the focal length, with OpenCV's USAC (LO-RANSAC, deterministic seed): on a
   synthetic test with a 10 % independently moving object the classic ``cv2.RANSAC`` kept 59 %
   of the object's tracks and took 5 ms, USAC kept none and took 0.5 ms. HybVIO uses a
   gyro-aided 2-point or a 5-point RANSAC; this front end has no IMU input, so it uses the
   5-point one, which needs no rotation prior. It is skipped when the median flow is below
   ``ransac_min_parallax_px``: with (near) zero motion every epipolar geometry fits and
   RANSAC would only reject noise;
4. new Shi-Tomasi corners (``cv2.goodFeaturesToTrack``) away from the live tracks
   (``min_distance_px``), bucketed on a grid so that they spread over the image, until
   ``max_features`` tracks are live;
5. left->right matching of every track by LK seeded with the projection into cam1 of the
   point at a guessed depth (the track's last stereo depth, else the median depth of the
   previous frame, else ``stereo_depth_guess_m``), then a right->left LK consistency check and
   an epipolar check on undistorted coordinates with the calibrated essential matrix, and a
   positive-depth check.

Bad images never raise (except a size that does not match the calibration): a black, blank,
frozen (identical to the previous) or blurred frame gives few or no features, and the stats
say why (``low_texture``, ``frozen``). A frozen frame returns no features and the tracks that
continue after it get new ids, so a consumer can treat a missing id as an ended track.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from adf_vio.errors import DataError
from adf_vio.geometry.camera import StereoGeometry, epipolar_distance
from adf_vio.io.ahead import map_ahead
from adf_vio.io.dataset import reader_prepares
from adf_vio.io.types import Calibration, StereoFrame
from adf_vio.vio.options import FrontEndOptions

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

__all__ = [
    'FrameFeatures',
    'FrontEnd',
    'FrontEndOptions',
    'PreparedFrame',
    'draw_tracks',
    'prepare_ahead',
    'reader_stream',
    'remove_shading',
]


@dataclass(frozen=True)
class FrameFeatures:
    """The tracked features of one stereo frame.

    Attributes:
        stamp_ns: Frame stamp [ns].
        ids: Persistent track ids, shape (M,), unique; a track keeps its id while tracked.
        left_px: Distorted cam0 pixels, shape (M, 2) [px].
        left_norm: Undistorted normalized cam0 coordinates (x/z, y/z), shape (M, 2).
        right_px: cam1 pixels, shape (M, 2) [px], NaN where there is no stereo match.
        right_norm: Undistorted normalized cam1 coordinates, shape (M, 2), NaN where none.
        stats: Diagnostics: n_features, n_tracked, n_new, n_stereo, n_lost_flow, n_lost_fb,
            n_ransac_rejected, ransac_skipped, n_stereo_rejected (tried, not matched),
            n_stereo_skipped (not tried this frame, see ``stereo_retry_interval``),
            parallax_px (median frame-to-frame flow of the tracked points, in undistorted
            pixels), mean_track_length (frames), image_mean, image_std, low_texture and
            frozen (0/1 flags), time_ms (wall clock of :meth:`FrontEnd.process`), and its
            stages track_ms (LK + RANSAC), detect_ms, stereo_ms (with undistortion) [ms].
    """

    stamp_ns: int
    ids: NDArray[np.int64]
    left_px: FloatArray
    left_norm: FloatArray
    right_px: FloatArray
    right_norm: FloatArray
    stats: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.ids.shape[0])


def _empty_features(stamp_ns: int, stats: dict[str, float]) -> FrameFeatures:
    z = np.zeros((0, 2))
    return FrameFeatures(
        stamp_ns, np.zeros(0, dtype=np.int64), z, z.copy(), z.copy(), z.copy(), stats
    )


@dataclass(frozen=True)
class PreparedFrame(StereoFrame):
    """A stereo frame checked and equalised ahead of tracking (:meth:`FrontEnd.prepare`).

    Attributes:
        left, right: The checked mono8 images (``right`` as given when stereo is off).
        left_eq, right_eq: The equalised images the front end tracks on (``right_eq`` None
            when stereo is off).
        equalize: What made them (equalisation, clip limit, stereo, image sizes): a front
            end with other settings ignores them, and checks and equalises the images again.
    """

    left_eq: NDArray[np.uint8]
    right_eq: NDArray[np.uint8] | None = None
    equalize: tuple[Any, ...] = ()


class FrontEnd:
    """KLT + stereo front end; feed it stereo frames in time order.

    Args:
        calibration: The stereo calibration (cam0 left, cam1 right).
        options: Front end options.
    """

    def __init__(self, calibration: Calibration, options: FrontEndOptions | None = None) -> None:
        self.options = options or FrontEndOptions()
        self.stereo = StereoGeometry.from_calibration(calibration)
        self.cam0 = self.stereo.cam0
        self.cam1 = self.stereo.cam1
        self._size0 = (calibration.cam0.height, calibration.cam0.width)
        self._size1 = (calibration.cam1.height, calibration.cam1.width)
        o = self.options
        self._win = (o.lk_window_px, o.lk_window_px)
        self._criteria = (
            cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
            o.lk_max_iterations,
            o.lk_epsilon,
        )
        self._stereo_win = (o.stereo_lk_window_px, o.stereo_lk_window_px)
        self._stereo_criteria = (
            cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
            o.stereo_lk_max_iterations,
            o.lk_epsilon,
        )
        self._equalize_key = (
            o.equalize,
            float(o.clahe_clip_limit),
            float(o.shading_sigma_px),
            o.stereo,
            self._size0,
            self._size1,
        )
        self._local = threading.local()  # one CLAHE object per thread (prepare may run ahead)
        self._next_id = 0
        self._warned: set[str] = set()
        self.reset()

    def reset(self) -> None:
        """Drop every track and the previous image; ids keep increasing (never reused)."""
        self._prev_raw: NDArray[np.uint8] | None = None
        self._prev_pyr: NDArray[np.uint8] | None = None
        self._ids = np.zeros(0, dtype=np.int64)
        self._px = np.zeros((0, 2), dtype=np.float32)
        self._age = np.zeros(0, dtype=np.int64)
        self._depth = np.zeros(0)
        self._fails = np.zeros(0, dtype=np.int64)
        self._norm = np.zeros((0, 2))
        self._median_depth = float('nan')
        self._renumber = False

    # --- image handling -----------------------------------------------------------------------

    def _check_image(
        self, img: object, which: str, size: tuple[int, int], stamp: int
    ) -> NDArray[np.uint8]:
        arr = np.asarray(img)
        if arr.dtype not in (np.uint8, np.uint16):
            msg = f'stereo frame {stamp}: {which} image has dtype {arr.dtype}, expected uint8'
            raise DataError(msg)
        if arr.ndim == 3 and arr.shape[2] in (3, 4):
            self._warn_once('color', f'stereo frame {stamp}: {which} image is colour, using gray')
            arr = cv2.cvtColor(
                arr, cv2.COLOR_BGR2GRAY if arr.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
            )
        elif arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[:, :, 0]
        if arr.ndim != 2 or arr.shape != size:
            msg = (
                f'stereo frame {stamp}: {which} image has shape {arr.shape}, the calibration '
                f'says {size[1]}x{size[0]} (width x height) mono'
            )
            raise DataError(msg)
        if arr.dtype == np.uint16:
            self._warn_once('u16', f'stereo frame {stamp}: {which} image is 16 bit, using >> 8')
            arr = (arr >> 8).astype(np.uint8)
        return np.ascontiguousarray(arr)

    def _warn_once(self, key: str, msg: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            logger.warning(msg)

    def _equalize(self, img: NDArray[np.uint8]) -> NDArray[np.uint8]:
        o = self.options
        if o.shading_sigma_px > 0:
            img = remove_shading(img, o.shading_sigma_px)
        if o.equalize == 'clahe':
            clahe = getattr(self._local, 'clahe', None)
            if clahe is None:
                clahe = cv2.createCLAHE(clipLimit=o.clahe_clip_limit, tileGridSize=(8, 8))
                self._local.clahe = clahe
            return np.asarray(clahe.apply(img), dtype=np.uint8)
        if o.equalize == 'hist':
            return np.asarray(cv2.equalizeHist(img), dtype=np.uint8)
        return img

    def prepare(self, frame: StereoFrame) -> PreparedFrame:
        """Check and equalise a frame's images for :meth:`process` (from any thread).

        Raises:
            DataError: As :meth:`process` would for these images.
        """
        stamp = int(frame.stamp_ns)
        left = self._check_image(frame.left, 'left', self._size0, stamp)
        stereo = self.options.stereo
        right = self._check_image(frame.right, 'right', self._size1, stamp) if stereo else None
        return PreparedFrame(
            stamp_ns=stamp,
            left=left,
            right=right if right is not None else frame.right,
            left_eq=self._equalize(left),
            right_eq=self._equalize(right) if right is not None else None,
            equalize=self._equalize_key,
        )

    def _lk(
        self,
        pyr_a: NDArray[np.uint8],
        pyr_b: NDArray[np.uint8],
        pts: NDArray[np.float32],
        *,
        guess: NDArray[np.float32] | None = None,
        stereo: bool = False,
        levels: int | None = None,
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        o = self.options
        flags = 0
        nxt = None
        if guess is not None:
            flags = cv2.OPTFLOW_USE_INITIAL_FLOW
            nxt = guess.reshape(-1, 1, 2).copy()
        out, status, _ = cv2.calcOpticalFlowPyrLK(
            pyr_a,
            pyr_b,
            pts.reshape(-1, 1, 2),
            nxt,
            winSize=self._stereo_win if stereo else self._win,
            maxLevel=(o.stereo_lk_levels if stereo else o.lk_levels) if levels is None else levels,
            criteria=self._stereo_criteria if stereo else self._criteria,
            flags=flags,
            minEigThreshold=o.lk_min_eigenvalue,
        )
        ok = status.reshape(-1).astype(bool) & np.all(np.isfinite(out.reshape(-1, 2)), axis=1)
        return out.reshape(-1, 2).astype(np.float32), ok

    def _inside(self, px: NDArray[np.float32], size: tuple[int, int]) -> NDArray[np.bool_]:
        b = self.options.border_px
        h, w = size
        inside: NDArray[np.bool_] = (
            (px[:, 0] >= b) & (px[:, 1] >= b) & (px[:, 0] <= w - 1 - b) & (px[:, 1] <= h - 1 - b)
        )
        return inside

    # --- main entry ----------------------------------------------------------------------------

    def process(
        self, frame: StereoFrame, rotation_prior: FloatArray | None = None
    ) -> FrameFeatures:
        """Track, detect and stereo-match one frame.

        Args:
            frame: The stereo pair (uint8 mono images of the calibrated size).
            rotation_prior: Optional R_CkCk-1, shape (3, 3): the rotation taking cam0 vectors
                of the previous frame into this frame's cam0 (e.g. integrated gyro,
                R_CB R_BkBk-1 R_BC). It seeds the temporal LK at the rotated bearing of each
                track, which keeps tracks under fast rotation (the LK pyramid alone reaches
                ~50 px). None: each track starts at its previous position.

        Returns:
            The live tracks of this frame.

        Raises:
            DataError: If an image does not have the calibrated size or is not 8/16 bit.
        """
        t0 = time.perf_counter()
        o = self.options
        stamp = int(frame.stamp_ns)
        if not (isinstance(frame, PreparedFrame) and frame.equalize == self._equalize_key):
            frame = self.prepare(frame)
        left_raw, pyr = frame.left, frame.left_eq
        right_pyr = frame.right_eq  # None without stereo
        stats: dict[str, float] = dict.fromkeys(
            (
                'n_features', 'n_tracked', 'n_new', 'n_stereo', 'n_lost_flow', 'n_lost_fb',
                'n_ransac_rejected', 'ransac_skipped', 'n_stereo_rejected', 'n_stereo_skipped',
                'parallax_px', 'mean_track_length', 'low_texture', 'frozen',
                'track_ms', 'detect_ms', 'stereo_ms', 'ransac_two_point',
            ),
            0.0,
        )  # fmt: skip
        mean, std = cv2.meanStdDev(np.ascontiguousarray(left_raw[::4, ::4]))
        stats['image_mean'] = float(mean[0, 0])
        stats['image_std'] = float(std[0, 0])
        low_texture = stats['image_std'] < o.low_texture_std
        stats['low_texture'] = float(low_texture)

        if (
            o.drop_frozen
            and self._prev_raw is not None
            and np.array_equal(left_raw, self._prev_raw)
        ):
            # A repeated image carries no new information; report nothing, keep the tracks,
            # and give them new ids when they continue (a gap ends a track for the consumer).
            self._renumber = True
            stats['frozen'] = 1.0
            self._warn_once(
                'frozen', f'stereo frame {stamp}: left image identical to the previous'
            )
            stats['time_ms'] = (time.perf_counter() - t0) * 1e3
            return _empty_features(stamp, stats)
        self._prev_raw = left_raw

        ids, px, age, depth, fails = self._ids, self._px, self._age, self._depth, self._fails
        norm = self._norm
        n_prev = int(ids.shape[0])

        # 1. temporal tracking with a forward-backward check
        t1 = time.perf_counter()
        if n_prev > 0 and self._prev_pyr is not None:
            guess, left_view = self._predict(norm, px, rotation_prior)
            fwd, ok = self._lk(self._prev_pyr, pyr, px, guess=guess)
            ok &= self._inside(fwd, self._size0)
            if left_view is not None:
                ok &= ~left_view
            stats['n_lost_flow'] = float(n_prev - ok.sum())
            if np.any(ok):
                back, ok_b = self._lk(
                    pyr, self._prev_pyr, fwd[ok], guess=px[ok], levels=o.fb_lk_levels
                )
                fb_ok = ok_b & (np.linalg.norm(back - px[ok], axis=1) < o.fb_threshold_px)
                stats['n_lost_fb'] = float((~fb_ok).sum())
                ok[np.flatnonzero(ok)[~fb_ok]] = False
            prev_n = norm[ok]
            ids, px, age, depth, fails = ids[ok], fwd[ok], age[ok] + 1, depth[ok], fails[ok]
            norm = self.cam0.undistort(px.astype(np.float64))
            # 2. RANSAC on the temporal tracks
            if ids.shape[0] > 0:
                flow = np.linalg.norm(norm - prev_n, axis=1) * self.cam0.fu
                stats['parallax_px'] = float(np.median(flow))
                keep = self._ransac(prev_n, norm, stats, rotation_prior)
                ids, px, age, norm = ids[keep], px[keep], age[keep], norm[keep]
                depth, fails = depth[keep], fails[keep]
        else:
            ids, px, age, depth, fails = ids[:0], px[:0], age[:0], depth[:0], fails[:0]
            norm = norm[:0]
        if self._renumber and ids.shape[0] > 0:
            ids = np.arange(self._next_id, self._next_id + ids.shape[0], dtype=np.int64)
            self._next_id += int(ids.shape[0])
            age = np.ones_like(age)
        self._renumber = False
        stats['n_tracked'] = float(ids.shape[0])

        # 3. new corners
        t2 = time.perf_counter()
        stats['track_ms'] = (t2 - t1) * 1e3
        if ids.shape[0] < o.detect_threshold * o.max_features and not low_texture:
            new = self._detect(pyr, px, o.max_features - int(ids.shape[0]))
            new_norm = self.cam0.undistort(new.astype(np.float64))
            finite = np.all(np.isfinite(new_norm), axis=1)  # always, inside a sane calibration
            new, new_norm = new[finite], new_norm[finite]
            n_new = int(new.shape[0])
            stats['n_new'] = float(n_new)
            if n_new:
                ids = np.concatenate(
                    [ids, np.arange(self._next_id, self._next_id + n_new, dtype=np.int64)]
                )
                self._next_id += n_new
                px = np.vstack([px, new])
                age = np.concatenate([age, np.ones(n_new, dtype=np.int64)])
                depth = np.concatenate([depth, np.full(n_new, np.nan)])
                fails = np.concatenate([fails, np.zeros(n_new, dtype=np.int64)])
                norm = np.vstack([norm, new_norm])

        left_px = px.astype(np.float64)
        left_norm = norm
        right_px = np.full_like(left_px, np.nan)
        right_norm = np.full_like(left_px, np.nan)

        # 4. stereo matching
        t3 = time.perf_counter()
        stats['detect_ms'] = (t3 - t2) * 1e3
        if right_pyr is not None and ids.shape[0] > 0 and not low_texture:
            depth, fails = self._stereo(
                pyr,
                right_pyr,
                px=px,
                left_norm=left_norm,
                depth=depth,
                fails=fails,
                right_px=right_px,
                right_norm=right_norm,
                stats=stats,
            )

        self._ids, self._px, self._age, self._depth, self._fails = ids, px, age, depth, fails
        self._norm = norm
        self._prev_pyr = pyr
        stats['stereo_ms'] = (time.perf_counter() - t3) * 1e3
        stats['n_features'] = float(ids.shape[0])
        stats['mean_track_length'] = float(age.mean()) if age.shape[0] else 0.0
        stats['time_ms'] = (time.perf_counter() - t0) * 1e3
        if low_texture:
            self._warn_once(
                'texture', f'stereo frame {stamp}: image without texture (black/blank)'
            )
        return FrameFeatures(
            stamp, ids.copy(), left_px, left_norm.copy(), right_px, right_norm, stats
        )

    # --- stages --------------------------------------------------------------------------------

    def _predict(
        self, norm: FloatArray, px: NDArray[np.float32], rotation: FloatArray | None
    ) -> tuple[NDArray[np.float32] | None, NDArray[np.bool_] | None]:
        """Rotated bearings of the tracks projected into cam0 (points at infinity), and which
        tracks the rotation takes out of view (behind the camera or outside the image, or
        ``(None, None)`` without a prior). Those are seeded at their previous position, and
        the caller drops them: from there Lucas-Kanade can only lock onto other texture
        (measured: 3 of 114 tracks 96-170 px off under a 0.2 rad turn, passing the
        forward-backward check, which starts at the previous position)."""
        if rotation is None:
            return None, None
        R = np.asarray(rotation, dtype=np.float64)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            self._warn_once(
                'prior', f'rotation prior of shape {R.shape} ignored (need finite 3x3)'
            )
            return None, None
        rays = np.hstack([norm, np.ones((norm.shape[0], 1))]) @ R.T
        guess = px.copy()
        front = rays[:, 2] > 1e-3
        if np.any(front):
            guess[front] = self.cam0.project(rays[front]).astype(np.float32)
        bad = ~(front & np.all(np.isfinite(guess), axis=1) & self._inside(guess, self._size0))
        guess[bad] = px[bad]
        return guess, bad

    def _ransac(
        self,
        prev_n: FloatArray,
        cur_n: FloatArray,
        stats: dict[str, float],
        rotation: FloatArray | None = None,
    ) -> NDArray[np.bool_]:
        o = self.options
        keep: NDArray[np.bool_] = np.all(np.isfinite(prev_n), axis=1) & np.all(
            np.isfinite(cur_n), axis=1
        )
        if not o.ransac or keep.sum() < 8 or stats['parallax_px'] < o.ransac_min_parallax_px:
            stats['ransac_skipped'] = 1.0
            return keep
        R = None if rotation is None else np.asarray(rotation, dtype=np.float64)
        if o.ransac_two_point and R is not None and R.shape == (3, 3) and np.all(np.isfinite(R)):
            idx = np.flatnonzero(keep)
            inl2 = self._ransac_two_point(prev_n[idx], cur_n[idx], R)
            if inl2 is not None:
                stats['ransac_two_point'] = 1.0
                stats['n_ransac_rejected'] = float((~inl2).sum())
                keep[idx[~inl2]] = False
                return keep
        idx = np.flatnonzero(keep)
        found: Any = cv2.findEssentialMat(
            prev_n[idx],
            cur_n[idx],
            np.eye(3),
            method=cv2.USAC_DEFAULT,
            prob=o.ransac_confidence,
            threshold=o.ransac_threshold_px / self.cam0.fu,
        )
        E, mask = found if found is not None else (None, None)
        if E is None or mask is None:
            stats['ransac_skipped'] = 1.0
            return keep
        inl = mask.reshape(-1).astype(bool)
        stats['n_ransac_rejected'] = float((~inl).sum())
        keep[idx[~inl]] = False
        return keep

    def _ransac_two_point(
        self, prev_n: FloatArray, cur_n: FloatArray, R: FloatArray
    ) -> NDArray[np.bool_] | None:
        """2-point RANSAC on the translation direction given the rotation (Kneip et al. 2011).

        With R known, x1^T [t]x R x0 = 0 is linear in t: a . t = 0 with a = (R x0) x x1, so two
        tracks give t = a_i x a_j. Hypotheses from seeded random pairs; the inliers are within
        ``ransac_threshold_px`` of their epipolar line. The pairs are drawn from the tracks the
        rotation alone does not explain (tracks that only rotate fit any t); with fewer than 8
        of those the motion is taken as a pure rotation and they are rejected.

        Returns:
            The inlier mask, or None when fewer than half the tracks fit (the prior is then
            likely off, and the caller falls back to the 5-point solver).
        """
        o = self.options
        n = prev_n.shape[0]
        x0 = np.hstack([prev_n, np.ones((n, 1))]) @ R.T
        x1 = np.hstack([cur_n, np.ones((n, 1))])
        with np.errstate(divide='ignore', invalid='ignore'):
            derotated = np.linalg.norm(x0[:, :2] / x0[:, 2:] - cur_n, axis=1) * self.cam0.fu
        movers = np.flatnonzero(~(derotated < o.ransac_threshold_px))
        if movers.shape[0] < 8:
            # (near) pure rotation: t is unobservable and would fit any single outlier;
            # keep the tracks that the rotation explains
            inl_rot: NDArray[np.bool_] = derotated < o.ransac_threshold_px
            return inl_rot if inl_rot.sum() >= 0.5 * n else None
        a = np.cross(x0, x1)
        rng = np.random.default_rng(n)
        pairs = movers[rng.integers(0, movers.shape[0], size=(o.ransac_two_point_hypotheses, 2))]
        t = np.cross(a[pairs[:, 0]], a[pairs[:, 1]])
        norm_t = np.linalg.norm(t, axis=1)
        t = t[norm_t > 1e-12] / norm_t[norm_t > 1e-12, None]
        if t.shape[0] == 0:
            return None
        # epipolar lines l = [t]x (R x0) in image 1, per hypothesis and track: (H, n, 3)
        lines = np.cross(t[:, None, :], x0[None, :, :])
        num = np.abs(np.einsum('hnk,nk->hn', lines, x1))
        with np.errstate(divide='ignore', invalid='ignore'):
            dist = num / np.hypot(lines[..., 0], lines[..., 1]) * self.cam0.fu
        inliers = dist < o.ransac_threshold_px
        best = int(np.argmax(inliers.sum(axis=1)))
        inl: NDArray[np.bool_] = inliers[best]
        if inl.sum() < 0.5 * n:
            return None
        return inl

    def _detect(
        self, img: NDArray[np.uint8], px: NDArray[np.float32], n_want: int
    ) -> NDArray[np.float32]:
        o = self.options
        if n_want <= 0:
            return np.zeros((0, 2), dtype=np.float32)
        scale = 2**o.detect_level
        small = img
        for _ in range(o.detect_level):
            small = np.asarray(cv2.pyrDown(small), dtype=np.uint8)
        h, w = small.shape
        mask = np.zeros((h, w), dtype=np.uint8)
        b = max(1, int(np.ceil(o.border_px / scale)))
        mask[b : h - b, b : w - b] = 255
        r = max(1, round(o.min_distance_px / scale))
        # np.rint rounds half to even, as round() did: the same centres
        for c in np.rint((px + 0.5) / scale - 0.5).astype(np.int64).tolist():
            cv2.circle(mask, c, r, 0, -1)
        cand: NDArray[np.float32]
        cand, quality = _corners(
            small,
            max_corners=4 * n_want,
            quality_level=o.quality_level,
            min_distance=o.min_distance_px / scale,
            mask=mask,
            block_size=o.block_size,
        )
        if o.min_corner_eigenvalue > 0:
            cand = cand[quality >= o.min_corner_eigenvalue]
        if cand.shape[0] == 0:
            return cand
        cand = ((cand + 0.5) * scale - 0.5).astype(np.float32)
        if cand.shape[0] <= n_want:
            return cand
        # Bucketing: fill the emptiest grid cells first, strongest corners first in each cell.
        H, W = img.shape
        gc, gr = o.grid_cols, o.grid_rows

        def cell_of(p: NDArray[np.float32]) -> NDArray[np.int64]:
            cx = np.clip((p[:, 0] * gc / W).astype(np.int64), 0, gc - 1)
            cy = np.clip((p[:, 1] * gr / H).astype(np.int64), 0, gr - 1)
            return cy * gc + cx  # type: ignore[no-any-return]

        occupancy = np.bincount(cell_of(px), minlength=gc * gr)
        cells = cell_of(cand)
        # rank of each candidate within its cell (goodFeaturesToTrack sorts by quality)
        order = np.argsort(cells, kind='stable')
        sorted_cells = cells[order]
        starts = np.searchsorted(sorted_cells, sorted_cells, side='left')
        rank = np.empty_like(cells)
        rank[order] = np.arange(cells.shape[0]) - starts
        level = occupancy[cells] + rank
        pick = np.lexsort((np.arange(cells.shape[0]), level))[:n_want]
        return cand[np.sort(pick)]

    def _stereo(
        self,
        left_img: NDArray[np.uint8],
        right_img: NDArray[np.uint8],
        *,
        px: NDArray[np.float32],
        left_norm: FloatArray,
        depth: FloatArray,
        fails: NDArray[np.int64],
        right_px: FloatArray,
        right_norm: FloatArray,
        stats: dict[str, float],
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """Match the tracks into cam1; fills right_px / right_norm in place.

        Returns:
            The updated per-track depth [m] (last stereo depth, NaN if never matched) and
            count of consecutive stereo failures.
        """
        o = self.options
        R = self.stereo.T_C1C0[:3, :3]
        t = self.stereo.T_C1C0[:3, 3]
        n = px.shape[0]
        valid = np.all(np.isfinite(left_norm), axis=1)
        rays = np.hstack([left_norm, np.ones((n, 1))])
        rays[~valid] = [0.0, 0.0, 1.0]
        # tracks that failed repeatedly (occluded, out of cam1's view) are retried periodically
        retry = (fails < 2) | (fails % o.stereo_retry_interval == 0)
        todo = valid & retry
        stats['n_stereo_skipped'] = float((valid & ~retry).sum())
        wh = np.array([self._size1[1] - 1, self._size1[0] - 1], dtype=np.float64)

        def seed(idx: NDArray[np.int64], d: FloatArray) -> NDArray[np.float32]:
            g = self.cam1.project(rays[idx] * d[:, None] @ R.T + t)
            bad = ~np.all(np.isfinite(g), axis=1)
            g[bad] = px[idx][bad]
            return np.clip(g, 0.0, wh).astype(np.float32)

        # Candidates: each track with a stereo depth once, from that depth, with few pyramid
        # levels (a close seed; robust on repeated texture); each other track once per depth
        # hypothesis. All candidates of equal levels go through one LK call each way.
        seeded = np.flatnonzero(todo & np.isfinite(depth))
        unseeded = np.flatnonzero(todo & ~np.isfinite(depth))
        default = self._median_depth if np.isfinite(self._median_depth) else o.stereo_depth_guess_m
        hyps = (default, *o.stereo_depth_hypotheses_m)
        idx = np.concatenate([seeded, np.tile(unseeded, len(hyps))])
        seed_d = np.concatenate([depth[seeded], np.repeat(np.asarray(hyps), unseeded.shape[0])])
        levels = np.concatenate(
            [
                np.full(seeded.shape[0], o.stereo_lk_levels_seeded),
                np.full(unseeded.shape[0] * len(hyps), o.stereo_lk_levels),
            ]
        )
        guess = seed(idx, seed_d)
        m = np.full_like(guess, np.nan)
        lr = np.full(idx.shape[0], np.inf)
        for level in np.unique(levels):
            sel = np.flatnonzero(levels == level)
            mf, ok = self._lk(
                left_img, right_img, px[idx[sel]], guess=guess[sel], stereo=True, levels=int(level)
            )
            ok &= self._inside(mf, self._size1)
            sel, mf = sel[ok], mf[ok]
            if sel.shape[0] == 0:
                continue
            back, ok = self._lk(
                right_img, left_img, mf, guess=px[idx[sel]], stereo=True, levels=int(level)
            )
            err = np.linalg.norm(back - px[idx[sel]], axis=1)
            ok &= err < o.stereo_lr_threshold_px
            m[sel[ok]] = mf[ok]
            lr[sel[ok]] = err[ok]
        keep = np.flatnonzero(np.isfinite(lr))
        idx, m, lr = idx[keep], m[keep], lr[keep]
        n1 = self.cam1.undistort(m.astype(np.float64))
        epi = epipolar_distance(self.stereo.E, left_norm[idx], n1) * self.cam1.fu
        # depth along the cam0 ray: [x1]x (R x0 d + t) = 0 in least squares
        x1 = np.hstack([n1, np.ones((n1.shape[0], 1))])
        a = np.cross(x1, rays[idx] @ R.T)
        b = np.cross(x1, np.broadcast_to(t, x1.shape))
        with np.errstate(divide='ignore', invalid='ignore'):
            d = -np.sum(a * b, axis=1) / np.sum(a * a, axis=1)
        good = np.flatnonzero((epi < o.stereo_epipolar_threshold_px) & (d > o.stereo_min_depth_m))
        # per track, the candidate with the smallest left-right-left error
        good = good[np.lexsort((lr[good], idx[good]))]
        first = np.ones(good.shape[0], dtype=bool)
        first[1:] = idx[good][1:] != idx[good][:-1]
        best = good[first]
        tracks = idx[best]
        new_depth = np.full(n, np.nan)
        right_px[tracks] = m[best]
        right_norm[tracks] = n1[best]
        new_depth[tracks] = d[best]
        matched = np.isfinite(new_depth)
        n_stereo = int(matched.sum())
        stats['n_stereo'] = float(n_stereo)
        stats['n_stereo_rejected'] = float(todo.sum() - n_stereo)
        if n_stereo:
            self._median_depth = float(np.median(new_depth[matched]))
        fails = np.where(matched, 0, fails + 1)
        # a track that failed forgets its depth: next time it searches all the hypotheses
        return np.where(matched | todo, new_depth, depth), fails


def _corners(
    img: NDArray[np.uint8],
    *,
    max_corners: int,
    quality_level: float,
    min_distance: float,
    mask: NDArray[np.uint8],
    block_size: int,
    with_quality: bool | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Shi-Tomasi corners (N, 2) and their ``cv2.cornerMinEigenVal`` scores (N,).

    ``cv2.goodFeaturesToTrackWithQuality`` returns the scores it ranked by; an OpenCV without
    it (``with_quality`` False) scores the corners with a second ``cornerMinEigenVal`` over
    the image: the same numbers (test_vio_frontend.py), at 0.2 ms more per detection.
    """
    if with_quality is None:
        with_quality = hasattr(cv2, 'goodFeaturesToTrackWithQuality')
    detect: Any = cv2.goodFeaturesToTrackWithQuality if with_quality else cv2.goodFeaturesToTrack
    out = detect(
        img,
        maxCorners=max_corners,
        qualityLevel=quality_level,
        minDistance=min_distance,
        mask=mask,
        blockSize=block_size,
    )
    found, quality = out if with_quality else (out, None)
    if found is None or len(found) == 0:
        return np.zeros((0, 2), dtype=np.float32), np.zeros(0, dtype=np.float32)
    corners = np.asarray(found, dtype=np.float32).reshape(-1, 2)
    if with_quality:
        return corners, np.asarray(quality, dtype=np.float32).reshape(-1)
    eig = cv2.cornerMinEigenVal(img, block_size)
    ij = np.round(corners).astype(np.int64)
    return corners, np.asarray(eig[ij[:, 1], ij[:, 0]], dtype=np.float32)


#: The local mean is taken as at least this [gray levels] (the gain at most 128 / this): a
#: dark area, and its noise, is stretched at most 4x, and a black one stays black.
_SHADING_FLOOR = 32.0


def remove_shading(img: NDArray[np.uint8], sigma_px: float) -> NDArray[np.uint8]:
    """``128 img / max(G_sigma * img, floor)``: the image over its local mean brightness.

    The local mean (a Gaussian of std ``sigma_px``) is computed at up to 1/8 of the resolution
    (``sigma_px / 4`` at most, so the coarse grid still resolves the Gaussian) and its inverse
    interpolated bilinearly; the floor (32 gray levels) bounds the gain at 4, so a dark area
    and its noise are stretched at most 4x and a black one stays black.

    Args:
        img: An 8-bit mono image, shape (H, W).
        sigma_px: Std of the local mean [px], > 0.

    Returns:
        The unshaded 8-bit image (saturated at 255), shape (H, W).
    """
    h, w = img.shape
    step = int(min(8.0, max(1.0, sigma_px / 4.0)))
    small = cv2.resize(img, (max(1, w // step), max(1, h // step)), interpolation=cv2.INTER_AREA)
    mean = cv2.GaussianBlur(small.astype(np.float32), (0, 0), sigma_px / step)
    gain = cv2.resize(
        128.0 / np.maximum(mean, _SHADING_FLOOR), (w, h), interpolation=cv2.INTER_LINEAR
    )
    return np.asarray(cv2.multiply(img, gain, dtype=cv2.CV_8U), dtype=np.uint8)


def _ahead_depth(frontend: Any, depth: int | None) -> int:
    """How far :func:`prepare_ahead` prepares (0: not at all)."""
    equalizes = isinstance(frontend, FrontEnd) and (
        frontend.options.equalize != 'none' or frontend.options.shading_sigma_px > 0
    )
    if not equalizes:
        return 0
    return frontend.options.equalize_ahead if depth is None else depth


def reader_stream(frontend: Any, dataset: Any) -> tuple[Iterator[Any], bool]:
    """``dataset``'s stream, its frames prepared by ``frontend`` in the reader's own decoding
    thread where it has one (``Dataset.stream(prepare=...)``, :func:`~adf_vio.io.dataset.
    reader_prepares`: ASL folders and wrappers of them) and :func:`prepare_ahead` would
    prepare them; and whether they are (the caller then skips :func:`prepare_ahead`).
    Decoding and equalising in that one thread measured faster than one thread for each
    (docs/SPEED.md): the two threads beside the filter's slowed its prediction down. The
    frames, and so the results, are the same."""
    if _ahead_depth(frontend, None) > 0 and reader_prepares(dataset):
        return iter(dataset.stream(prepare=frontend.prepare)), True
    return iter(dataset.stream()), False


def prepare_ahead(frontend: Any, items: Iterable[Any], depth: int | None = None) -> Iterator[Any]:
    """``items`` with each stereo frame made a :class:`PreparedFrame` up to ``depth`` ahead.

    The frames are prepared (:meth:`FrontEnd.prepare`: checked and equalised) in one worker
    thread while the caller tracks the frames before them; IMU samples and anything else pass
    as they are, in order. A frame that ``prepare`` rejects passes unchanged (``process`` then
    raises its DataError in its turn), and an error of the source is raised after the items
    read before it. ``items`` pass unchanged, in the calling thread, with ``depth`` 0 (default:
    ``equalize_ahead``), without equalisation and shading removal, or for another kind of
    front end (e.g. the simulator's projections, which take no images).
    """
    depth = _ahead_depth(frontend, depth)
    if depth <= 0:
        yield from items
        return
    fe: FrontEnd = frontend

    def prepare(frame: StereoFrame) -> StereoFrame:
        try:
            return fe.prepare(frame)
        except DataError:
            return frame

    yield from map_ahead(
        prepare,
        items,
        depth,
        when=lambda item: isinstance(item, StereoFrame),
        max_buffer=64 * depth,
        name='adf_vio_equalize',
    )


def draw_tracks(
    frame: StereoFrame, features: FrameFeatures, previous: FrameFeatures | None = None
) -> NDArray[np.uint8]:
    """A debug image: cam0 with the tracks (green: stereo match, orange: mono only).

    Args:
        frame: The stereo frame the features belong to.
        features: The features of that frame.
        previous: The previous frame's features; when given, each track's flow since then is
            drawn as a line.

    Returns:
        BGR image, shape (H, W, 3), uint8.
    """
    left = np.asarray(frame.left)
    img = cv2.cvtColor(left, cv2.COLOR_GRAY2BGR) if left.ndim == 2 else left.copy()
    prev_pos: dict[int, FloatArray] = {}
    if previous is not None:
        prev_pos = {int(i): p for i, p in zip(previous.ids, previous.left_px, strict=True)}
    stereo = np.all(np.isfinite(features.right_px), axis=1)
    for i, p, s in zip(features.ids, features.left_px, stereo, strict=True):
        colour = (0, 220, 0) if s else (0, 140, 255)
        c = (round(float(p[0])), round(float(p[1])))
        q = prev_pos.get(int(i))
        if q is not None:
            q_int = (round(float(q[0])), round(float(q[1])))
            cv2.line(img, q_int, c, (255, 180, 0), 1, cv2.LINE_AA)
        cv2.circle(img, c, 3, colour, 1, cv2.LINE_AA)
    st = features.stats
    text = (
        f'tracks {len(features)}  stereo {int(st.get("n_stereo", 0))}  '
        f'new {int(st.get("n_new", 0))}  {st.get("time_ms", 0.0):.1f} ms'
    )
    cv2.putText(img, text, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1, cv2.LINE_AA)
    return np.asarray(img, dtype=np.uint8)
