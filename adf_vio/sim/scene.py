"""The synthetic 3D world: a textured room with boxes, ray casting, and procedural textures.

The room is an axis-aligned box seen from inside (floor, ceiling, four walls); inside stand
boxes (yawed about z) on the floor or floating, and floor-to-ceiling pillars, kept clear of the
camera path. Every planar face has a texture frame (origin, u and v axes in metres), a
texture index and a constant Lambertian shade. Ray casting finds the nearest hit per ray
(slab test for each box, exit test for the room), so occlusion is exact.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from adf_vio.errors import DataError
from adf_vio.io.types import FloatArray

logger = logging.getLogger(__name__)

_LIGHT_DIR = np.array([0.35, -0.25, 0.9]) / np.linalg.norm([0.35, -0.25, 0.9])


@dataclass(frozen=True)
class Faces:
    """All planar faces of a scene, as arrays over faces.

    Attributes:
        origin: A corner of the face's texture frame, shape (F, 3) [m].
        u_axis: Unit texture u direction, shape (F, 3).
        v_axis: Unit texture v direction, shape (F, 3).
        normal: Unit normal pointing to the viewer's side, shape (F, 3).
        texture: Texture index of each face, shape (F,).
        shade: Lambertian brightness factor, shape (F,).
    """

    origin: FloatArray
    u_axis: FloatArray
    v_axis: FloatArray
    normal: FloatArray
    texture: NDArray[np.int64]
    shade: FloatArray


@dataclass(frozen=True)
class Scene:
    """A room with boxes.

    Attributes:
        room_lo: Room's lower corner (x, y, floor z), shape (3,) [m].
        room_hi: Room's upper corner (x, y, ceiling z), shape (3,) [m].
        box_centers: Box centres, shape (B, 3) [m].
        box_half: Box half sizes in the box frame, shape (B, 3) [m].
        box_yaw: Box yaw about world z, shape (B,) [rad].
        seed: Seed of the textures and of the face texture offsets.
    """

    room_lo: FloatArray
    room_hi: FloatArray
    box_centers: FloatArray
    box_half: FloatArray
    box_yaw: FloatArray
    seed: int

    @property
    def n_boxes(self) -> int:
        """Number of boxes."""
        return int(self.box_centers.shape[0])

    def box_rotation(self, i: int) -> FloatArray:
        """``R_box_to_world`` of box ``i``, shape (3, 3)."""
        c, s = np.cos(self.box_yaw[i]), np.sin(self.box_yaw[i])
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def box_corners(self, i: int) -> FloatArray:
        """The 8 corners of box ``i`` in the world, shape (8, 3) [m]."""
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing='ij')).reshape(3, -1).T
        return np.asarray(
            self.box_centers[i] + (signs * self.box_half[i]) @ self.box_rotation(i).T,
            dtype=np.float64,
        )

    def faces(self) -> Faces:
        """The face table: 6 room faces (index 2k: the low side of axis k, 2k+1: high side),
        then 6 per box in the same order (box b's faces are 6 + 6 b ...)."""
        rng = np.random.default_rng(self.seed + 1)
        origin, u_ax, v_ax, normal = [], [], [], []
        eye = np.eye(3)
        for k in range(3):
            for side in (0, 1):
                n = eye[k] * (1.0 if side == 0 else -1.0)  # room faces look inward
                a, b = (k + 1) % 3, (k + 2) % 3
                if k < 2:  # walls: u horizontal, v up
                    a, b = (1 - k), 2
                o = self.room_lo.copy()
                o[k] = self.room_lo[k] if side == 0 else self.room_hi[k]
                o[a] -= rng.uniform(0.0, 8.0)
                o[b] -= rng.uniform(0.0, 8.0)
                origin.append(o)
                u_ax.append(eye[a])
                v_ax.append(eye[b])
                normal.append(n)
        for i in range(self.n_boxes):
            R = self.box_rotation(i)
            for k in range(3):
                for side in (0, 1):
                    sgn = -1.0 if side == 0 else 1.0
                    n_local = eye[k] * sgn
                    a, b = (1 - k, 2) if k < 2 else (0, 1)
                    o_local = -self.box_half[i].copy()
                    o_local[k] = sgn * self.box_half[i][k]
                    o = self.box_centers[i] + R @ o_local
                    o = o - R @ (eye[a] * rng.uniform(0.0, 8.0) + eye[b] * rng.uniform(0.0, 8.0))
                    origin.append(o)
                    u_ax.append(R @ eye[a])
                    v_ax.append(R @ eye[b])
                    normal.append(R @ n_local)
        normals = np.array(normal)
        n_room = 6
        texture = np.empty(normals.shape[0], dtype=np.int64)
        texture[0:2] = 0  # x walls
        texture[2:4] = 1  # y walls
        texture[4] = 2  # floor
        texture[5] = 3  # ceiling
        texture[n_room:] = 4 + rng.integers(0, N_BOX_TEXTURES, size=normals.shape[0] - n_room)
        lambert = np.clip(normals @ _LIGHT_DIR, 0.0, None)
        shade = 0.55 + 0.45 * lambert
        shade[:n_room] = 0.75 + 0.25 * lambert[:n_room]
        shade[5] = 0.85  # the ceiling is lit by the room's lamps
        return Faces(
            origin=np.array(origin),
            u_axis=np.array(u_ax),
            v_axis=np.array(v_ax),
            normal=normals,
            texture=texture,
            shade=shade,
        )

    def intersect(
        self, origin: FloatArray, dirs: FloatArray
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """Nearest hit of rays from one origin inside the room.

        Args:
            origin: Ray origin, shape (3,) [m] (inside the room).
            dirs: Unit ray directions in the world, shape (N, 3).

        Returns:
            (distance along the ray [m], shape (N,); face index, shape (N,), int).
        """
        d = np.ascontiguousarray(np.asarray(dirs, dtype=np.float64).T)
        t, face = _room_exit(origin, d, self.room_lo, self.room_hi)
        for i in range(self.n_boxes):
            _box_hit(origin, d, self, i, None, t, face)
        return np.asarray(t, dtype=np.float64), face

    def distance_to_boxes(self, points: FloatArray) -> FloatArray:
        """Distance of points to the nearest box (0 inside one), shape (N,) [m]."""
        best = np.full(points.shape[0], np.inf)
        for i in range(self.n_boxes):
            q = (points - self.box_centers[i]) @ self.box_rotation(i)
            d = np.linalg.norm(np.clip(np.abs(q) - self.box_half[i], 0.0, None), axis=1)
            best = np.minimum(best, d)
        return best

    def sample_surface_points(self, n: int, seed: int = 0) -> FloatArray:
        """Random points on the scene's visible surfaces (walls, floor, ceiling, box faces).

        Points are drawn by area over all faces; points inside another box are redrawn.

        Args:
            n: Number of points.
            seed: Seed.

        Returns:
            World points, shape (n, 3) [m].
        """
        rng = np.random.default_rng(seed)
        rects = self._face_rects()
        areas = np.array([np.linalg.norm(np.cross(e1, e2)) for _, e1, e2 in rects])
        out: list[FloatArray] = []
        count = 0
        while count < n:
            m = 2 * (n - count) + 16
            idx = rng.choice(len(rects), size=m, p=areas / areas.sum())
            ab = rng.uniform(0.0, 1.0, size=(m, 2))
            corner = np.array([rects[i][0] for i in idx])
            e1 = np.array([rects[i][1] for i in idx])
            e2 = np.array([rects[i][2] for i in idx])
            pts = corner + ab[:, :1] * e1 + ab[:, 1:] * e2
            inside = np.zeros(m, dtype=bool)
            for i in range(self.n_boxes):
                q = (pts - self.box_centers[i]) @ self.box_rotation(i)
                inside |= np.all(np.abs(q) < self.box_half[i] - 1e-6, axis=1)
            pts = pts[~inside]
            out.append(pts)
            count += pts.shape[0]
        return np.concatenate(out)[:n]

    def _face_rects(self) -> list[tuple[FloatArray, FloatArray, FloatArray]]:
        """Each face as (corner, edge1, edge2) [m]."""
        rects = []
        lo, hi = self.room_lo, self.room_hi
        size = hi - lo
        eye = np.eye(3)
        for k in range(3):
            a, b = (k + 1) % 3, (k + 2) % 3
            for side in (0, 1):
                c = lo.copy()
                c[k] = lo[k] if side == 0 else hi[k]
                rects.append((c, eye[a] * size[a], eye[b] * size[b]))
        for i in range(self.n_boxes):
            R = self.box_rotation(i)
            h = self.box_half[i]
            for k in range(3):
                a, b = (k + 1) % 3, (k + 2) % 3
                for sgn in (-1.0, 1.0):
                    c_local = -h.copy()
                    c_local[k] = sgn * h[k]
                    rects.append(
                        (
                            self.box_centers[i] + R @ c_local,
                            R @ (eye[a] * 2 * h[a]),
                            R @ (eye[b] * 2 * h[b]),
                        )
                    )
        return rects

    def arrays(self) -> dict[str, Any]:
        """The scene as named numpy arrays, the ``.npz`` layout :meth:`load` reads."""
        return {
            'room_lo': self.room_lo,
            'room_hi': self.room_hi,
            'box_centers': self.box_centers,
            'box_half': self.box_half,
            'box_yaw': self.box_yaw,
            'seed': np.array(self.seed),
        }

    def save(self, path: Path) -> None:
        """Write the scene to an ``.npz`` file (see :meth:`load`)."""
        np.savez(path, **self.arrays())

    @classmethod
    def load(cls, path: Path) -> Scene:
        """Read a scene written by :meth:`save`.

        Raises:
            DataError: the file is missing or lacks a field.
        """
        try:
            with np.load(path) as z:
                return cls(
                    room_lo=np.asarray(z['room_lo'], dtype=np.float64),
                    room_hi=np.asarray(z['room_hi'], dtype=np.float64),
                    box_centers=np.asarray(z['box_centers'], dtype=np.float64).reshape(-1, 3),
                    box_half=np.asarray(z['box_half'], dtype=np.float64).reshape(-1, 3),
                    box_yaw=np.asarray(z['box_yaw'], dtype=np.float64).reshape(-1),
                    seed=int(z['seed']),
                )
        except (OSError, KeyError, ValueError) as exc:
            msg = f'{path}: not a scene file ({exc})'
            raise DataError(msg) from None

    @classmethod
    def around_path(
        cls,
        path_points: FloatArray,
        seed: int = 0,
        *,
        room: tuple[FloatArray, FloatArray] | None = None,
        wall_margin: float = 2.5,
        clearance: float = 1.0,
        box_density: float = 0.3,
        max_boxes: int = 40,
    ) -> Scene:
        """A room that contains a camera path, with boxes clear of it.

        Args:
            path_points: Camera (and body) positions along the path, shape (N, 3) [m].
            seed: Seed of the layout and the textures.
            room: Fixed (lo, hi) room corners; default: the path's bounding box grown by
                ``wall_margin`` horizontally, 0.5 m below and 1.6 m above.
            wall_margin: Horizontal distance from the path's bounding box to the walls [m].
            clearance: Minimum distance between the path and any box [m].
            box_density: Boxes per square metre of floor.
            max_boxes: Upper limit on the number of boxes.

        Returns:
            The scene.

        Raises:
            DataError: the path leaves the given room.
        """
        rng = np.random.default_rng(seed)
        pts = np.asarray(path_points, dtype=np.float64)
        if room is None:
            lo = pts.min(axis=0) - np.array([wall_margin, wall_margin, 0.5])
            hi = pts.max(axis=0) + np.array([wall_margin, wall_margin, 1.6])
        else:
            lo, hi = (np.asarray(r, dtype=np.float64) for r in room)
            if np.any(pts < lo + 0.2) or np.any(pts > hi - 0.2):
                msg = 'the camera path leaves the room (keep 0.2 m from every wall)'
                raise DataError(msg)
        size = hi - lo
        n_target = min(max_boxes, int(box_density * size[0] * size[1]))
        centers: list[FloatArray] = []
        halves: list[FloatArray] = []
        yaws: list[float] = []
        sub = pts[:: max(1, pts.shape[0] // 2000)]
        for _ in range(40 * n_target):
            if len(centers) >= n_target:
                break
            kind = rng.uniform()
            if kind < 0.15:  # a pillar
                h = np.array([rng.uniform(0.12, 0.3), rng.uniform(0.12, 0.3), 0.5 * size[2]])
                c = np.array([rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1]), 0.0])
                c[2] = lo[2] + h[2]
            else:
                h = np.array(
                    [rng.uniform(0.15, 0.8), rng.uniform(0.15, 0.8), rng.uniform(0.15, 0.9)]
                )
                c = np.array([rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1]), 0.0])
                top_room = size[2] - 2 * h[2] - 0.2
                floating = kind > 0.8 and top_room > 0.5
                bottom = lo[2] + (rng.uniform(0.4, top_room) if floating else 0.0)
                c[2] = bottom + h[2]
            if c[2] + h[2] > hi[2]:
                continue
            yaw = float(rng.uniform(-np.pi, np.pi)) if rng.uniform() < 0.6 else 0.0
            cand = cls(lo, hi, c[None], h[None], np.array([yaw]), seed)
            corners = cand.box_corners(0)
            if np.any(corners[:, :2] < lo[:2] + 0.05) or np.any(corners[:, :2] > hi[:2] - 0.05):
                continue
            if np.min(cand.distance_to_boxes(sub)) < clearance:
                continue
            if centers:
                r_new = np.linalg.norm(h[:2])
                d = np.linalg.norm(np.array(centers)[:, :2] - c[:2], axis=1)
                r_old = np.linalg.norm(np.array(halves)[:, :2], axis=1)
                if np.any(d < r_new + r_old + 0.05):
                    continue
            centers.append(c)
            halves.append(h)
            yaws.append(yaw)
        logger.debug('scene: room %s..%s, %d boxes', lo, hi, len(centers))
        return cls(
            room_lo=lo,
            room_hi=hi,
            box_centers=np.array(centers).reshape(-1, 3),
            box_half=np.array(halves).reshape(-1, 3),
            box_yaw=np.array(yaws),
            seed=seed,
        )


