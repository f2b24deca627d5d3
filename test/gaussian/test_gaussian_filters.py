"""Predict and update: EKF == moment matching on linear models, closed-form posteriors, blocks."""

from __future__ import annotations

import numpy as np
import pytest

from adf_vio.errors import NumericalError
from adf_vio.gaussian import (
    chi2_gate,
    chi2_threshold,
    ekf_predict,
    ekf_predict_additive,
    ekf_predict_block,
    ekf_update,
    ekf_update_block,
    ukf_predict,
    ukf_predict_additive,
    ukf_predict_block,
    ukf_update,
    ukf_update_block,
)

TOL = 1e-10


def _spd(n: int, rng: np.random.Generator) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.5 * np.eye(n)


@pytest.fixture
def linear() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    d, s, k = 5, 3, 2
    return {
        'm': rng.normal(size=d),
        'P': _spd(d, rng),
        'F': rng.normal(size=(d, d)),
        'G': rng.normal(size=(d, s)),
        'Q': _spd(s, rng),
        'b': rng.normal(size=d),
        'H': rng.normal(size=(k, d)),
        'R': _spd(k, rng),
        'y': rng.normal(size=k),
    }


def test_ekf_and_moment_matching_predictions_agree_on_a_linear_model(linear: dict) -> None:
    F, G, b = linear['F'], linear['G'], linear['b']
    m, P, Q = linear['m'], linear['P'], linear['Q']
    calls: list[tuple[int, ...]] = []

    def f(X: np.ndarray, E: np.ndarray) -> np.ndarray:
        calls.append(X.shape)
        return X @ F.T + E @ G.T + b

    mu, Pu = ukf_predict(f, m, P, Q)
    me, Pe = ekf_predict(f, lambda x, e: F, lambda x, e: G, m, P, Q)
    np.testing.assert_allclose(mu, me, atol=TOL)
    np.testing.assert_allclose(Pu, Pe, atol=TOL)
    np.testing.assert_allclose(Pe, F @ P @ F.T + G @ Q @ G.T, atol=TOL)
    assert calls[0] == (2 * (5 + 3), 5)  # 2(d + s) augmented points
    np.testing.assert_array_equal(Pu, Pu.T)


def test_additive_predictions_agree_and_add_the_noise(linear: dict) -> None:
    F, b, m, P = linear['F'], linear['b'], linear['m'], linear['P']
    Q = _spd(5, np.random.default_rng(1))
    mu, Pu = ukf_predict_additive(lambda X: X @ F.T + b, m, P, Q)
    me, Pe = ekf_predict_additive(lambda X: X @ F.T + b, lambda x: F, m, P, Q)
    np.testing.assert_allclose(mu, F @ m + b, atol=TOL)
    np.testing.assert_allclose(me, F @ m + b, atol=TOL)
    np.testing.assert_allclose(Pu, F @ P @ F.T + Q, atol=TOL)
    np.testing.assert_allclose(Pe, F @ P @ F.T + Q, atol=TOL)


def _closed_form_posterior(m, P, H, R, y):  # type: ignore[no-untyped-def]
    """Information form, independent of the gain form the filters use."""
    Pi = np.linalg.inv(P) + H.T @ np.linalg.inv(R) @ H
    P_post = np.linalg.inv(Pi)
    return P_post @ (np.linalg.solve(P, m) + H.T @ np.linalg.solve(R, y)), P_post


@pytest.mark.parametrize('joseph', [True, False])
def test_both_updates_equal_the_closed_form_linear_gaussian_posterior(
    linear: dict, joseph: bool
) -> None:
    m, P, H, R, y = linear['m'], linear['P'], linear['H'], linear['R'], linear['y']
    m_post, P_post = _closed_form_posterior(m, P, H, R, y)
    u = ukf_update(lambda X: X @ H.T, m, P, y, R)
    e = ekf_update(lambda X: X @ H.T, lambda x: H, m, P, y, R, joseph=joseph)
    for r in (u, e):
        np.testing.assert_allclose(r.mean, m_post, atol=TOL)
        np.testing.assert_allclose(r.cov, P_post, atol=TOL)
        np.testing.assert_array_equal(r.cov, r.cov.T)
        S = H @ P @ H.T + R
        np.testing.assert_allclose(r.S, S, atol=TOL)
        np.testing.assert_allclose(r.innovation, y - H @ m, atol=TOL)
        v = y - H @ m
        assert r.nis == pytest.approx(float(v @ np.linalg.solve(S, v)), rel=1e-10)
    np.testing.assert_allclose(u.K, e.K, atol=TOL)
    np.testing.assert_allclose(u.C, e.C, atol=TOL)


def test_numerical_jacobians_stand_in_when_none_are_given(linear: dict) -> None:
    F, G, m, P, Q = linear['F'], linear['G'], linear['m'], linear['P'], linear['Q']
    H, R, y = linear['H'], linear['R'], linear['y']
    _, Pe = ekf_predict(lambda X, E: np.sin(X) @ F.T + E @ G.T, None, None, m, P, Q)
    Fx = F * np.cos(m)[None, :]
    np.testing.assert_allclose(Pe, Fx @ P @ Fx.T + G @ Q @ G.T, rtol=1e-8, atol=1e-8)
    e_num = ekf_update(lambda X: X @ H.T, None, m, P, y, R)
    e_ana = ekf_update(lambda X: X @ H.T, lambda x: H, m, P, y, R)
    np.testing.assert_allclose(e_num.mean, e_ana.mean, atol=1e-8)


