"""The cubature rule: exact up to degree 3, not 4; moment matching vs a Monte Carlo."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from adf_vio.errors import NumericalError
from adf_vio.gaussian import cubature_rule, moment_match, sigma_points

TOL = 1e-10


def _random_gaussian(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    return rng.normal(size=n), A @ A.T + 0.5 * np.eye(n)


def _std_normal_moment(powers: tuple[int, ...]) -> float:
    """E[prod z_j^k_j] for z ~ N(0, I): product of 0 (odd), 1, 1, 3 (k = 0, 2, 4)."""
    table = {0: 1.0, 1: 0.0, 2: 1.0, 3: 0.0, 4: 3.0}
    return float(np.prod([table[k] for k in powers]))


def _rule_moment(powers: tuple[int, ...], n: int) -> float:
    xi, w = cubature_rule(n)
    return float(w @ np.prod(xi ** np.array(powers)[None, :], axis=1))


def test_the_rule_has_2n_points_with_equal_weights_summing_to_one() -> None:
    xi, w = cubature_rule(4)
    assert xi.shape == (8, 4)
    assert w.shape == (8,)
    np.testing.assert_allclose(w, 1.0 / 8.0)
    np.testing.assert_allclose(xi[:4], 2.0 * np.eye(4))
    np.testing.assert_allclose(xi[4:], -2.0 * np.eye(4))


def test_every_monomial_up_to_degree_three_is_integrated_exactly() -> None:
    n = 4
    count = 0
    for powers in itertools.product(range(4), repeat=n):
        if sum(powers) <= 3:
            assert _rule_moment(powers, n) == pytest.approx(_std_normal_moment(powers), abs=TOL)
            count += 1
    assert count == 35


def test_a_mixed_degree_four_monomial_is_not_integrated_exactly() -> None:
    # E[z1^2 z2^2] = 1, but no cubature point has two nonzero coordinates.
    assert _std_normal_moment((2, 2, 0)) == 1.0
    assert _rule_moment((2, 2, 0), 3) == pytest.approx(0.0, abs=TOL)
    # E[z1^4] = 3, the rule gives n.
    assert _rule_moment((4, 0, 0, 0, 0), 5) == pytest.approx(5.0)


def test_cubic_polynomials_of_a_general_gaussian_are_exact_and_quartics_are_not() -> None:
    m, P = _random_gaussian(3, seed=1)
    a = np.array([0.3, -1.2, 0.7])
    A = np.array([[1.0, 0.2, -0.4], [0.2, 2.0, 0.1], [-0.4, 0.1, 0.5]])
    mu_s, var_s = float(a @ m), float(a @ P @ a)

    def g(X: np.ndarray) -> np.ndarray:
        s = X @ a
        return np.c_[s**3, np.einsum('ni,ij,nj->n', X, A, X), s**4]

    mu, _, _ = moment_match(g, m, P)
    assert mu[0] == pytest.approx(mu_s**3 + 3 * mu_s * var_s, rel=TOL)
    assert mu[1] == pytest.approx(m @ A @ m + np.trace(A @ P), rel=TOL)
    exact4 = mu_s**4 + 6 * mu_s**2 * var_s + 3 * var_s**2
    assert abs(mu[2] - exact4) > 1e-3 * exact4


def test_moment_match_of_a_linear_map_gives_the_exact_mean_covariance_and_cross_covariance() -> (
    None
):
    m, P = _random_gaussian(4, seed=2)
    A = np.random.default_rng(3).normal(size=(2, 4))
    b = np.array([1.0, -2.0])
    mu, S, C = moment_match(lambda X: X @ A.T + b, m, P)
    np.testing.assert_allclose(mu, A @ m + b, atol=TOL)
    np.testing.assert_allclose(S, A @ P @ A.T, atol=TOL)
    np.testing.assert_allclose(C, P @ A.T, atol=TOL)


def _polar(X: np.ndarray) -> np.ndarray:
    return np.c_[X[:, 0] * np.cos(X[:, 1]), X[:, 0] * np.sin(X[:, 1])]


def test_polar_to_cartesian_mean_agrees_with_a_large_monte_carlo_within_sampling_error() -> None:
    m = np.array([1.0, 0.6])
    P = np.diag([0.05**2, 0.2**2])
    mu, S, C = moment_match(_polar, m, P)
    rng = np.random.default_rng(20261213)
    N = 1_000_000
    Z = m + rng.normal(size=(N, 2)) * np.sqrt(np.diag(P))
    Y = _polar(Z)
    mc_mean = Y.mean(axis=0)
    se = Y.std(axis=0) / np.sqrt(N)
    assert np.all(np.abs(mu - mc_mean) < 4 * se)
    # The linearised mean h(m) is many standard errors away: moment matching sees the bias.
    assert np.all(np.abs(_polar(m[None])[0] - mc_mean) > 20 * se)
    # The 3rd-order rule is not exact for the covariance (trigonometric terms of all
    # orders); at this spread it is within 3 % of the Monte Carlo covariance.
    mc_cov = np.cov(Y.T)
    assert np.abs(S - mc_cov).max() < 0.03 * np.abs(mc_cov).max()
    mc_cross = ((Z - m).T @ (Y - mc_mean)) / N
    assert np.abs(C - mc_cross).max() < 0.03 * np.abs(mc_cross).max()


def test_sigma_points_have_the_mean_and_covariance_they_were_built_from() -> None:
    m, P = _random_gaussian(5, seed=4)
    X = sigma_points(m, P)
    _, w = cubature_rule(5)
    np.testing.assert_allclose(w @ X, m, atol=TOL)
    np.testing.assert_allclose((X - m).T @ ((X - m) * w[:, None]), P, atol=TOL)


def test_a_covariance_that_is_not_positive_definite_gives_a_clear_error() -> None:
    with pytest.raises(NumericalError, match=r'prior: Cholesky failed.*not positive definite'):
        sigma_points(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]), name='prior')


def test_a_function_returning_the_wrong_shape_or_nan_is_reported() -> None:
    m, P = np.zeros(2), np.eye(2)
    with pytest.raises(ValueError, match=r'g must map \(4, 2\) points'):
        moment_match(lambda X: X[0], m, P)
    with pytest.raises(NumericalError, match='non-finite values'):
        moment_match(lambda X: np.full_like(X, np.nan), m, P)


def test_the_rule_needs_a_positive_dimension() -> None:
    with pytest.raises(ValueError, match='dimension must be >= 1'):
        cubature_rule(0)


@pytest.mark.parametrize('spread', [1.0, np.sqrt(3.0), 3.0])
def test_a_spread_rule_is_exact_on_a_linear_map_and_on_the_mean_of_a_quadratic(
    spread: float,
) -> None:
    # spread 1 and sqrt(3) put a negative weight on the mean (n = 4), 3 a positive one
    m, P = _random_gaussian(4, seed=4)
    A = np.random.default_rng(5).normal(size=(2, 4))
    mu, S, C = moment_match(lambda X: X @ A.T, m, P, spread=spread)
    np.testing.assert_allclose(mu, A @ m, atol=TOL)
    np.testing.assert_allclose(S, A @ P @ A.T, atol=TOL)
    np.testing.assert_allclose(C, P @ A.T, atol=TOL)
    # E[x^T x] = m^T m + tr P: exact at every spread (degree 2)
    mu2, S2, _ = moment_match(lambda X: np.sum(X * X, axis=1, keepdims=True), m, P, spread=spread)
    np.testing.assert_allclose(mu2, [m @ m + np.trace(P)], rtol=1e-12)
    assert S2[0, 0] >= 0.0


def test_the_modified_form_keeps_the_covariance_positive_semidefinite() -> None:
    # a strongly nonlinear map with the mean's weight 1 - 30/3 = -9: the plain weighted sum
    # would be indefinite; the rule's covariance, taken about g(m), is not
    m, P = np.zeros(30), np.eye(30)

    def g(X: np.ndarray) -> np.ndarray:
        return np.c_[np.sum(X**2, axis=1), np.sum(X[:, :3] ** 4, axis=1), X[:, 0]]

    _, S, _ = moment_match(g, m, P, spread=np.sqrt(3.0))
    assert np.linalg.eigvalsh(S).min() >= -1e-9


def test_a_small_spread_matches_a_sine_far_better_than_the_cubature_in_many_dimensions() -> None:
    # x ~ N(0, s^2 I) in 36 dimensions (the prediction's), g = sin(x_0) with s = 20 deg:
    # Cov(x_0, sin x_0) = s^2 exp(-s^2 / 2) and Var(sin x_0) = (1 - exp(-2 s^2)) / 2. The
    # cubature's points sit at 6 s = 120 deg, where the sine has turned over.
    s = np.deg2rad(20.0)
    n = 36
    m, P = np.zeros(n), s * s * np.eye(n)
    cov_ref = s * s * np.exp(-s * s / 2)
    var_ref = (1 - np.exp(-2 * s * s)) / 2
    errs = {}
    for spread in (0.0, np.sqrt(3.0)):
        _, S, C = moment_match(lambda X: np.sin(X[:, :1]), m, P, spread=spread)
        errs[spread] = (abs(C[0, 0] / cov_ref - 1), abs(S[0, 0] / var_ref - 1))
    assert min(errs[0.0]) > 0.5, errs  # 56 % and 81 % low
    assert errs[np.sqrt(3.0)][0] < 0.01, errs
    assert errs[np.sqrt(3.0)][1] < 0.02, errs
