"""vio_node's parameters as a ROS 2 user meets them (issue 33): namespaces and params files,
typed and described parameters, live changes, one-line errors, remapped names, /clock.

Real processes over DDS, each test its own ROS_DOMAIN_ID: the node runs as ``adf-vio node``;
the test talks to it through the rcl_interfaces parameter services (what ``ros2 param`` uses).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from conftest import REPO
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import String

from adf_vio.io.types import ImuSample
from adf_vio.ros import convert
from adf_vio.ros.qos import ensure_dds_profile, sensor_qos
from adf_vio.ros.spin import Spinner

ensure_dds_profile()

pytestmark = pytest.mark.ros
CONFIG = REPO / 'config' / 'ros.yaml'
NODE = [sys.executable, '-m', 'adf_vio.cli', 'node', '--ros-args']


class Node:
    """``adf-vio node`` with ROS arguments, its output in a log file."""

    def __init__(self, log: Path, *ros_args: str) -> None:
        self.log = log
        self.file = log.open('wb')
        self.proc = subprocess.Popen([*NODE, *ros_args], stdout=self.file, stderr=self.file)

    def text(self) -> str:
        return self.log.read_text(errors='replace')

    def wait_for(self, text: str, timeout_s: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.text():
                return True
            if self.proc.poll() is not None:
                return text in self.text()
            time.sleep(0.1)
        return False

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=20)
        finally:
            self.proc.kill()
            self.file.close()


class Client:
    """The test's rclpy node: parameter service calls and subscriptions, spun in a thread."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('test_client', context=self.ctx)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def call(self, srv: Any, name: str, request: Any, timeout_s: float = 30.0) -> Any:
        client = self.node.create_client(srv, name)
        assert client.wait_for_service(timeout_sec=timeout_s), f'{name} did not come'
        future = client.call_async(request)
        deadline = time.monotonic() + timeout_s
        while not future.done():
            assert time.monotonic() < deadline, f'{name}: no answer'
            time.sleep(0.02)
        return future.result()

    def set(self, node: str, name: str, value: ParameterValue) -> Any:
        req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
        return self.call(SetParameters, f'{node}/set_parameters', req).results[0]

    def get(self, node: str, *names: str) -> list[Any]:
        req = GetParameters.Request(names=list(names))
        return list(self.call(GetParameters, f'{node}/get_parameters', req).values)

    def describe(self, node: str, *names: str) -> list[Any]:
        req = DescribeParameters.Request(names=list(names))
        return list(self.call(DescribeParameters, f'{node}/describe_parameters', req).descriptors)

    def close(self) -> None:
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def client(ros_domain: int) -> Iterator[Client]:
    c = Client()
    yield c
    c.close()


def _int(v: int) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)


def _bool(v: bool) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)


def _str(v: str) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)


def _my_params_file(tmp_path: Path, key: str = '/**') -> Path:
    """A user's copy of config/ros.yaml with visual.pixel_sigma 2.5 (the issue's case)."""
    data = yaml.safe_load(CONFIG.read_text())
    (shipped_key,) = data
    assert shipped_key == '/**'
    data[shipped_key]['ros__parameters']['visual']['pixel_sigma'] = 2.5
    out = tmp_path / 'my_vio.yaml'
    out.write_text(yaml.safe_dump({key: data[shipped_key]}, sort_keys=False))
    return out


def test_a_namespaced_node_reads_the_params_file_and_a_file_for_another_name_is_named(
    client: Client, tmp_path: Path
) -> None:
    mine = _my_params_file(tmp_path)
    node = Node(
        tmp_path / 'node.log',
        '--params-file', str(mine), '-r', '__ns:=/robot1', '-p', 'imu_timeout_s:=1',
    )  # fmt: skip
    try:
        assert node.wait_for('waiting for'), node.text()
        sigma, timeout, depth = client.get(
            '/robot1/vio_node', 'visual.pixel_sigma', 'imu_timeout_s', 'qos_depth'
        )
        assert sigma.double_value == 2.5
        # an integer for a double, given after a /** file (rcl alone dropped it: 0.5 stayed)
        assert timeout.type == ParameterType.PARAMETER_DOUBLE
        assert timeout.double_value == 1.0
        assert depth.integer_value == 100
    finally:
        assert node.stop() == 0, node.text()
    assert 'no key matches this node' not in node.text()
    # The same file keyed by the node's bare name: it sets nothing under /robot1: warned.
    old = _my_params_file(tmp_path, key='vio_node')
    node = Node(tmp_path / 'old.log', '--params-file', str(old), '-r', '__ns:=/robot1')
    try:
        assert node.wait_for('waiting for'), node.text()
        (sigma,) = client.get('/robot1/vio_node', 'visual.pixel_sigma')
        assert sigma.double_value == 1.5
    finally:
        assert node.stop() == 0, node.text()
    warned = [ln for ln in node.text().splitlines() if 'no key matches this node' in ln]
    assert len(warned) == 1, node.text()
    assert f'parameter file {old}: no key matches this node (/robot1/vio_node' in warned[0]
    assert 'its keys: vio_node' in warned[0]
    assert 'key it /**:' in warned[0]


