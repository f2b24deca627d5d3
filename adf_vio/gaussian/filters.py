"""Gaussian filter prediction and update: moment matching (cubature "UKF") and the EKF.

The model (METHOD.md §1)::

    x_k = f(x_{k-1}, eps_k),  eps_k ~ N(0, Q)        (non-additive dynamics noise)
    y_k = h(x_k) + r_k,       r_k ~ N(0, R)          (additive measurement noise)

Conventions, shared by every function:

* model functions are vectorised over rows: ``f(X, E)`` takes states (N, d) and noises
  (N, s) and returns (N, d'); ``h(X)`` takes (N, d) and returns (N, k). The EKF calls them
  with N = 1 at the mean.
* Jacobians are single-point: ``jac_x(x, eps) -> (d', d)``, ``jac_eps(x, eps) -> (d', s)``,
  ``jac_h(x) -> (k, d)``; pass ``None`` to use a central-difference
  :func:`~adf_vio.gaussian.jacobian.numerical_jacobian` instead.
* predictions return ``(m_pred, P_pred)``; updates return a :class:`GaussianUpdate`.
* nothing is inverted (Cholesky solves), every covariance returned is symmetrised.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg

from adf_vio.gaussian.cubature import BatchFn, moment_match
from adf_vio.gaussian.jacobian import numerical_jacobian
from adf_vio.gaussian.linalg import cho_solve, cholesky_psd, symmetrize

Array = npt.NDArray[np.float64]

#: Dynamics with non-additive noise, vectorised over rows: (N, d), (N, s) -> (N, d').
NoiseFn = Callable[[Array, Array], Array]
#: Single-point Jacobian of a dynamics function: (x (d,), eps (s,)) -> matrix.
NoiseJacFn = Callable[[Array, Array], Array]
#: Single-point Jacobian of a function of the state: x (d,) -> matrix (k, d).
JacFn = Callable[[Array], Array]
#: State indices a block step touches: an integer index array or a slice.
Index = npt.NDArray[np.intp] | slice


@dataclass(frozen=True)
class GaussianUpdate:
    """Result of one measurement update (METHOD.md §2).

    Attributes:
        mean: Posterior mean ``m``, shape (d,).
        cov: Posterior covariance ``P``, shape (d, d), symmetric.
        y_pred: Predicted measurement ``mu = E[h(x)]``, shape (k,).
        innovation: ``v = y - mu``, shape (k,).
        S: Innovation covariance, shape (k, k).
        C: State-measurement cross-covariance ``E[(x - m^-)(h(x) - mu)^T]``, shape (d, k).
        K: Gain ``C S^{-1}``, shape (d, k).
        nis: Normalised innovation squared ``v^T S^{-1} v`` (chi-square with k dof when the
            model is right; gate it with :func:`~adf_vio.gaussian.linalg.chi2_gate`).
    """

    mean: Array
    cov: Array
    y_pred: Array
    innovation: Array
    S: Array
    C: Array
    K: Array
    nis: float


def _as_vec(x: Array) -> Array:
    return np.asarray(x, dtype=np.float64).reshape(-1)


def _as_mat(P: Array, n: int, name: str) -> Array:
    P = np.asarray(P, dtype=np.float64)
    if P.shape != (n, n):
        msg = f'{name}: expected shape ({n}, {n}), got {P.shape}'
        raise ValueError(msg)
    return P


def _gain(m: Array, v: Array, S: Array, C: Array) -> tuple[Array, Array, float]:
    """Kalman gain, posterior mean, innovation and NIS from the moments, by one Cholesky."""
    L = cholesky_psd(S, 'innovation covariance S')
    K: Array = cho_solve(L, C.T).T
    return K, m + K @ v, float(v @ cho_solve(L, v))


def ukf_predict(f: NoiseFn, m: Array, P: Array, Q: Array) -> tuple[Array, Array]:
    """Moment-matching prediction with non-additive noise, by state augmentation.

    With ``x_hat = (x, eps) ~ N((m, 0), blkdiag(P, Q))`` and ``n = d + s``, the 2n cubature
    points ``(X_i, E_i)`` give (METHOD.md §2; Särkkä 2013, Algorithm 6.7, the cubature
    Kalman filter for non-additive noise)::

        m^- = sum_i w_i f(X_i, E_i)
        P^- = sum_i w_i (f(X_i, E_i) - m^-)(f(X_i, E_i) - m^-)^T

    Args:
        f: Dynamics, vectorised: (N, d), (N, s) -> (N, d').
        m: Mean, shape (d,).
        P: Covariance, shape (d, d).
        Q: Noise covariance, shape (s, s).

    Returns:
        ``(m_pred, P_pred)``, shapes (d',) and (d', d').

    Raises:
        NumericalError: ``blkdiag(P, Q)`` is not positive definite.
    """
    m = _as_vec(m)
    d = m.shape[0]
    P = _as_mat(P, d, 'ukf_predict: P')
    Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
    s = Q.shape[0]
    Q = _as_mat(Q, s, 'ukf_predict: Q')
    m_aug = np.concatenate([m, np.zeros(s)])
    P_aug = scipy.linalg.block_diag(P, Q)

    def g(Xa: Array) -> Array:
        return np.asarray(f(Xa[:, :d], Xa[:, d:]), dtype=np.float64)

    mu, S, _ = moment_match(g, m_aug, P_aug, 'ukf_predict: blkdiag(P, Q)')
    return mu, S


def ukf_predict_additive(f: BatchFn, m: Array, P: Array, Q: Array) -> tuple[Array, Array]:
    """Moment-matching prediction for ``x_k = f(x_{k-1}) + eps``, ``eps ~ N(0, Q)``.

    ``m^- = sum_i w_i f(X_i)``, ``P^- = sum_i w_i (f(X_i) - m^-)(.)^T + Q`` over the 2d points
    of ``N(m, P)`` (Särkkä 2013, Algorithm 6.6, cubature Kalman filter prediction).

    Args:
        f: Dynamics, vectorised: (N, d) -> (N, d').
        m: Mean, shape (d,).
        P: Covariance, shape (d, d).
        Q: Noise covariance, shape (d', d').

    Returns:
        ``(m_pred, P_pred)``, shapes (d',) and (d', d').
    """
    m = _as_vec(m)
    P = _as_mat(P, m.shape[0], 'ukf_predict_additive: P')
    mu, S, _ = moment_match(f, m, P, 'ukf_predict_additive: P')
    return mu, symmetrize(S + _as_mat(Q, mu.shape[0], 'ukf_predict_additive: Q'))


def ukf_update(h: BatchFn, m: Array, P: Array, y: Array, R: Array) -> GaussianUpdate:
    """Moment-matching (cubature) update with additive measurement noise.

    Over the 2d cubature points of ``N(m^-, P^-)`` (METHOD.md §2; Särkkä 2013, Algorithm 6.6,
    update step)::

        mu = E[h(x)],  S = Cov[h(x)] + R,  C = E[(x - m^-)(h(x) - mu)^T]
        K = C S^{-1},  m = m^- + K (y - mu),  P = P^- - K S K^T

    Args:
        h: Measurement function, vectorised: (N, d) -> (N, k).
        m: Predicted mean, shape (d,).
        P: Predicted covariance, shape (d, d).
        y: Measurement, shape (k,).
        R: Measurement noise covariance, shape (k, k).

    Returns:
        The :class:`GaussianUpdate`.

    Raises:
        NumericalError: ``P`` or ``S`` is not positive definite.
    """
    m = _as_vec(m)
    P = _as_mat(P, m.shape[0], 'ukf_update: P')
    y = _as_vec(y)
    mu, S0, C = moment_match(h, m, P, 'ukf_update: P')
    S = symmetrize(S0 + _as_mat(R, mu.shape[0], 'ukf_update: R'))
    v = y - mu
    K, m_new, nis = _gain(m, v, S, C)
    P_new = symmetrize(P - K @ S @ K.T)
    return GaussianUpdate(m_new, P_new, mu, v, S, C, K, nis)


def _jac_noise(
    f: NoiseFn, jac_x: NoiseJacFn | None, jac_eps: NoiseJacFn | None, m: Array, s: int
) -> tuple[Array, Array, Array]:
    e0 = np.zeros(s)
    m_pred = np.asarray(f(m[None, :], e0[None, :]), dtype=np.float64)[0]
    if jac_x is None:
        F = numerical_jacobian(lambda X: f(X, np.zeros((X.shape[0], s))), m)
    else:
        F = np.asarray(jac_x(m, e0), dtype=np.float64)
    if jac_eps is None:
        G = numerical_jacobian(lambda E: f(np.repeat(m[None, :], E.shape[0], 0), E), e0)
    else:
        G = np.asarray(jac_eps(m, e0), dtype=np.float64)
    return m_pred, F, G


def ekf_predict(  # noqa: PLR0917 (the textbook argument order)
    f: NoiseFn,
    jac_x: NoiseJacFn | None,
    jac_eps: NoiseJacFn | None,
    m: Array,
    P: Array,
    Q: Array,
) -> tuple[Array, Array]:
    """EKF prediction with non-additive noise (METHOD.md §2; Särkkä 2013, Algorithm 5.5).

    ``m^- = f(m, 0)``, ``P^- = F_x P F_x^T + F_eps Q F_eps^T``, Jacobians at ``(m, 0)``.

    Args:
        f: Dynamics, vectorised: (N, d), (N, s) -> (N, d').
        jac_x: ``(x, eps) -> F_x`` (d', d), or None for a numerical Jacobian.
        jac_eps: ``(x, eps) -> F_eps`` (d', s), or None for a numerical Jacobian.
        m: Mean, shape (d,).
        P: Covariance, shape (d, d).
        Q: Noise covariance, shape (s, s).

    Returns:
        ``(m_pred, P_pred)``, shapes (d',) and (d', d').
    """
    m = _as_vec(m)
    P = _as_mat(P, m.shape[0], 'ekf_predict: P')
    Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
    Q = _as_mat(Q, Q.shape[0], 'ekf_predict: Q')
    m_pred, F, G = _jac_noise(f, jac_x, jac_eps, m, Q.shape[0])
    return m_pred, symmetrize(F @ P @ F.T + G @ Q @ G.T)


def ekf_predict_additive(
    f: BatchFn, jac: JacFn | None, m: Array, P: Array, Q: Array
) -> tuple[Array, Array]:
    """EKF prediction for ``x_k = f(x_{k-1}) + eps``: ``m^- = f(m)``, ``P^- = F P F^T + Q``.

    Särkkä 2013, Algorithm 5.4.

    Args:
        f: Dynamics, vectorised: (N, d) -> (N, d').
        jac: ``x -> F`` (d', d), or None for a numerical Jacobian.
        m: Mean, shape (d,).
        P: Covariance, shape (d, d).
        Q: Noise covariance, shape (d', d').

    Returns:
        ``(m_pred, P_pred)``.
    """
    m = _as_vec(m)
    P = _as_mat(P, m.shape[0], 'ekf_predict_additive: P')
    m_pred = np.asarray(f(m[None, :]), dtype=np.float64)[0]
    F = numerical_jacobian(f, m) if jac is None else np.asarray(jac(m), dtype=np.float64)
    Q = _as_mat(Q, m_pred.shape[0], 'ekf_predict_additive: Q')
    return m_pred, symmetrize(F @ P @ F.T + Q)


def ekf_update(  # noqa: PLR0917 (the textbook argument order)
    h: BatchFn,
    jac_h: JacFn | None,
    m: Array,
    P: Array,
    y: Array,
    R: Array,
    *,
    joseph: bool = True,
) -> GaussianUpdate:
    """EKF update with additive noise (METHOD.md §2; Särkkä 2013, Algorithms 5.4-5.5).

    ``mu = h(m^-)``, ``S = H P^- H^T + R``, ``C = P^- H^T``, ``K = C S^{-1}``,
    ``m = m^- + K (y - mu)``; the covariance is the Joseph form
    ``P = (I - K H) P^- (I - K H)^T + K R K^T`` (stays PSD under round-off and for a
    suboptimal gain), or ``P = P^- - K S K^T`` with ``joseph=False``.

    Args:
        h: Measurement function, vectorised: (N, d) -> (N, k).
        jac_h: ``x -> H`` (k, d), or None for a numerical Jacobian.
        m: Predicted mean, shape (d,).
        P: Predicted covariance, shape (d, d).
        y: Measurement, shape (k,).
        R: Measurement noise covariance, shape (k, k).
        joseph: Use the Joseph form (default).

    Returns:
        The :class:`GaussianUpdate`.

    Raises:
        NumericalError: ``S`` is not positive definite.
    """
    m = _as_vec(m)
    d = m.shape[0]
    P = _as_mat(P, d, 'ekf_update: P')
    y = _as_vec(y)
    mu = np.asarray(h(m[None, :]), dtype=np.float64)[0]
    H = numerical_jacobian(h, m) if jac_h is None else np.asarray(jac_h(m), dtype=np.float64)
    if H.shape != (mu.shape[0], d):
        msg = f'ekf_update: H must have shape ({mu.shape[0]}, {d}), got {H.shape}'
        raise ValueError(msg)
    R = _as_mat(R, mu.shape[0], 'ekf_update: R')
    C = P @ H.T
    S = symmetrize(H @ C + R)
    v = y - mu
    K, m_new, nis = _gain(m, v, S, C)
    if joseph:
        A = np.eye(d) - K @ H
        P_new = A @ P @ A.T + K @ R @ K.T
    else:
        P_new = P - K @ S @ K.T
    return GaussianUpdate(m_new, symmetrize(P_new), mu, v, S, C, K, nis)


def _block_apply(
    m: Array, P: Array, a: npt.NDArray[np.intp], moments: tuple[Array, Array, Array]
) -> tuple[Array, Array]:
    """Write a block prediction back: ``m[a] = mu``, ``P[a, a] = P_aa``, ``P[a, b] = A P_ab``."""
    mu, P_aa, A = moments
    b = np.setdiff1d(np.arange(m.shape[0]), a)
    m_new = m.copy()
    m_new[a] = mu
    P_new = P.copy()
    P_ab = A @ P[np.ix_(a, b)]
    P_new[np.ix_(a, a)] = P_aa
    P_new[np.ix_(a, b)] = P_ab
    P_new[np.ix_(b, a)] = P_ab.T
    return m_new, symmetrize(P_new)


def _block(m: Array, P: Array, idx: Index, name: str) -> tuple[Array, Array, npt.NDArray[np.intp]]:
    m = _as_vec(m)
    P = _as_mat(P, m.shape[0], name)
    if isinstance(idx, np.ndarray) and idx.ndim == 1 and idx.dtype.kind in 'iu' and idx.size:
        a: npt.NDArray[np.intp] = np.arange(m.shape[0])[idx] if idx.min() < 0 else idx
    else:
        a = np.arange(m.shape[0])[idx]
    if a.size == 0:
        msg = f'{name}: the block index selects no state'
        raise ValueError(msg)
    return m, P, a


def ukf_predict_block(f: NoiseFn, m: Array, P: Array, Q: Array, idx: Index) -> tuple[Array, Array]:
    """Moment-matching prediction of the state block ``x_a = x[idx]``; the rest is static.

    ``x_a' = f(x_a, eps)``, ``x_b' = x_b``. The block moments use the 2(a + s) cubature points
    of ``N((m_a, 0), blkdiag(P_aa, Q))`` only (as :func:`ukf_predict`). The cross terms follow
    exactly from the Gaussian conditional ``x_b | x_a``::

        P_ab' = Cov[f(x_a, eps), x_b] = C_a^T P_aa^{-1} P_ab,  C_a = E[(x_a - m_a)(f - m_a^-)^T]

    so the cost does not grow with the size of the static part (e.g. a pose trail).

    Args:
        f: Block dynamics, vectorised: (N, a), (N, s) -> (N, a) (same block size).
        m: Full mean, shape (n,).
        P: Full covariance, shape (n, n).
        Q: Noise covariance, shape (s, s).
        idx: The block's state indices (integer array or slice).

    Returns:
        ``(m_pred, P_pred)``, shapes (n,) and (n, n).
    """
    m, P, a = _block(m, P, idx, 'ukf_predict_block: P')
    Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
    s = Q.shape[0]
    Q = _as_mat(Q, s, 'ukf_predict_block: Q')
    na = a.size
    P_aa = P[np.ix_(a, a)]
    L = cholesky_psd(P_aa, 'ukf_predict_block: P_aa')
    m_aug = np.concatenate([m[a], np.zeros(s)])
    L_aug = scipy.linalg.block_diag(L, cholesky_psd(Q, 'ukf_predict_block: Q'))

    def g(Xa: Array) -> Array:
        return np.asarray(f(Xa[:, :na], Xa[:, na:]), dtype=np.float64)

    P_aug = scipy.linalg.block_diag(P_aa, Q)
    mu, S, C = moment_match(g, m_aug, P_aug, 'ukf_predict_block: blkdiag(P_aa, Q)', chol=L_aug)
    if mu.shape[0] != na:
        msg = f'ukf_predict_block: f must keep the block size {na}, returned {mu.shape[0]}'
        raise ValueError(msg)
    A: Array = cho_solve(L, C[:na]).T
    return _block_apply(m, P, a, (mu, S, A))


def ekf_predict_block(  # noqa: PLR0917 (the textbook argument order)
    f: NoiseFn,
    jac_x: NoiseJacFn | None,
    jac_eps: NoiseJacFn | None,
    m: Array,
    P: Array,
    Q: Array,
    idx: Index,
) -> tuple[Array, Array]:
    """EKF prediction of the state block ``x[idx]``; the rest is static.

    ``m_a^- = f(m_a, 0)``, ``P_aa^- = F P_aa F^T + G Q G^T``, ``P_ab^- = F P_ab`` (the
    EKF counterpart of :func:`ukf_predict_block`; on linear models the two agree).

    Args:
        f: Block dynamics, vectorised: (N, a), (N, s) -> (N, a).
        jac_x: ``(x_a, eps) -> F`` (a, a), or None for a numerical Jacobian.
        jac_eps: ``(x_a, eps) -> G`` (a, s), or None for a numerical Jacobian.
        m: Full mean, shape (n,).
        P: Full covariance, shape (n, n).
        Q: Noise covariance, shape (s, s).
        idx: The block's state indices (integer array or slice).

    Returns:
        ``(m_pred, P_pred)``, shapes (n,) and (n, n).
    """
    m, P, a = _block(m, P, idx, 'ekf_predict_block: P')
    Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
    Q = _as_mat(Q, Q.shape[0], 'ekf_predict_block: Q')
    mu, F, G = _jac_noise(f, jac_x, jac_eps, m[a], Q.shape[0])
    if F.shape != (a.size, a.size):
        msg = f'ekf_predict_block: F must have shape ({a.size}, {a.size}), got {F.shape}'
        raise ValueError(msg)
    P_aa = F @ P[np.ix_(a, a)] @ F.T + G @ Q @ G.T
    return _block_apply(m, P, a, (mu, P_aa, F))


def ukf_update_block(  # noqa: PLR0917 (the textbook argument order)
    h: BatchFn, m: Array, P: Array, y: Array, R: Array, idx: Index, *, spread: float = 0.0
) -> GaussianUpdate:
    """Moment-matching update for a measurement that depends on the state block ``x[idx]`` only.

    The Gaussian integrals of :func:`ukf_update` involve ``h(x_a)`` only, so they are taken
    over the marginal ``N(m_a, P_aa)`` with its 2a cubature points (the same integrals, a
    smaller and tighter rule); the cross-covariance with the whole state follows exactly
    from the Gaussian conditional::

        mu, S_h, C_a = moments of h(x_a), x_a ~ N(m_a, P_aa)
        S = S_h + R,   C = P[:, a] P_aa^{-1} C_a,   K = C S^{-1}
        m = m^- + K (y - mu),   P = P^- - K S K^T

    On a linear model this equals :func:`ukf_update` and :func:`ekf_update` exactly.

    Args:
        h: Measurement function of the block, vectorised: (N, a) -> (N, k).
        m: Predicted mean, shape (d,).
        P: Predicted covariance, shape (d, d).
        y: Measurement, shape (k,).
        R: Measurement noise covariance, shape (k, k).
        idx: The block's state indices (integer array or slice).
        spread: The points' distance in standard deviations (:func:`moment_match`; 0: the
            cubature rule's ``sqrt(a)``).

    Returns:
        The :class:`GaussianUpdate` (``C`` and ``K`` are full-state, shape (d, k)).

    Raises:
        NumericalError: ``P_aa`` or ``S`` is not positive definite.
    """
    m, P, a = _block(m, P, idx, 'ukf_update_block: P')
    y = _as_vec(y)
    P_a = P[:, a]
    P_aa = P_a[a]
    L = cholesky_psd(P_aa, 'ukf_update_block: P_aa')
    mu, S0, C_a = moment_match(h, m[a], P_aa, 'ukf_update_block: P_aa', chol=L, spread=spread)
    S = symmetrize(S0 + _as_mat(R, mu.shape[0], 'ukf_update_block: R'))
    C = P_a @ cho_solve(L, C_a)
    v = y - mu
    K, m_new, nis = _gain(m, v, S, C)
    P_new = symmetrize(P - K @ S @ K.T)
    return GaussianUpdate(m_new, P_new, mu, v, S, C, K, nis)


def ekf_update_block(  # noqa: PLR0917 (the textbook argument order)
    h: BatchFn,
    jac_h: JacFn | None,
    m: Array,
    P: Array,
    y: Array,
    R: Array,
    idx: Index,
) -> GaussianUpdate:
    """EKF update for a measurement that depends on the state block ``x[idx]`` only.

    With ``H_a = dh/dx_a`` at ``m_a`` (the full Jacobian is zero outside the block)::

        mu = h(m_a),  C = P[:, a] H_a^T,  S = H_a P_aa H_a^T + R,  K = C S^{-1}
        m = m^- + K (y - mu)
        P = P^- - K C^T - C K^T + K S K^T

    the last line being the Joseph form ``(I - K H) P (I - K H)^T + K R K^T`` written
    without forming the d x d ``I - K H``.

    Args:
        h: Measurement function of the block, vectorised: (N, a) -> (N, k).
        jac_h: ``x_a -> H_a`` (k, a), or None for a numerical Jacobian.
        m: Predicted mean, shape (d,).
        P: Predicted covariance, shape (d, d).
        y: Measurement, shape (k,).
        R: Measurement noise covariance, shape (k, k).
        idx: The block's state indices (integer array or slice).

    Returns:
        The :class:`GaussianUpdate`.

    Raises:
        NumericalError: ``S`` is not positive definite.
    """
    m, P, a = _block(m, P, idx, 'ekf_update_block: P')
    y = _as_vec(y)
    m_a = m[a]
    mu = np.asarray(h(m_a[None, :]), dtype=np.float64)[0]
    H = numerical_jacobian(h, m_a) if jac_h is None else np.asarray(jac_h(m_a), np.float64)
    if H.shape != (mu.shape[0], a.size):
        msg = f'ekf_update_block: H must have shape ({mu.shape[0]}, {a.size}), got {H.shape}'
        raise ValueError(msg)
    R = _as_mat(R, mu.shape[0], 'ekf_update_block: R')
    C = P[:, a] @ H.T
    S = symmetrize(H @ C[a] + R)
    v = y - mu
    K, m_new, nis = _gain(m, v, S, C)
    KCt = K @ C.T
    P_new = P - KCt - KCt.T + K @ S @ K.T
    return GaussianUpdate(m_new, symmetrize(P_new), mu, v, S, C, K, nis)
