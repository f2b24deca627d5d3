"""``adf-vio eval`` agrees with evo_ape to 1e-6 on real EuRoC ground truth vs a perturbed copy."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from evo.core import sync
from evo.core.metrics import PoseRelation
from evo.main_ape import ape as evo_ape
from evo.tools import file_interface
from scipy.spatial.transform import Rotation

from adf_vio.cli import main
from adf_vio.eval.load import load_trajectory
from adf_vio.eval.metrics import ate
from adf_vio.io.trajectory import write_tum
from adf_vio.io.types import Trajectory

TOL = 1e-6
STATS = ('rmse', 'mean', 'median', 'std', 'min', 'max')


def perturbed(gt: Trajectory, seed: int) -> Trajectory:
    """A 20 Hz copy of ``gt``: rigid transform, 2 cm noise, a drift, 3 ms stamp jitter."""
    rng = np.random.default_rng(seed)
    idx = np.arange(0, len(gt), 10)
    t = (gt.stamps_ns[idx] - gt.stamps_ns[0]) * 1e-9
    R = Rotation.from_euler('zyx', [40.0, 3.0, -2.0], degrees=True)
    shift = np.array([1.5, -0.7, 0.2])
    drift = np.outer(t, [0.004, -0.002, 0.001]) + np.cumsum(
        rng.normal(scale=0.002, size=(idx.size, 3)), axis=0
    )
    pos = R.apply(gt.positions[idx] + drift) + shift + rng.normal(scale=0.02, size=(idx.size, 3))
    noise = Rotation.from_rotvec(rng.normal(scale=0.01, size=(idx.size, 3)))
    q = (R * Rotation.from_quat(gt.orientations_wxyz[idx], scalar_first=True) * noise).as_quat(
        scalar_first=True
    )
    jitter = rng.integers(-3_000_000, 3_000_000, size=idx.size)
    return Trajectory(gt.stamps_ns[idx] + jitter, pos, q)


def _evo_stats(ref_path: Path, est_path: Path, euroc: bool, align: bool, scale: bool) -> dict:
    ref = (
        file_interface.read_euroc_csv_trajectory(str(ref_path))
        if euroc
        else file_interface.read_tum_trajectory_file(str(ref_path))
    )
    est = file_interface.read_tum_trajectory_file(str(est_path))
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
    result = evo_ape(ref, est, PoseRelation.translation_part, align=align, correct_scale=scale)
    return dict(result.stats)


def evo_ape_cli(gt_path: Path, est_path: Path, zip_path: Path) -> tuple[dict, int]:
    """``evo_ape euroc GT EST -a``: its statistics and its number of associated pairs."""
    evo_bin = Path(sys.executable).with_name('evo_ape')
    subprocess.run(
        [
            str(evo_bin),
            'euroc',
            str(gt_path),
            str(est_path),
            '-a',
            '--save_results',
            str(zip_path),
        ],
        check=True,
        capture_output=True,
    )
    with zipfile.ZipFile(zip_path) as zf, zf.open('error_array.npy') as f:
        return json.loads(zf.read('stats.json')), int(np.load(f).size)


@pytest.mark.parametrize(
    ('name', 'euroc', 'mode'),
    [
        ('MH_01_easy.txt', False, 'se3'),
        ('V1_02_medium.csv', True, 'se3'),
        ('V1_02_medium.csv', True, 'sim3'),
        ('V1_02_medium.csv', True, 'none'),
    ],
)
def test_ate_equals_evo_ape_on_euroc_ground_truth(
    groundtruth_dir: Path, tmp_path: Path, name: str, euroc: bool, mode: str
) -> None:
    gt_path = groundtruth_dir / name
    gt = load_trajectory(gt_path)
    est_path = tmp_path / 'est.txt'
    write_tum(est_path, perturbed(gt, seed=7))
    ours = ate(gt, load_trajectory(est_path), mode)
    theirs = _evo_stats(gt_path, est_path, euroc, align=mode != 'none', scale=mode == 'sim3')
    assert ours.stats.count > 1500  # 20 Hz over 83 s (V1_02) or 182 s (MH_01)
    assert 0.05 < ours.stats.rmse < 5.0  # the perturbation is visible, not absurd
    for key in STATS:
        assert getattr(ours.stats, key) == pytest.approx(theirs[key], abs=TOL), key


@pytest.mark.slow
def test_the_eval_command_prints_what_the_evo_ape_command_computes(
    groundtruth_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt_path = groundtruth_dir / 'V1_02_medium.csv'
    est_path = tmp_path / 'est.txt'
    write_tum(est_path, perturbed(load_trajectory(gt_path), seed=11))
    out_json = tmp_path / 'ours.json'
    assert (
        main(['eval', '--gt', str(gt_path), '--est', str(est_path), '--json', str(out_json)]) == 0
    )
    printed = capsys.readouterr().out
    ours = json.loads(out_json.read_text())['ate_m']
    assert f'rmse     {ours["rmse"]:.6f}' in printed
    theirs, _ = evo_ape_cli(gt_path, est_path, tmp_path / 'evo.zip')
    for key in STATS:
        assert ours[key] == pytest.approx(theirs[key], abs=TOL), key


def with_repeated_stamps(traj: Trajectory, n: int, seed: int) -> Trajectory:
    """``traj`` with ``n`` poses written twice, the second copy 1 cm away (a re-published
    update, as some VIO outputs do)."""
    idx = np.sort(np.random.default_rng(seed).choice(len(traj), n, replace=False))
    rows = np.sort(np.concatenate([np.arange(len(traj)), idx]))
    positions = traj.positions[rows].copy()
    positions[np.flatnonzero(np.diff(rows) == 0) + 1] += 0.01
    return Trajectory(traj.stamps_ns[rows], positions, traj.orientations_wxyz[rows])


@pytest.mark.slow
def test_an_estimate_with_repeated_stamps_is_scored_as_evo_ape_scores_it(
    groundtruth_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt_path = groundtruth_dir / 'V1_02_medium.csv'
    est_path = tmp_path / 'est.txt'
    est = with_repeated_stamps(perturbed(load_trajectory(gt_path), seed=5), n=9, seed=3)
    write_tum(est_path, est)
    assert int(np.sum(np.diff(est.stamps_ns) == 0)) == 9
    theirs, evo_pairs = evo_ape_cli(gt_path, est_path, tmp_path / 'evo.zip')
    ours_json, dropped_json = tmp_path / 'ours.json', tmp_path / 'dropped.json'
    base = ['eval', '--gt', str(gt_path), '--est', str(est_path), '--json']
    assert main([*base, str(ours_json)]) == 0
    printed = capsys.readouterr().out
    assert main([*base, str(dropped_json), '--drop-repeated']) == 0
    ours = json.loads(ours_json.read_text())
    dropped = json.loads(dropped_json.read_text())
    # evo keeps both rows of a repeated stamp: so does adf-vio eval, and it says so.
    assert evo_pairs == ours['ate_m']['count'] == len(est)
    assert ours['repeated_stamps'] == {'gt': 0, 'est': 9}
    assert f'pairs      {evo_pairs} of {len(est)}' in printed
    assert 'repeated   9 est poses repeat the previous stamp (kept, as evo_ape does)' in printed
    for key in STATS:
        assert ours['ate_m'][key] == pytest.approx(theirs[key], abs=TOL), key
    # --drop-repeated: the old behaviour, 9 pairs fewer and a different RMSE.
    assert dropped['ate_m']['count'] == evo_pairs - 9
    assert abs(dropped['ate_m']['rmse'] - theirs['rmse']) > TOL
