"""IMU mechanization and the EKF / moment-matching predictions, with the trail shortcut."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
from vio_minisim import trajectory

from adf_vio.gaussian.jacobian import check_jacobian
from adf_vio.geometry.quaternion import quat_exp, quat_normalize, rotation_angle
from adf_vio.vio import imu, predict
from adf_vio.vio.state import BA_, CA_, D_IMU, FilterState

RNG = np.random.default_rng(7)
G = 9.81


def random_imu_block() -> np.ndarray:
    x = np.zeros(D_IMU)
    x[0:6] = RNG.standard_normal(6)
    x[6:10] = quat_normalize(RNG.standard_normal(4))
    x[10:13] = 1.0 + 0.01 * RNG.standard_normal(3)
    x[13:22] = 0.05 * RNG.standard_normal(9)
    return x


def random_state(n_slots: int) -> FilterState:
    st = FilterState(n_slots, n_slots)
    st.x[:D_IMU] = random_imu_block()
    for j in range(n_slots):
        idx = st.slot_index(j)
        st.x[idx[:3]] = RNG.standard_normal(3)
        st.x[idx[3:]] = quat_normalize(RNG.standard_normal(4))
    A = RNG.standard_normal((st.n, st.n)) * 0.005
    st.P = A @ A.T + 1e-4 * np.eye(st.n)
    return st


def test_mechanization_jacobians_match_central_differences() -> None:
    x = random_imu_block()
    gyro, accel, dt = np.array([0.3, -0.2, 0.5]), np.array([0.5, 0.2, 9.7]), 0.005
    u = imu.ImuStep(gyro, accel, dt, G, 0.99)
    F, Gm = imu.jacobians(x, u)
    z = np.zeros(imu.D_NOISE)
    check_jacobian(
        lambda X: imu.propagate(X, np.zeros((X.shape[0], imu.D_NOISE)), u), F, x, name='F'
    )
    check_jacobian(
        lambda E: imu.propagate(np.repeat(x[None], E.shape[0], 0), E, u),
        Gm,
        z,
        name='G',
    )


def test_scalar_mean_propagation_equals_the_batched_mechanization() -> None:
    x = random_imu_block()
    for theta in (np.array([0.3, -0.2, 0.5]), np.array([1e-7, 0.0, -1e-7])):
        u = imu.ImuStep(theta, np.array([0.5, 0.2, 9.7]), 0.005, G, 0.99)
        ref = imu.propagate(x[None, :], np.zeros((1, imu.D_NOISE)), u)[0]
        assert np.allclose(imu.propagate_mean(x, u), ref, atol=1e-15, rtol=1e-13)


def test_batched_mechanization_equals_the_scalar_one_row_by_row() -> None:
    # a batch that mixes rows with a small rotation increment (the series branch) and not,
    # with noise: each row equals the scalar code with the noise folded into its inputs
    # (e_v into the specific force, e_th into the rate) and added to the biases and c_a
    X = np.stack([random_imu_block() for _ in range(6)])
    u = imu.ImuStep(np.array([0.3, -0.2, 0.5]), np.array([0.5, 0.2, 9.7]), 0.005, G, 0.99)
    E = 1e-3 * RNG.standard_normal((6, imu.D_NOISE))
    small = [1, 4]
    X[small, 16:19] = u.gyro + np.array([1e-7, 0.0, -1e-7]) / u.dt  # |theta| ~ 1e-7
    E[small, 3:6] = 0.0
    out = imu.propagate(X, E, u)
    for x, e, y in zip(X, E, out, strict=True):
        accel = u.accel + e[0:3] / (x[10:13] * u.dt)
        gyro = u.gyro + e[3:6] / u.dt
        ref = imu.propagate_mean(x, u._replace(gyro=gyro, accel=accel))
        ref[13:22] += e[6:15]
        assert np.allclose(y, ref, atol=1e-14, rtol=1e-12)
    assert imu.propagate(X[:0], E[:0], u).shape == (0, D_IMU)


@pytest.mark.parametrize('kind', ['ekf', 'ukf'])
def test_dead_reckoning_on_noiseless_imu_reproduces_the_trajectory(kind: str) -> None:
    seq = trajectory(10.0)
    st = FilterState(4, 4)
    st.x[0:3], st.x[3:6], st.x[6:10] = seq.p[0], seq.v[0], seq.q[0]
    st.P[:D_IMU, :D_IMU] = 1e-12 * np.eye(D_IMU)
    Qd = 1e-14 * np.eye(imu.D_NOISE)
    step = predict.ekf_predict if kind == 'ekf' else predict.ukf_predict
    for k in range(len(seq.stamps_ns) - 1):
        step(st, imu.ImuStep(seq.gyro[k], seq.accel[k], seq.dt, G), Qd)
    k = len(seq.stamps_ns) - 1
    assert np.linalg.norm(st.x[0:3] - seq.p[k]) < 1e-6
    assert np.linalg.norm(st.x[3:6] - seq.v[k]) < 1e-6
    assert float(rotation_angle(st.x[6:10], seq.q[k])) < 1e-6
    assert np.all(np.linalg.eigvalsh(st.P[:D_IMU, :D_IMU]) > -1e-12)


def test_moment_matching_shortcut_equals_the_full_augmented_rule() -> None:
    st = random_state(3)
    gyro, accel, dt = np.array([0.8, -0.4, 1.2]), np.array([1.5, -0.7, 9.0]), 0.005
    Qd = imu.noise_covariance(2e-2, 1e-2, 3e-2, 2e-3, dt, markov_std=0.05, markov_time=5.0)
    u = imu.ImuStep(gyro, accel, dt, G, float(np.exp(-dt / 5.0)))
    m_full, P_full = predict.ukf_predict_full(st.x, st.P, u, Qd)
    mu, P_ii, A = predict.ukf_moments(
        st.x[:D_IMU], st.P[:D_IMU, :D_IMU], Qd, u, d_trail=st.n - D_IMU, jitter=0.0
    )
    assert np.allclose(mu, m_full[:D_IMU], atol=1e-12, rtol=0)
    assert np.allclose(P_ii, P_full[:D_IMU, :D_IMU], atol=1e-12, rtol=0)
    cross = A @ st.P[:D_IMU, D_IMU:]
    assert np.allclose(cross, P_full[:D_IMU, D_IMU:], atol=1e-12, rtol=0)
    assert np.allclose(P_full[D_IMU:, D_IMU:], st.P[D_IMU:, D_IMU:], atol=1e-12)
    assert np.allclose(m_full[D_IMU:], st.x[D_IMU:], atol=1e-12)


@pytest.mark.parametrize('kind', ['ekf', 'ukf'])
def test_the_slow_accelerometer_error_keeps_its_std_and_forgets_its_value(kind: str) -> None:
    # c_a is a first-order Gauss-Markov process: from N(m, s^2) its mean decays as
    # exp(-t / tau) and its variance stays s^2, unlike the random-walk bias, whose grows
    s, tau, dt = 0.05, 5.0, 0.005
    st = FilterState(3, 3)
    P = np.zeros((D_IMU, D_IMU))
    P[CA_, CA_] = s**2 * np.eye(3)
    P[BA_, BA_] = 0.1**2 * np.eye(3)
    st.P[:D_IMU, :D_IMU] = P + 1e-12 * np.eye(D_IMU)
    st.x[CA_] = [0.1, -0.05, 0.02]
    Qd = imu.noise_covariance(0.0, 0.0, 3e-3, 0.0, dt, markov_std=s, markov_time=tau)
    u = imu.ImuStep(np.zeros(3), np.array([0.0, 0.0, G]), dt, G, float(np.exp(-dt / tau)))
    step = predict.ekf_predict if kind == 'ekf' else predict.ukf_predict
    for _ in range(2000):  # 10 s = 2 tau
        step(st, u, Qd)
    assert np.allclose(st.x[CA_], np.array([0.1, -0.05, 0.02]) * np.exp(-2.0), rtol=1e-6)
    assert np.allclose(np.diag(st.P)[CA_], s**2, rtol=2e-3)  # Q dt is first order in dt / tau
    assert np.allclose(np.diag(st.P)[BA_], 0.1**2 + 3e-3**2 * 10.0, rtol=1e-3)
    # it enters the specific force like the bias: the velocity follows -(b_a + c_a)
    moved = imu.propagate_mean(st.x[:D_IMU], u)[3:6] - st.x[3:6]
    assert np.allclose(moved, -(st.x[BA_] + st.x[CA_]) * dt, atol=1e-12)


def test_deferred_cross_covariance_over_a_frame_equals_per_sample_updates() -> None:
    gyro, accel, dt = np.array([0.8, -0.4, 1.2]), np.array([1.5, -0.7, 9.0]), 0.005
    Qd = imu.noise_covariance(2e-3, 2e-4, 3e-3, 2e-5, dt)
    for step in (predict.ekf_predict, predict.ukf_predict):
        st = random_state(4)
        ref = FilterState(4, 4)
        ref.x, ref.P = st.x.copy(), st.P.copy()
        for _ in range(10):
            step(st, imu.ImuStep(gyro, accel, dt, G), Qd)
            step(ref, imu.ImuStep(gyro, accel, dt, G), Qd)
            ref.flush()
        st.flush()
        assert np.allclose(st.P, ref.P, atol=1e-12)
        assert np.allclose(st.x, ref.x, atol=1e-14)


def test_moment_matching_captures_the_rotation_uncertainty_the_ekf_linearises() -> None:
    # velocity after a step with a very uncertain attitude: E[R(q) a] shrinks toward zero,
    # the EKF keeps R(m) a; the cubature rule matches a Monte Carlo reference better.
    x = random_imu_block()
    x[6:10] = quat_exp(np.array([0.0, 0.0, 0.0]))
    P = np.zeros((D_IMU, D_IMU))
    P[6:10, 6:10] = np.diag([0.0, 0.01, 0.01, 0.0])
    P += 1e-12 * np.eye(D_IMU)
    accel, gyro, dt = np.array([0.0, 0.0, 9.81]), np.zeros(3), 0.1
    Qd = np.diag(np.full(imu.D_NOISE, 1e-12))
    u = imu.ImuStep(gyro, accel, dt, G)
    mu, _, _ = predict.ukf_moments(x, P, Qd, u, d_trail=0)
    samples = RNG.multivariate_normal(x, P, size=100000)
    mc = imu.propagate(samples, np.zeros((100000, imu.D_NOISE)), u).mean(0)
    ekf = imu.propagate_mean(x, u)
    assert abs(mu[5] - mc[5]) < 0.3 * abs(ekf[5] - mc[5])


def test_pose_covariance_without_a_flush_is_the_same_and_leaves_the_deferred_map() -> None:
    st = random_state(3)
    u = imu.ImuStep(np.array([0.3, -0.2, 0.5]), np.array([0.5, 0.2, 9.7]), 0.005, G)
    for _ in range(3):
        predict.ukf_predict(st, u, 1e-6 * np.eye(imu.D_NOISE))
    assert st.phi_dirty
    Phi, P = st.Phi.copy(), st.P.copy()
    C = st.pose_covariance(flush=False)
    assert st.phi_dirty  # the filter's arithmetic is untouched by an IMU-rate output
    np.testing.assert_array_equal(st.Phi, Phi)
    np.testing.assert_array_equal(st.P, P)
    np.testing.assert_array_equal(C, st.pose_covariance())
    assert not st.phi_dirty


def _linear_case() -> tuple[FilterState, imu.ImuStep, np.ndarray]:
    """A state whose uncertain parts enter the mechanization linearly: position, velocity,
    accelerometer bias and slow error (attitude, scale and gyro bias known), and noise on the
    velocity and the biases only."""
    st = FilterState(4, 4)
    st.x[:D_IMU] = random_imu_block()
    P = np.zeros((st.n, st.n))
    lin = np.r_[0:6, 13:16, 19:22]
    B = RNG.standard_normal((lin.size, lin.size)) * 0.05
    P[np.ix_(lin, lin)] = B @ B.T + 1e-3 * np.eye(lin.size)
    st.P = P
    Qd = np.diag(np.r_[1e-4, 2e-4, 3e-4, np.zeros(3), 1e-6 * np.ones(6), 1e-5 * np.ones(3)])
    u = imu.ImuStep(np.array([0.3, -0.2, 0.5]), np.array([0.4, 0.1, G]), 0.005, G, 0.999)
    return st, u, Qd


@pytest.mark.parametrize(
    ('rule', 'spread'),
    [
        ('augmented', 0.0),
        ('augmented', np.sqrt(3.0)),
        ('imu', 0.0),
        ('imu', np.sqrt(3.0)),
        ('tangent', 0.0),
        ('tangent', np.sqrt(3.0)),
        ('tangent', 8.0),
    ],
)
def test_every_moment_matching_rule_equals_the_kalman_prediction_on_a_linear_model(
    rule: str, spread: float
) -> None:
    # at sqrt(3) every rule weighs its centre negatively; the tangent rule at 8 positively
    st, u, Qd = _linear_case()
    kf = copy.deepcopy(st)
    predict.ekf_predict(kf, u, Qd)  # exact here: the model is linear in the uncertain parts
    predict.ukf_predict(st, u, Qd, rule, spread)
    assert np.allclose(st.x, kf.x, atol=1e-10, rtol=0)
    assert np.allclose(st.P[:D_IMU, :D_IMU], kf.P[:D_IMU, :D_IMU], atol=1e-10, rtol=0)
    assert np.allclose(st.Phi, kf.Phi, atol=1e-7, rtol=0)


def _large_attitude_case(std_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
    """An IMU block with a large attitude std and an uncertain gyro bias, turning fast."""
    x = np.zeros(D_IMU)
    x[6:10] = quat_normalize(np.array([0.9, 0.1, -0.3, 0.2]))
    x[10:13] = 1.0
    Pe = np.zeros((21, 21))
    s = np.deg2rad(std_deg)
    Pe[0:3, 0:3] = 0.01 * np.eye(3)
    Pe[3:6, 3:6] = 0.25 * np.eye(3)
    Pe[6:9, 6:9] = np.diag([s**2, s**2, (0.5 * s) ** 2])
    Pe[15:18, 15:18] = 0.3**2 * np.eye(3)
    _, M = predict.tangent_maps(x[6:10])
    Qd = np.diag(np.r_[1e-4 * np.ones(3), 1e-5 * np.ones(3), 1e-8 * np.ones(9)])
    u = imu.ImuStep(np.array([2.0, -1.0, 1.5]), np.array([0.3, 0.2, 9.9]), 0.05, G, 1.0)
    return x, Pe, M @ Pe @ M.T, (Qd, u)


def _monte_carlo_mean(x: np.ndarray, Pe: np.ndarray, Qd: np.ndarray, u: Any) -> np.ndarray:
    """The propagated mean of 1e5 samples of the tangent-space Gaussian the state means
    (attitude ``exp(theta) * q``): positions, velocities and the average attitude."""
    return _monte_carlo_moments(x, Pe, Qd, u)[0]


def _monte_carlo_moments(
    x: np.ndarray, Pe: np.ndarray, Qd: np.ndarray, u: Any
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`_monte_carlo_mean`, and the covariance of position, velocity and the
    attitude's rotation vector from the average attitude, shape (9, 9)."""
    from adf_vio.geometry.quaternion import quat_conj, quat_log, quat_mul

    rng = np.random.default_rng(1)
    n = 100_000
    e = rng.standard_normal((n, 21)) @ np.linalg.cholesky(Pe + 1e-18 * np.eye(21)).T
    X = np.zeros((D_IMU, n))
    X[0:6] = x[0:6, None] + e[:, 0:6].T
    X[10:22] = x[10:22, None] + e[:, 9:21].T
    X[6:10] = quat_mul(quat_exp(e[:, 6:9]), x[6:10]).T
    E = rng.standard_normal((15, n)) * np.sqrt(Qd.diagonal())[:, None]
    Y = imu.propagate_columns(X, E, u)
    mean = Y.mean(axis=1)
    mean[6:10] = predict.quaternion_average(Y[6:10].T, np.full(n, 1.0 / n), Y[6:10, 0])
    theta = quat_log(quat_mul(Y[6:10].T, quat_conj(mean[6:10])))
    return mean, np.cov(np.c_[Y[0:6].T, theta].T)


