"""One frame's visual updates: the candidate tracks in turn, each linearised, gated, applied.

HybVIO's rule (docs/METHOD.md §4): one update per track, longest first, a chi-square gate
(``visual.chi2_prob``), at most ``visual.max_updates`` successful updates a frame. With
``visual.batch_linearize`` every candidate is linearised at the frame's prior state in one
batch and each later update corrects its innovation to first order, ``r0 - H0 (x - x_prior)``;
the EKF updates then write the covariance once, after the last one (:class:`SequentialEkf`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from adf_vio.vio.calib import CalibrationLayout, effective_rig, extrinsic_columns
from adf_vio.vio.options import VisualOptions
from adf_vio.vio.state import FilterState
from adf_vio.vio.update import (
    Rig,
    SequentialEkf,
    Track,
    TrackMeasurement,
    drift_noise,
    ekf_update_linear,
    gate_threshold,
    linearize_track,
    linearize_tracks,
    ukf_update,
)

__all__ = ['VisualResult', 'frame_visual_options', 'visual_updates']


@dataclass
class VisualResult:
    """What a frame's visual updates did.

    Attributes:
        n_updates: Tracks that passed the gate.
        n_rejected: Tracks linearised and rejected by the gate.
        n_tried: Candidates looked at (the first ``n_tried`` of the list).
        seq: The open batched EKF update (None unless batched EKF): the zero-velocity
            update joins it before :meth:`SequentialEkf.finish`.
    """

    n_updates: int
    n_rejected: int
    n_tried: int
    seq: SequentialEkf | None


def frame_visual_options(visual: VisualOptions, frame: int) -> VisualOptions:
    """The visual options at frame ``frame``. While starting (in motion, the velocity is
    still unknown) the trail poses can be off by centimetres per frame or more, so for the
    first ``startup_frames`` there is no reprojection check (the chi-square gate remains),
    and each candidate is linearised at the state the updates before it left instead of all
    at the frame's prior: from a prior 2 m/s off, a batch linearised at the prior took the
    velocity std from 2 to 0.16 m/s in one frame with the error still 1.4 m/s, and the gate
    then rejected every later track; one at a time, the error was 0.05 m/s after that frame
    (V1_02_medium projections, seed 1)."""
    if frame <= visual.startup_frames:
        return dataclasses.replace(visual, max_reprojection_px=float('inf'), batch_linearize=False)
    return visual


def visual_updates(
    st: FilterState,
    cands: list[Track],
    rig: Rig,
    vo: VisualOptions,
    *,
    sigma: float,
    drift: float,
    use_ukf: bool,
    calib: CalibrationLayout | None = None,
) -> VisualResult:
    """Update ``st`` with the candidate tracks in order (moment matching with ``use_ukf``).

    Args:
        st: The filter state, updated in place.
        cands: The candidate tracks, in the order to try them.
        rig: The stereo extrinsics.
        vo: The frame's visual options (:func:`frame_visual_options`).
        sigma: Pixel noise std in normalised coordinates [-].
        drift: Track drift std per frame in normalised coordinates [-].
        use_ukf: Moment-matching update instead of the EKF's.
        calib: Where the online calibration states are (:mod:`adf_vio.vio.calib`): with the
            extrinsics estimated, the tracks are linearised with the corrected rig and get
            the correction's columns; the moment-matching update composes it at each point.
    """
    ext = calib is not None and calib.ext >= 0

    def linearize(tr: Track) -> TrackMeasurement | str:
        if not ext:
            return linearize_track(tr, st, rig, vo)
        assert calib is not None
        rig_e = effective_rig(st, calib, rig)
        meas = linearize_track(tr, st, rig_e, vo)
        return meas if isinstance(meas, str) else extrinsic_columns(meas, st, calib, rig_e)

    if vo.batch_linearize:
        cands = cands[: vo.max_updates + vo.spare_candidates]
        x_prior = st.x.copy()
        if ext:
            assert calib is not None
            rig_e = effective_rig(st, calib, rig)
            lin = [
                m if isinstance(m, str) else extrinsic_columns(m, st, calib, rig_e)
                for m in linearize_tracks(cands, st, rig_e, vo)
            ]
        else:
            lin = linearize_tracks(cands, st, rig, vo)
    seq = SequentialEkf(st) if vo.batch_linearize and not use_ukf else None
    n_up = n_rej = n_tried = 0
    for k, tr in enumerate(cands):
        if n_up >= vo.max_updates:
            break
        n_tried = k + 1
        meas = lin[k] if vo.batch_linearize else linearize(tr)
        if isinstance(meas, str):
            continue
        noise = None
        if vo.track_drift > 0.0:
            noise = drift_noise(meas, st.slot_frame, sigma, drift)
        if use_ukf:
            nis = ukf_update(st, meas, rig, vo, sigma, noise=noise)
        elif seq is not None:
            r0 = meas.r0 - meas.H0 @ (st.x[meas.cols] - x_prior[meas.cols])
            nis = seq.update(r0, meas.H0, meas.cols, sigma, prob=vo.chi2_prob, noise=noise)
        else:
            nis = ekf_update_linear(
                st, meas.r0, meas.H0, meas.cols, sigma, prob=vo.chi2_prob, noise=noise
            )
        if np.isfinite(nis) and nis <= gate_threshold(meas.r0.shape[0], vo.chi2_prob):
            n_up += 1
        else:
            n_rej += 1
    return VisualResult(n_up, n_rej, n_tried, seq)
