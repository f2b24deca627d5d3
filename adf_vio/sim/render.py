"""The stereo renderer: vectorised ray casting of a textured :class:`Scene` through EuRoC cameras.

Per camera the undistorted unit ray of every (distorted) pixel is computed once
(:func:`adf_vio.sim.camera.pixel_rays`), so the rendered images carry the calibration's
radial-tangential distortion exactly. Per frame the rays are rotated into the world, the nearest
surface is found by ray casting (room exit + slab test per box, boxes culled by their projected
bounding rectangle), and the texture is sampled mipmap-style: each pixel's footprint on the
surface (distance x pixel angle / cos(incidence)) picks a blend of two levels of a Gaussian
pyramid, sampled bilinearly with ``cv2.remap``, which avoids aliasing at a distance. A slight
optical blur (sigma 0.6 px) and vignetting finish the image.
"""

from __future__ import annotations

import functools
import itertools
import logging
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from adf_vio.io.types import Calibration, CameraCalibration, FloatArray
from adf_vio.sim.camera import pixel_rays
from adf_vio.sim.scene import N_TEXTURES, Scene, _box_hit, _room_exit

logger = logging.getLogger(__name__)

TEXTURE_SIZE = 2048
"""Texture side [texels]."""
TEXEL = 0.01
"""Texel size on the surfaces [m] (a texture spans 20.48 m before it repeats)."""
LEVELS = 7
"""Pyramid levels of each texture."""
DETAIL_TEXEL = 0.0025
"""Texel size of the fine detail texture multiplied onto every surface [m]."""
DETAIL_LEVELS = 6
"""Levels of the detail pyramid; the last is a constant 1 (where the detail is unresolved)."""


@dataclass(frozen=True)
class Photometric:
    """Optional photometric effects.

    Attributes:
        noise: Standard deviation of additive Gaussian pixel noise [grey levels].
        exposure: Relative amplitude of slow exposure changes (0.3: gain 0.7 .. 1.3).
        blur: Exposure time for motion blur [s] (0: none).
        exposure_steps: Std of the auto-exposure steps, relative (0.15: the gain jumps by
            about 15 %), each camera on its own (a step every 2 s on average), and the slow
            changes out of phase between the cameras (0: none, both cameras alike).
        vignetting: Extra darkening at the image corners, relative (0.3: 30 % darker), on top
            of the lens's cos^4 falloff [-].
        blur_method: ``'subframes'``: the blur is rendered as 5 sub-frames over the exposure
            (5x the rendering cost); ``'rotation'``: the one rendered image is warped by the
            camera's rotation at 5 instants over the exposure and averaged (a few percent of
            the cost; the translation's share of the blur is left out: over 5 ms at 1 m/s a
            point 2 m away moves about 1 px, at 1 rad/s the rotation moves it 2.3 px).
    """

    noise: float = 0.0
    exposure: float = 0.0
    blur: float = 0.0
    exposure_steps: float = 0.0
    vignetting: float = 0.0
    blur_method: str = 'subframes'

    def __post_init__(self) -> None:
        if self.blur_method not in ('subframes', 'rotation'):
            msg = f"blur_method must be 'subframes' or 'rotation', got {self.blur_method!r}"
            raise ValueError(msg)

    @classmethod
    def hard(cls) -> Photometric:
        """EuRoC-like image defects: sensor noise 3 grey levels, auto-exposure drift (+-25 %)
        and steps (15 %) that differ between the cameras, 30 % extra vignetting, motion blur
        over a 5 ms exposure (rotation warp)."""
        return cls(
            noise=3.0,
            exposure=0.25,
            blur=0.005,
            exposure_steps=0.15,
            vignetting=0.3,
            blur_method='rotation',
        )

    @property
    def active(self) -> bool:
        """Any effect on."""
        return bool(self.noise or self.exposure or self.blur or self.exposure_steps)


@dataclass
class _CameraTables:
    rays: NDArray[np.float32]  # (3, N) unit rays in the camera frame
    xn: NDArray[np.float32]  # (N,) x / z of the rays
    yn: NDArray[np.float32]
    row_ymin: FloatArray  # (H,)
    row_ymax: FloatArray
    angle: NDArray[np.float32]  # (N,) angular pixel size [rad]
    vignette: NDArray[np.float32]  # (N,)


_TABLE_CACHE: dict[tuple[float, ...], _CameraTables] = {}


