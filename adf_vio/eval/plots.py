"""Plots of the evaluation: top views, position error over time, EKF vs UKF, robustness.

Drawn on ``matplotlib.figure.Figure`` objects (no pyplot global state, no display needed),
saved as PNG.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from adf_vio.eval.metrics import AteResult
    from adf_vio.io.types import Trajectory

FloatArray = NDArray[np.float64]


def _figure(width: float, height: float):  # type: ignore[no-untyped-def]
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=110, layout='constrained')


def _save(fig, path: Path) -> None:  # type: ignore[no-untyped-def]
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


def _legend(ax, **kw: Any) -> None:  # type: ignore[no-untyped-def]
    """The axes' legend, or a note that they hold no run (a bench with no scored run)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)
    else:
        ax.text(0.5, 0.5, 'no run with ground truth', ha='center', transform=ax.transAxes)


def _top(ax, ref: Trajectory, runs: Mapping[str, Trajectory], title: str) -> None:  # type: ignore[no-untyped-def]
    ax.plot(ref.positions[:, 0], ref.positions[:, 1], 'k--', lw=1.2, label='ground truth')
    for name, traj in runs.items():
        ax.plot(traj.positions[:, 0], traj.positions[:, 1], lw=1.0, label=name)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)


def plot_single_run(result: AteResult, path: Path, title: str = 'estimate') -> None:
    """Top view of an aligned estimate against ground truth, and its ATE over time.

    Args:
        result: The ATE result (holds the associated, aligned trajectories).
        path: Output PNG.
        title: Name of the estimate.
    """
    fig = _figure(10, 4)
    ax1, ax2 = fig.subplots(1, 2)
    _top(ax1, result.ref, {title: result.est_aligned}, f'top view ({result.alignment.mode})')
    ax1.legend(fontsize=8)
    t = (result.stamps_ns - result.stamps_ns[0]) * 1e-9
    ax2.plot(t, result.errors, lw=1.0)
    ax2.set_xlabel('time [s]')
    ax2.set_ylabel('position error [m]')
    ax2.set_title(f'ATE rmse {result.stats.rmse:.3f} m', fontsize=9)
    ax2.grid(alpha=0.3)
    _save(fig, path)


def plot_top_views(
    sequences: Mapping[str, tuple[Trajectory, Mapping[str, Trajectory]]], path: Path
) -> None:
    """One top-view panel per sequence: ground truth and each configuration's aligned estimate.

    Args:
        sequences: Sequence name -> (ground truth, {configuration: aligned estimate}).
        path: Output PNG.
    """
    n = max(len(sequences), 1)
    fig = _figure(4.2 * n, 4.2)
    axes = np.atleast_1d(fig.subplots(1, n))
    for ax, (name, (ref, runs)) in zip(axes, sequences.items(), strict=False):
        _top(ax, ref, runs, name)
    _legend(axes[0], fontsize=7)
    _save(fig, path)


def plot_position_errors(
    sequences: Mapping[str, Mapping[str, tuple[FloatArray, FloatArray]]], path: Path
) -> None:
    """Position error over time, one panel per sequence, one line per configuration.

    Args:
        sequences: Sequence -> {configuration: (time from start [s] (N,), error [m] (N,))}.
        path: Output PNG.
    """
    n = max(len(sequences), 1)
    fig = _figure(4.2 * n, 3.4)
    axes = np.atleast_1d(fig.subplots(1, n))
    for ax, (name, runs) in zip(axes, sequences.items(), strict=False):
        for cfg, (t, err) in runs.items():
            ax.plot(t, err, lw=1.0, label=cfg)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel('time [s]')
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('position error [m]')
    _legend(axes[0], fontsize=7)
    _save(fig, path)


