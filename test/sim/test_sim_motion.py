"""Spline motion and synthetic IMU: the noiseless IMU integrates back to the trajectory."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from adf_vio.errors import ConfigError, DataError
from adf_vio.io import Trajectory, default_calibration, read_trajectory
from adf_vio.sim.imu import synthesize_imu
from adf_vio.sim.motion import G_UP, SplineMotion, procedural_room_bounds
from adf_vio.sim.sequence import make_sequence


def _integrate_midpoint(
    motion: SplineMotion, stamps_s: np.ndarray, gyro: np.ndarray, accel: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Strapdown integration over pairs of samples: step 2h, mid sample as the midpoint."""
    R = motion.rotation_matrix(stamps_s[0])[0]
    v = motion.velocity(stamps_s[0])[0]
    p = motion.position(stamps_s[0])[0]
    n = (stamps_s.shape[0] - 1) // 2 * 2
    for i in range(0, n, 2):
        h = stamps_s[i + 2] - stamps_s[i]
        w, f = gyro[i + 1], accel[i + 1]
        a = R @ Rotation.from_rotvec(w * h / 2).as_matrix() @ f - G_UP
        p = p + v * h + 0.5 * a * h * h
        v = v + a * h
        R = R @ Rotation.from_rotvec(w * h).as_matrix()
    return p, v, R


def _errors(motion: SplineMotion, t_end: float, p, v, R) -> tuple[float, float, float]:
    dp = float(np.linalg.norm(p - motion.position(t_end)[0]))
    dv = float(np.linalg.norm(v - motion.velocity(t_end)[0]))
    R_true = motion.rotation_matrix(t_end)[0]
    dr = float(np.degrees(np.linalg.norm(Rotation.from_matrix(R.T @ R_true).as_rotvec())))
    return dp, dv, dr


