"""The hard image variant: per-camera exposure, vignetting, rotation motion blur, hardening."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adf_vio.sim import Photometric, SimSequence, make_sequence


@pytest.fixture(scope='module')
def seq() -> SimSequence:
    return make_sequence(None, duration=3.0, seed=0)


def test_exposure_steps_and_drift_differ_between_the_cameras(seq: SimSequence) -> None:
    hard = dataclasses.replace(seq, photometric=Photometric.hard(), _steps={})
    t = np.linspace(0.0, 3.0, 61)
    g0 = np.array([hard.gain(x, 0) for x in t])
    g1 = np.array([hard.gain(x, 1) for x in t])
    assert np.max(np.abs(g0 - g1)) > 0.05
    assert np.all((g0 > 0.4) & (g0 < 1.8))
    # plain: both cameras alike, 1
    assert seq.gain(1.0, 0) == seq.gain(1.0, 1) == 1.0


def test_hardening_a_plain_frame_equals_rendering_it_hard(seq: SimSequence) -> None:
    hard = dataclasses.replace(seq, photometric=Photometric.hard(), _steps={})
    j = 40  # in motion
    plain = seq.render_frame(j)
    rendered = hard.render_frame(j)
    hardened = hard.harden_frame(plain, j)
    for a, b, p in zip(
        (rendered.left, rendered.right),
        (hardened.left, hardened.right),
        (plain.left, plain.right),
        strict=True,
    ):
        diff = a.astype(float) - b.astype(float)
        # the same image up to the order of the lens blur and rounding (noise 3 each)
        assert abs(float(diff.mean())) < 1.0
        assert float(np.std(diff)) < 6.0
        # and not the plain one: darker corners (vignetting), blur, exposure
        assert np.std(a.astype(float) - p.astype(float)) > 4.0
    h, w = plain.left.shape
    corner = (slice(0, h // 8), slice(0, w // 8))
    centre = (slice(3 * h // 8, 5 * h // 8), slice(3 * w // 8, 5 * w // 8))
    ratio_plain = plain.left[corner].mean() / plain.left[centre].mean()
    ratio_hard = hardened.left[corner].mean() / hardened.left[centre].mean()
    assert ratio_hard < 0.9 * ratio_plain


def test_rotation_blur_smooths_a_moving_frame(seq: SimSequence) -> None:
    blurred = dataclasses.replace(
        seq, photometric=Photometric(blur=0.02, blur_method='rotation'), _steps={}
    )
    sharp = seq.render_frame(30).left.astype(float)
    soft = blurred.render_frame(30).left.astype(float)

    def energy(img: np.ndarray) -> float:
        return float(np.mean(np.abs(np.diff(img, axis=1))) + np.mean(np.abs(np.diff(img, axis=0))))

    assert energy(soft) < 0.95 * energy(sharp)
    assert abs(soft.mean() - sharp.mean()) < 3.0
    with pytest.raises(ValueError, match='blur_method'):
        Photometric(blur_method='smear')
