"""The synthetic scene: a room around the camera path, boxes clear of it, exact ray casting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adf_vio.errors import DataError
from adf_vio.sim.motion import SplineMotion
from adf_vio.sim.scene import Scene


@pytest.fixture(scope='module')
def path_and_scene() -> tuple[np.ndarray, Scene]:
    motion = SplineMotion.procedural(30.0, seed=2)
    pts = motion.position(np.arange(0.0, 30.0, 0.05))
    return pts, Scene.around_path(pts, seed=2)


def test_the_room_contains_the_path_and_every_box_keeps_clear_of_it(path_and_scene):
    pts, scene = path_and_scene
    assert np.all(pts[:, :2] > scene.room_lo[:2] + 2.0)
    assert np.all(pts[:, :2] < scene.room_hi[:2] - 2.0)
    assert np.all(pts[:, 2] > scene.room_lo[2] + 0.4)  # floor 0.5 m, ceiling 1.6 m away
    assert np.all(pts[:, 2] < scene.room_hi[2] - 1.5)
    assert scene.n_boxes >= 10
    assert scene.distance_to_boxes(pts).min() >= 1.0
    for i in range(scene.n_boxes):
        corners = scene.box_corners(i)
        assert np.all(corners >= scene.room_lo - 1e-9)
        assert np.all(corners <= scene.room_hi + 1e-9)


def test_rays_hit_the_nearest_surface(path_and_scene):
    _, scene = path_and_scene
    origin = np.array([0.0, 0.0, 1.4])
    pts = scene.sample_surface_points(3000, seed=4)
    rel = pts - origin
    dist = np.linalg.norm(rel, axis=1)
    t, face = scene.intersect(origin, rel / dist[:, None])
    # Each ray stops at its surface point, or earlier when something occludes it.
    assert np.all(t <= dist + 1e-6)
    unoccluded = np.abs(t - dist) < 1e-6
    assert 0.3 < unoccluded.mean() < 1.0
    # A point straight above the origin on the ceiling: the ceiling is face 5.
    t_up, f_up = scene.intersect(origin, np.array([[0.0, 0.0, 1.0]]))
    if scene.distance_to_boxes(np.array([[0.0, 0.0, scene.room_hi[2] - 0.01]]))[0] > 0.3:
        assert t_up[0] == pytest.approx(scene.room_hi[2] - 1.4)
        assert f_up[0] == 5
    assert face.max() < 6 + 6 * scene.n_boxes


def test_surface_points_lie_on_faces_and_not_inside_boxes(path_and_scene):
    _, scene = path_and_scene
    pts = scene.sample_surface_points(500, seed=1)
    on_room = np.any(
        np.isclose(pts, scene.room_lo, atol=1e-9) | np.isclose(pts, scene.room_hi, atol=1e-9),
        axis=1,
    )
    on_box = scene.distance_to_boxes(pts) < 1e-9
    assert np.all(on_room | on_box)
    for i in range(scene.n_boxes):
        q = (pts - scene.box_centers[i]) @ scene.box_rotation(i)
        assert not np.any(np.all(np.abs(q) < scene.box_half[i] - 1e-6, axis=1))


def test_a_scene_saves_and_loads_and_a_path_outside_a_given_room_is_rejected(
    tmp_path: Path, path_and_scene
):
    pts, scene = path_and_scene
    scene.save(tmp_path / 'scene.npz')
    back = Scene.load(tmp_path / 'scene.npz')
    assert np.array_equal(back.box_centers, scene.box_centers)
    assert back.seed == scene.seed
    small = (np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 3.0]))
    with pytest.raises(DataError, match='camera path leaves the room'):
        Scene.around_path(pts, room=small)
    (tmp_path / 'bad.npz').write_bytes(b'not a zip')
    with pytest.raises(DataError, match=r'bad\.npz: not a scene file'):
        Scene.load(tmp_path / 'bad.npz')