def plot_imu_noise(sequences: Mapping[str, Mapping[str, Any]], path: Path) -> None:
    """The learned IMU noise densities over time: one column per sequence, the gyro above the
    accelerometer, one line per body axis (log scale), the configured densities dashed.

    Args:
        sequences: Sequence -> an ``imu_noise`` report with its ``trace`` (``t_s``, ``gyro``,
            ``accel``) and the ``gyro_configured`` / ``accel_configured`` densities.
        path: Output PNG.
    """
    n = max(len(sequences), 1)
    fig = _figure(3.6 * n, 5.0)
    axes = np.array(fig.subplots(2, n, squeeze=False))
    for j, (name, rep) in enumerate(sequences.items()):
        tr = rep['trace']
        for i, (key, unit) in enumerate((('gyro', 'rad/s/sqrt(Hz)'), ('accel', 'm/s^2/sqrt(Hz)'))):
            ax = axes[i, j]
            vals = np.asarray(tr[key], dtype=np.float64).reshape(-1, 3)
            for k, axis in enumerate('xyz'):
                ax.plot(tr['t_s'], vals[:, k], lw=1.0, label=axis)
            conf = float(np.max(rep[f'{key}_configured']))
            ax.axhline(conf, ls='--', lw=0.8, color='k')
            ax.set_yscale('log')
            ax.set_ylim(0.05 * conf, max(2.0 * conf, 1.2 * float(np.max(vals, initial=0.0))))
            ax.grid(alpha=0.3)
            ax.set_ylabel(f'{key} [{unit}]', fontsize=8)
        axes[0, j].set_title(name, fontsize=9)
        axes[1, j].set_xlabel('time [s]')
    _legend(axes[0, 0], fontsize=7)
    _save(fig, path)


def plot_config_comparison(
    sequences: Sequence[str],
    ate_by_config: Mapping[str, Sequence[float | None]],
    path: Path,
    title: str = 'RMS ATE per sequence',
) -> None:
    """Grouped bars of RMS ATE per sequence and configuration (diverged runs marked x).

    Args:
        sequences: Sequence names (the groups).
        ate_by_config: Configuration -> ATE per sequence [m], None for a diverged run.
        path: Output PNG.
        title: Plot title.
    """
    fig = _figure(max(6.5, 1.8 * len(sequences) + 2), 3.8)
    ax = fig.subplots()
    k = max(len(ate_by_config), 1)
    width = 0.8 / k
    x = np.arange(len(sequences))
    for j, (cfg, values) in enumerate(ate_by_config.items()):
        vals = np.array([np.nan if v is None else v for v in values], dtype=np.float64)
        pos = x - 0.4 + width * (j + 0.5)
        bars = ax.bar(pos, np.nan_to_num(vals), width, label=cfg)
        color = bars.patches[0].get_facecolor() if bars.patches else None
        bad = ~np.isfinite(vals)
        if np.any(bad):
            ax.plot(pos[bad], np.zeros(int(bad.sum())), 'x', color=color, ms=8, mew=2)
    ax.set_xticks(x, list(sequences), fontsize=8)
    ax.set_ylabel('RMS ATE [m]')
    ax.set_title(f'{title}; x = diverged', fontsize=9)
    ax.grid(alpha=0.3, axis='y')
    ax.legend(fontsize=7)
    _save(fig, path)


def plot_robustness(
    levels: Sequence[float],
    curves: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    path: Path,
    xlabel: str = 'swapped track proportion',
    title: str = 'ATE against corruption',
) -> None:
    """Mean RMS ATE with a +-1 std band against the corruption level, one curve per config.

    Args:
        levels: Corruption levels (x axis), shape (L,).
        curves: Configuration -> (mean ATE (L,), std ATE (L,)) [m]; NaN where all diverged.
        path: Output PNG.
        xlabel: Label of the x axis.
        title: Plot title.
    """
    fig = _figure(5.5, 3.8)
    ax = fig.subplots()
    x = np.asarray(levels, dtype=np.float64)
    for name, (mean, std) in curves.items():
        m = np.asarray(mean, dtype=np.float64)
        s = np.asarray(std, dtype=np.float64)
        (line,) = ax.plot(x, m, 'o-', label=name)
        ax.fill_between(x, m - s, m + s, alpha=0.2, color=line.get_color())
    ax.set_xlabel(xlabel)
    ax.set_ylabel('RMS ATE [m]')
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)
