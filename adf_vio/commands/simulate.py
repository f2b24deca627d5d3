"""``adf-vio simulate``: generate a synthetic EuRoC-like sequence (ASL folder + bag).

Writes into ``--out DIR``:

- ``DIR/mav0``: EuRoC ASL folder (cam0, cam1 PNGs and CSVs, imu0, sensor.yaml files,
  ``state_groundtruth_estimate0/data.csv`` with the body ground truth at 200 Hz);
- ``DIR/<name>_bag``: a ROS 2 bag (sqlite3, or mcap with ``--storage mcap``) with
  ``/cam0/image_raw``, ``/cam1/image_raw`` (sensor_msgs/Image mono8), ``/imu0``
  (sensor_msgs/Imu) and the ground truth (nav_msgs/Odometry); ``--ros1`` writes
  ``DIR/<name>.bag`` instead, ``--no-bag`` none;
- ``DIR/truth.npz``: the true scene (room, boxes), camera poses per frame and IMU biases
  (and ``accel_markov``, the slow accelerometer error of ``--accel-markov``).

``<name>`` is the trajectory file's stem, or ``procedural`` for the built-in flight.

With ``--imu IMU_CSV`` (a recorded IMU of the trajectory's flight, e.g. EuRoC's
``imu0/data.csv``) the sequence is semi-real: the recorded samples are written as they are,
the stereo frames are rendered along the trajectory at every 10th IMU stamp, in the IMU frame
(the rotation and time offset between the trajectory's body and the IMU are estimated from the
gyro first, and printed).
"""

from __future__ import annotations

import argparse

HELP = 'generate a synthetic EuRoC-like stereo-inertial sequence (ASL folder + bag)'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's arguments."""
    parser.add_argument('--out', required=True, help='output folder (created)')
    parser.add_argument(
        '--trajectory',
        help='ground-truth trajectory to follow (TUM .txt or EuRoC state .csv); '
        'default: a built-in procedural drone flight',
    )
    parser.add_argument(
        '--imu',
        metavar='IMU_CSV',
        help="a recorded IMU of the trajectory's flight (EuRoC imu0/data.csv or an ASL folder): "
        'semi-real sequence with these samples as they are (needs --trajectory)',
    )
    parser.add_argument(
        '--start', type=float, default=0.0, help="window start after the trajectory's start [s]"
    )
    parser.add_argument('--duration', type=float, default=30.0, help='window length [s]')
    parser.add_argument('--seed', type=int, default=0, help='seed of noise, scene and flight')
    parser.add_argument(
        '--imu-seed',
        type=int,
        metavar='K',
        help="seed of the synthetic IMU's error (white noise, biases, vibration) instead of "
        '--seed: another draw of the IMU along the same flight and images',
    )
    parser.add_argument(
        '--calibration', help='calibration YAML or EuRoC mav0 folder (default: packaged EuRoC)'
    )
    parser.add_argument('--storage', choices=['sqlite3', 'mcap'], default='sqlite3')
    parser.add_argument('--ros1', action='store_true', help='write a ROS 1 .bag instead')
    parser.add_argument('--no-bag', action='store_true', help='write only the ASL folder')
    parser.add_argument(
        '--no-imu-noise',
        action='store_true',
        help='exact IMU (no white noise, no bias walk, no vibration; an --accel-markov error '
        'is still added)',
    )
    parser.add_argument(
        '--no-vibration',
        action='store_true',
        help="no rotor vibration on the synthetic IMU (by default a real MAV's, fitted to EuRoC "
        'V1_01_easy)',
    )
    parser.add_argument(
        '--accel-markov',
        type=float,
        nargs=2,
        metavar=('STD', 'TAU'),
        help='add a slow, bounded accelerometer error to the synthetic IMU: a first-order '
        'Gauss-Markov process of this std [m/s^2] and time constant [s] per axis (the error '
        "the estimator's noise.accel_markov_* model; e.g. 0.05 5)",
    )
    parser.add_argument(
        '--noise', type=float, default=0.0, help='image noise standard deviation [grey levels]'
    )
    parser.add_argument(
        '--exposure', type=float, default=0.0, help='exposure change amplitude (0.3: +-30%%)'
    )
    parser.add_argument('--blur', type=float, default=0.0, help='motion blur exposure time [s]')
    parser.add_argument(
        '--time-offset',
        type=float,
        default=0.0,
        metavar='SEC',
        help='stamp the images SEC earlier than the (IMU clock) time they are rendered at: '
        'a camera-IMU time offset td = +SEC [s]',
    )
    parser.add_argument(
        '--extrinsic-error',
        type=float,
        nargs=6,
        metavar=('RX', 'RY', 'RZ', 'TX', 'TY', 'TZ'),
        help="a body-frame error E of both cameras' T_BS in the sensor files (rotation from "
        "the x-y-z Euler angles in degrees, as scipy's from_euler('xyz'), translation in "
        'metres): the files get E T_BS_true, the images are rendered with T_BS_true',
    )
    parser.add_argument('--overwrite', action='store_true', help='replace an existing DIR/mav0')


