"""The 2D SLAM world, camera, swaps, alignment and scoring (METHOD.md §5A)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adf_vio.errors import ConfigError
from adf_vio.gaussian import check_jacobian
from adf_vio.sim.slam2d import (
    FilterRun,
    RunResult,
    Slam2dConfig,
    make_world,
    project,
    project_jacobian,
    run_filter,
    run_study,
    score,
    similarity_align,
    simulate,
    summarize,
    visible,
    write_results,
)

CFG = Slam2dConfig()


def test_the_world_has_197_poses_on_two_loops_and_20_separated_features() -> None:
    world = make_world(CFG)
    assert world.poses.shape == (197, 3)
    assert world.features.shape == (20, 2)
    bearing = np.unwrap(np.arctan2(world.poses[:, 1], world.poses[:, 0]))
    assert bearing[-1] - bearing[0] == pytest.approx(4 * math.pi)
    gaps = np.linalg.norm(world.features[:, None] - world.features[None], axis=2)
    assert gaps[~np.eye(20, dtype=bool)].min() >= CFG.min_separation
    assert np.linalg.norm(world.poses[:, :2], axis=1).min() > CFG.feature_radius


def test_the_camera_is_the_papers_1d_projection_with_f_three_halves() -> None:
    pose = np.array([1.0, -2.0, 0.3])
    point = np.array([-1.5, 6.0])
    c, s = math.cos(0.3), math.sin(0.3)
    Rt = np.array([[c, s], [-s, c]])
    u = np.array([[1.5, 0.0], [0.0, 1.0]]) @ np.c_[Rt, -Rt @ pose[:2]] @ np.r_[point, 1.0]
    y = project(np.r_[pose, point][None, :], CFG)
    assert y.shape == (1, 1)
    assert y[0, 0] == pytest.approx(u[0] / u[1])


def test_the_analytic_camera_jacobian_matches_the_numerical_one() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.r_[rng.normal(size=2), rng.uniform(-3, 3), rng.normal(size=2) * 5]
        x[3:5] = x[:2] + 6.0 * np.array([-math.sin(x[2]), math.cos(x[2])]) + rng.normal(size=2)
        J = project_jacobian(x, CFG)
        assert check_jacobian(lambda X: project(X, CFG), J, x, name='camera') < 1e-6


def test_only_features_in_front_and_inside_the_field_of_view_are_seen() -> None:
    pose = np.array([0.0, 0.0, 0.0])  # optical axis +y
    feats = np.array([[0.0, 5.0], [0.0, -5.0], [3.0, 4.0], [4.0, 4.0]])
    # |y| = 1.5 |x| / depth: 0, behind, 1.125 (out), 1.5 (out); the limit is 1.
    np.testing.assert_array_equal(visible(pose, feats, CFG), [True, False, False, False])
    world = make_world(CFG)
    counts = [int(visible(p, world.features, CFG).sum()) for p in world.poses]
    assert min(counts) >= 5
    assert max(counts) < 20 or min(counts) < 20


def test_swaps_corrupt_about_the_requested_proportion_of_observations() -> None:
    world = make_world(CFG)
    clean = simulate(world, CFG, 0.0, 0.0, np.random.default_rng(0))
    assert clean.swapped == 0
    swapped = simulate(world, CFG, 0.0, 0.15, np.random.default_rng(0))
    n_obs = sum(len(ids) for ids, _ in swapped.observations)
    assert 0.12 * n_obs < swapped.swapped < 0.18 * n_obs


def test_the_similarity_alignment_recovers_a_known_rotation_translation_and_scale() -> None:
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(30, 2))
    a = 0.7
    Rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    est = (ref - np.array([1.0, 2.0])) @ Rot / 1.8  # ref = 1.8 R est + t
    s, R_hat, t = similarity_align(est, ref)
    assert s == pytest.approx(1.8)
    np.testing.assert_allclose(R_hat, Rot, atol=1e-12)
    np.testing.assert_allclose(s * est @ R_hat.T + t, ref, atol=1e-12)
    mirrored = est * np.array([1.0, -1.0])
    _, R_m, _ = similarity_align(mirrored, ref)
    assert np.linalg.det(R_m) == pytest.approx(1.0)


def test_a_perfect_estimate_scores_zero_and_a_scaled_one_too() -> None:
    world = make_world(CFG)
    means = np.c_[world.poses, np.tile(world.features.reshape(-1), (197, 1))]
    assert score(world, FilterRun(means), CFG) == pytest.approx((0.0, 0.0), abs=1e-9)
    scaled = means.copy()
    scaled[:, :2] *= 2.0
    scaled[:, 3:] *= 2.0
    assert score(world, FilterRun(scaled), CFG) == pytest.approx((0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize('method', ['ekf', 'ukf'])
def test_both_filters_beat_dead_reckoning_and_the_prior_map(method: str) -> None:
    world = make_world(CFG)
    scen = simulate(world, CFG, 0.04, 0.0, np.random.default_rng(5))
    rmse_path, rmse_map = score(world, run_filter(world, scen, CFG, method), CFG)
    dead = np.r_[world.poses[:1], world.poses[0] + np.cumsum(scen.odometry, axis=0)]
    dead_run = FilterRun(np.c_[dead, np.tile(scen.prior_features.reshape(-1), (197, 1))])
    dead_path, prior_map = score(world, dead_run, CFG)
    assert rmse_path < 0.7 * dead_path
    assert rmse_map < 0.5 * prior_map


def test_unknown_methods_studies_and_run_counts_are_rejected() -> None:
    world = make_world(CFG)
    scen = simulate(world, CFG, 0.0, 0.0, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="unknown method 'pf', expected one of ekf, ukf"):
        run_filter(world, scen, CFG, 'pf')
    with pytest.raises(ConfigError, match="unknown study 'x', expected one of init-noise, swap"):
        run_study('x', 1, CFG)
    with pytest.raises(ConfigError, match='--runs must be >= 1'):
        run_study('swap', 0, CFG)


def test_the_summary_leaves_diverged_runs_out_and_counts_them(tmp_path) -> None:  # type: ignore[no-untyped-def]
    rows = [
        RunResult('swap', 'ekf', 0.1, 0, 1.0, 2.0),
        RunResult('swap', 'ekf', 0.1, 1, math.nan, math.nan),
        RunResult('swap', 'ekf', 0.1, 2, 3.0, 4.0),
        RunResult('swap', 'ukf', 0.1, 0, 0.5, 0.25),
    ]
    ekf, ukf = summarize(rows)
    assert (ekf.runs, ekf.diverged, ekf.path_mean, ekf.path_std) == (3, 1, 2.0, 1.0)
    assert (ukf.runs, ukf.diverged, ukf.map_mean) == (1, 0, 0.25)
    write_results(tmp_path / 'r.csv', rows)
    lines = (tmp_path / 'r.csv').read_text().splitlines()
    assert lines[0] == 'study,method,level,run,rmse_path,rmse_map'
    assert lines[2] == 'swap,ekf,0.1,1,nan,nan'


def test_a_run_whose_covariance_breaks_down_is_recorded_as_diverged(
    caplog: pytest.LogCaptureFixture,
) -> None:
    from adf_vio.sim.slam2d import run_one

    rows = run_one('init-noise', 0, 0, Slam2dConfig(prior_feature_std=math.nan))
    assert [r.method for r in rows] == ['ekf', 'ukf']
    assert all(math.isnan(r.rmse_path) and math.isnan(r.rmse_map) for r in rows)
    assert 'init-noise level 0.0001 run 0: ukf diverged' in caplog.text
    assert 'Cholesky failed' in caplog.text
