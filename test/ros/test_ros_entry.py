"""``ros2 run adf_vio vio_node``: a Ctrl-C at any time during start-up exits without traceback,
and OpenCV's thread pool is set up before OpenCV loads."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from typing import Any

import pytest

pytest.importorskip('rclpy')
pytestmark = pytest.mark.ros

ENTRY = 'import sys; from adf_vio.ros.entry import vio_node; sys.exit(vio_node())'


def _default_sigint() -> None:
    # A shell without job control starts a background job (`scripts/test &`) with SIGINT
    # ignored, and children inherit that: Python then installs no handler of its own, and a
    # SIGINT before the entry installs ours is lost (the node ran on; seen in a dry run).
    # A terminal's Ctrl-C meets a process with the default disposition: test that one.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize('delay_s', [0.0, 0.05, 0.3, 0.8, 2.5])
def test_ctrl_c_while_the_node_starts_exits_quietly(ros_domain: int, delay_s: float) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    proc = subprocess.Popen(
        [sys.executable, '-c', ENTRY],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
        preexec_fn=_default_sigint,  # noqa: PLW1509 (one signal call, no lock taken)
    )
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        pytest.fail(f'SIGINT after {delay_s} s: still running 60 s later\n{out.decode()}')
    text = out.decode(errors='replace')
    if 'Traceback' in text:
        # Only a signal that came before the entry module could install its handler (the
        # interpreter's own start, the package's __init__, the entry's own `import signal`,
        # the first statement that can: on a loaded machine with a fresh clone that can take
        # over 0.05 s; CI, 25 Dec) ends in Python's KeyboardInterrupt. Python then exits by
        # the signal (-SIGINT), so this is checked first.
        assert text.rstrip().endswith('KeyboardInterrupt'), text
        lines = text.splitlines()
        ours = [k for k, line in enumerate(lines) if 'adf_vio/ros/' in line]
        for k in ours:
            assert 'adf_vio/ros/entry.py' in lines[k], text
            assert 'in <module>' in lines[k], text
            assert lines[k + 1].strip() == 'import signal', text
        return
    if proc.returncode == -signal.SIGINT and delay_s < 0.8:
        # A signal before the interpreter installed any handler (the first milliseconds, or
        # longer on a loaded machine: the ROS wheels' start-up re-executes Python) ends the
        # process by the signal's default action, silently, as a shell's Ctrl-C does.
        assert text == '', text
        return
    # 130 while the modules load ("interrupted while starting"), 0 once rclpy handles SIGINT
    assert proc.returncode in (0, 130), text
    if proc.returncode == 130:
        assert 'interrupted while starting' in text


# Records the OpenCV pool variables at the moment cv2 is first imported, then starts the node
# through an entry point (ENTRY_CALLS) with a calibration that does not exist: the node stops
# with a configuration error that names the file.
PROBE = """
import json, os, sys
NAMES = ('OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER', 'OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN')
seen = {}
class Probe:
    def find_spec(self, name, path=None, target=None):
        if name == 'cv2' and not seen:
            seen.update({k: os.environ.get(k) for k in NAMES})
        return None
sys.meta_path.insert(0, Probe())
%s
print('PROBE', json.dumps(seen), code)
"""
ENTRY_CALLS = {
    'vio_node': 'from adf_vio.ros.entry import vio_node; code = vio_node()',
    'adf-vio node': 'from adf_vio.cli import main; code = main(sys.argv[1:])',
}


@pytest.mark.parametrize('entry', sorted(ENTRY_CALLS))
@pytest.mark.parametrize(
    ('preset', 'expected'),
    [({}, ['0', '0']), ({'OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER': '2000'}, ['2000', '0'])],
)
def test_entry_sets_the_opencv_pool_before_opencv_loads(
    ros_domain: int, tmp_path: Any, entry: str, preset: dict[str, str], expected: list[str]
) -> None:
    env = {
        k: v for k, v in os.environ.items() if not k.startswith('OPENCV_THREAD_POOL_ACTIVE_WAIT')
    }
    env.update(preset, ROS_DOMAIN_ID=str(ros_domain))
    missing = tmp_path / 'missing.yaml'
    ros_args = ['--ros-args', '-p', f'calibration:={missing}']
    argv = ros_args if entry == 'vio_node' else ['node', *ros_args]
    try:
        proc = subprocess.run(
            [sys.executable, '-c', PROBE % ENTRY_CALLS[entry], *argv],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f'{entry}: still running after 120 s\n{exc.stdout!r}\n{exc.stderr!r}')
    out = proc.stdout + proc.stderr
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith('PROBE ')]
    assert line, out
    seen, code = line[0].removeprefix('PROBE ').rsplit(' ', 1)
    assert code == '1', out  # the configuration error: the node ran ...
    assert 'missing.yaml' in out, out  # ... and stopped on the calibration
    values = json.loads(seen)
    assert values, f'cv2 was not imported before the configuration error\n{out}'
    assert [
        values['OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER'],
        values['OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN'],
    ] == expected


@pytest.mark.parametrize(('entry', 'module'), [('vio_node', 'cv2'), ('bag_replay', 'rosbags')])
def test_a_missing_dependency_is_one_line_naming_it_and_the_install_command(
    ros_domain: int, entry: str, module: str
) -> None:
    code = (
        f'import sys; sys.modules[{module!r}] = None\n'  # as if it were not installed
        f'from adf_vio.ros.entry import {entry}; sys.exit({entry}())'
    )
    proc = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, timeout=60, check=False
    )
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, text
    assert 'Traceback' not in text
    (line,) = text.strip().splitlines()
    assert f"missing Python module '{module}'" in line
    assert 'rosdep install --from-paths src -y --ignore-src' in line
    assert 'pip install -r src/adf_vio/requirements/core.txt' in line
