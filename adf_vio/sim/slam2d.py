"""The paper's simulated 2D SLAM study: EKF vs moment-matching ("UKF") update (METHOD.md §5A).

The world: 20 static 2D feature points inside a room, and a camera that drives two loops
around them (197 poses) looking roughly at the centre. The camera is 1D: a feature at ``p_i``
seen from the pose ``(p, theta)`` gives::

    q = R(theta)^T (p_i - p)                     (camera frame; q_2 is the depth)
    u = [[f, c], [0, 1]] q,   y_i = u_1 / u_2 + r,   r ~ N(0, sigma_r^2)

with ``f = 3/2``, ``c = 0``; a feature is observed when it is in front of the camera and
inside the image, ``|y_i| <= image_half_width`` (a field of view of 2 atan(1 / f) = 67 deg).

The filter state is ``x = (p, theta, p_1, ..., p_20)`` (43 numbers). The prediction is the
linear Kalman prediction on the odometry increments, ``(p, theta)_k = (p, theta)_{k-1} +
(dp, dtheta)_k + eps_k``, which drifts. The update is either the EKF or moment matching
with the 3rd-order cubature rule, applied **sequentially, one feature at a time** (the
classic EKF-SLAM update): each observation depends on the pose and its own feature only,
so its Gaussian integrals are taken over that 5-D marginal
(:func:`adf_vio.gaussian.ukf_update_block`, 10 points) and the cross terms to the other
features follow from the Gaussian conditional; the EKF uses the Joseph form
(:func:`adf_vio.gaussian.ekf_update_block`). There is no outlier gating in either filter.

The feature prior is ``N(p_i + n_i, 4^2 I)`` with corrupting noise ``n_i ~ N(0, v I)``
(study ``init-noise``: the variance ``v``); study ``swap`` gives each observation, with
probability ``s``, the measurement of the feature nearest to it in the image (a data
association swap between nearby features). The estimate (the filtered path and the final
map) is aligned to the truth by one similarity transform (Umeyama's Procrustes: rotation,
translation, scale) fitted to the path and the map together; the scores are the RMSE of
the aligned path and of the aligned map.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from adf_vio.errors import ConfigError, NumericalError
from adf_vio.gaussian import ekf_update_block, ukf_update_block

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

#: The two filters compared, as written in ``results.csv``.
METHODS: tuple[str, ...] = ('ekf', 'ukf')
#: The perturbation levels of the two studies (METHOD.md §5A).
INIT_NOISE_LEVELS: tuple[float, ...] = (
    0.0001,
    0.0025,
    0.01,
    0.04,
    0.16,
    0.36,
    1.0,
    1.69,
    2.56,
    4.0,
)
SWAP_LEVELS: tuple[float, ...] = tuple(i / 100.0 for i in range(16))
STUDIES: dict[str, tuple[float, ...]] = {'init-noise': INIT_NOISE_LEVELS, 'swap': SWAP_LEVELS}
#: 2-D chi-square 95 % quantile, for the error ellipses.
CHI2_2D_95 = 5.991464547107979


@dataclass(frozen=True)
class Slam2dConfig:
    """Every parameter of the simulation and the filters (units: metres, radians).

    Attributes:
        steps: Number of poses on the path (two loops).
        n_features: Number of feature points.
        focal: Camera focal length ``f`` (image units per unit of lateral / depth).
        principal: Principal point ``c``.
        image_half_width: A feature is seen when ``|y| <= image_half_width``.
        min_depth: ... and when its depth is at least this.
        meas_std: Measurement noise std ``sigma_r`` (image units).
        odo_pos_std: Odometry noise std per step on each of ``dp`` (m).
        odo_theta_std: Odometry noise std per step on ``dtheta`` (rad).
        prior_feature_std: Std of the feature prior, whatever its corruption (m).
        prior_pose_std: Std of the (known) initial pose.
        swap_init_variance: Feature corruption variance used in the swap study (m^2).
        path_radius: Mean radius of the path around the centre (m).
        feature_radius: Features lie in a disc of this radius (m).
        min_separation: ... at least this far apart (m).
        world_seed: Seed of the fixed world (features); the path is deterministic.
    """

    steps: int = 197
    n_features: int = 20
    focal: float = 1.5
    principal: float = 0.0
    image_half_width: float = 1.0
    min_depth: float = 0.1
    meas_std: float = 0.01
    odo_pos_std: float = 0.06
    odo_theta_std: float = 0.02
    prior_feature_std: float = 4.0
    prior_pose_std: float = 1e-3
    swap_init_variance: float = 0.01
    path_radius: float = 21.0
    feature_radius: float = 13.5
    min_separation: float = 2.1
    world_seed: int = 2022


@dataclass(frozen=True)
class World:
    """The ground truth.

    Attributes:
        poses: Camera poses ``(x, y, theta)``, shape (steps, 3).
        features: Feature points, shape (n_features, 2).
    """

    poses: Array
    features: Array


@dataclass(frozen=True)
class Scenario:
    """One run's noisy data, shared by both filters.

    Attributes:
        odometry: Noisy increments ``(dp, dtheta)``, shape (steps - 1, 3).
        observations: Per pose, ``(feature ids (k,), measurements (k,))``.
        prior_features: Corrupted prior means of the features, shape (n_features, 2).
        swapped: Number of swapped observations.
    """

    odometry: Array
    observations: list[tuple[npt.NDArray[np.intp], Array]]
    prior_features: Array
    swapped: int


@dataclass
class FilterRun:
    """A filter's output on one scenario.

    Attributes:
        means: Filtered state means, shape (steps, 3 + 2 n_features).
        covs: Filtered covariances, shape (steps, d, d), when kept.
    """

    means: Array
    covs: list[Array] = field(default_factory=list)


def make_world(cfg: Slam2dConfig) -> World:
    """The fixed world: a two-loop path around 20 features.

    The path is ``r(phi) = R (1 + 0.17 sin(1.5 phi))`` for ``phi`` in ``[0, 4 pi]`` with
    ``R = cfg.path_radius`` (the second loop differs from the first), and the camera looks
    at the centre with a slow sway of +-0.35 rad. Features are drawn uniformly in a disc of
    radius ``cfg.feature_radius``, at least ``cfg.min_separation`` apart.

    Args:
        cfg: The configuration.

    Returns:
        The :class:`World`.
    """
    phi = np.linspace(0.0, 4.0 * math.pi, cfg.steps)
    r = cfg.path_radius * (1.0 + 0.17 * np.sin(1.5 * phi))
    xy = np.c_[r * np.cos(phi), r * np.sin(phi)]
    theta = phi + math.pi / 2 + 0.35 * np.sin(2.5 * phi)
    rng = np.random.default_rng(cfg.world_seed)
    feats: list[Array] = []
    while len(feats) < cfg.n_features:
        c = rng.uniform(-cfg.feature_radius, cfg.feature_radius, size=2)
        if np.hypot(*c) > cfg.feature_radius or any(
            np.hypot(*(c - f)) < cfg.min_separation for f in feats
        ):
            continue
        feats.append(c)
    return World(np.c_[xy, theta], np.array(feats))


def camera_frame(poses: Array, points: Array) -> Array:
    """``q = R(theta)^T (p_i - p)`` for rows of poses (N, 3) and points (N, 2) -> (N, 2)."""
    d = points - poses[:, :2]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    q: Array = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    return q


def project(X: Array, cfg: Slam2dConfig) -> Array:
    """The camera ``h``: rows ``(x, y, theta, p_x, p_y)`` (N, 5) -> image coordinate (N, 1)."""
    d0 = X[:, 3] - X[:, 0]
    d1 = X[:, 4] - X[:, 1]
    c, s = np.cos(X[:, 2]), np.sin(X[:, 2])
    y: Array = (cfg.focal * (c * d0 + s * d1) / (c * d1 - s * d0) + cfg.principal)[:, None]
    return y


def project_jacobian(x: Array, cfg: Slam2dConfig) -> Array:
    """Analytic Jacobian of :func:`project` at one row ``x`` (5,) -> (1, 5).

    With ``q = R^T d``, ``d = p_i - p``: ``dy/dq = (f / q_2, -f q_1 / q_2^2)``,
    ``dq/dp_i = R^T = -dq/dp`` and ``dq/dtheta = (q_2, -q_1)``.
    """
    x0, x1, th, f0, f1 = (float(v) for v in x)
    c, s = math.cos(th), math.sin(th)
    d0, d1 = f0 - x0, f1 - x1
    q1, q2 = c * d0 + s * d1, c * d1 - s * d0
    a, b = cfg.focal / q2, -cfg.focal * q1 / (q2 * q2)
    g0, g1 = a * c - b * s, a * s + b * c  # dy/dq R^T
    return np.array([[-g0, -g1, a * q2 - b * q1, g0, g1]])


def visible(pose: Array, features: Array, cfg: Slam2dConfig) -> npt.NDArray[np.bool_]:
    """Which features (n, 2) the camera at ``pose`` (3,) sees, shape (n,)."""
    q = camera_frame(np.repeat(pose[None, :], len(features), 0), features)
    ok = q[:, 1] >= cfg.min_depth
    y = cfg.focal * q[:, 0] / np.where(ok, q[:, 1], 1.0) + cfg.principal
    return ok & (np.abs(y) <= cfg.image_half_width)


def simulate(
    world: World,
    cfg: Slam2dConfig,
    init_variance: float,
    swap_prob: float,
    rng: np.random.Generator,
) -> Scenario:
    """Draw one run's odometry, observations (with swaps) and corrupted feature prior.

    Args:
        world: The ground truth.
        cfg: The configuration.
        init_variance: Variance of the corrupting noise on the feature prior means (m^2).
        swap_prob: Probability that an observation takes the measurement of the feature
            nearest to it in the image (needs another visible feature).
        rng: The run's random generator.

    Returns:
        The :class:`Scenario`.
    """
    true_inc = np.diff(world.poses, axis=0)
    std = np.array([cfg.odo_pos_std, cfg.odo_pos_std, cfg.odo_theta_std])
    odometry = true_inc + rng.normal(size=true_inc.shape) * std
    observations: list[tuple[npt.NDArray[np.intp], Array]] = []
    swapped = 0
    for pose in world.poses:
        ids = np.flatnonzero(visible(pose, world.features, cfg))
        n = len(ids)
        X = np.c_[np.repeat(pose[None, :], n, 0), world.features[ids]]
        y_true = project(X, cfg)[:, 0] if n else np.zeros(0)
        y = y_true.copy()
        if n >= 2 and swap_prob > 0.0:
            for j in np.flatnonzero(rng.random(n) < swap_prob):
                gap = np.abs(y_true - y_true[j])
                gap[j] = np.inf
                y[j] = y_true[int(np.argmin(gap))]
                swapped += 1
        y = y + rng.normal(size=n) * cfg.meas_std
        observations.append((ids, y))
    prior = world.features + rng.normal(size=world.features.shape) * math.sqrt(init_variance)
    return Scenario(odometry, observations, prior, swapped)


def run_filter(
    world: World, scenario: Scenario, cfg: Slam2dConfig, method: str, keep_covs: bool = False
) -> FilterRun:
    """Run one filter over a scenario (linear prediction, sequential per-feature updates).

    Args:
        world: The ground truth (only the initial pose is used, as the known start).
        scenario: The run's data.
        cfg: The configuration.
        method: ``'ekf'`` or ``'ukf'``.
        keep_covs: Keep every filtered covariance (for the frame plot).

    Returns:
        The :class:`FilterRun`.

    Raises:
        ConfigError: Unknown method.
        NumericalError: A covariance lost positive definiteness (the run diverged).
    """
    if method not in METHODS:
        msg = f'slam2d: unknown method {method!r}, expected one of {", ".join(METHODS)}'
        raise ConfigError(msg)
    nf = cfg.n_features
    d = 3 + 2 * nf
    m = np.r_[world.poses[0], scenario.prior_features.reshape(-1)]
    P = np.diag(
        np.r_[np.full(3, cfg.prior_pose_std**2), np.full(2 * nf, cfg.prior_feature_std**2)]
    )
    Q = np.diag([cfg.odo_pos_std**2, cfg.odo_pos_std**2, cfg.odo_theta_std**2])
    R = np.array([[cfg.meas_std**2]])
    means = np.zeros((len(world.poses), d))
    out = FilterRun(means)
    blocks = [np.array([0, 1, 2, 3 + 2 * i, 4 + 2 * i]) for i in range(nf)]

    def h(X: Array) -> Array:
        return project(X, cfg)

    def jac(x: Array) -> Array:
        return project_jacobian(x, cfg)

    for k, (ids, y) in enumerate(scenario.observations):
        if k > 0:  # linear Kalman prediction on the odometry increment
            m = m.copy()
            m[:3] += scenario.odometry[k - 1]
            P = P.copy()
            P[:3, :3] += Q
        for i, yi in zip(ids, y, strict=True):
            idx = blocks[i]
            if method == 'ukf':
                upd = ukf_update_block(h, m, P, np.array([yi]), R, idx)
            else:
                upd = ekf_update_block(h, jac, m, P, np.array([yi]), R, idx)
            m, P = upd.mean, upd.cov
        if not np.all(np.isfinite(m)):
            msg = f'slam2d: the {method} estimate became non-finite at step {k}'
            raise NumericalError(msg)
        means[k] = m
        if keep_covs:
            out.covs.append(P)
    return out


def similarity_align(est: Array, ref: Array) -> tuple[float, Array, Array]:
    """Least-squares similarity ``ref ~= s R est + t`` (Umeyama 1991, Procrustes with scale).

    Args:
        est: Points to align, shape (N, 2).
        ref: Reference points, shape (N, 2).

    Returns:
        ``(s, R, t)``: scale, rotation (2, 2, det +1) and translation (2,).
    """
    mu_e, mu_r = est.mean(0), ref.mean(0)
    E, F = est - mu_e, ref - mu_r
    U, sig, Vt = np.linalg.svd(F.T @ E / len(est))
    D = np.diag([1.0, float(np.sign(np.linalg.det(U @ Vt)) or 1.0)])
    Rot = U @ D @ Vt
    var_e = float((E**2).sum() / len(est))
    s = float(np.trace(np.diag(sig) @ D) / var_e) if var_e > 0 else 1.0
    return s, Rot, mu_r - s * Rot @ mu_e


def score(world: World, run: FilterRun, cfg: Slam2dConfig) -> tuple[float, float]:
    """Path and map RMSE after one similarity alignment of path and final map together.

    Returns:
        ``(rmse_path, rmse_map)`` in metres.
    """
    path = run.means[:, :2]
    fmap = run.means[-1, 3:].reshape(cfg.n_features, 2)
    s, Rot, t = similarity_align(np.r_[path, fmap], np.r_[world.poses[:, :2], world.features])
    path_a = s * path @ Rot.T + t
    map_a = s * fmap @ Rot.T + t
    rmse_path = float(np.sqrt(np.mean(np.sum((path_a - world.poses[:, :2]) ** 2, axis=1))))
    rmse_map = float(np.sqrt(np.mean(np.sum((map_a - world.features) ** 2, axis=1))))
    return rmse_path, rmse_map


def run_seed(study: str, level_index: int, run: int) -> np.random.SeedSequence:
    """The fixed seed of one run: both methods see the same data."""
    return np.random.SeedSequence([sum(map(ord, study)), level_index, run, 197])


@dataclass(frozen=True)
class RunResult:
    """One row of ``results.csv`` (RMSE are NaN when the run diverged)."""

    study: str
    method: str
    level: float
    run: int
    rmse_path: float
    rmse_map: float


def run_one(study: str, level_index: int, run: int, cfg: Slam2dConfig) -> list[RunResult]:
    """Simulate one run of a study level and score both filters on it.

    A filter whose covariance breaks down counts as diverged: its row has NaN RMSE and a
    warning is logged.
    """
    levels = STUDIES[study]
    level = levels[level_index]
    world = make_world(cfg)
    rng = np.random.default_rng(run_seed(study, level_index, run))
    if study == 'init-noise':
        scen = simulate(world, cfg, level, 0.0, rng)
    else:
        scen = simulate(world, cfg, cfg.swap_init_variance, level, rng)
    rows = []
    for method in METHODS:
        try:
            rp, rm = score(world, run_filter(world, scen, cfg, method), cfg)
        except NumericalError as exc:
            log.warning('%s level %g run %d: %s diverged (%s)', study, level, run, method, exc)
            rp = rm = math.nan
        rows.append(RunResult(study, method, level, run, rp, rm))
    return rows


def run_study(
    study: str,
    runs: int,
    cfg: Slam2dConfig,
    *,
    jobs: int = 1,
    levels: Sequence[int] | None = None,
    progress: bool = False,
) -> list[RunResult]:
    """All runs of one study, in parallel over ``jobs`` processes (joblib).

    Args:
        study: ``'init-noise'`` or ``'swap'``.
        runs: Runs per level (the paper: 20).
        cfg: The configuration.
        jobs: Worker processes (1 = in this process).
        levels: Indices into the study's levels (default: all).
        progress: Show a tqdm progress bar on stderr.

    Returns:
        Rows ordered by level, run, method.

    Raises:
        ConfigError: Unknown study or a non-positive number of runs.
    """
    if study not in STUDIES:
        msg = f'slam2d: unknown study {study!r}, expected one of {", ".join(STUDIES)}'
        raise ConfigError(msg)
    if runs < 1:
        msg = f'slam2d: --runs must be >= 1, got {runs}'
        raise ConfigError(msg)
    idx = list(range(len(STUDIES[study]))) if levels is None else list(levels)
    tasks = [(li, r) for li in idx for r in range(runs)]
    bar = tqdm(total=len(tasks), desc=f'slam2d {study}', unit='run', disable=not progress)
    out: list[list[RunResult]] = []
    if jobs == 1:
        for li, r in tasks:
            out.append(run_one(study, li, r, cfg))
            bar.update()
    else:
        from joblib import Parallel, delayed

        par = Parallel(n_jobs=jobs, return_as='generator')
        for rows in par(delayed(run_one)(study, li, r, cfg) for li, r in tasks):
            out.append(rows)
            bar.update()
    bar.close()
    return [row for rows in out for row in rows]


#: The header of ``results.csv``.
CSV_HEADER = 'study,method,level,run,rmse_path,rmse_map'


def write_results(path: Path, rows: Sequence[RunResult]) -> None:
    """Write ``results.csv``: the header :data:`CSV_HEADER`, one row per run and method."""
    lines = [CSV_HEADER]
    lines += [
        f'{r.study},{r.method},{r.level:g},{r.run},{r.rmse_path:.6f},{r.rmse_map:.6f}'
        for r in rows
    ]
    path.write_text('\n'.join(lines) + '\n')


@dataclass(frozen=True)
class LevelSummary:
    """Mean and std over the runs of one method at one level (diverged runs left out)."""

    method: str
    level: float
    runs: int
    diverged: int
    path_mean: float
    path_std: float
    map_mean: float
    map_std: float


def summarize(rows: Sequence[RunResult]) -> list[LevelSummary]:
    """Per level and method: mean and std of the path and map RMSE, ordered by level."""
    out = []
    for level in sorted({r.level for r in rows}):
        for method in METHODS:
            sel = [r for r in rows if r.level == level and r.method == method]
            if not sel:
                continue
            ok = [r for r in sel if math.isfinite(r.rmse_path)]
            rp = np.array([r.rmse_path for r in ok])
            rm = np.array([r.rmse_map for r in ok])
            nan = math.nan
            out.append(
                LevelSummary(
                    method,
                    level,
                    len(sel),
                    len(sel) - len(ok),
                    float(rp.mean()) if ok else nan,
                    float(rp.std()) if ok else nan,
                    float(rm.mean()) if ok else nan,
                    float(rm.std()) if ok else nan,
                )
            )
    return out