def _camera_tables(camera: CameraCalibration) -> _CameraTables:
    """Per-pixel rays and footprints of a camera (cached by its intrinsics and distortion)."""
    key = (camera.width, camera.height, *camera.intrinsics, *camera.distortion)
    if key not in _TABLE_CACHE:
        if len(_TABLE_CACHE) > 4:
            _TABLE_CACHE.clear()
        _TABLE_CACHE[key] = _make_camera_tables(camera)
    return _TABLE_CACHE[key]


def _make_camera_tables(camera: CameraCalibration) -> _CameraTables:
    rays = pixel_rays(camera)
    du = np.linalg.norm(np.gradient(rays, axis=1), axis=2)
    dv = np.linalg.norm(np.gradient(rays, axis=0), axis=2)
    angle = np.sqrt(du * dv)
    xn = rays[..., 0] / rays[..., 2]
    yn = rays[..., 1] / rays[..., 2]
    cos_axis = rays[..., 2]
    vignette = 0.55 + 0.45 * cos_axis**4
    return _CameraTables(
        rays=np.ascontiguousarray(rays.reshape(-1, 3).T.astype(np.float32)),
        xn=xn.ravel().astype(np.float32),
        yn=yn.ravel().astype(np.float32),
        row_ymin=yn.min(axis=1),
        row_ymax=yn.max(axis=1),
        angle=angle.ravel().astype(np.float32),
        vignette=vignette.ravel().astype(np.float32),
    )


