"""Quaternion helpers: products, rotations, exp/log and their Jacobians."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from adf_vio.gaussian.jacobian import check_jacobian
from adf_vio.geometry import quaternion as qt

RNG = np.random.default_rng(3)


def random_quats(n: int) -> np.ndarray:
    return qt.quat_normalize(RNG.standard_normal((n, 4)))


def test_rotation_matrix_matches_scipy_for_wxyz_quaternions() -> None:
    q = random_quats(10)
    R_ref = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    assert np.allclose(qt.quat_to_rot(q), R_ref, atol=1e-12)
    v = RNG.standard_normal((10, 3))
    assert np.allclose(qt.rotate(q, v), np.einsum('nij,nj->ni', R_ref, v), atol=1e-12)


def test_hamilton_product_composes_rotations() -> None:
    a, b = random_quats(5), random_quats(5)
    assert np.allclose(
        qt.quat_to_rot(qt.quat_mul(a, b)), qt.quat_to_rot(a) @ qt.quat_to_rot(b), atol=1e-12
    )
    assert np.allclose(np.einsum('nij,nj->ni', qt.quat_left(a), b), qt.quat_mul(a, b))
    assert np.allclose(np.einsum('nij,nj->ni', qt.quat_right(b), a), qt.quat_mul(a, b))


def test_exp_and_log_are_inverse_and_match_scipy() -> None:
    th = RNG.standard_normal((20, 3))
    th /= np.maximum(1.0, np.linalg.norm(th, axis=1, keepdims=True) / 3.0)
    q = qt.quat_exp(th)
    assert np.allclose(qt.quat_log(q), th, atol=1e-10)
    ref = Rotation.from_rotvec(th).as_matrix()
    assert np.allclose(qt.quat_to_rot(q), ref, atol=1e-12)
    assert np.allclose(qt.quat_log(qt.quat_exp(np.array([1e-9, 0.0, -2e-9]))), [1e-9, 0.0, -2e-9])


def test_analytic_jacobians_match_central_differences() -> None:
    q = random_quats(1)[0] * 1.1
    v = RNG.standard_normal(3)
    check_jacobian(lambda Q: qt.rotate(Q, v), qt.d_rotate_dq(q, v), q, name='dRv/dq')
    check_jacobian(
        lambda Q: qt.rotate(qt.quat_conj(Q), v), qt.d_rotate_inv_dq(q, v), q, name='dR^Tv/dq'
    )
    for th in (RNG.standard_normal(3), np.array([1e-6, -2e-6, 3e-7])):
        check_jacobian(qt.quat_exp, qt.d_quat_exp(th), th, name='dexp')
    for th in (RNG.standard_normal(3), np.array([1e-5, 0.0, 2e-5]), np.array([1e-8, 0.0, 0.0])):
        q, J = qt.quat_exp_with_jacobian(th)
        assert np.allclose(q, qt.quat_exp(th), atol=1e-16, rtol=1e-15)
        check_jacobian(qt.quat_exp, J, th, name='dexp')
    check_jacobian(qt.quat_normalize, qt.d_normalize(q), q, name='dnormalize')


def test_quat_between_aligns_directions_and_handles_opposite_vectors() -> None:
    a = RNG.standard_normal(3)
    b = RNG.standard_normal(3)
    q = qt.quat_between(a, b)
    assert np.allclose(qt.rotate(q, a / np.linalg.norm(a)), b / np.linalg.norm(b))
    q = qt.quat_between(np.array([1.0, 0, 0]), np.array([-1.0, 0, 0]))
    assert np.allclose(qt.rotate(q, np.array([1.0, 0, 0])), [-1, 0, 0])


def test_quat_from_rot_and_rotation_angle_round_trip() -> None:
    q = random_quats(4)
    q2 = qt.quat_from_rot(qt.quat_to_rot(q))
    assert np.allclose(qt.rotation_angle(q, q2), 0.0, atol=1e-6)
    assert np.all(q2[:, 0] >= 0)
    d = qt.quat_mul(q[0], qt.quat_exp(np.array([0.0, 0.2, 0.0])))
    assert abs(float(qt.rotation_angle(q[0], d)) - 0.2) < 1e-9
