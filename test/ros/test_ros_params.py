"""config/ros.yaml maps every estimator option and node parameter; the node reads it."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from conftest import REPO

from adf_vio.ros.parameters import PARAMETERS
from adf_vio.ros.params import flatten, nested, ros_params_yaml
from adf_vio.vio.options import Options, options_to_flat

CONFIG = REPO / 'config' / 'ros.yaml'


def _interrupt_when_up(proc: subprocess.Popen[str], timeout_s: float = 60.0) -> str:
    """Ctrl-C the node once it is up (its 'waiting for' line), not after a fixed sleep: a
    loaded machine can take longer than that to start it. Returns its whole output."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    assert proc.stdout is not None
    for line in proc.stdout:  # the node keeps logging, so this does not block for long
        lines.append(line)
        if 'waiting for' in line or time.monotonic() > deadline:
            break
    proc.send_signal(2)
    rest, _ = proc.communicate(timeout=20)
    return ''.join(lines) + rest


def test_ros_yaml_has_every_estimator_option_and_node_parameter() -> None:
    data = yaml.safe_load(CONFIG.read_text())
    params = flatten(data['/**']['ros__parameters'])
    expected = {**PARAMETERS, **options_to_flat(Options())}
    assert sorted(params) == sorted(expected), 'regenerate: python -m adf_vio.ros.params'
    assert CONFIG.read_text() == ros_params_yaml()


def test_nested_and_flatten_are_inverse() -> None:
    flat = {'a': 1, 'b.c': 2.0, 'b.d.e': 'x'}
    assert nested(flat) == {'a': 1, 'b': {'c': 2.0, 'd': {'e': 'x'}}}
    assert flatten(nested(flat)) == flat