def test_the_default_tangent_rule_matches_the_monte_carlo_covariance_better_than_additive() -> (
    None
):
    # 20 deg attitude std: the covariance of position, velocity and attitude (in tangent
    # coordinates) after one step, against 1e5 samples. Measured: the default (tangent,
    # sqrt(3)) 0.9 % off, the additive rules 10 % (imu) and 17 % (augmented), the tangent rule
    # at its cubature spread of 6 std 12 %.
    x, Pe, P, (Qd, u) = _large_attitude_case(20.0)
    _, ref = _monte_carlo_moments(x, Pe, Qd, u)

    def tangent_cov(mu: np.ndarray, Pn: np.ndarray) -> np.ndarray:
        K, _ = predict.tangent_maps(quat_normalize(mu[6:10]))
        return (K @ Pn @ K.T)[:9, :9]

    errs = {}
    for name, (rule, spread) in {
        'default': ('tangent', np.sqrt(3.0)),
        'imu': ('imu', 0.0),
        'augmented': ('augmented', 0.0),
    }.items():
        if rule == 'tangent':
            mu, Pn, _ = predict.ukf_moments_tangent(x, P, Qd, u, spread=spread)
        else:
            mu, Pn, _ = predict.ukf_moments(x, P, Qd, u, d_trail=140 if rule == 'augmented' else 0)
        errs[name] = float(np.linalg.norm(tangent_cov(mu, Pn) - ref) / np.linalg.norm(ref))
    assert errs['default'] < 0.03, errs
    assert errs['default'] < 0.3 * min(errs['imu'], errs['augmented']), errs