class StereoRenderer:
    """Render the scene as the stereo pair of a calibrated rig.

    Args:
        scene: The world.
        calibration: cam0/cam1 intrinsics, distortion and T_BS.
    """

    def __init__(self, scene: Scene, calibration: Calibration) -> None:
        self.scene = scene
        self.calibration = calibration
        self.faces = scene.faces()
        self.pyramids = textures(scene.seed)
        self.detail = detail_texture(scene.seed)
        self._tables = [_camera_tables(calibration.cam0), _camera_tables(calibration.cam1)]
        self._corners = [scene.box_corners(i) for i in range(scene.n_boxes)]

    def cast(
        self, T_WC: FloatArray, cam_index: int
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]:
        """Ray-cast every pixel of one camera: nearest hit distance and face.

        Args:
            T_WC: Camera-to-world pose, shape (4, 4).
            cam_index: 0 (left, cam0) or 1 (right, cam1).

        Returns:
            (world ray directions, shape (3, N); distance along each ray [m], shape (N,);
            face index into :attr:`faces`, shape (N,)), N = height * width, row-major.
        """
        cam = self.calibration.cam0 if cam_index == 0 else self.calibration.cam1
        tab = self._tables[cam_index]
        R = T_WC[:3, :3]
        o = T_WC[:3, 3].astype(np.float64)
        dirs = R.astype(np.float32) @ tab.rays  # (3, N)
        t, face = _room_exit(o, dirs, self.scene.room_lo, self.scene.room_hi)
        W = cam.width
        for i, corners in enumerate(self._corners):
            rect = _clipped_rect((corners - o) @ R)
            if rect is None:
                continue
            x0, x1, y0, y1 = rect
            rows = np.flatnonzero((tab.row_ymax >= y0) & (tab.row_ymin <= y1))
            if rows.size == 0:
                continue
            s0, s1 = int(rows[0]) * W, (int(rows[-1]) + 1) * W
            xn, yn = tab.xn[s0:s1], tab.yn[s0:s1]
            m = (xn >= x0) & (xn <= x1) & (yn >= y0) & (yn <= y1)
            idx = np.flatnonzero(m) + s0
            _box_hit(o, dirs, self.scene, i, idx, t, face)
        return dirs, np.asarray(t, dtype=np.float32), face

    def depth(self, T_WC: FloatArray, cam_index: int) -> tuple[FloatArray, NDArray[np.int64]]:
        """Distance along each pixel's ray to the nearest surface and its face index.

        Args:
            T_WC: Camera-to-world pose, shape (4, 4).
            cam_index: 0 (left, cam0) or 1 (right, cam1).

        Returns:
            (distance [m], shape (H, W); face index, shape (H, W)).
        """
        cam = self.calibration.cam0 if cam_index == 0 else self.calibration.cam1
        _, t, face = self.cast(T_WC, cam_index)
        shape = (cam.height, cam.width)
        return np.asarray(t, dtype=np.float64).reshape(shape), face.reshape(shape)

    def render_radiance(self, T_WC: FloatArray, cam_index: int) -> NDArray[np.float32]:
        """Render one camera: linear brightness in [0, 1] before gain and noise.

        Args:
            T_WC: Camera-to-world pose, shape (4, 4).
            cam_index: 0 (left, cam0) or 1 (right, cam1).

        Returns:
            Image, shape (height, width), float32.
        """
        cam = self.calibration.cam0 if cam_index == 0 else self.calibration.cam1
        dirs, t, face = self.cast(T_WC, cam_index)
        img = self._shade(T_WC[:3, 3].astype(np.float64), dirs, t, face, self._tables[cam_index])
        return img.reshape(cam.height, cam.width)

    def _shade(
        self,
        o: FloatArray,
        dirs: NDArray[np.float32],
        t: NDArray[np.floating],
        face: NDArray[np.int64],
        tab: _CameraTables,
    ) -> NDArray[np.float32]:
        """Texture and shade the ray-cast pixels.

        Pixels are sorted by (texture, face) once; per face the texture coordinates are
        ``u = (o + t d - O_f) . U_f = t (d . U_f) + (o - O_f) . U_f`` (one small matrix product
        per face), and each texture is sampled on its contiguous run of pixels.
        """
        F = self.faces
        n_faces = F.texture.shape[0]
        key = F.texture[face] * n_faces + face
        # Small integer keys: numpy's stable sort is then a radix sort (linear time).
        small = key.astype(np.int16) if n_faces * N_TEXTURES < 32767 else key
        order = np.argsort(small, kind='stable')
        key_s = key[order]
        d = dirs[:, order]
        ts = t[order].astype(np.float32)
        n = ts.shape[0]
        uvn = np.empty((3, n), dtype=np.float32)
        axes = np.stack([F.u_axis, F.v_axis, F.normal], axis=1).astype(np.float32)  # (F, 3, 3)
        offs = np.einsum('fij,fj->fi', axes[:, :2].astype(np.float64), o - F.origin)
        bounds = np.r_[0, np.flatnonzero(np.diff(key_s)) + 1, n]
        seg_face = key_s[bounds[:-1]] % n_faces
        for a, b, f in zip(bounds[:-1], bounds[1:], seg_face, strict=True):
            uvn[:, a:b] = axes[f] @ d[:, a:b]
            uvn[0, a:b] = uvn[0, a:b] * ts[a:b] + np.float32(offs[f, 0])
            uvn[1, a:b] = uvn[1, a:b] * ts[a:b] + np.float32(offs[f, 1])
        u, v = uvn[0], uvn[1]
        cos = np.abs(uvn[2])
        foot = ts * tab.angle[order] / np.maximum(cos, np.float32(0.25)) / np.float32(TEXEL)
        level = np.clip(np.log2(np.maximum(foot, np.float32(1.0))), 0.0, LEVELS - 1.0)
        albedo = np.empty(n, dtype=np.float32)
        tex_s = F.texture[seg_face]
        tex_bounds = np.r_[bounds[:-1][np.r_[True, np.diff(tex_s) != 0]], n]
        for a, b in itertools.pairwise(tex_bounds):
            k = int(F.texture[key_s[a] % n_faces])
            albedo[a:b] = _sample(self.pyramids[k], u[a:b], v[a:b], level[a:b])
        # Fine detail only where it is resolved (near surfaces); farther it averages to 1.
        detail_level = level + np.float32(np.log2(TEXEL / DETAIL_TEXEL))
        near = np.flatnonzero(detail_level < DETAIL_LEVELS - 1)
        if near.size:
            un, vn = u[near], v[near]
            albedo[near] *= _sample(
                self.detail, un + vn * 0.37, vn - un * 0.29, detail_level[near], DETAIL_TEXEL
            )
        albedo *= F.shade.astype(np.float32)[face[order]] * tab.vignette[order]
        out = np.empty(n, dtype=np.float32)
        out[order] = albedo
        return out


_BOX_EDGES = [(i, j) for i in range(8) for j in range(i + 1, 8) if (i ^ j) in (1, 2, 4)]
_NEAR = 0.05


def _clipped_rect(pc: FloatArray) -> tuple[float, float, float, float] | None:
    """Bounding rectangle in normalised coordinates of a box clipped at z = 5 cm.

    Args:
        pc: The 8 box corners in the camera frame, shape (8, 3) (order of
            :meth:`Scene.box_corners`).

    Returns:
        (x_min, x_max, y_min, y_max) of the x/z, y/z projections, or None when the box is
        behind the near plane.
    """
    z = pc[:, 2]
    front = z >= _NEAR
    if not np.any(front):
        return None
    pts = [pc[front]]
    if not np.all(front):
        for i, j in _BOX_EDGES:
            if front[i] != front[j]:
                a = (_NEAR - z[i]) / (z[j] - z[i])
                pts.append((pc[i] + a * (pc[j] - pc[i]))[None])
    q = np.concatenate(pts)
    xs, ys = q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]
    return float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max())


