"""The track store: feature tracks by id, and which of them a frame's visual update uses.

Tracks are not in the filter state (MSCKF family, docs/METHOD.md §4): each live track
collects its observations here until it ends or reaches the maximum length, when it becomes
a candidate for one visual update and is dropped after it has been tried.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from adf_vio.vio.options import VisualOptions
from adf_vio.vio.update import Track

Array = npt.NDArray[np.float64]

__all__ = ['TrackStore']


class TrackStore:
    """Feature tracks by id (``tracks``), as the front end's ids continue them."""

    def __init__(self) -> None:
        self.tracks: dict[int, Track] = {}

    def add_frame(self, frame: int, ids: list[int], left: Array, right: Array) -> set[int]:
        """Append frame ``frame``'s observations (normalised left / right points, (N, 2));
        new ids start tracks. Returns the ids present in this frame."""
        tracks = self.tracks
        for tid, obs_l, obs_r in zip(ids, list(left), list(right), strict=True):
            tr = tracks.get(tid)
            if tr is None:
                tr = tracks[tid] = Track([], [], [])
            tr.frames.append(frame)
            tr.left.append(obs_l)
            tr.right.append(obs_r)
        return set(ids)

    def candidates(self, frame: int, present: set[int], visual: VisualOptions) -> list[int]:
        """Ids of the tracks to try at this frame, longest first: ended tracks and tracks at
        the maximum length (shorter while starting: the first updates come after a few
        frames instead of ``max_track_length``). Ended tracks too short to use are dropped;
        a long track left over by the per-frame cap stays and comes first next frame."""
        max_len = min(visual.max_track_length, max(visual.min_observations, frame // 2 + 1))
        cand_ids: list[int] = []
        for tid in list(self.tracks):
            tr = self.tracks[tid]
            ended = tid not in present
            if ended or len(tr.frames) >= max_len:
                if len(tr.frames) >= visual.min_observations:
                    cand_ids.append(tid)
                elif ended:
                    del self.tracks[tid]
        cand_ids.sort(key=lambda t: -len(self.tracks[t].frames))
        return cand_ids

    def drop_tried(self, cand_ids: list[int], n_tried: int, present: set[int]) -> None:
        """Drop the first ``n_tried`` candidates (used or rejected) and every ended one."""
        for k, tid in enumerate(cand_ids):
            if k < n_tried or tid not in present:
                del self.tracks[tid]
