"""Figures of the 2D SLAM study: RMSE vs level (the paper's Figs. 3-4) and a frame strip (Fig. 2).

matplotlib with the Agg backend (no display needed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from adf_vio.sim.slam2d import (
    CHI2_2D_95,
    METHODS,
    FilterRun,
    LevelSummary,
    Slam2dConfig,
    World,
)

Array = npt.NDArray[np.float64]

COLORS = {'ekf': '#d62728', 'ukf': '#1f77b4'}
LABELS = {'ekf': 'EKF (linearisation)', 'ukf': 'UKF (moment matching)'}
XLABELS = {
    'init-noise': 'variance of the initial feature corruption [m$^2$]',
    'swap': 'proportion of swapped observations',
}


def plot_rmse(study: str, summary: Sequence[LevelSummary], path: Path) -> None:
    """RMSE of the path and of the map vs level, mean +- std over the runs, per method.

    Args:
        study: ``'init-noise'`` (log x axis) or ``'swap'``.
        summary: From :func:`adf_vio.sim.slam2d.summarize`.
        path: PNG to write.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for ax, what in zip(axes, ('path', 'map'), strict=True):
        for method in METHODS:
            rows = [s for s in summary if s.method == method]
            x = np.array([s.level for s in rows])
            mean = np.array([getattr(s, f'{what}_mean') for s in rows])
            std = np.array([getattr(s, f'{what}_std') for s in rows])
            if study == 'swap':
                x = 100.0 * x
            shift = 1.03 if method == 'ukf' else 1 / 1.03
            xs = x * shift if study == 'init-noise' else x + (0.12 if method == 'ukf' else -0.12)
            ax.errorbar(
                xs,
                mean,
                yerr=std,
                color=COLORS[method],
                marker='o',
                ms=4,
                capsize=3,
                label=LABELS[method],
            )
        if study == 'init-noise':
            ax.set_xscale('log')
            ax.set_xlabel(XLABELS[study])
        else:
            ax.set_xlabel('swapped observations [%]')
        ax.set_ylabel(f'{what} RMSE [m]')
        ax.set_title(f'{what} RMSE after similarity alignment')
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)
    runs = max((s.runs for s in summary), default=0)
    axes[0].legend(loc='upper left')
    fig.suptitle(f'2D SLAM, study {study}: mean +- std over {runs} runs per level')
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ellipse(mean: Array, cov: Array, n: int = 48) -> Array:
    """95 % ellipse points of a 2-D Gaussian, shape (n, 2)."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    t = np.linspace(0.0, 2.0 * math.pi, n)
    circle = np.c_[np.cos(t), np.sin(t)]
    radii = np.sqrt(CHI2_2D_95 * np.clip(vals, 0.0, None))
    out: Array = mean + (circle * radii) @ vecs.T
    return out


def plot_frames(
    world: World,
    runs: dict[str, FilterRun],
    cfg: Slam2dConfig,
    frames: Sequence[int],
    *,
    title: str,
    path: Path,
) -> None:
    """A strip of frames per method: the estimate so far, features with their 95 % ellipses.

    Args:
        world: The ground truth.
        runs: Per method, a :class:`FilterRun` with its covariances kept.
        cfg: The configuration (field of view).
        frames: Step indices to draw.
        title: Figure title.
        path: PNG to write.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    nm, nf = len(runs), len(frames)
    fig, axes = plt.subplots(
        nm, nf, figsize=(2.9 * nf, 3.0 * nm), squeeze=False, constrained_layout=True
    )
    lim = 1.2 * cfg.path_radius
    half_fov = math.atan(cfg.image_half_width / cfg.focal)
    for row, (method, run) in enumerate(runs.items()):
        for col, k in enumerate(frames):
            ax = axes[row, col]
            m, P = run.means[k], run.covs[k]
            ax.plot(*world.poses[:, :2].T, color='0.8', lw=0.8)
            ax.plot(*world.features.T, 'kx', ms=4)
            ax.plot(*run.means[: k + 1, :2].T, color=COLORS[method], lw=1.0)
            for i in range(cfg.n_features):
                mi = m[3 + 2 * i : 5 + 2 * i]
                Pi = P[3 + 2 * i : 5 + 2 * i, 3 + 2 * i : 5 + 2 * i]
                ax.plot(*_ellipse(mi, Pi).T, color=COLORS[method], lw=0.6, alpha=0.8)
                ax.plot(*mi, '.', color=COLORS[method], ms=3)
            p, th = world.poses[k, :2], world.poses[k, 2]
            reach = 0.5 * lim
            for side in (-1.0, 1.0):
                a = th + math.pi / 2 - side * half_fov  # optical axis = R(theta) e_2
                ax.plot(
                    [p[0], p[0] + reach * math.cos(a)],
                    [p[1], p[1] + reach * math.sin(a)],
                    color='0.5',
                    lw=0.6,
                    ls='--',
                )
            ax.plot(*m[:2], 'o', color=COLORS[method], ms=4)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_aspect('equal')
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f'{method.upper()}  step {k + 1}/{len(world.poses)}', fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