def _sample(
    pyramid: list[NDArray[np.float32]],
    u: NDArray[np.floating],
    v: NDArray[np.floating],
    level: NDArray[np.floating],
    texel: float = TEXEL,
) -> NDArray[np.float32]:
    """Trilinear (mipmap) sample of a texture pyramid at surface coordinates (u, v).

    Pixel i blends levels floor(level_i) and floor(level_i) + 1 with weights 1 - w and w,
    w = level_i - floor(level_i); each level is sampled bilinearly (cv2.remap, wrapping).

    Args:
        pyramid: Texture levels, level l of side ``size / 2**l``.
        u: Surface coordinates [m], shape (N,).
        v: Surface coordinates [m], shape (N,).
        level: Fractional pyramid level per sample, shape (N,), in [0, len(pyramid) - 1].
        texel: Texel size of level 0 [m].

    Returns:
        Texture values, shape (N,).
    """
    l0 = np.floor(level).astype(np.int64)
    w = (level - l0).astype(np.float32)
    out = np.zeros(u.shape[0], dtype=np.float32)
    order = np.argsort(l0.astype(np.int8), kind='stable')  # radix sort
    counts = np.bincount(l0, minlength=len(pyramid))
    starts = np.r_[0, np.cumsum(counts)]
    for lv in range(len(pyramid)):
        if counts[lv] == 0:
            continue
        idx = order[starts[lv] : starts[lv + 1]]
        wi = w[idx]
        out[idx] = (1.0 - wi) * _remap(pyramid[lv], u[idx], v[idx], texel * 2.0**lv)
        if lv + 1 < len(pyramid):
            out[idx] += wi * _remap(pyramid[lv + 1], u[idx], v[idx], texel * 2.0 ** (lv + 1))
    return out


