"""Careful linear algebra for covariances: symmetrise, Cholesky with jitter, solve, chi2 gate.

The filters never invert a matrix: every ``A^{-1} B`` is a Cholesky solve (dynamax
``utils/utils.py: psd_solve``), and every covariance returned is symmetrised.
"""

from __future__ import annotations

import functools
import logging

import numpy as np
import numpy.typing as npt
from scipy.linalg.lapack import dpotrf as _potrf
from scipy.linalg.lapack import dpotrs as _potrs
from scipy.special import chdtri

from adf_vio.errors import NumericalError

log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

#: Relative diagonal boosts tried, in order, when a plain Cholesky factorisation fails:
#: ``P + j * max(mean(diag(P)), tiny) * I`` for ``j`` in this tuple. The largest (1e-9 of the
#: average variance) is far below any variance a filter state carries, so the boost only
#: repairs round-off (a covariance that is PSD but numerically singular); a matrix that
#: needs more is reported as a :class:`~adf_vio.errors.NumericalError`.
JITTERS: tuple[float, ...] = (1e-15, 1e-13, 1e-11, 1e-9)


def symmetrize(P: Array) -> Array:
    """Return ``(P + P^T) / 2``.

    Args:
        P: Square matrix, shape (n, n), or a stack of them, shape (..., n, n).

    Returns:
        The symmetric part, same shape.
    """
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def cholesky_psd(P: Array, name: str = 'covariance') -> Array:
    """Lower Cholesky factor ``L`` with ``L L^T = P`` of a symmetric PSD matrix.

    Tries the plain factorisation (LAPACK ``dpotrf``, which reads the lower triangle) first;
    if it fails, retries on the symmetrised matrix with the documented diagonal boosts in
    :data:`JITTERS` (relative to the mean variance) before giving up.

    Args:
        P: Symmetric positive (semi-)definite matrix, shape (n, n).
        name: What ``P`` is, for the error message.

    Returns:
        Lower-triangular ``L``, shape (n, n).

    Raises:
        NumericalError: ``P`` is not finite, or not positive definite even after the
            largest boost.
    """
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        msg = f'{name}: expected a square matrix, got shape {P.shape}'
        raise NumericalError(msg)
    if not np.all(np.isfinite(P)):
        msg = f'{name}: Cholesky failed, the matrix has non-finite entries'
        raise NumericalError(msg)
    L, info = _potrf(P, lower=1, clean=1)
    if info == 0:
        out: Array = L
        return out
    Ps = symmetrize(P)
    n = P.shape[0]
    scale = max(float(np.mean(np.abs(np.diag(Ps)))) if n else 0.0, 1e-300)
    for j in JITTERS:
        L, info = _potrf(Ps + (j * scale) * np.eye(n), lower=1, clean=1)
        if info == 0:
            log.debug('%s: Cholesky needed a relative diagonal boost of %g', name, j)
            return np.asarray(L, dtype=np.float64)
    eig_min = float(np.linalg.eigvalsh(Ps).min()) if n else 0.0
    msg = (
        f'{name}: Cholesky failed, the {n}x{n} matrix is not positive definite '
        f'(smallest eigenvalue {eig_min:.3g}, even with a {JITTERS[-1]:g} relative boost)'
    )
    raise NumericalError(msg)


def psd_solve(A: Array, B: Array, name: str = 'matrix') -> Array:
    """Solve ``A X = B`` for a symmetric positive definite ``A`` through its Cholesky factor.

    Args:
        A: SPD matrix, shape (n, n).
        B: Right-hand side, shape (n,) or (n, k).
        name: What ``A`` is, for the error message.

    Returns:
        ``X = A^{-1} B``, same shape as ``B``.

    Raises:
        NumericalError: ``A`` is not positive definite (see :func:`cholesky_psd`).
    """
    return cho_solve(cholesky_psd(A, name), B)


def cho_solve(L: Array, B: Array) -> Array:
    """Solve ``(L L^T) X = B`` given the lower Cholesky factor ``L`` (LAPACK ``dpotrs``).

    Args:
        L: Lower-triangular factor, shape (n, n).
        B: Right-hand side, shape (n,) or (n, k).

    Returns:
        ``X``, same shape as ``B``.
    """
    X, info = _potrs(L, B, lower=1)
    if info != 0:  # pragma: no cover - only for malformed arguments
        msg = f'cho_solve: LAPACK dpotrs failed with info={info}'
        raise NumericalError(msg)
    out: Array = X
    return out


@functools.lru_cache(maxsize=1024)
def chi2_threshold(dof: int, prob: float = 0.95) -> float:
    """The ``prob`` quantile of the chi-square distribution with ``dof`` degrees of freedom.

    Cached per ``(dof, prob)``. scipy.special's inverse of the complemented CDF, which equals
    ``scipy.stats.chi2.ppf`` to 4e-15 relative (dof 1-199): importing scipy.stats would add
    ~34 MB of resident memory and 0.25 s of start-up to every process.

    Args:
        dof: Degrees of freedom (the measurement dimension), >= 1.
        prob: Gate probability in (0, 1); HybVIO uses 0.95.

    Returns:
        The threshold ``t`` with ``P(chi2_dof <= t) = prob``.

    Raises:
        ValueError: ``dof < 1`` or ``prob`` outside (0, 1).
    """
    if dof < 1 or not 0.0 < prob < 1.0:
        msg = f'chi2 gate: need dof >= 1 and 0 < prob < 1, got dof={dof}, prob={prob}'
        raise ValueError(msg)
    return float(chdtri(dof, 1.0 - prob))


def chi2_gate(nis: float, dof: int, prob: float = 0.95) -> bool:
    """Innovation test: accept when ``nis = v^T S^{-1} v`` is below the chi-square quantile.

    Args:
        nis: Normalised innovation squared of a measurement.
        dof: Measurement dimension.
        prob: Gate probability (0.95 = reject the 5 % least likely).

    Returns:
        True when the measurement passes the gate.
    """
    return bool(nis <= chi2_threshold(dof, prob))