@pytest.mark.ros
def test_the_node_logs_effective_parameters_overrides_and_rejects_bad_ones(
    ros_domain: int,
) -> None:
    base = [
        sys.executable,
        '-m',
        'adf_vio.cli',
        'node',
        '--ros-args',
        '--params-file',
        str(CONFIG),
    ]
    overrides = ['-p', 'visual.pixel_sigma:=2', '-p', 'update:=ukf', '-p', 'noise.no_such:=2.0']
    overrides += ['-p', 'publish_imu_odometry:=true']
    proc = subprocess.Popen(
        [*base, *overrides, '--log-level', 'vio_node:=debug'],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out = _interrupt_when_up(proc)
    assert proc.returncode == 0, out
    # each value at DEBUG, the overrides marked (the node's own parameters too) ...
    assert '[DEBUG] [' in out
    assert "parameter imu_topic = '/imu0'" in out
    assert 'parameter visual.pixel_sigma = 2.0 (override; default 1.5)' in out
    assert "parameter update = 'ukf' (override; default 'ekf')" in out
    assert 'parameter publish_imu_odometry = True (override; default False)' in out
    assert 'parameter trail.size = 20\n' in out
    # ... and one INFO line lists the overrides
    info = [ln for ln in out.splitlines() if '[INFO]' in ln and 'parameters: ' in ln]
    assert len(info) == 1, out
    assert 'parameters: 3 of ' in info[0]
    for text in ('publish_imu_odometry = True (default False)', "update = 'ukf' (default 'ekf')"):
        assert text in info[0]
    assert 'parameter noise.no_such is not a parameter of vio_node: ignored' in out
    quiet = subprocess.Popen(base, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = _interrupt_when_up(quiet)
    assert 'parameters: the defaults (' in out
    assert sum(']: parameter' in ln for ln in out.splitlines()) == 1, out  # not ~140 lines
    bad = subprocess.run(
        [*base, '-p', 'update:=magic', '-p', 'path_max_length:=long'],
        capture_output=True, text=True, timeout=30, check=False,
    )  # fmt: skip
    assert bad.returncode == 1
    assert "parameter path_max_length must be of type int, got 'long'" in bad.stderr + bad.stdout
    assert 'Traceback' not in bad.stderr + bad.stdout
    bad = subprocess.run(
        [*base, '-p', 'update:=magic'], capture_output=True, text=True, timeout=30, check=False
    )
    assert bad.returncode == 1
    assert "parameter update = 'magic' is out of range: must be one of ekf, ukf, hybrid" in (
        bad.stderr + bad.stdout
    )


def _calib_args(drop: str = '') -> list[str]:
    from adf_vio.io.calibration import default_calibration

    c = default_calibration()
    args: list[str] = []

    def arr(v: object) -> str:
        return '[' + ','.join(repr(float(x)) for x in np.asarray(v).reshape(-1)) + ']'

    for name, cam in (('cam0', c.cam0), ('cam1', c.cam1)):
        if name == drop:
            continue
        args += [
            '-p',
            f'calib.{name}.width:={cam.width}',
            '-p',
            f'calib.{name}.height:={cam.height}',
        ]
        args += ['-p', f'calib.{name}.intrinsics:={arr(cam.intrinsics)}']
        args += ['-p', f'calib.{name}.distortion:={arr(cam.distortion)}']
        args += ['-p', f'calib.{name}.T_BS:={arr(cam.T_BS)}']
    imu = c.imu
    for key in (
        'gyro_noise_density',
        'gyro_random_walk',
        'accel_noise_density',
        'accel_random_walk',
    ):
        args += ['-p', f'calib.imu.{key}:={float(getattr(imu, key))!r}']
    return args


@pytest.mark.ros
def test_the_calibration_can_be_given_as_ros_parameters(ros_domain: int) -> None:
    base = [sys.executable, '-m', 'adf_vio.cli', 'node', '--ros-args']
    proc = subprocess.Popen(
        [*base, *_calib_args()], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    out = _interrupt_when_up(proc)
    assert proc.returncode == 0, out
    assert 'calibration from the ROS parameters calib.cam0.T_BS, calib.cam0.distortion' in out
    bad = subprocess.run(
        [*base, *_calib_args(drop='cam1')], capture_output=True, text=True, timeout=30, check=False
    )
    assert bad.returncode == 1
    text = bad.stderr + bad.stdout
    assert 'ROS parameters calib.*: calibration is missing key(s) cam1' in text
    assert 'Traceback' not in text


def test_params_file_keys_match_node_names_as_rcl_reads_them() -> None:
    from adf_vio.ros.parameters import name_matches

    for key in ('/**', '**', '/**/vio_node', '/*/vio_node', 'robot1/vio_node', '/robot1/*'):
        assert name_matches(key, '/robot1/vio_node'), key
    for key in ('vio_node', '/vio_node', '/*/vio_node/x', '/robot2/vio_node', '/robot1/vio'):
        assert not name_matches(key, '/robot1/vio_node'), key
    assert name_matches('vio_node', '/vio_node')
    assert name_matches('/**/vio_node', '/vio_node')
    assert not name_matches('/*/vio_node', '/vio_node')


def test_the_command_line_values_after_the_last_params_file_are_read() -> None:
    from adf_vio.ros.parameters import command_line_values, params_files

    argv = [
        'vio_node', '--ros-args', '-p', 'a:=1', '--params-file', 'x.yaml', '-p', 'b:=1',
        '-p', 'c:=1e-3', '-p', 'd:=true', '-p', 'e:=[1, 2]', '-p', 'f:=long', '--',
        '-p', 'g:=2', '--ros-args', '--params-file', 'y.yaml',
    ]  # fmt: skip
    assert params_files(argv) == ['x.yaml', 'y.yaml']
    assert command_line_values(argv[:-2]) == {
        'b': 1, 'c': 0.001, 'd': True, 'e': [1, 2], 'f': 'long',
    }  # fmt: skip
    assert command_line_values(argv) == {}  # y.yaml came last: the file wins, as in rcl


def test_values_are_coerced_and_checked_with_one_line_naming_the_range() -> None:
    from adf_vio.ros.parameters import NODE, coerce, problem

    spec = NODE['imu_timeout_s']
    assert coerce(1, 0.5) == 1.0
    assert isinstance(coerce(1, 0.5), float)
    assert coerce(True, 0.5) is True  # a bool is not a number here
    assert coerce([0, 1, 2], (0.0, 0.0, 0.0)) == [0.0, 1.0, 2.0]
    assert problem('imu_timeout_s', 1.0, 0.5, spec.allowed) is None
    assert problem('imu_timeout_s', 0.0, 0.5, spec.allowed) == (
        'parameter imu_timeout_s = 0.0 is out of range: must be > 0'
    )
    assert problem('imu_timeout_s', True, 0.5, spec.allowed) == (
        'parameter imu_timeout_s must be of type float, got True'
    )
    assert problem('init.velocity_body', [0.0, 'x'], (0.0,), None) is not None
    assert all(s.text for s in NODE.values())


def test_docs_ros_md_has_the_generated_parameter_tables() -> None:
    from adf_vio.ros.params import parameters_markdown

    doc = (REPO / 'docs' / 'ROS.md').read_text()
    assert parameters_markdown() in doc, 'regenerate: python -m adf_vio.ros.params --markdown'
    for name in (*PARAMETERS, *options_to_flat(Options())):
        assert f'| `{name}` |' in doc, name
