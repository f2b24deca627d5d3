"""The README's first command: ``adf-vio demo`` simulates, runs and prints an accurate ATE."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_the_demo_prints_its_ate_and_warns_of_nothing() -> None:
    done = subprocess.run(
        [sys.executable, '-m', 'adf_vio.cli', 'demo', '--duration', '4'],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    m = re.search(r'RMS ATE (\d+\.\d+) m over (\d+) poses, resets (\d+)', done.stdout)
    assert m is not None, done.stdout
    assert float(m.group(1)) < 0.03
    assert int(m.group(2)) > 60
    assert int(m.group(3)) == 0
    # a user's first run: no warning on the package's own synthetic data
    warnings = [line for line in done.stderr.splitlines() if 'WARNING' in line or 'ERROR' in line]
    assert warnings == []
