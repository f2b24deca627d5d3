"""PSD linear algebra and numerical Jacobians."""

from __future__ import annotations

import numpy as np
import pytest

from adf_vio.errors import NumericalError
from adf_vio.gaussian import (
    JITTERS,
    check_jacobian,
    cholesky_psd,
    numerical_jacobian,
    psd_solve,
    symmetrize,
)


def test_psd_solve_matches_a_dense_solve() -> None:
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    A = A @ A.T + np.eye(6)
    B = rng.normal(size=(6, 3))
    np.testing.assert_allclose(psd_solve(A, B), np.linalg.solve(A, B), rtol=1e-10)


def test_a_singular_psd_matrix_is_repaired_by_the_documented_boost_only() -> None:
    P = np.ones((3, 3))  # rank one, PSD
    L = cholesky_psd(P)
    np.testing.assert_allclose(L @ L.T, P, atol=10 * JITTERS[-1])


def test_an_indefinite_or_non_finite_matrix_gives_a_clear_error() -> None:
    with pytest.raises(NumericalError, match=r'P_test: Cholesky failed, the 2x2 matrix is not'):
        cholesky_psd(np.diag([1.0, -1e-3]), 'P_test')
    with pytest.raises(NumericalError, match='non-finite entries'):
        cholesky_psd(np.array([[np.nan]]))
    with pytest.raises(NumericalError, match='expected a square matrix'):
        cholesky_psd(np.ones((2, 3)))


def test_symmetrize_returns_the_symmetric_part() -> None:
    A = np.array([[1.0, 2.0], [0.0, 3.0]])
    np.testing.assert_array_equal(symmetrize(A), [[1.0, 1.0], [1.0, 3.0]])


def _polar(X: np.ndarray) -> np.ndarray:
    return np.c_[X[:, 0] * np.cos(X[:, 1]), X[:, 0] * np.sin(X[:, 1])]


def test_the_numerical_jacobian_matches_the_analytic_one() -> None:
    x = np.array([2.0, 0.7])
    J = np.array([[np.cos(0.7), -2.0 * np.sin(0.7)], [np.sin(0.7), 2.0 * np.cos(0.7)]])
    np.testing.assert_allclose(numerical_jacobian(_polar, x), J, atol=1e-9)
    assert check_jacobian(_polar, J, x) < 1e-9


def test_a_wrong_analytic_jacobian_is_caught_with_the_worst_entry_named() -> None:
    x = np.array([2.0, 0.7])
    J = np.array([[np.cos(0.7), 2.0 * np.sin(0.7)], [np.sin(0.7), 2.0 * np.cos(0.7)]])
    with pytest.raises(NumericalError, match=r'H_polar: entry \(0, 1\)'):
        check_jacobian(_polar, J, x, name='H_polar')
    with pytest.raises(NumericalError, match=r'shape \(2,\) but the numerical'):
        check_jacobian(_polar, J[0], x)


def test_a_function_of_the_wrong_shape_is_reported_by_the_numerical_jacobian() -> None:
    with pytest.raises(ValueError, match='f must map'):
        numerical_jacobian(lambda X: X[0], np.zeros(2))