N_BOX_TEXTURES = 3
"""Box faces use textures 4 .. 4 + N_BOX_TEXTURES - 1 (0-1 walls, 2 floor, 3 ceiling)."""
N_TEXTURES = 4 + N_BOX_TEXTURES


def _room_exit(
    origin: FloatArray, dirs: NDArray[np.floating], lo: FloatArray, hi: FloatArray
) -> tuple[NDArray[np.floating], NDArray[np.int64]]:
    """Distance and face index where rays from inside leave the room box.

    Args:
        origin: Ray origin inside the room, shape (3,) [m].
        dirs: Unit directions, shape (3, N) (one row per axis).
        lo: Room's lower corner, shape (3,) [m].
        hi: Room's upper corner, shape (3,) [m].

    Returns:
        (distance, shape (N,); face index 2 k + (exits through the high side)).
    """
    t_best = None
    face = np.zeros(dirs.shape[1], dtype=np.int64)
    with np.errstate(divide='ignore', invalid='ignore'):
        for k in range(3):
            d = dirs[k]
            pos = d > 0
            tk = np.where(pos, (hi[k] - origin[k]) / d, (lo[k] - origin[k]) / d)
            tk[~np.isfinite(tk) | (tk < 0)] = np.inf
            if t_best is None:
                t_best = tk
                face[:] = pos
            else:
                better = tk < t_best
                t_best = np.where(better, tk, t_best)
                face[better] = 2 * k + pos[better]
    assert t_best is not None
    return t_best, face


