"""launch/vio.launch.py and config/adf_vio.rviz without ROS 2's launch (not on PyPI).

The launch file is compiled and read with ast (its imports need launch_ros); the RViz layout
is loaded as YAML and checked for the displays the README promises.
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
    readme = (REPO / 'README.md').read_text()
    section = readme[readme.index('## ROS 2 node') : readme.index('## The paper')]
    for name in args:
        assert f'`{name}' in section, f'launch argument {name} not documented in the README'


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
