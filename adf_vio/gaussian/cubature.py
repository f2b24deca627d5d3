"""The symmetric 3rd-order spherical-radial cubature rule and moment matching (METHOD.md §2).

Gaussian integrals are approximated as (Särkkä 2013, *Bayesian Filtering and Smoothing*,
Sec. 6.3, Algorithm 6.5; Arasaratnam and Haykin 2009)::

    E_N(m, P)[g(x)] ~= sum_i w_i g(m + L xi_i),    L L^T = P,
    xi_i = +sqrt(n) e_i (i = 1..n),  -sqrt(n) e_i (i = n+1..2n),  w_i = 1 / (2n),

exact for every polynomial of total degree <= 3. The functions here are vectorised over
rows: a model function takes a batch of points, shape (N, n), and returns shape (N, k).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from adf_vio.errors import NumericalError
from adf_vio.gaussian.linalg import cholesky_psd

Array = npt.NDArray[np.float64]

#: A model function vectorised over rows: points (N, n) -> values (N, k).
BatchFn = Callable[[Array], Array]


def cubature_rule(n: int) -> tuple[Array, Array]:
    """Unit sigma points and weights of the symmetric 3rd-order cubature rule.

    Args:
        n: Dimension, >= 1.

    Returns:
        ``(xi, w)``: unit points ``xi``, shape (2n, n), rows ``+sqrt(n) e_i`` then
        ``-sqrt(n) e_i``; weights ``w``, shape (2n,), all ``1 / (2n)``.

    Raises:
        ValueError: ``n < 1``.
    """
    if n < 1:
        msg = f'cubature_rule: dimension must be >= 1, got {n}'
        raise ValueError(msg)
    eye = np.sqrt(float(n)) * np.eye(n)
    xi = np.concatenate([eye, -eye], axis=0)
    w = np.full(2 * n, 1.0 / (2 * n))
    return xi, w


def sigma_points(m: Array, P: Array, name: str = 'covariance') -> Array:
    """Cubature points ``X_i = m + L xi_i`` of ``N(m, P)`` with ``L`` the Cholesky factor.

    Args:
        m: Mean, shape (n,).
        P: Covariance, shape (n, n).
        name: What ``P`` is, for the error message.

    Returns:
        Points, shape (2n, n), one per row, in the order of :func:`cubature_rule`.

    Raises:
        NumericalError: ``P`` is not positive definite (see :func:`cholesky_psd`, which
            documents the small diagonal boost tried first).
    """
    m = np.asarray(m, dtype=np.float64)
    return m[None, :] + _unit_offsets(cholesky_psd(P, name))


def _unit_offsets(L: Array) -> Array:
    """``xi_i`` mapped through ``L``: rows ``sqrt(n) L[:, i]`` then ``-sqrt(n) L[:, i]``."""
    Lt = math.sqrt(L.shape[0]) * L.T
    return np.concatenate([Lt, -Lt], axis=0)


def moment_match(
    g: BatchFn,
    m: Array,
    P: Array,
    name: str = 'covariance',
    *,
    chol: Array | None = None,
    spread: float = 0.0,
) -> tuple[Array, Array, Array]:
    """Moments of ``g(x)`` for ``x ~ N(m, P)`` by the cubature rule.

    Computes (METHOD.md §2; Särkkä 2013, Algorithm 6.5 applied as in Algorithm 6.6)::

        mu = sum_i w_i g(X_i)
        S  = sum_i w_i (g(X_i) - mu)(g(X_i) - mu)^T       ~= Cov[g(x)]
        C  = sum_i w_i (X_i - m)(g(X_i) - mu)^T           ~= E[(x - m)(g(x) - mu)^T]

    Args:
        g: Function vectorised over rows, (N, n) -> (N, k).
        m: Mean, shape (n,).
        P: Covariance, shape (n, n).
        name: What ``P`` is, for error messages.
        chol: The lower Cholesky factor of ``P`` when the caller already has it (then
            ``P`` itself is not read).
        spread: The points' distance ``r`` from the mean in standard deviations (0 or
            ``sqrt(n)``: the rule above). Otherwise the mean is a point too: the ``2n``
            points weigh ``1 / (2 r^2)`` each and the mean ``w_0 = 1 - n / r^2``, still exact
            to third order. With ``w_0 < 0`` (``r < sqrt(n)``) ``S`` is taken about
            ``g(m)`` (Julier's modified form, positive semi-definite, larger than the sum
            above by ``(mu - g(m))(mu - g(m))^T``), and ``g`` gets ``2n + 1`` rows, the mean
            last.

    Returns:
        ``(mu, S, C)`` with shapes (k,), (k, k) symmetric, and (n, k).

    Raises:
        NumericalError: ``P`` is not positive definite, or ``g`` returned non-finite values.
        ValueError: ``g`` returned an array of the wrong shape.
    """
    m = np.asarray(m, dtype=np.float64)
    n = m.shape[0]
    L = cholesky_psd(P, name) if chol is None else chol
    if spread > 0.0 and spread * spread != n:
        return _moment_match_spread(g, m, L, spread, name)
    dX = _unit_offsets(L)
    X = m[None, :] + dX
    w = 1.0 / (2 * n)
    Y = _evaluate(g, X, name)
    mu = w * Y.sum(axis=0)
    dY = Y - mu[None, :]
    S = w * (dY.T @ dY)
    C = w * (dX.T @ dY)
    return mu, 0.5 * (S + S.T), C


def _evaluate(g: BatchFn, X: Array, name: str) -> Array:
    """``g`` at the points ``X``, checked for its shape and for finite values."""
    Y = np.asarray(g(X), dtype=np.float64)
    if Y.ndim != 2 or Y.shape[0] != X.shape[0]:
        msg = f'moment_match: g must map {X.shape} points to ({X.shape[0]}, k), got {Y.shape}'
        raise ValueError(msg)
    if not np.isfinite(Y).all():
        msg = f'moment_match: the function returned non-finite values at the {name} points'
        raise NumericalError(msg)
    return Y


def _moment_match_spread(
    g: BatchFn, m: Array, L: Array, spread: float, name: str
) -> tuple[Array, Array, Array]:
    """:func:`moment_match` with the points at ``spread`` standard deviations and the mean
    as a point of weight ``1 - n / spread^2`` (its docstring)."""
    n = m.shape[0]
    r2 = spread * spread
    Lt = spread * L.T
    dX = np.concatenate([Lt, -Lt, np.zeros((1, n))], axis=0)
    Y = _evaluate(g, m[None, :] + dX, name)
    w = np.full(2 * n + 1, 0.5 / r2)
    w[-1] = 1.0 - n / r2
    mu = w @ Y
    ref = mu if w[-1] >= 0.0 else Y[-1]
    w[-1] = max(w[-1], 0.0)  # the modified form: the mean's own deviation is zero
    dY = Y - ref[None, :]
    S = (dY.T * w) @ dY
    C = (dX.T * w) @ dY
    return mu, 0.5 * (S + S.T), C