def test_the_tangent_rule_keeps_the_mean_under_a_large_attitude_error_better_than_additive() -> (
    None
):
    # 20 deg attitude std (the study's hard start): the additive rules' sigma points are
    # offsets on four quaternion numbers, renormalised afterwards, so a point's rotation is
    # not the one its offset stands for; the tangent rule's points are rotations.
    x, Pe, P, (Qd, u) = _large_attitude_case(20.0)
    ref = _monte_carlo_mean(x, Pe, Qd, u)
    errs = {}
    for rule in ('augmented', 'imu', 'tangent'):
        if rule == 'tangent':
            mu, _, _ = predict.ukf_moments_tangent(x, P, Qd, u)
        else:
            mu, _, _ = predict.ukf_moments(x, P, Qd, u, d_trail=140 if rule == 'augmented' else 0)
        errs[rule] = float(np.linalg.norm(mu[0:6] - ref[0:6]))
        assert rotation_angle(quat_normalize(mu[6:10]), ref[6:10]) < np.deg2rad(0.2)
    # MC standard error of the velocity mean ~ 2e-3 m/s here
    assert errs['tangent'] < 0.7 * errs['imu'] < 0.7 * errs['augmented'], errs


def test_a_small_spread_matches_the_monte_carlo_covariance_under_a_large_attitude_error() -> None:
    # 20 deg attitude std: the cubature's points at 6 std are 120 deg rotations, where the
    # velocity's response to a rotation has fallen to 40 % of its slope at the mean; at
    # sqrt(3) std (35 deg) the regression of the velocity on the attitude and the velocity's
    # covariance match a Monte Carlo reference (1e5 samples) far better.
    from adf_vio.geometry.quaternion import quat_mul

    x, Pe, P, (Qd, u) = _large_attitude_case(20.0)
    u = imu.ImuStep(u.gyro, u.accel, 0.5, G, 1.0)  # one long step: the attitude's effect grows
    rng = np.random.default_rng(2)
    e = rng.standard_normal((100_000, 21)) @ np.linalg.cholesky(Pe + 1e-18 * np.eye(21)).T
    X = np.zeros((D_IMU, e.shape[0]))
    X[0:6] = x[0:6, None] + e[:, 0:6].T
    X[10:22] = x[10:22, None] + e[:, 9:21].T
    X[6:10] = quat_mul(quat_exp(e[:, 6:9]), x[6:10]).T
    v = imu.propagate_columns(X, np.zeros((15, e.shape[0])), u)[3:6].T
    th = e[:, 6:9]
    slope_ref = np.linalg.solve(np.cov(th.T), np.cov(np.c_[th, v].T)[:3, 3:]).T
    cov_ref = np.cov(v.T)
    _, M = predict.tangent_maps(x[6:10])
    err = {}
    for spread in (0.0, np.sqrt(3.0)):
        _, Pn, A = predict.ukf_moments_tangent(x, P, 0.0 * Qd, u, spread=spread)
        slope = (A @ M)[3:6, 6:9]
        err[spread] = (
            np.linalg.norm(slope - slope_ref) / np.linalg.norm(slope_ref),
            np.linalg.norm(Pn[3:6, 3:6] - cov_ref) / np.linalg.norm(cov_ref),
        )
    small, wide = err[np.sqrt(3.0)], err[0.0]
    assert small[0] < 0.3 * wide[0], err
    assert small[1] < 0.3 * wide[1], err