def test_set_parameters_refuses_wrong_types_and_read_only_ones_and_applies_live_ones(
    client: Client, tmp_path: Path
) -> None:
    node = Node(tmp_path / 'node.log')
    name = '/vio_node'
    try:
        assert node.wait_for('waiting for'), node.text()
        wrong = client.set(name, 'path_max_length', _str('abc'))  # a live one, of a wrong type
        assert not wrong.successful
        assert 'Wrong parameter type' in wrong.reason
        assert client.get(name, 'path_max_length')[0].integer_value == 2000
        read_only = client.set(name, 'update', _str('ukf'))
        assert not read_only.successful
        assert 'read-only' in read_only.reason
        assert client.get(name, 'update')[0].string_value == 'ekf'
        out_of_range = client.set(name, 'path_max_length', _int(0))
        assert not out_of_range.successful
        assert 'path_max_length' in out_of_range.reason
        assert 'out of range' in out_of_range.reason
        # A live one: vio/odometry_imu is advertised once it is turned on.
        topic = '/vio/odometry_imu'
        assert client.node.count_publishers(topic) == 0
        live = client.set(name, 'publish_imu_odometry', _bool(True))
        assert live.successful, live.reason
        deadline = time.monotonic() + 5
        while client.node.count_publishers(topic) == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert client.node.count_publishers(topic) == 1
        assert client.get(name, 'publish_imu_odometry')[0].bool_value is True
        assert client.set(name, 'path_max_length', _int(5)).successful
        assert node.wait_for('parameter path_max_length = 5 (set while running)')
    finally:
        assert node.stop() == 0, node.text()
    assert 'Traceback' not in node.text()


def test_describe_parameters_gives_each_its_own_name_type_range_and_description(
    client: Client, tmp_path: Path
) -> None:
    node = Node(tmp_path / 'node.log')
    names = [
        'max_pending_frames', 'path_max_length', 'publish_tf', 'imu_topic', 'imu_timeout_s',
        'visual.pixel_sigma', 'init.velocity_body', 'frontend.equalize', 'calib.cam0.width',
        'calib.imu.T_BS',
    ]  # fmt: skip
    types = [
        ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_INTEGER,
        ParameterType.PARAMETER_BOOL, ParameterType.PARAMETER_STRING,
        ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_DOUBLE,
        ParameterType.PARAMETER_DOUBLE_ARRAY, ParameterType.PARAMETER_STRING,
        ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE_ARRAY,
    ]  # fmt: skip
    try:
        assert node.wait_for('waiting for'), node.text()
        before = client.describe('/vio_node', *names)
        # after a set, each still describes as itself (one shared descriptor object did not)
        assert client.set('/vio_node', 'publish_tf', _bool(False)).successful
        after = client.describe('/vio_node', *names)
    finally:
        assert node.stop() == 0, node.text()
    for described in (before, after):
        assert [d.name for d in described] == names
        assert [d.type for d in described] == types
        assert all(d.description for d in described)
    d = {x.name: x for x in after}
    assert not d['path_max_length'].read_only
    assert d['path_max_length'].integer_range[0].from_value == 1
    assert d['max_pending_frames'].read_only
    assert 'restart the node' in d['max_pending_frames'].description
    assert d['visual.pixel_sigma'].additional_constraints == 'allowed: > 0'
    assert 'Feature position noise std' in d['visual.pixel_sigma'].description
    assert d['frontend.equalize'].additional_constraints == 'allowed: one of none, hist, clahe'


