"""Numerical Jacobians by central differences, and a check of analytic Jacobians against them."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from adf_vio.errors import NumericalError
from adf_vio.gaussian.cubature import BatchFn

Array = npt.NDArray[np.float64]


def numerical_jacobian(f: BatchFn, x: Array, step: float | None = None) -> Array:
    """Jacobian ``J = df/dx`` at ``x`` by central differences, in one batched call of ``f``.

    ``J[:, j] = (f(x + h_j e_j) - f(x - h_j e_j)) / (2 h_j)`` with
    ``h_j = step * max(1, |x_j|)``; the default ``step = eps^(1/3) ~ 6e-6`` balances
    truncation (O(h^2)) and round-off (O(eps / h)) errors, giving about 1e-10 relative
    accuracy for smooth ``f``.

    Args:
        f: Function vectorised over rows, (N, n) -> (N, k).
        x: Point, shape (n,).
        step: Relative step; default ``eps^(1/3)``.

    Returns:
        ``J``, shape (k, n).

    Raises:
        ValueError: ``f`` returned an array of the wrong shape.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    h0 = float(np.finfo(np.float64).eps ** (1.0 / 3.0)) if step is None else step
    h = h0 * np.maximum(1.0, np.abs(x))
    D = np.diag(h)
    X = np.concatenate([x[None, :] + D, x[None, :] - D], axis=0)
    Y = np.asarray(f(X), dtype=np.float64)
    if Y.ndim != 2 or Y.shape[0] != 2 * n:
        msg = f'numerical_jacobian: f must map ({2 * n}, {n}) to ({2 * n}, k), got {Y.shape}'
        raise ValueError(msg)
    J: Array = ((Y[:n] - Y[n:]) / (2.0 * h[:, None])).T
    return J


def check_jacobian(
    f: BatchFn,
    J: Array,
    x: Array,
    *,
    rtol: float = 1e-5,
    atol: float = 1e-7,
    name: str = 'jacobian',
) -> float:
    """Compare an analytic Jacobian with :func:`numerical_jacobian` at ``x``.

    Args:
        f: Function vectorised over rows, (N, n) -> (N, k).
        J: The analytic Jacobian at ``x``, shape (k, n).
        x: Point, shape (n,).
        rtol: Relative tolerance (to ``max(1, max |J_num|)``).
        atol: Absolute tolerance.
        name: What ``J`` is, for the error message.

    Returns:
        The largest absolute difference.

    Raises:
        NumericalError: The Jacobians differ by more than ``atol + rtol * scale`` or have
            different shapes; the message names the worst entry.
    """
    Jn = numerical_jacobian(f, x)
    J = np.asarray(J, dtype=np.float64)
    if J.shape != Jn.shape:
        msg = f'{name}: shape {J.shape} but the numerical Jacobian has shape {Jn.shape}'
        raise NumericalError(msg)
    err = np.abs(J - Jn)
    worst = float(err.max()) if err.size else 0.0
    scale = max(1.0, float(np.abs(Jn).max()) if Jn.size else 1.0)
    if worst > atol + rtol * scale:
        i, j = np.unravel_index(int(np.argmax(err)), err.shape)
        msg = (
            f'{name}: entry ({i}, {j}) is {J[i, j]:.6g} but the numerical Jacobian '
            f'gives {Jn[i, j]:.6g} (difference {worst:.3g})'
        )
        raise NumericalError(msg)
    return worst