def _dead_reckon_turning_body(rate: float, duration: float = 2.0) -> float:
    """Velocity error after dead reckoning a body that turns at a constant rate about a
    tilted axis at a constant velocity (the specific force is gravity, turning in the body),
    with the mean of consecutive point samples over each interval (imu_integration midpoint)."""
    w = np.array([0.6, -0.4, 1.0])
    dt = 1.0 / rate
    n = round(duration * rate)
    q0 = quat_normalize(np.array([0.9, 0.1, -0.2, 0.3]))
    qs = [quat_normalize(predict.quat_mul(q0, quat_exp(w * (k * dt)))) for k in range(n + 1)]
    from adf_vio.geometry.quaternion import rotate

    accel = [rotate(predict.quat_conj(q), np.array([0.0, 0.0, G])) for q in qs]
    st = FilterState(2, 2)
    st.x[3:6] = [0.5, -0.2, 0.1]
    st.x[6:10] = q0
    st.P[:D_IMU, :D_IMU] = 1e-12 * np.eye(D_IMU)
    Qd = 1e-14 * np.eye(imu.D_NOISE)
    for k in range(n):
        predict.ekf_predict(st, imu.ImuStep(w, 0.5 * (accel[k] + accel[k + 1]), dt, G), Qd)
    return float(np.linalg.norm(st.x[3:6] - np.array([0.5, -0.2, 0.1])))


def test_the_mechanization_is_second_order_in_the_sample_interval() -> None:
    # the specific force is rotated by the interval's middle attitude: halving the interval
    # quarters the error (the start attitude gave a first-order error: 0.19 m/s at 25 Hz here)
    e25, e50 = _dead_reckon_turning_body(25.0), _dead_reckon_turning_body(50.0)
    assert e25 < 0.01
    assert e25 / e50 > 3.5
