"""Health checks after each frame: a bad state or a long loss of tracks asks for a reset."""

from __future__ import annotations

import numpy as np

from adf_vio.vio.options import HealthOptions
from adf_vio.vio.state import D_IMU, P_, FilterState

__all__ = ['HealthMonitor']


class HealthMonitor:
    """Checks the filter state and the track count frame by frame (``options.health``)."""

    def __init__(self, options: HealthOptions) -> None:
        self.options = options
        #: Stamp of the first frame of the current loss of tracks (None: tracking).
        self.lost_since: int | None = None

    @property
    def lost(self) -> bool:
        """Fewer than ``min_tracks`` tracks since an earlier frame."""
        return self.lost_since is not None

    def check(self, state: FilterState, stamp_ns: int, n_tracks: int) -> str:
        """Why the filter must be reset after this frame ('' when it need not)."""
        h = self.options
        reason = ''
        diag = np.diag(state.P)
        if not (np.all(np.isfinite(state.x)) and np.all(np.isfinite(diag))):
            reason = 'non-finite state or covariance'
        elif diag.min() < -1e-9 or np.any(np.diag(state.P[:D_IMU, :D_IMU])[:6] <= 0):
            reason = 'covariance not positive definite'
        elif np.sqrt(diag[P_].max()) > h.max_position_std:
            reason = f'position std above {h.max_position_std} m'
        if n_tracks < h.min_tracks:
            if self.lost_since is None:
                self.lost_since = stamp_ns
            elif (stamp_ns - self.lost_since) * 1e-9 > h.max_lost_s and not reason:
                reason = f'fewer than {h.min_tracks} tracks for {h.max_lost_s} s'
        else:
            self.lost_since = None
        return reason
