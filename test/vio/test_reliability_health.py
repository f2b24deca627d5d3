"""Issue 8, filter health: the covariance stays symmetric and positive definite for 10 minutes.

600 s of the mini simulation (test/vio/vio_minisim.py: an analytic 3D figure with rotation about
every axis, IMU with white noise and constant biases, projected landmarks with finite track
lives) drive the real Estimator through ``feed_imu`` / ``feed_features`` (no rendering, no front
end). The test runs at 100 Hz IMU and 10 Hz frames with 50 tracks to fit the test budget
(~35 s); the full EuRoC rates (200 Hz, 20 Hz, 100 tracks) and both predictions are the
benchmark::

    python test/vio/test_reliability_health.py --duration 600

At every frame after the update the whole covariance is checked: symmetric (to rounding,
relative to its largest entry) and, in error-state coordinates, positive definite.

Error-state coordinates: each quaternion's 4 covariance rows become the world-frame rotation
vector ``dtheta = 2 Omega(q)[:, 1:]^T dq`` (as in ``FilterState.pose_covariance``), because a
unit quaternion's covariance is singular along ``q`` by construction; and the trail slot just
written by ``augment`` is left out, being an exact copy of the current pose (HybVIO's
augmentation makes it perfectly correlated with it until the next IMU step).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest
import vio_minisim as ms

from adf_vio.geometry.quaternion import quat_right
from adf_vio.vio.estimator import Estimator
from adf_vio.vio.options import Options
from adf_vio.vio.state import D_IMU, D_SLOT, Q_, FilterState

Array = npt.NDArray[np.float64]


def error_state_covariance(st: FilterState, skip_slot: int | None) -> Array:
    """``T P T^T``: quaternions as rotation vectors, ``skip_slot`` left out.

    Returns:
        Shape (21 + 6 S', 21 + 6 S'), S' the slots kept.
    """
    blocks: list[tuple[int, Array]] = []  # (first state index, map of that block)
    q = st.x[Q_]
    imu = np.zeros((D_IMU - 1, D_IMU))
    imu[:6, :6] = np.eye(6)
    imu[6:9, 6:10] = 2.0 * quat_right(q)[:, 1:].T
    imu[9:, 10:] = np.eye(D_IMU - 10)  # T_a, b_a, b_w, c_a
    blocks.append((0, imu))
    for j in range(st.n_slots):
        if j == skip_slot:
            continue
        s = D_IMU + D_SLOT * j
        m = np.zeros((6, D_SLOT))
        m[:3, :3] = np.eye(3)
        m[3:, 3:7] = 2.0 * quat_right(st.x[s + 3 : s + 7])[:, 1:].T
        blocks.append((s, m))
    T = np.zeros((sum(b.shape[0] for _, b in blocks), st.n))
    r = 0
    for s, b in blocks:
        T[r : r + b.shape[0], s : s + b.shape[1]] = b
        r += b.shape[0]
    return T @ st.P @ T.T


@dataclass
class HealthRun:
    frames: int
    checked: int
    max_asymmetry: float  # max |P - P^T| / max |P|
    min_eig: float  # smallest eigenvalue of the error-state covariance
    min_eig_ratio: float  # smallest min/max eigenvalue ratio
    max_position_std: float  # [m]
    final_error: float  # [m], position error after removing the start offset
    resets: int
    all_finite: bool
    cpu_s: float


def health_run(
    duration: float,
    *,
    prediction: str = 'ekf',
    rate: float = 100.0,
    frame_every: int = 10,
    max_tracks: int = 50,
    seed: int = 3,
) -> HealthRun:
    """Run the estimator on the mini simulation, checking P at every frame."""
    rng = np.random.default_rng(seed)
    calib = ms.calibration()
    seq = ms.add_imu_noise(
        ms.trajectory(duration, rate=rate),
        rng,
        calib,
        np.array([0.003, -0.002, 0.001]),
        np.array([0.05, -0.03, 0.04]),
    )
    est = Estimator(Options(prediction=prediction), calib, frontend=object())
    trk = ms.LandmarkTracker(calib, rng=rng, max_tracks=max_tracks)
    frames = checked = 0
    asym, min_eig, min_ratio, max_std = 0.0, np.inf, np.inf, 0.0
    finite = True
    offset: Array | None = None
    err = np.nan
    c0 = time.process_time()
    for k in range(len(seq.stamps_ns)):
        est.feed_imu(seq.imu(k))
        if k % frame_every:
            continue
        out = est.feed_features(int(seq.stamps_ns[k]), trk.frame(seq.p[k], seq.q[k]))
        if out is None:
            continue
        frames += 1
        finite &= bool(np.all(np.isfinite(out.position)))
        finite &= bool(np.all(np.isfinite(out.pose_covariance)))
        if offset is None:
            offset = seq.p[k] - out.position
        err = float(np.linalg.norm(out.position + offset - seq.p[k]))
        st = est.state
        assert st is not None
        if np.any(st.slot_frame < 0):
            continue  # unused slots are copies of the pose until the trail is full
        st.flush()
        P = st.P
        asym = max(asym, float(np.abs(P - P.T).max() / np.abs(P).max()))
        ev = np.linalg.eigvalsh(error_state_covariance(st, int(np.argmax(st.slot_frame))))
        min_eig = min(min_eig, float(ev[0]))
        min_ratio = min(min_ratio, float(ev[0] / ev[-1]))
        max_std = max(max_std, float(np.sqrt(np.diag(P)[:3].max())))
        checked += 1
    return HealthRun(
        frames,
        checked,
        asym,
        min_eig,
        min_ratio,
        max_std,
        err,
        est.reset_count,
        finite,
        time.process_time() - c0,
    )


@pytest.fixture(scope='module')
def ten_minutes() -> HealthRun:
    return health_run(600.0)


# The module's 10-minute run is this test's setup: ~35 s idle, 213 s seen at load 20.
@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_covariance_is_symmetric_and_positive_definite_over_ten_minutes(
    ten_minutes: HealthRun,
) -> None:
    r = ten_minutes
    assert r.frames >= 5990
    assert r.checked >= r.frames - 30
    assert r.all_finite
    assert r.resets == 0
    assert r.max_asymmetry < 1e-12
    assert r.min_eig > 0.0
    assert r.min_eig_ratio > 1e-14


def test_ten_minutes_of_filtering_neither_diverge_nor_collapse(ten_minutes: HealthRun) -> None:
    r = ten_minutes
    assert r.final_error < 2.0
    assert 1e-3 < r.max_position_std < 5.0


def test_the_check_detects_a_covariance_that_is_not_positive_definite() -> None:
    st = FilterState(2, 1)
    st.x[D_IMU + 3 :: D_SLOT] = 1.0  # identity slot quaternions
    st.P = np.eye(st.n)
    assert np.linalg.eigvalsh(error_state_covariance(st, None))[0] == pytest.approx(1.0)
    st.P[0, 0] = -1e-6
    assert np.linalg.eigvalsh(error_state_covariance(st, None))[0] < 0.0
    st.P[0, 0] = 1.0
    st.P[D_IMU : D_IMU + D_SLOT, D_IMU : D_IMU + D_SLOT] = 0.0  # slot 0 without variance
    assert np.linalg.eigvalsh(error_state_covariance(st, 1))[0] <= 0.0
    assert np.linalg.eigvalsh(error_state_covariance(st, 0))[0] == pytest.approx(1.0)


def main(argv: list[str] | None = None) -> int:
    """Benchmark: full EuRoC rates, both predictions; one line per run."""
    parser = argparse.ArgumentParser(description='filter health over a long synthetic run')
    parser.add_argument('--duration', type=float, default=600.0)
    args = parser.parse_args(argv)
    for pred in ('ekf', 'ukf'):
        r = health_run(args.duration, prediction=pred, rate=200.0, frame_every=10, max_tracks=100)
        print(
            f'{args.duration:g} s, 200 Hz IMU, 20 Hz frames, prediction {pred}: '
            f'{r.frames} frames, {r.checked} checked, max |P-P^T|/max|P| {r.max_asymmetry:.1e}, '
            f'min eig {r.min_eig:.2e}, min eig ratio {r.min_eig_ratio:.1e}, max position std '
            f'{r.max_position_std:.3f} m, final error {r.final_error:.3f} m, resets {r.resets}, '
            f'finite {r.all_finite}, CPU {r.cpu_s:.1f} s',
            flush=True,
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
