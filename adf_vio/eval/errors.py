"""Errors of the evaluation: trajectories that cannot be associated or aligned."""

from __future__ import annotations

from adf_vio.errors import DataError, NumericalError


class AssociationError(DataError):
    """Two trajectories share too few time stamps (within the tolerance) to be compared."""


class AlignmentError(NumericalError):
    """The Umeyama alignment is degenerate (too few or collinear positions)."""
