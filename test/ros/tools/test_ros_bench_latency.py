"""``python -m adf_vio.ros.tools.bench_latency``: a node that cannot start is said in one line."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
pytestmark = pytest.mark.ros


def test_a_node_that_does_not_start_ends_the_benchmark_at_once(
    ros_domain: int, sim_bag: Path, tmp_path: Path
) -> None:
    missing = tmp_path / 'missing.yaml'
    t0 = time.monotonic()
    proc = subprocess.run(
        [
            sys.executable,
            '-m',
            'adf_vio.ros.tools.bench_latency',
            str(sim_bag),
            '--calibration',
            str(missing),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    took = time.monotonic() - t0
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('bench_latency: vio_node exited with code 1 before it published')
    assert 'missing.yaml' in lines[0]  # the node's own error, naming the file
    assert 'log: ' in lines[0]
    assert 'Traceback' not in proc.stdout + proc.stderr
    assert took < 60, f'{took:.0f} s: it waited for a node that had gone'  # 30 s wait + replay
