"""launch/vio.launch.py and config/adf_vio.rviz without ROS 2's launch (not on PyPI).

The launch file is compiled and read with ast (its imports need launch_ros); the RViz layout
is loaded as YAML and checked for the displays docs/ROS.md promises.
"""

from __future__ import annotations

import ast
from typing import Any

import yaml
from conftest import REPO

LAUNCH = REPO / 'launch' / 'vio.launch.py'
RVIZ = REPO / 'config' / 'adf_vio.rviz'


def _launch_arguments() -> dict[str, str]:
    tree = ast.parse(LAUNCH.read_text(), str(LAUNCH))
    compile(tree, str(LAUNCH), 'exec')
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'ARGUMENTS':
            return {name: default for name, default, _ in ast.literal_eval(node.value)}
    raise AssertionError('launch/vio.launch.py has no ARGUMENTS')


def test_the_launch_file_compiles_and_declares_its_arguments() -> None:
    args = _launch_arguments()
    assert set(args) == {
        'params_file', 'use_sim_time', 'imu_topic', 'left_topic', 'right_topic', 'namespace',
        'rviz', 'rviz_config', 'log_level',
    }  # fmt: skip
    from adf_vio.ros.parameters import PARAMETERS

    for name in ('imu_topic', 'left_topic', 'right_topic'):
        assert args[name] == PARAMETERS[name]  # the remapping's identity by default
    assert args['rviz'] == 'false'
    text = LAUNCH.read_text()
    assert "condition=IfCondition(arg('rviz'))" in text
    assert "executable='rviz2'" in text
    ros_doc = (REPO / 'docs' / 'ROS.md').read_text()
    section = ros_doc[ros_doc.index('## Run') :]
    for name in args:
        assert f'`{name}' in section, f'launch argument {name} not documented in docs/ROS.md'


def _display(displays: list[dict[str, Any]], cls: str) -> dict[str, Any]:
    found = [d for d in displays if d['Class'] == f'rviz_default_plugins/{cls}']
    assert len(found) == 1, cls
    return found[0]


def test_the_rviz_layout_shows_odometry_with_covariance_path_tf_and_the_debug_image() -> None:
    data = yaml.safe_load(RVIZ.read_text())
    manager = data['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'odom'
    displays = manager['Displays']
    odom = _display(displays, 'Odometry')
    assert odom['Topic']['Value'] == '/vio/odometry'
    assert odom['Covariance']['Value'] is True
    assert odom['Covariance']['Position']['Value'] is True
    assert odom['Covariance']['Orientation']['Value'] is True
    assert _display(displays, 'Path')['Topic']['Value'] == '/vio/path'
    assert _display(displays, 'Image')['Topic']['Value'] == '/vio/debug_image'
    assert _display(displays, 'TF')['Enabled'] is True
    for d in displays:
        assert d['Enabled'] is True
        if 'Topic' in d:  # vio_node's outputs are reliable, volatile
            assert d['Topic']['Reliability Policy'] == 'Reliable'
            assert d['Topic']['Durability Policy'] == 'Volatile'


def test_the_rviz_check_stops_the_launch_before_anything_starts(tmp_path: Any) -> None:
    import os

    from adf_vio.ros.launch_check import rviz_problem

    def missing(package: str) -> str:
        raise KeyError(package)  # ament_index_python's PackageNotFoundError is a KeyError

    installed = tmp_path / 'opt'
    exe = installed / 'lib' / 'rviz2' / 'rviz2'
    exe.parent.mkdir(parents=True)
    exe.write_text('#!/bin/sh\n')
    for off in ('false', 'False', '0', ''):
        assert rviz_problem(off, missing) is None  # not asked for: nothing to check
    problem = rviz_problem('true', missing)
    assert problem is not None
    assert problem.startswith('rviz:=true but the rviz2 package is not installed')
    assert problem.endswith('nothing started')
    assert '\n' not in problem
    assert 'is not an executable' in str(rviz_problem('True', lambda _: str(installed)))
    os.chmod(exe, 0o755)
    assert rviz_problem('1', lambda _: str(installed)) is None
    # The launch file: the nodes come from the one function that asks rviz_problem first
    # and raises (launch prints one error line and exits 1) before it returns any node.
    tree = ast.parse(LAUNCH.read_text())
    (fn,) = [
        n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == '_checked_actions'
    ]
    kinds = [type(stmt).__name__ for stmt in fn.body if not isinstance(stmt, ast.Expr)]
    assert kinds[:2] == ['Assign', 'If'], kinds
    assert 'rviz_problem' in ast.unparse(fn.body[1])
    assert isinstance(fn.body[2].body[0], ast.Raise)
    assert 'OpaqueFunction(function=_checked_actions)' in LAUNCH.read_text()
    assert LAUNCH.read_text().count('Node(\n') == 2  # both nodes inside _checked_actions
    assert ast.unparse(fn).count('Node(') == 2
