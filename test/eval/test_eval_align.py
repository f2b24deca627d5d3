"""Umeyama alignment: recovers known SE(3) and Sim(3) transforms; 'none' is the identity."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adf_vio.errors import ConfigError
from adf_vio.eval.align import Alignment, align, umeyama
from adf_vio.eval.errors import AlignmentError
from adf_vio.io.types import Trajectory


def _points(n: int = 200, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 3)) * [3.0, 2.0, 1.0]


def _transform(seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3) * 5.0


def test_umeyama_recovers_a_known_rigid_transform() -> None:
    x = _points()
    R, t = _transform()
    y = x @ R.T + t
    tf = umeyama(x, y)
    np.testing.assert_allclose(tf.rotation, R, atol=1e-12)
    np.testing.assert_allclose(tf.translation, t, atol=1e-12)
    assert tf.scale == 1.0
    assert tf.mode == 'se3'
    np.testing.assert_allclose(tf.apply_positions(x), y, atol=1e-12)


def test_umeyama_with_scale_recovers_the_scale() -> None:
    x = _points()
    R, t = _transform(2)
    y = 0.37 * x @ R.T + t
    tf = align(x, y, 'sim3')
    assert tf.scale == pytest.approx(0.37, rel=1e-12)
    np.testing.assert_allclose(tf.rotation, R, atol=1e-12)
    np.testing.assert_allclose(tf.matrix[:3, :3], 0.37 * R, atol=1e-12)


def test_se3_alignment_does_not_fit_the_scale_of_a_shrunk_estimate() -> None:
    x = _points()
    tf = align(0.5 * x, x, 'se3')
    assert tf.scale == 1.0
    np.testing.assert_allclose(tf.rotation, np.eye(3), atol=1e-9)


def test_umeyama_with_noise_stays_close_to_the_true_transform() -> None:
    x = _points(500, 3)
    R, t = _transform(4)
    y = x @ R.T + t + np.random.default_rng(5).normal(scale=0.01, size=x.shape)
    tf = umeyama(x, y)
    angle = Rotation.from_matrix(tf.rotation @ R.T).magnitude()
    assert angle < 1e-3
    assert np.linalg.norm(tf.translation - t) < 2e-3


def test_umeyama_never_returns_a_reflection() -> None:
    x = _points()
    y = x * [1.0, 1.0, -1.0]
    tf = umeyama(x, y)
    assert np.linalg.det(tf.rotation) == pytest.approx(1.0)


def test_alignment_none_is_the_identity() -> None:
    x = _points()
    tf = align(x, x + 10.0, 'none')
    assert tf.mode == 'none'
    np.testing.assert_array_equal(tf.matrix, Alignment.identity().matrix)
    np.testing.assert_array_equal(tf.apply_positions(x), x)


def test_alignment_on_the_first_poses_only_uses_those() -> None:
    x = _points()
    R, t = _transform(6)
    y = x @ R.T + t
    y[50:] += 100.0
    tf = align(x, y, 'se3', n_first=50)
    np.testing.assert_allclose(tf.rotation, R, atol=1e-12)


def test_alignment_rotates_orientations_and_velocities() -> None:
    R, t = _transform(7)
    q = Rotation.random(10, random_state=8)
    traj = Trajectory(
        stamps_ns=np.arange(10, dtype=np.int64),
        positions=_points(10),
        orientations_wxyz=q.as_quat(scalar_first=True),
        velocities=np.ones((10, 3)),
    )
    out = Alignment(R, t, 2.0, 'sim3').apply(traj)
    expected = (Rotation.from_matrix(R) * q).as_matrix()
    got = Rotation.from_quat(out.orientations_wxyz, scalar_first=True).as_matrix()
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert out.velocities is not None
    np.testing.assert_allclose(out.velocities, 2.0 * np.ones((10, 3)) @ R.T, atol=1e-12)


def test_collinear_points_cannot_be_aligned() -> None:
    x = np.outer(np.linspace(0, 1, 20), [1.0, 2.0, 3.0])
    with pytest.raises(AlignmentError, match='degenerate'):
        umeyama(x, x)


def test_alignment_needs_three_points_of_matching_shape() -> None:
    with pytest.raises(AlignmentError, match='at least 3'):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(AlignmentError, match=r'\(N, 3\)'):
        umeyama(np.zeros((5, 3)), np.zeros((4, 3)))


def test_an_unknown_alignment_mode_names_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match='se3, sim3, none'):
        align(_points(), _points(), 'affine')
