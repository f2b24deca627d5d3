"""``adf-vio eval`` on bags (ROS 1 and ROS 2 Odometry topics) and its one-line errors."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adf_vio.cli import main
from adf_vio.errors import DataError
from adf_vio.eval.load import load_trajectory, read_bag_trajectory
from adf_vio.io.bag import BagWriter
from adf_vio.io.trajectory import write_tum
from adf_vio.io.types import Trajectory


def _circle(n: int = 300, shift: float = 0.0, seed: int = 0) -> Trajectory:
    t = np.arange(n) * 0.05
    rng = np.random.default_rng(seed)
    pos = np.stack([np.cos(0.3 * t), np.sin(0.3 * t), 0.1 * np.sin(t)], 1)
    pos = pos + shift + rng.normal(scale=0.01 if seed else 0.0, size=pos.shape)
    q = Rotation.from_euler('z', 0.3 * t[:, None]).as_quat(scalar_first=True)
    return Trajectory((1_000_000_000 + t * 1e9).astype(np.int64), pos, q)


def _bag(path: Path, traj: Trajectory, topic: str, ros1: bool = False) -> Path:
    with BagWriter(path, ros1=ros1, groundtruth_topic=topic) as writer:
        writer.write_groundtruth(traj)
    return path


def _json(tmp_path: Path, argv: list[str]) -> dict:
    out = tmp_path / 'out.json'
    assert main(['eval', *argv, '--json', str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize('ros1', [False, True])
def test_eval_reads_odometry_topics_of_bags_like_tum_files(tmp_path: Path, ros1: bool) -> None:
    gt, est = _circle(), _circle(shift=2.0, seed=3)
    write_tum(tmp_path / 'gt.txt', gt)
    write_tum(tmp_path / 'est.txt', est)
    suffix = '.bag' if ros1 else ''
    gt_bag = _bag(tmp_path / f'gt{suffix}', gt, '/groundtruth', ros1)
    est_bag = _bag(tmp_path / f'est{suffix}', est, '/adf_vio/odometry', ros1)
    from_files = _json(
        tmp_path, ['--gt', str(tmp_path / 'gt.txt'), '--est', str(tmp_path / 'est.txt')]
    )
    from_bags = _json(
        tmp_path, ['--gt', str(gt_bag), '--gt-topic', '/groundtruth', '--est', str(est_bag)]
    )
    assert from_bags['ate_m']['rmse'] == pytest.approx(from_files['ate_m']['rmse'], abs=1e-8)
    assert 0.005 < from_bags['ate_m']['rmse'] < 0.03


@pytest.mark.slow
def test_eval_prints_the_ate_statistics_and_the_rpe(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_tum(tmp_path / 'gt.txt', _circle())
    write_tum(tmp_path / 'est.txt', _circle(seed=5))
    argv = ['eval', '--gt', str(tmp_path / 'gt.txt'), '--est', str(tmp_path / 'est.txt')]
    assert main([*argv, '--align', 'sim3', '--plot', str(tmp_path / 'p.png')]) == 0
    out = capsys.readouterr().out
    for word in ('rmse', 'mean', 'median', 'std', 'max', 'RPE', 'scale'):
        assert word in out
    assert (tmp_path / 'p.png').stat().st_size > 1000


def test_a_missing_topic_is_one_line_naming_the_topics(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    bag = _bag(tmp_path / 'gt', _circle(), '/groundtruth')
    write_tum(tmp_path / 'est.txt', _circle())
    with caplog.at_level(logging.ERROR):
        code = main(
            ['eval', '--gt', str(bag), '--gt-topic', '/nope', '--est', str(tmp_path / 'est.txt')]
        )
    assert code == 1
    assert 'no topic /nope; topics in the bag: /cam0/image_raw' in caplog.text


def test_bag_topics_of_the_wrong_type_or_ambiguous_are_errors(tmp_path: Path) -> None:
    bag = _bag(tmp_path / 'gt', _circle(), '/groundtruth')
    with pytest.raises(DataError, match=r'/imu0 is sensor_msgs/msg/Imu, expected one of'):
        read_bag_trajectory(bag, '/imu0')
    with pytest.raises(DataError, match='has no usable pose message'):
        read_bag_trajectory(_bag(tmp_path / 'empty', _circle(0), '/gt'), '/gt')


def test_a_topic_for_a_file_and_a_missing_file_are_errors(tmp_path: Path) -> None:
    write_tum(tmp_path / 'gt.txt', _circle())
    with pytest.raises(DataError, match='not a bag'):
        load_trajectory(tmp_path / 'gt.txt', '/groundtruth')
    with pytest.raises(DataError, match='no such file'):
        load_trajectory(tmp_path / 'missing.txt')


def test_disjoint_time_ranges_fail_with_one_line(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    late = _circle()
    late = Trajectory(late.stamps_ns + 10**12, late.positions, late.orientations_wxyz)
    write_tum(tmp_path / 'gt.txt', _circle())
    write_tum(tmp_path / 'est.txt', late)
    argv = ['eval', '--gt', str(tmp_path / 'gt.txt'), '--est', str(tmp_path / 'est.txt')]
    assert main(argv) == 1
    assert 'no matching time stamps' in caplog.text
    assert main([*argv, '--max-diff-ms', '-1']) == 1
    assert '--max-diff-ms must be >= 0' in caplog.text