def run(args: argparse.Namespace) -> int:
    """Generate and write the sequence."""
    import logging
    import sys
    import time
    from pathlib import Path

    from tqdm import tqdm

    from adf_vio.io import AslWriter, BagWriter, ImuSample, load_calibration
    from adf_vio.sim.render import Photometric
    from adf_vio.sim.sequence import make_sequence

    log = logging.getLogger(__name__)
    _check_arguments(args)
    calibration = load_calibration(args.calibration) if args.calibration else None
    t_start = time.perf_counter()
    seq = make_sequence(
        args.trajectory,
        start=args.start,
        duration=args.duration,
        seed=args.seed,
        calibration=calibration,
        imu_noise=not args.no_imu_noise,
        photometric=Photometric(noise=args.noise, exposure=args.exposure, blur=args.blur),
        imu=args.imu,
        vibration=not args.no_vibration,
        imu_seed=args.imu_seed,
        accel_markov=tuple(args.accel_markov) if args.accel_markov else None,
        time_offset=args.time_offset,
        extrinsic_error=tuple(args.extrinsic_error) if args.extrinsic_error else None,
    )
    if seq.alignment is not None:
        print(seq.alignment.summary(), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bag_path: Path | None = None
    if not args.no_bag:
        bag_path = out / (f'{seq.name}.bag' if args.ros1 else f'{seq.name}_bag')
    bag = (
        BagWriter(
            bag_path, storage=args.storage, ros1=args.ros1, calibration=seq.sensor_calibration
        )
        if bag_path is not None
        else None
    )
    groundtruth = seq.groundtruth()
    n_frames = int(seq.frame_stamps_ns.shape[0])
    with AslWriter(out, seq.sensor_calibration, overwrite=args.overwrite) as asl:
        if bag is not None:
            bag.open()
        try:
            bar = tqdm(
                total=n_frames,
                unit='frame',
                desc='simulate',
                file=sys.stderr,
                disable=None,
                dynamic_ncols=True,
            )
            for item in seq.stream():
                if isinstance(item, ImuSample):
                    asl.write_imu(item)
                    if bag is not None:
                        bag.write_imu(item)
                else:
                    asl.write_stereo(item)
                    if bag is not None:
                        bag.write_stereo(item)
                    bar.update(1)
            bar.close()
            asl.write_groundtruth(groundtruth)
            if bag is not None:
                bag.write_groundtruth(groundtruth)
        finally:
            if bag is not None:
                bag.close()
    seq.save_truth(out / 'truth.npz')
    elapsed = time.perf_counter() - t_start
    log.info('wrote %s in %.1f s', out, elapsed)
    print(f'ASL folder:   {out / "mav0"}')
    if bag_path is not None:
        print(f'bag:          {bag_path}')
    print(f'truth:        {out / "truth.npz"}')
    print(
        f'{n_frames} stereo pairs, {seq.imu_stamps_ns.shape[0]} IMU samples, '
        f'{len(groundtruth)} ground-truth poses over {seq.duration:.2f} s; '
        f'{seq.scene.n_boxes} boxes; {elapsed:.1f} s ({elapsed / max(n_frames, 1):.3f} s/frame)'
    )
    return 0


def _check_arguments(args: argparse.Namespace) -> None:
    """Refuse values out of range; warn about arguments that have no effect."""
    import logging

    from adf_vio.errors import ConfigError

    log = logging.getLogger(__name__)
    if args.duration <= 0.0 or args.start < 0.0:
        msg = f'--start must be >= 0 and --duration > 0 (got {args.start:g}, {args.duration:g})'
        raise ConfigError(msg)
    if min(args.noise, args.exposure, args.blur) < 0.0:
        msg = '--noise, --exposure and --blur must be >= 0'
        raise ConfigError(msg)
    if args.exposure >= 1.0:
        msg = f'--exposure must be below 1 (got {args.exposure:g})'
        raise ConfigError(msg)
    if args.imu_seed is not None and args.imu_seed < 0:
        msg = f'--imu-seed must be >= 0 (got {args.imu_seed})'
        raise ConfigError(msg)
    if args.imu is not None and args.trajectory is None:
        msg = '--imu needs --trajectory (the ground truth of the same flight)'
        raise ConfigError(msg)
    if args.imu is not None and args.no_imu_noise:
        log.warning('--no-imu-noise is ignored with --imu: the recorded samples are kept as is')
    if args.trajectory is None and args.start != 0.0:
        log.warning('--start %g is ignored: the procedural flight starts at 0', args.start)