def _box_hit(  # noqa: PLR0917
    origin: FloatArray,
    dirs: NDArray[np.floating],
    scene: Scene,
    i: int,
    idx: NDArray[np.int64] | None,
    t_best: NDArray[np.floating],
    face: NDArray[np.int64],
) -> None:
    """Slab test of box ``i`` for the rays ``idx`` (None: all); updates ``t_best``, ``face``.

    Args:
        origin: Ray origin, shape (3,) [m].
        dirs: Unit directions, shape (3, N).
        scene: The scene.
        i: Box index.
        idx: Ray indices to test, or None for all.
        t_best: Nearest hit so far, shape (N,) [m], updated in place.
        face: Face of the nearest hit, shape (N,), updated in place.
    """
    if idx is not None and idx.size == 0:
        return
    R = scene.box_rotation(i)
    o = (origin - scene.box_centers[i]) @ R
    d = R.T.astype(dirs.dtype) @ (dirs if idx is None else dirs[:, idx])
    h = scene.box_half[i]
    near = []
    t_in = None
    t_out = None
    with np.errstate(divide='ignore', invalid='ignore'):
        for k in range(3):
            inv = 1.0 / d[k]
            t1 = (-h[k] - o[k]) * inv
            t2 = (h[k] - o[k]) * inv
            tn = np.minimum(t1, t2)
            tf = np.maximum(t1, t2)
            near.append(tn)
            t_in = tn if t_in is None else np.maximum(t_in, tn)
            t_out = tf if t_out is None else np.minimum(t_out, tf)
    assert t_in is not None
    assert t_out is not None
    tb = t_best if idx is None else t_best[idx]
    hit = (t_in <= t_out) & (t_in > 1e-6) & (t_in < tb)
    sel_local = np.flatnonzero(hit)
    if sel_local.size == 0:
        return
    sel = sel_local if idx is None else idx[sel_local]
    tin = t_in[sel_local]
    t_best[sel] = tin
    ax = np.where(near[0][sel_local] >= tin, 0, np.where(near[1][sel_local] >= tin, 1, 2))
    d_ax = d[ax, sel_local]
    face[sel] = 6 + 6 * i + 2 * ax + (d_ax < 0)  # entering through the + face