def _remap(
    tex: NDArray[np.float32], u: NDArray[np.floating], v: NDArray[np.floating], texel: float
) -> NDArray[np.float32]:
    """Bilinear, wrapping lookup of one texture level at (u, v) [m] with texel size [m]."""
    n = u.shape[0]
    cols = 1024  # cv2.remap needs map sides < 32767: fold the list into rows
    m = -(-n // cols) * cols
    mx = np.zeros(m, dtype=np.float32)
    my = np.zeros(m, dtype=np.float32)
    scale = np.float32(1.0 / texel)
    np.multiply(u, scale, out=mx[:n], casting='unsafe')
    np.multiply(v, scale, out=my[:n], casting='unsafe')
    mx[:n] -= np.float32(0.5)
    my[:n] -= np.float32(0.5)
    val = cv2.remap(
        tex,
        mx.reshape(-1, cols),
        my.reshape(-1, cols),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_WRAP,  # wraps any coordinate (the maps stay below 1e4 texels)
    )
    return np.asarray(val.reshape(-1)[:n], dtype=np.float32)


def vignette_map(camera: CameraCalibration, strength: float) -> NDArray[np.float32]:
    """``1 - strength r^2``, r the distance from the principal point over the farthest
    corner's, shape (height, width)."""
    cu, cv = float(camera.intrinsics[2]), float(camera.intrinsics[3])
    u = np.arange(camera.width, dtype=np.float32) - np.float32(cu)
    v = np.arange(camera.height, dtype=np.float32) - np.float32(cv)
    r2 = u[None, :] ** 2 + v[:, None] ** 2
    return np.asarray(1.0 - strength * r2 / r2.max(), dtype=np.float32)


def rotation_blur(
    radiance: NDArray[np.float32],
    camera: CameraCalibration,
    rotations: FloatArray,
    step: int = 8,
) -> NDArray[np.float32]:
    """Motion blur by the camera's rotation: the image warped to each instant and averaged.

    Pixel ``x`` at an instant with camera rotation ``R_k`` relative to the rendered one (world
    from camera, ``R_k = R_0^T R(t_k)``) sees the direction ``R_k ray(x)``, which the rendered
    image shows at ``pi(R_k ray(x))``. The maps are computed on a grid every ``step`` pixels
    and interpolated bilinearly (they are smooth).

    Args:
        radiance: The rendered image, shape (H, W).
        camera: Its calibration (distortion included).
        rotations: Relative rotations, shape (K, 3, 3).
        step: Grid spacing of the exact maps [px].

    Returns:
        The blurred image, shape (H, W).
    """
    from adf_vio.sim.camera import project_camera

    tab = _camera_tables(camera)
    H, W = camera.height, camera.width
    rays = tab.rays.T.reshape(H, W, 3)
    gy = np.r_[np.arange(0, H - 1, step), H - 1]
    gx = np.r_[np.arange(0, W - 1, step), W - 1]
    grid = rays[np.ix_(gy, gx)].reshape(-1, 3).astype(np.float64)
    # full-resolution coordinates in grid units (for the bilinear upsampling of the maps)
    fy = np.interp(np.arange(H), gy, np.arange(gy.size)).astype(np.float32)
    fx = np.interp(np.arange(W), gx, np.arange(gx.size)).astype(np.float32)
    ux, uy = np.meshgrid(fx, fy)
    acc = np.zeros((H, W), dtype=np.float32)
    for R in rotations:
        d = grid @ np.asarray(R, dtype=np.float64).T
        d[d[:, 2] < 1e-3, 2] = 1e-3
        uv = project_camera(d, camera).reshape(gy.size, gx.size, 2).astype(np.float32)
        mx = cv2.remap(uv[..., 0], ux, uy, cv2.INTER_LINEAR)
        my = cv2.remap(uv[..., 1], ux, uy, cv2.INTER_LINEAR)
        acc += cv2.remap(radiance, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return acc / np.float32(len(rotations))


def finish(
    radiance: NDArray[np.float32],
    gain: float,
    noise: float,
    rng: np.random.Generator,
    *,
    optics: bool = True,
) -> NDArray[np.uint8]:
    """Optics blur, gain, noise and 8-bit quantisation of a rendered image.

    Args:
        radiance: Linear brightness in [0, 1], shape (H, W).
        gain: Exposure gain (1: nominal).
        noise: Gaussian noise standard deviation [grey levels].
        rng: Noise generator.
        optics: Apply the lens's slight blur (sigma 0.6 px); False for an image that has it.

    Returns:
        mono8 image, shape (H, W).
    """
    rad = cv2.GaussianBlur(radiance, (0, 0), 0.6) if optics else radiance
    img = (np.float32(20.0) + rad * np.float32(300.0)) * np.float32(gain)
    if noise > 0.0:
        img = img + rng.normal(0.0, noise, size=img.shape).astype(np.float32)
    return np.asarray(np.clip(np.rint(img), 0, 255), dtype=np.uint8)


# ----------------------------------------------------------------------------- textures


@functools.lru_cache(maxsize=2)
def textures(seed: int) -> list[list[NDArray[np.float32]]]:
    """The scene's procedural textures as Gaussian pyramids (cached per seed).

    Index 0-1: walls (posters, panels, noise), 2: floor (tiles, stains), 3: ceiling (panels),
    4..: box surfaces (noise, stripes, labels). Values in [0, 1].

    Args:
        seed: Seed.

    Returns:
        ``N_TEXTURES`` pyramids of ``LEVELS`` float32 images, level l of side
        ``TEXTURE_SIZE / 2**l`` (half that for the box textures).
    """
    rng = np.random.default_rng(seed + 12345)
    kinds = ['wall', 'wall', 'floor', 'ceiling'] + ['box'] * (N_TEXTURES - 4)
    out = []
    for kind in kinds:
        img = _texture(kind, rng, TEXTURE_SIZE if kind != 'box' else TEXTURE_SIZE // 2)
        pyr = [np.asarray(cv2.GaussianBlur(img, (0, 0), 0.6), dtype=np.float32)]
        for _ in range(LEVELS - 1):
            pyr.append(np.asarray(cv2.pyrDown(pyr[-1]), dtype=np.float32))
        out.append(pyr)
    return out


@functools.lru_cache(maxsize=2)
def detail_texture(seed: int, size: int = 1024) -> list[NDArray[np.float32]]:
    """Fine multiplicative detail (mean 1, +-25 %) as a pyramid down to a constant 1.

    It gives close surfaces the fine grain real ones have, where the main textures
    (1 cm texels) would be magnified to blur.

    Args:
        seed: Seed.
        size: Side [texels].

    Returns:
        ``DETAIL_LEVELS`` pyramid levels (float32), the last one constant 1.
    """
    rng = np.random.default_rng(seed + 999)
    n = _noise(rng, size, size // 3) + 0.6 * _noise(rng, size, size // 8)
    img = np.asarray(1.0 + 0.25 * n / np.abs(n).max(), dtype=np.float32)
    pyr = [np.asarray(cv2.GaussianBlur(img, (0, 0), 0.6), dtype=np.float32)]
    while len(pyr) < DETAIL_LEVELS:
        pyr.append(np.asarray(cv2.pyrDown(pyr[-1]), dtype=np.float32))
    pyr[-1][:] = 1.0
    return pyr


def _noise(rng: np.random.Generator, size: int, cells: int) -> NDArray[np.float32]:
    """Smooth value noise in [-1, 1] with about ``cells`` blobs per side."""
    grid = rng.uniform(-1.0, 1.0, size=(cells, cells)).astype(np.float32)
    return np.asarray(cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC))


def _fractal(rng: np.random.Generator, size: int, octaves: tuple[int, ...]) -> FloatArray:
    acc = np.zeros((size, size), dtype=np.float32)
    for i, c in enumerate(octaves):
        acc += _noise(rng, size, c) * (0.75**i)
    return np.asarray(acc / np.abs(acc).max(), dtype=np.float64)


def _shapes(
    img: NDArray[np.float32], rng: np.random.Generator, n: int, smin: int, smax: int
) -> None:
    """Draw random filled rectangles, discs and triangles (anti-aliased) of random grey."""
    size = img.shape[0]
    for _ in range(n):
        g = float(rng.uniform(0.05, 0.95))
        x, y = (int(c) for c in rng.integers(0, size, 2))
        s = int(rng.integers(smin, smax))
        kind = rng.uniform()
        if kind < 0.5:
            w, h = s, int(s * rng.uniform(0.4, 1.6))
            cv2.rectangle(img, (x, y), (x + w, y + h), g, -1, cv2.LINE_AA)
        elif kind < 0.75:
            cv2.circle(img, (x, y), s // 2, g, -1, cv2.LINE_AA)
        else:
            pts = (np.array([x, y]) + rng.integers(-s, s, size=(3, 2))).astype(np.int32)
            cv2.fillPoly(img, [pts], g, cv2.LINE_AA)


def _texture(kind: str, rng: np.random.Generator, size: int) -> NDArray[np.float32]:
    """One procedural texture."""
    base = float(rng.uniform(0.35, 0.6))
    img = (base + 0.18 * _fractal(rng, size, (4, 9, 20, 45, 100, 220))).astype(np.float32)
    if kind == 'floor':
        tile = int(rng.integers(40, 70))
        tiles = rng.uniform(-0.12, 0.12, size=(size // tile + 2, size // tile + 2))
        yy, xx = np.mgrid[0:size, 0:size] // tile
        img += tiles[yy, xx].astype(np.float32)
        for i in range(0, size, tile):
            cv2.line(img, (i, 0), (i, size), 0.15, 2, cv2.LINE_AA)
            cv2.line(img, (0, i), (size, i), 0.15, 2, cv2.LINE_AA)
        _shapes(img, rng, 250, 8, 60)
    elif kind == 'ceiling':
        panel = int(rng.integers(55, 65))
        for i in range(0, size, panel):
            cv2.line(img, (i, 0), (i, size), 0.2, 3, cv2.LINE_AA)
            cv2.line(img, (0, i), (size, i), 0.2, 3, cv2.LINE_AA)
        _shapes(img, rng, 150, 10, 50)
    elif kind == 'wall':
        _shapes(img, rng, 550, 10, 90)
        for _ in range(60):  # posters with their own content
            x, y = (int(c) for c in rng.integers(0, size - 200, 2))
            w, h = (int(c) for c in rng.integers(60, 200, 2))
            cv2.rectangle(img, (x, y), (x + w, y + h), float(rng.uniform(0.7, 0.95)), -1)
            sub = img[y : y + h, x : x + w]
            _shapes(sub, rng, 12, 6, max(8, min(w, h) // 2))
            cv2.rectangle(img, (x, y), (x + w, y + h), 0.1, 2, cv2.LINE_AA)
    else:
        _shapes(img, rng, 700, 6, 60)
        for _ in range(40):
            y = int(rng.integers(0, size))
            cv2.line(img, (0, y), (size, y), float(rng.uniform(0.1, 0.9)), int(rng.integers(2, 9)))
    img += 0.05 * _noise(rng, size, 400)
    return np.clip(img, 0.0, 1.0).astype(np.float32)
