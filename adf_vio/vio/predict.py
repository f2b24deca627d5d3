"""Prediction (time update) per IMU sample: EKF or moment matching with the trail shortcut.

Both act on the IMU block ``x_i`` (22) of :class:`~adf_vio.vio.state.FilterState` and leave
the trail ``x_t`` untouched (``f`` does not change it). Write ``P = [[P_ii, P_it],
[P_ti, P_tt]]``.

EKF (METHOD.md §2; Särkkä 2013, Alg. 5.4)::

    m_i' = f(m_i, 0),  P_ii' = F P_ii F^T + G (Q dt) G^T,  P_it' = F P_it,  P_tt' = P_tt

Moment matching, the full augmented rule (METHOD.md §2): the cubature rule over
``z = (x_i, x_t, eps) ~ N((m_i, m_t, 0), blkdiag(P, Q dt))``, ``n = d_i + d_t + s``, with the
Cholesky factor ``L`` of that covariance. Ordered this way, ``L = [[L_i, 0, 0],
[P_ti L_i^-T, L_t|i, 0], [0, 0, L_Q]]``, so of the ``2n`` points

- the ``2 d_i`` along the IMU columns move ``x_i`` by ``+-sqrt(n) L_i e_j`` (``eps = 0``),
- the ``2 s`` along the noise columns move ``eps`` by ``+-sqrt(n) L_Q e_j`` (``x_i = m_i``),
- the ``2 d_t`` along the trail columns keep ``x_i = m_i, eps = 0``: all give ``f(m_i, 0)``.

Hence, exactly (to rounding), with ``w = 1 / (2n)`` and ``f_0 = f(m_i, 0)``::

    m_i'  = w sum_k f_k + (d_t / n) f_0                         (2(d_i + s) + 1 evaluations)
    P_ii' = w sum_k (f_k - m_i')(.)^T + (d_t / n)(f_0 - m_i')(.)^T
    P_ti' = sum_k w (z_t,k - m_t)(f_k - m_i')^T = P_ti L_i^-T L_i^-1 C_if = P_ti P_ii^-1 C_if

since the trail columns come in +- pairs with equal ``f`` (they cancel), and the IMU columns
move the trail by ``+-sqrt(n) P_ti L_i^-T e_j``. ``C_if = w sum_k (x_i,k - m_i)(f_k - m_i')^T``
is the IMU-block cross-covariance, so ``P_it' = A P_it`` with the statistical-linearisation
regression matrix ``A = C_if^T P_ii^-1 = D L_i^-1 / (2 sqrt(n))``, ``D[:, j] = f_{+j} - f_{-j}``.
Like the EKF's ``F``, ``A`` depends only on the IMU block, so the products ``A_k ... A_1``
are accumulated over a frame interval in ``FilterState.Phi`` and applied once per frame
(exact). The cost per sample is ``2(22 + 15) + 1 = 75`` evaluations of ``f`` instead of
``2(22 + 7 S + 15)`` (354 with S = 20), and a 22 x 22 product instead of 22 x 22 x 140.

The mean quaternion after moment matching is not unit: it is renormalised and the
covariance projected with the Jacobian of the normalisation, ``J = (I - q q^T) / |q|``
(applied to the q rows and columns of ``P_ii`` and to the q rows of ``Phi``).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dtrtrs as _trtrs

from adf_vio.gaussian.linalg import cholesky_psd
from adf_vio.geometry.quaternion import quat_conj, quat_exp, quat_log, quat_mul, quat_right
from adf_vio.vio.imu import (
    D_NOISE,
    ImuStep,
    jacobians,
    propagate,
    propagate_columns,
    propagate_mean,
)
from adf_vio.vio.state import D_IMU, Q_, FilterState

Array = npt.NDArray[np.float64]

#: Diagonal regularisation [state units^2] of P_ii for its Cholesky factor in the
#: moment-matching prediction: the 4-number quaternion block has a zero variance along q
#: (after normalisation), so a tiny floor keeps the factor defined. 1e-14 moves the sigma
#: points by ~1e-6 at sqrt(n) ~ 13, far below every modelled noise.
UKF_JITTER = 1e-14

_EYE4 = np.eye(4)

# flat indices of the noise points' nonzero entries in the (15, 75) noise columns
_NOISE_POS = np.arange(D_NOISE) * (2 * (D_IMU + D_NOISE) + 1) + 2 * D_IMU + np.arange(D_NOISE)
_NOISE_NEG = _NOISE_POS + D_NOISE

#: The IMU block's tangent (error-state) dimension: the attitude as a rotation vector (3)
#: instead of 4 quaternion numbers.
D_TANGENT = D_IMU - 1
_N_TANGENT = 2 * (D_TANGENT + D_NOISE) + 1
_TNOISE_POS = np.arange(D_NOISE) * _N_TANGENT + 2 * D_TANGENT + np.arange(D_NOISE)
_TNOISE_NEG = _TNOISE_POS + D_NOISE
_TQ = slice(6, 9)  # the rotation vector's rows in the tangent block


def normalize_quaternion(state: FilterState) -> None:
    """Renormalise the mean q and project P_ii and the deferred map with ``d(q/|q|)/dq``."""
    q = state.x[Q_]
    n = math.sqrt(float(q @ q))
    qn = q / n
    J = _EYE4 - qn[:, None] * qn  # d(q / |q|) / dq = (I - qn qn^T) / |q|
    J /= n
    state.x[Q_] = qn
    P = state.P
    P[Q_, :D_IMU] = J @ P[Q_, :D_IMU]
    P[:D_IMU, Q_] = P[:D_IMU, Q_] @ J.T
    state.Phi[Q_, :] = J @ state.Phi[Q_, :]


def ekf_predict(state: FilterState, u: ImuStep, Qd: Array) -> None:
    """EKF prediction of the IMU block, in place; the cross terms are deferred in ``Phi``.

    Args:
        state: The belief (changed in place).
        u: The IMU sample (rates, specific force, interval, gravity).
        Qd: Noise covariance ``Q dt``, shape (15, 15).
    """
    xi = state.x[:D_IMU]
    F, G = jacobians(xi, u)
    state.x[:D_IMU] = propagate_mean(xi, u)
    Pii = state.P[:D_IMU, :D_IMU]
    Pn = F @ Pii @ F.T + G @ Qd @ G.T
    state.P[:D_IMU, :D_IMU] = 0.5 * (Pn + Pn.T)
    state.Phi = F @ state.Phi
    state.phi_dirty = True
    normalize_quaternion(state)


def ukf_moments(
    m_i: Array,
    P_ii: Array,
    Qd: Array,
    u: ImuStep,
    *,
    d_trail: int,
    spread: float = 0.0,
    jitter: float = UKF_JITTER,
) -> tuple[Array, Array, Array]:
    """Moment matching of the IMU block with the trail shortcut (module docstring).

    Args:
        m_i: IMU-block mean, shape (22,).
        P_ii: IMU-block covariance, shape (22, 22).
        Qd: Noise covariance ``Q dt``, shape (15, 15), diagonal.
        u: The IMU sample.
        d_trail: Trail dimension ``d_t`` (7 S) of the full rule being reproduced.
        spread: The points' distance in standard deviations, as in
            :func:`ukf_moments_tangent` (0: the cubature rule's ``sqrt(n)``).
        jitter: Diagonal floor of ``P_ii`` for its Cholesky factor.

    Returns:
        ``(m', P_ii', A)``: shapes (22,), (22, 22), and the regression matrix (22, 22).
    """
    d, s = D_IMU, D_NOISE
    # the trail's points all give the centre: its weight takes theirs (d_trail / n at sqrt(n))
    r2 = spread * spread if spread > 0.0 else float(d + d_trail + s)
    r = math.sqrt(r2)
    w = 0.5 / r2
    w0 = 1.0 - (d + s) / r2
    Pj = P_ii.copy()
    Pj.flat[:: d + 1] += jitter
    L, info = _potrf(Pj, lower=1, clean=1)
    if info != 0:  # not PD or not finite: the careful factorisation (or its error)
        L = cholesky_psd(Pj, 'IMU-block covariance')
    # the sigma points as columns (imu.propagate_columns): m +- r L e_j, then the noise
    # points m with eps = +- r sqrt(Qd_jj) e_j, then m itself
    X = np.empty((d, 2 * (d + s) + 1))
    X[:] = m_i[:, None]
    rL = r * L
    X[:, :d] += rL
    X[:, d : 2 * d] -= rL
    E = np.zeros((s, 2 * (d + s) + 1))
    rq = r * np.sqrt(Qd.diagonal())
    E.flat[_NOISE_POS] = rq
    E.flat[_NOISE_NEG] = -rq
    # one hemisphere for the sigma-point quaternions
    flip = m_i[6:10] @ X[6:10] < 0.0
    if flip.any():
        X[6:10, flip] *= -1.0
    Y = propagate_columns(X, E, u)
    mu = w * Y[:, :-1].sum(axis=1) + w0 * Y[:, -1]
    # a negative centre weight: the covariance about the centre (the modified form)
    dY = Y - (mu if w0 >= 0.0 else Y[:, -1])[:, None]
    P = w * (dY[:, :-1] @ dY[:, :-1].T) + max(w0, 0.0) * np.outer(dY[:, -1], dY[:, -1])
    # A = D^T L^-1 / (2 r), D[j] = f_{+j} - f_{-j}:  solve L^T A^T = D / (2 r)
    Dt = Y[:, :d] - Y[:, d : 2 * d]
    At, _ = _trtrs(L, Dt.T / (2.0 * r), lower=1, trans=1)
    return mu, 0.5 * (P + P.T), At.T


def tangent_maps(q: Array) -> tuple[Array, Array]:
    """The IMU block's 22 numbers against its 21 tangent coordinates at attitude ``q``.

    The attitude error is a world-frame rotation vector ``theta``, ``q = exp(theta) * q_m``,
    so to first order ``dq = G theta`` with ``G = quat_right(q_m)[:, 1:] / 2`` (orthogonal
    columns of norm 1/2, all orthogonal to ``q_m``).

    Returns:
        ``(K, M)``: ``K`` (21, 22) takes a 22-number deviation to tangent coordinates
        (``theta = 4 G^T dq``), ``M`` (22, 21) takes tangent coordinates back (``dq = G
        theta``); ``K M = I``.
    """
    G = 0.5 * quat_right(q)[:, 1:]
    K = np.zeros((D_TANGENT, D_IMU))
    M = np.zeros((D_IMU, D_TANGENT))
    for rows, cols in ((slice(0, 6), slice(0, 6)), (slice(9, 21), slice(10, 22))):
        K[rows, cols] = np.eye(rows.stop - rows.start)
        M[cols, rows] = np.eye(rows.stop - rows.start)
    K[_TQ, Q_] = 4.0 * G.T
    M[Q_, _TQ] = G
    return K, M


def quaternion_average(q: Array, w: Array, ref: Array) -> Array:
    """The weighted average of unit quaternions ``q`` (N, 4), weights ``w`` (N,) >= 0: the
    principal eigenvector of ``sum_k w_k q_k q_k^T`` (Markley et al. 2007), which does not
    depend on each quaternion's sign; returned in the hemisphere of ``ref`` (4,)."""
    Mq = (q * w[:, None]).T @ q
    _, vec = np.linalg.eigh(Mq)
    avg: Array = vec[:, -1]
    return avg if avg @ ref >= 0.0 else -avg


def ukf_moments_tangent(
    m_i: Array,
    P_ii: Array,
    Qd: Array,
    u: ImuStep,
    *,
    d_trail: int = 0,
    spread: float = 0.0,
    jitter: float = UKF_JITTER,
) -> tuple[Array, Array, Array]:
    """Moment matching of the IMU block with the attitude's sigma points in its tangent space.

    The cubature rule runs over the 21 tangent coordinates and the noise (``n = 21 + s``,
    plus ``d_trail`` to reproduce the augmented rule's weights): each point's attitude is the
    mean rotated by its rotation vector, ``exp(theta_k) * q_m``, so every point is a unit
    quaternion and a point's distance from the mean is an angle, however large the
    covariance. The propagated mean's attitude is the quaternion average of the points
    (:func:`quaternion_average`); the covariance is taken over their rotation vectors from it
    (``log(q_k * q_mean^-1)``) and mapped back to the filter's 4-number parametrisation
    through ``G`` (:func:`tangent_maps`). The regression matrix of the trail's cross-covariance
    is formed in tangent coordinates and mapped the same way, ``A = M' A_t K``.

    Args:
        m_i: IMU-block mean, shape (22,) (its quaternion need not be unit).
        P_ii: IMU-block covariance, shape (22, 22).
        Qd: Noise covariance ``Q dt``, shape (15, 15), diagonal.
        u: The IMU sample.
        d_trail: Extra dimension counted in ``n`` whose points all give the centre (0: the
            rule over the IMU block and the noise only).
        spread: The points' distance ``r`` from the mean in standard deviations (0: the
            cubature rule's ``sqrt(n)``). Each of the ``2 (21 + s)`` points weighs
            ``1 / (2 r^2)`` and the centre the rest, ``1 - (21 + s) / r^2``: the rule stays
            exact to third order for any ``r``. Below ``sqrt(21 + s)`` the centre's weight is
            negative; the mean and covariance are then taken about the propagated centre
            point (the covariance in Julier's modified form, positive semi-definite, larger
            than the exact one by the square of the mean's shift).
        jitter: Diagonal floor of the tangent covariance for its Cholesky factor.

    Returns:
        ``(m', P_ii', A)``: shapes (22,), (22, 22), (22, 22).
    """
    d, s = D_TANGENT, D_NOISE
    r2 = spread * spread if spread > 0.0 else float(d + d_trail + s)
    r = math.sqrt(r2)
    q_m = m_i[Q_] / math.sqrt(float(m_i[Q_] @ m_i[Q_]))
    K, _ = tangent_maps(q_m)
    Pe = K @ P_ii @ K.T
    Pe = 0.5 * (Pe + Pe.T)
    Pe.flat[:: d + 1] += jitter
    L, info = _potrf(Pe, lower=1, clean=1)
    if info != 0:
        L = cholesky_psd(Pe, 'IMU-block tangent covariance')
    dev = np.zeros((d, _N_TANGENT))
    dev[:, :d] = r * L
    dev[:, d : 2 * d] = -r * L
    X = np.empty((D_IMU, _N_TANGENT))
    X[0:6] = m_i[0:6, None] + dev[0:6]
    X[10:22] = m_i[10:22, None] + dev[9:21]
    X[Q_] = quat_mul(quat_exp(dev[_TQ].T), q_m).T
    E = np.zeros((s, _N_TANGENT))
    rq = r * np.sqrt(Qd.diagonal())
    E.flat[_TNOISE_POS] = rq
    E.flat[_TNOISE_NEG] = -rq
    Y = propagate_columns(X, E, u)
    w = np.full(_N_TANGENT, 0.5 / r2)
    w[-1] = 1.0 - (d + s) / r2
    mu = Y @ w
    # the deviations about the mean (weights >= 0) or about the propagated centre
    if w[-1] >= 0.0:
        q_ref = quaternion_average(Y[Q_].T, w, Y[Q_, -1])
        ref = mu
    else:
        q_ref = Y[Q_, -1] / math.sqrt(float(Y[Q_, -1] @ Y[Q_, -1]))
        ref = Y[:, -1]
    dY = np.empty((d, _N_TANGENT))
    dY[0:6] = Y[0:6] - ref[0:6, None]
    dY[9:21] = Y[10:22] - ref[10:22, None]
    dY[_TQ] = quat_log(quat_mul(Y[Q_].T, quat_conj(q_ref))).T
    if w[-1] >= 0.0:
        q_mean = q_ref
    else:
        q_mean = quat_mul(quat_exp(dY[_TQ] @ w), q_ref)
        w = w.copy()
        w[-1] = 0.0  # the centre's deviation is zero: the modified form
    mu[Q_] = q_mean
    Pt = (dY * w) @ dY.T
    _, M = tangent_maps(q_mean)
    # A_t = D L^-1 / (2 r), D[:, j] = dY_{+j} - dY_{-j}: solve L^T A_t^T = D^T / (2 r)
    Dt = dY[:, :d] - dY[:, d : 2 * d]
    At, _ = _trtrs(L, Dt.T / (2.0 * r), lower=1, trans=1)
    Pn = M @ Pt @ M.T
    return mu, 0.5 * (Pn + Pn.T), M @ At.T @ K


def ukf_predict(
    state: FilterState, u: ImuStep, Qd: Array, rule: str = 'augmented', spread: float = 0.0
) -> None:
    """Moment-matching prediction of the IMU block, in place (cross terms deferred in Phi).

    Args: as :func:`ekf_predict`, and ``rule`` (``Options.ukf_rule``): 'augmented' the
    paper's rule over the whole state (:func:`ukf_moments` with the trail's dimension),
    'imu' the rule over the IMU block and the noise, 'tangent' that rule with the attitude
    in its tangent space (:func:`ukf_moments_tangent`); each at ``spread`` (0: ``sqrt(n)``).
    """
    xi = state.x[:D_IMU]
    Pii = state.P[:D_IMU, :D_IMU]
    if rule == 'tangent':
        mu, Pn, A = ukf_moments_tangent(xi, Pii, Qd, u, spread=spread)
    else:
        d_trail = state.n - D_IMU if rule == 'augmented' else 0
        mu, Pn, A = ukf_moments(xi, Pii, Qd, u, d_trail=d_trail, spread=spread)
    state.x[:D_IMU] = mu
    state.P[:D_IMU, :D_IMU] = Pn
    state.Phi = A @ state.Phi
    state.phi_dirty = True
    normalize_quaternion(state)


def ukf_predict_full(x: Array, P: Array, u: ImuStep, Qd: Array) -> tuple[Array, Array]:
    """Reference: the full augmented 2(d + s)-point cubature prediction of the whole state.

    Uses :func:`adf_vio.gaussian.cubature.moment_match` on ``z = (x, eps)``; costs
    ``2(d + s)`` evaluations and an (n x n) Cholesky factor. No quaternion renormalisation.

    Returns:
        ``(m', P')``, shapes (d,), (d, d).
    """
    from adf_vio.gaussian.cubature import moment_match

    d = x.shape[0]
    s = Qd.shape[0]
    m = np.concatenate([x, np.zeros(s)])
    Pa = np.zeros((d + s, d + s))
    Pa[:d, :d] = P
    Pa[d:, d:] = Qd

    def g_fn(Z: Array) -> Array:
        out = Z[:, :d].copy()
        out[:, :D_IMU] = propagate(Z[:, :D_IMU], Z[:, d:], u)
        return out

    mu, S, _ = moment_match(g_fn, m, Pa, 'augmented covariance')
    return mu, S