def test_noiseless_200hz_imu_of_the_procedural_flight_integrates_back_to_its_ground_truth():
    seq = make_sequence(None, duration=6.0, seed=3, imu_noise=False, initial_bias=False)
    t = (seq.imu_stamps_ns - seq.motion.t0_ns) * 1e-9
    p, v, R = _integrate_midpoint(seq.motion, t, seq.imu.gyro, seq.imu.accel)
    t_end = t[(t.shape[0] - 1) // 2 * 2]
    dp, dv, dr = _errors(seq.motion, t_end, p, v, R)
    assert t_end > 5.9
    assert dp < 1e-3  # mm over 6 s, from the 200 Hz stream itself
    assert dv < 1e-3
    assert dr < 1e-2
    # And the motion really moves: an IMU that ignored it would be far off.
    assert np.linalg.norm(seq.motion.position(t_end)[0] - seq.motion.position(0.0)[0]) > 0.5


def test_noiseless_imu_along_a_real_euroc_flight_reproduces_it_to_the_millimetre(
    groundtruth_dir: Path,
):
    traj = read_trajectory(groundtruth_dir / 'MH_01_easy.txt')
    motion = SplineMotion.from_trajectory(traj, start=40.0, duration=8.0, source='MH_01')
    t = np.arange(0.0, 8.0 + 1e-9, 1.0 / 400.0)
    imu = synthesize_imu(motion, t, default_calibration().imu, noise=False)
    p, v, R = _integrate_midpoint(motion, t, imu.gyro, imu.accel)
    dp, dv, dr = _errors(motion, t[-1], p, v, R)
    assert dp < 1e-3
    assert dv < 1e-3
    assert dr < 1e-2
    # The spline follows the real flight closely (Vicon noise is sub-mm to mm).
    stamps = (traj.stamps_ns - motion.t0_ns) * 1e-9
    m = (stamps >= 0) & (stamps <= 8.0)
    err = np.linalg.norm(motion.position(stamps[m]) - traj.positions[m], axis=1)
    assert np.sqrt(np.mean(err**2)) < 3e-3
    assert float(np.max(np.linalg.norm(motion.velocity(t), axis=1))) > 0.3


def test_the_accelerometer_at_rest_reads_plus_g_on_the_up_axis():
    seq = make_sequence(None, duration=2.0, seed=0, imu_noise=False, initial_bias=False)
    # The procedural flight hovers for its first second, body x up (EuRoC's IMU mounting).
    accel = seq.imu.accel[:100]
    assert np.allclose(np.linalg.norm(accel, axis=1), 9.81, atol=1e-3)
    R0 = seq.motion.rotation_matrix(0.0)[0]
    assert np.allclose(R0 @ accel[0], [0.0, 0.0, 9.81], atol=1e-3)
    assert accel[0, 0] > 9.8
    assert np.allclose(seq.imu.gyro[:100], 0.0, atol=1e-4)


def test_imu_noise_and_bias_walks_follow_the_calibrated_densities():
    cal = default_calibration()
    motion = SplineMotion.procedural(20.0, seed=1)
    t = np.arange(0.0, 20.0, 1.0 / cal.imu.rate_hz)
    rng = np.random.default_rng(5)
    noisy = synthesize_imu(motion, t, cal.imu, rng)
    exact = synthesize_imu(motion, t, cal.imu, noise=False)
    white_g = noisy.gyro - exact.gyro - noisy.gyro_bias
    white_a = noisy.accel - exact.accel - noisy.accel_bias
    sg = cal.imu.gyro_noise_density * np.sqrt(cal.imu.rate_hz)
    sa = cal.imu.accel_noise_density * np.sqrt(cal.imu.rate_hz)
    assert np.std(white_g) == pytest.approx(sg, rel=0.03)
    assert np.std(white_a) == pytest.approx(sa, rel=0.03)
    steps = np.diff(noisy.accel_bias, axis=0)
    assert np.std(steps) == pytest.approx(cal.imu.accel_random_walk / np.sqrt(200.0), rel=0.03)
    with pytest.raises(ValueError, match='random generator is needed'):
        synthesize_imu(motion, t, cal.imu, None)


def test_the_same_seed_gives_the_same_imu_and_another_seed_does_not():
    a = make_sequence(None, duration=1.0, seed=4)
    b = make_sequence(None, duration=1.0, seed=4)
    c = make_sequence(None, duration=1.0, seed=5)
    assert np.array_equal(a.imu.accel, b.imu.accel)
    assert not np.allclose(a.imu.accel, c.imu.accel)


def test_the_procedural_flight_is_drone_like_and_stays_inside_its_room():
    motion = SplineMotion.procedural(60.0, seed=0)
    t = np.arange(0.0, 60.0, 0.05)
    speed = np.linalg.norm(motion.velocity(t), axis=1)
    assert 0.4 < np.median(speed) < 1.2
    assert speed.max() < 2.5
    z = motion.position(t)[:, 2]
    assert z.max() - z.min() > 0.5
    yaw_rate = np.abs(motion.angular_velocity(t))
    assert yaw_rate.max() > 0.2
    lo, hi = procedural_room_bounds()
    pos = motion.position(t)
    assert np.all(pos > lo + 0.5)
    assert np.all(pos < hi - 0.5)


def _trajectory(n: int, stamps: np.ndarray | None = None) -> Trajectory:
    st = np.arange(n, dtype=np.int64) * 5_000_000 if stamps is None else stamps
    q = np.tile([1.0, 0.0, 0.0, 0.0], (st.shape[0], 1))
    return Trajectory(st, np.zeros((st.shape[0], 3)), q)


def test_windows_outside_the_trajectory_and_bad_trajectories_are_rejected():
    traj = _trajectory(2001)  # 10 s
    with pytest.raises(DataError, match='outside the trajectory'):
        SplineMotion.from_trajectory(traj, start=5.0, duration=6.0, source='f.txt')
    with pytest.raises(DataError, match=r'f\.txt: only 5 poses'):
        SplineMotion.from_trajectory(_trajectory(5), source='f.txt')
    stamps = np.arange(50, dtype=np.int64) * 5_000_000
    stamps[10] = stamps[9]
    with pytest.raises(DataError, match='not strictly increasing'):
        SplineMotion.from_trajectory(_trajectory(50, stamps), source='f.txt')
    gappy = np.r_[np.arange(20), np.arange(2000, 2020)].astype(np.int64) * 5_000_000
    with pytest.raises(DataError, match='cannot fit a position spline'):
        SplineMotion.from_trajectory(_trajectory(40, gappy), source='f.txt')
    with pytest.raises(DataError, match='duration must be positive'):
        make_sequence(None, duration=0.0)
    cal = default_calibration()
    T = np.eye(4)
    T[0, 3] = 0.1
    moved = dataclasses.replace(cal, imu=dataclasses.replace(cal.imu, T_BS=T))
    with pytest.raises(ConfigError, match='IMU must be the body frame'):
        make_sequence(None, duration=1.0, calibration=moved)