@pytest.mark.parametrize(
    ('arg', 'line'),
    [
        ('qos_depth:=-5', 'parameter qos_depth = -5 is out of range: must be in [1, 100000]'),
        ('qos_depth:=0', 'parameter qos_depth = 0 is out of range: must be in [1, 100000]'),
        (
            'visual.pixel_sigma:=-1.0',
            'parameter visual.pixel_sigma = -1.0 is out of range: must be > 0',
        ),
        (
            'stereo_sync_tolerance_s:=-1.0',
            'parameter stereo_sync_tolerance_s = -1.0 is out of range: must be in [0, 1]',
        ),
        ('max_pending_frames:=abc', "parameter max_pending_frames must be of type int, got 'abc'"),
        ('imu_timeout_s:=.nan', 'parameter imu_timeout_s = nan is out of range: must be > 0'),
        (
            'executor:=fast',
            "parameter executor = 'fast' is out of range: must be one of events, single",
        ),
        ('imu_topic:=a b', "parameter imu_topic = 'a b' is not a valid name"),
        ('calib.cam0.width:=wide', "parameter calib.cam0.width must be an integer, got 'wide'"),
        ('use_sim_time:=1', "Trying to set parameter 'use_sim_time' to '1' of type 'INTEGER'"),
    ],
)
def test_each_bad_value_is_one_error_line_and_exit_1(ros_domain: int, arg: str, line: str) -> None:
    proc = subprocess.run(
        [*NODE, '--params-file', str(CONFIG), '-p', arg],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, text
    errors = [ln for ln in text.splitlines() if '[ERROR]' in ln or 'rror' in ln]
    assert len(errors) == 1, text
    assert line in errors[0], text
    assert 'Traceback' not in text
    assert 'RCLError' not in text


def test_logs_and_status_name_the_remapped_topics(client: Client, tmp_path: Path) -> None:
    statuses: list[dict[str, Any]] = []
    sub = client.node.create_subscription(
        String, '/vio/status', lambda m: statuses.append(json.loads(m.data)), 100
    )
    imu = client.node.create_publisher(Imu, '/imu/data', sensor_qos(True, 1000))
    node = Node(
        tmp_path / 'node.log',
        '-r', '/imu0:=/imu/data', '-r', '/cam0/image_raw:=/left/image_raw',
        '-p', 'wait_warning_s:=1.0',
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while imu.get_subscription_count() == 0 or sub.get_publisher_count() == 0:
            assert time.monotonic() < deadline, node.text()
            time.sleep(0.05)
        assert node.wait_for('nothing received on /left/image_raw'), node.text()
        t0 = 1_700_000_000_000_000_000
        for k in range(40):  # 0.2 s of IMU, then the stream stops
            sample = ImuSample(t0 + k * 5_000_000, np.zeros(3), np.array([0.0, 0.0, 9.81]))
            imu.publish(convert.sample_to_imu(sample))
            time.sleep(0.005)
        assert node.wait_for('no message on /imu/data for'), node.text()
        deadline = time.monotonic() + 5
        while not statuses and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        assert node.stop() == 0, node.text()
    text = node.text()
    assert 'subscribed to /imu/data (sensor_msgs/msg/Imu' in text
    assert 'subscribed to /left/image_raw (sensor_msgs/msg/Image' in text
    assert 'waiting for /imu/data, /left/image_raw and /cam1/image_raw' in text
    assert 'subscribed to /left/camera_info' in text
    assert '/imu0' not in text
    assert '/cam0/image_raw' not in text
    (event,) = [s for s in statuses if s.get('event') == 'streams_stopped']
    assert event['topics'] == ['/imu/data']
    assert event['streams'] == {
        '/imu/data': 'stopped', '/left/image_raw': 'waiting', '/cam1/image_raw': 'waiting',
    }  # fmt: skip


def test_use_sim_time_without_clock_warns_on_the_wall_clock_and_not_of_the_streams(
    client: Client, tmp_path: Path
) -> None:
    clock = client.node.create_publisher(Clock, '/clock', 10)
    node = Node(tmp_path / 'node.log', '-p', 'use_sim_time:=true', '-p', 'wait_warning_s:=1.0')
    try:
        assert node.wait_for('waiting for /imu0'), node.text()
        time.sleep(3.5)
        before = node.text()
        deadline = time.monotonic() + 10
        while clock.get_subscription_count() == 0:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        t0 = time.monotonic()
        stamp = rclpy.time.Time(seconds=1000).to_msg()
        while time.monotonic() - t0 < 3.0:
            clock.publish(Clock(clock=stamp))
            time.sleep(0.05)
        assert node.wait_for('nothing received on /imu0'), node.text()
    finally:
        assert node.stop() == 0, node.text()
    waits = [ln for ln in before.splitlines() if 'waiting for /clock' in ln]
    assert 3 <= len(waits) <= 5, before  # one per wait_warning_s (1 s) for 3.5 s
    assert all('[WARN]' in ln for ln in waits)
    assert 'nothing received' not in before
    after = node.text()[len(before) :]
    assert '/clock came' in after
    first = next(ln for ln in after.splitlines() if 'nothing received on /imu0' in ln)
    assert 'after 1 s' in first or 'after 2 s' in first, first  # counted from the clock


def test_the_node_stops_when_its_parent_process_dies(ros_domain: int, tmp_path: Path) -> None:
    log = tmp_path / 'node.log'
    parent = subprocess.Popen(
        [
            sys.executable, '-c',
            'import subprocess, sys, time\n'
            f'p = subprocess.Popen({NODE!r}, stdout=open({str(log)!r}, "wb"), '
            'stderr=subprocess.STDOUT)\n'
            'print(p.pid, flush=True)\n'
            'time.sleep(600)\n',
        ],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert parent.stdout is not None
    pid = int(parent.stdout.readline())
    try:
        deadline = time.monotonic() + 60
        while 'waiting for' not in (log.read_text() if log.exists() else ''):
            assert time.monotonic() < deadline
            time.sleep(0.1)
        parent.kill()  # as a launch that crashed or was killed with SIGKILL
        parent.wait()
        deadline = time.monotonic() + 15
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _alive(pid), log.read_text()
    finally:
        if _alive(pid):
            import os

            os.kill(pid, signal.SIGKILL)
    assert f'parent process {parent.pid} exited: stopping' in log.read_text()


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, reaped by init later, counts as ended)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return False
    return stat.rsplit(')', 1)[1].split()[0] != 'Z'
