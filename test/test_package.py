"""The two install routes: colcon (ament_python, ros2 run layout) and a pip wheel."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO

BIN = Path(sys.executable).parent


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """colcon build of a workspace whose src holds this repo (no ROS underlay)."""
    colcon = BIN / 'colcon'
    if not colcon.exists():
        pytest.skip('colcon not installed (pip install colcon-common-extensions)')
    ws = tmp_path_factory.mktemp('ws')
    (ws / 'src').mkdir()
    (ws / 'src' / 'adf_vio').symlink_to(REPO)
    subprocess.run(
        [str(colcon), 'build', '--base-paths', 'src'],
        cwd=ws,
        check=True,
        capture_output=True,
        text=True,
    )
    return ws / 'install'


@pytest.mark.slow
def test_colcon_build_gives_the_ros2_run_layout(colcon_install: Path) -> None:
    pkg = colcon_install / 'adf_vio'
    for exe in ('vio_node', 'bag_replay'):
        assert os.access(pkg / 'lib' / 'adf_vio' / exe, os.X_OK), exe
    assert (pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'adf_vio').exists()
    share = pkg / 'share' / 'adf_vio'
    assert (share / 'package.xml').exists()
    assert list((share / 'config').glob('*.yaml'))
    assert (share / 'config' / 'adf_vio.rviz').exists()  # for vio.launch.py rviz:=true
    assert list((share / 'launch').glob('*.launch.py'))


@pytest.mark.ros
@pytest.mark.slow
def test_built_vio_node_logs_parameters_and_exits_cleanly_on_sigint(
    colcon_install: Path, ros_domain: int, tmp_path: Path
) -> None:
    exe = colcon_install / 'adf_vio' / 'lib' / 'adf_vio' / 'vio_node'
    cmd = f'. {colcon_install}/setup.bash && exec {exe}'
    log = tmp_path / 'node.log'
    with log.open('wb') as f:
        proc = subprocess.Popen(['bash', '-c', cmd], stdout=f, stderr=subprocess.STDOUT)
        try:
            # Interrupt once it is up (a fixed 4 s was too short on the loaded machine).
            deadline = time.monotonic() + 60
            while 'waiting for /imu0' not in log.read_text(errors='replace'):
                assert time.monotonic() < deadline, log.read_text(errors='replace')
                time.sleep(0.1)
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=20)
        finally:
            proc.kill()
    out = log.read_text(errors='replace')
    assert proc.returncode == 0, out
    assert 'parameters: the defaults (' in out  # one INFO line; each value at DEBUG
    assert 'Traceback' not in out


@pytest.mark.slow
def test_pip_wheel_puts_adf_vio_on_path_despite_setup_cfg(tmp_path: Path) -> None:
    wheel_dir = tmp_path / 'wheels'
    subprocess.run(
        [sys.executable, '-m', 'pip', 'wheel', '-q', '--no-deps', '--no-build-isolation',
         '-w', str(wheel_dir), str(REPO)],
        check=True,
        capture_output=True,
    )  # fmt: skip
    (wheel,) = wheel_dir.glob('adf_vio-*.whl')
    prefix = tmp_path / 'prefix'
    subprocess.run(
        [sys.executable, '-m', 'pip', 'install', '-q', '--no-deps', '--ignore-installed',
         '--prefix', str(prefix),
         str(wheel)],
        check=True,
        capture_output=True,
    )  # fmt: skip
    assert (prefix / 'bin' / 'adf-vio').exists()
    assert (prefix / 'bin' / 'vio_node').exists()


@pytest.mark.ros
@pytest.mark.slow
def test_built_bag_replay_feeds_built_vio_node_in_lockstep(
    colcon_install: Path, ros_domain: int, tmp_path: Path
) -> None:
    import numpy as np

    from adf_vio.io.bag import BagWriter
    from adf_vio.io.calibration import default_calibration
    from adf_vio.io.types import ImuSample, StereoFrame

    calib = default_calibration()
    bag = tmp_path / 'noise_bag'
    rng = np.random.default_rng(0)
    t0 = 1_700_000_000_000_000_000
    with BagWriter(bag, calibration=calib) as w:
        for k in range(100):  # 0.5 s: 200 Hz IMU at rest, 20 Hz blocky-noise stereo
            s = t0 + k * 5_000_000
            w.write_imu(ImuSample(s, np.zeros(3), np.array([0.0, 0.0, 9.81])))
            if k % 10 == 0:
                img = np.kron(rng.integers(0, 256, (60, 94), dtype=np.uint8), np.ones((8, 8)))
                w.write_stereo(StereoFrame(s, img.astype(np.uint8), img.astype(np.uint8)))
    lib = colcon_install / 'adf_vio' / 'lib' / 'adf_vio'
    setup = f'. {colcon_install}/setup.bash'
    node = subprocess.Popen(
        ['bash', '-c', f'{setup} && exec {lib / "vio_node"} --ros-args -p calibration:={bag}'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        replay = subprocess.run(
            # --wait: the node may take more than the default 10 s to start on a loaded machine.
            ['bash', '-c', f'{setup} && exec {lib / "bag_replay"} {bag} --rate 0 --lockstep '
             '--wait 60'],
            capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
    finally:
        node.send_signal(signal.SIGINT)
        out, _ = node.communicate(timeout=20)
        node.kill()
    assert replay.returncode == 0, replay.stderr
    assert 'lockstep: 10 frames, 10 acknowledged' in replay.stderr
    assert node.returncode == 0, out
    assert '"frames_processed": 10' in out
    assert 'Traceback' not in out + replay.stderr
