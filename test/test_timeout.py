"""The suite's per-test time limit (pytest-timeout, configured in pyproject.toml).

A hang must end as a fast failure that shows where every thread was, not as a stuck CI.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import REPO

HANGING_TEST = """
import threading
import time


def _spin_forever():
    while True:
        time.sleep(0.01)


def test_that_hangs():
    threading.Thread(target=_spin_forever, name='busy_helper', daemon=True).start()
    threading.Event().wait()  # blocks forever, like a lost DDS reply
"""


def test_a_hanging_test_fails_fast_with_every_threads_stack(tmp_path: Path) -> None:
    test_file = tmp_path / 'test_hang.py'
    test_file.write_text(HANGING_TEST)
    t0 = time.monotonic()
    res = subprocess.run(
        [
            *(sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '--timeout=2'),
            *('-c', str(REPO / 'pyproject.toml'), '--rootdir', str(tmp_path), str(test_file)),
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    elapsed = time.monotonic() - t0
    out = res.stdout + res.stderr
    assert res.returncode != 0, out
    assert 'Timeout' in out, out
    # The thread method: the main thread's stack and the helper thread's, by name.
    assert 'test_that_hangs' in out, out
    assert 'busy_helper' in out, out
    assert '_spin_forever' in out, out
    assert elapsed < 60, f'{elapsed:.0f} s'


def test_the_suite_configures_a_generous_thread_method_limit() -> None:
    tomllib = pytest.importorskip('tomllib', reason='tomllib is in the standard library from 3.11')
    ini = tomllib.loads((REPO / 'pyproject.toml').read_text())['tool']['pytest']['ini_options']
    assert ini['timeout_method'] == 'thread'
    assert 60 <= int(ini['timeout']) <= 900
    dev = (REPO / 'requirements' / 'dev.txt').read_text()
    assert 'pytest-timeout==' in dev