def test_block_predictions_agree_with_the_full_state_prediction_on_a_linear_model(
    linear: dict,
) -> None:
    rng = np.random.default_rng(11)
    n, idx = 8, np.array([1, 4, 6])
    m, P = rng.normal(size=n), _spd(n, rng)
    F, G, Q = linear['F'][:3, :3], linear['G'][:3, :2], linear['Q'][:2, :2]

    def f(X: np.ndarray, E: np.ndarray) -> np.ndarray:
        return X @ F.T + E @ G.T

    Ff = np.eye(n)
    Ff[np.ix_(idx, idx)] = F
    Gf = np.zeros((n, 2))
    Gf[idx] = G
    m_full = Ff @ m
    P_full = Ff @ P @ Ff.T + Gf @ Q @ Gf.T
    for m_b, P_b in (
        ukf_predict_block(f, m, P, Q, idx),
        ekf_predict_block(f, lambda x, e: F, lambda x, e: G, m, P, Q, idx),
        ekf_predict_block(f, None, None, m, P, Q, idx),
    ):
        np.testing.assert_allclose(m_b, m_full, atol=1e-8)
        np.testing.assert_allclose(P_b, P_full, atol=1e-8)


def test_a_block_prediction_of_a_nonlinear_model_keeps_the_static_part_and_its_covariance() -> (
    None
):
    rng = np.random.default_rng(12)
    m, P = rng.normal(size=6), _spd(6, rng)

    def f(X: np.ndarray, E: np.ndarray) -> np.ndarray:
        return np.c_[X[:, 0] + np.sin(X[:, 1]) + E[:, 0], X[:, 1] * 0.9]

    m_b, P_b = ukf_predict_block(f, m, P, np.array([[0.01]]), slice(0, 2))
    np.testing.assert_array_equal(m_b[2:], m[2:])
    np.testing.assert_allclose(P_b[2:, 2:], P[2:, 2:], atol=1e-14)
    assert np.linalg.eigvalsh(P_b).min() > 0


def test_block_updates_equal_the_closed_form_posterior_on_a_linear_model(linear: dict) -> None:
    m, P, R, y = linear['m'], linear['P'], linear['R'], linear['y']
    idx = np.array([0, 2, 3])
    H_a = linear['H'][:, :3]
    H = np.zeros((2, 5))
    H[:, idx] = H_a
    m_post, P_post = _closed_form_posterior(m, P, H, R, y)
    for r in (
        ukf_update_block(lambda X: X @ H_a.T, m, P, y, R, idx),
        ukf_update_block(lambda X: X @ H_a.T, m, P, y, R, idx, spread=1.0),  # centre weight -2
        ekf_update_block(lambda X: X @ H_a.T, lambda x: H_a, m, P, y, R, idx),
        ekf_update_block(lambda X: X @ H_a.T, None, m, P, y, R, idx),
    ):
        np.testing.assert_allclose(r.mean, m_post, atol=1e-8)
        np.testing.assert_allclose(r.cov, P_post, atol=1e-8)


def test_a_block_update_of_a_nonlinear_measurement_matches_the_full_state_ekf(
    linear: dict,
) -> None:
    m, P = linear['m'], linear['P']
    R = np.array([[0.1]])

    def h(X: np.ndarray) -> np.ndarray:
        return np.c_[X[:, 0] * np.cos(X[:, 1])]

    def h_full(X: np.ndarray) -> np.ndarray:
        return h(X[:, 3:5])

    blk = ekf_update_block(h, None, m, P, np.array([0.3]), R, slice(3, 5))
    full = ekf_update(h_full, None, m, P, np.array([0.3]), R)
    np.testing.assert_allclose(blk.mean, full.mean, atol=1e-8)
    np.testing.assert_allclose(blk.cov, full.cov, atol=1e-8)
    ukf = ukf_update_block(h, m, P, np.array([0.3]), R, slice(3, 5))
    assert np.linalg.eigvalsh(ukf.cov).min() > 0
    assert np.trace(ukf.cov) < np.trace(P)


def test_an_update_with_an_indefinite_prior_gives_a_clear_error(linear: dict) -> None:
    H, R, y = linear['H'], linear['R'], linear['y']
    P = -np.eye(5)
    with pytest.raises(NumericalError, match=r'ukf_update: P: Cholesky failed'):
        ukf_update(lambda X: X @ H.T, np.zeros(5), P, y, R)
    with pytest.raises(NumericalError, match='innovation covariance S: Cholesky failed'):
        ekf_update(lambda X: X @ H.T, lambda x: H, np.zeros(5), P, y, R)


def test_shape_mismatches_name_the_argument(linear: dict) -> None:
    H, y = linear['H'], linear['y']
    with pytest.raises(ValueError, match=r'ukf_update: R: expected shape \(2, 2\)'):
        ukf_update(lambda X: X @ H.T, np.zeros(5), np.eye(5), y, np.eye(3))
    with pytest.raises(ValueError, match=r'ekf_update: H must have shape \(2, 5\)'):
        ekf_update(lambda X: X @ H.T, lambda x: H.T, np.zeros(5), np.eye(5), y, np.eye(2))
    with pytest.raises(ValueError, match='selects no state'):
        ukf_predict_block(lambda X, E: X, np.zeros(3), np.eye(3), np.eye(1), slice(0, 0))


def test_the_chi2_gate_uses_the_chi_square_quantile() -> None:
    assert chi2_threshold(1) == pytest.approx(3.841458820694124)
    assert chi2_threshold(2, 0.99) == pytest.approx(9.21034037197618)
    assert chi2_gate(3.8, 1)
    assert not chi2_gate(3.9, 1)
    with pytest.raises(ValueError, match='need dof >= 1'):
        chi2_threshold(0)
