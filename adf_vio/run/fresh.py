"""One ``adf-vio run`` in a fresh process, of this install or of another source checkout.

The speed benchmark (:mod:`adf_vio.benchmarks.speed`) and the sensitivity spread
(:mod:`adf_vio.experiments.sensitivity`) run each configuration this way: a fresh process
per run gives its own peak RSS and no state carried between runs.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ['RunFailedError', 'checkout_problem', 'run_one']


class RunFailedError(Exception):
    """An ``adf-vio run`` in a fresh process exited non-zero (its command in the message)."""


def checkout_problem(checkout: Path) -> str | None:
    """Why ``checkout`` cannot be run as another version's ``adf_vio`` (None: it can)."""
    if not (checkout / 'adf_vio' / 'cli.py').is_file():
        return 'not a source checkout (no adf_vio/cli.py)'
    return None


def run_one(
    source: Path, prediction: str, extra: list[str], checkout: Path | None = None
) -> dict[str, Any]:
    """One ``adf-vio run`` in a fresh process; its ``--stats`` summary.

    Args:
        source: The bag or ASL folder.
        prediction: ``ekf`` or ``ukf``.
        extra: More ``adf-vio run`` arguments.
        checkout: Run the ``adf_vio`` of this source checkout (its root, run from there with
            the same interpreter) instead of the installed one.

    Raises:
        RunFailedError: The run exited non-zero.
    """
    with tempfile.TemporaryDirectory(prefix='adf_vio_speed_') as tmp:
        stats = Path(tmp) / 'stats.json'
        cmd = [sys.executable, '-m', 'adf_vio.cli', '-q', 'run', str(source.resolve())]
        cmd += ['--prediction', prediction, '--out', str(Path(tmp) / 'traj.tum')]
        cmd += ['--stats', str(stats), '--no-progress', *extra]
        done = subprocess.run(cmd, stdout=subprocess.DEVNULL, cwd=checkout, check=False)
        if done.returncode != 0:
            where = f' in {checkout}' if checkout is not None else ''
            msg = f'adf-vio run failed (exit {done.returncode}){where}: {" ".join(cmd)}'
            raise RunFailedError(msg)
        summary: dict[str, Any] = json.loads(stats.read_text())
    return summary
