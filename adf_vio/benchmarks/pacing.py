"""What feeding the estimator at real time costs a frame.

``python -m adf_vio.benchmarks.pacing SOURCE``.

SOURCE is anything :func:`adf_vio.io.source.open_dataset` reads (an ASL folder, a ROS 1/2 bag).
Its items are read and decoded into memory first (about 0.9 GB for a 60 s EuRoC-like flight of
1200 stereo pairs). Then the estimator runs over them in one thread (the front end and the
filter, as in ``vio_node``'s estimator thread), in turn in three ways:

- ``none``: back to back, as fast as it can;
- ``sleep``: each IMU sample and stereo frame waits (``time.sleep``) until its stamp at
  ``--rate`` times real time, as a node's callbacks do; the cores idle between frames;
- ``spin``: the same wait as a busy loop, which keeps one core busy between frames.

Each run uses a fresh Estimator; the rounds alternate the order of the modes. Printed per run:
the wall time and the thread CPU time of ``feed_stereo`` per frame (p50 / p95, after the first
20 frames: ``--skip-frames``) and the load average. The work is the same in the three modes
(each run prints a digest of its output poses: they are the same), so a difference comes from
the waiting: the node's processing time at 1x compares with ``sleep``. (``adf-vio run``
equalises the images ahead in a thread of its own; here, as in the node, the estimator's
thread does it.)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adf_vio.errors import AdfVioError
from adf_vio.threads import OPENCV_POOL_ENV, quiet_opencv_pool

if TYPE_CHECKING:
    from adf_vio.io.types import Calibration, ImuSample, StereoFrame

MODES = ('none', 'sleep', 'spin')
#: Frames left out of the figures at the start of each run (initialisation, warm-up).
SKIP_FRAMES = 20
#: The slowest pace (--rate): 100 times slower than real time.
MIN_RATE = 0.01


def _rate_problem(rate: float) -> str:
    """Why ``rate`` cannot pace a run ('' if it can)."""
    if math.isfinite(rate) and rate >= MIN_RATE:
        return ''
    return f'must be at least {MIN_RATE}, got {rate}'


def _json_problem(path: Path) -> str:
    """Why the runs could not be written to ``path`` ('' if they can), checked before them."""
    if path.is_dir():
        return 'is a folder'
    if not path.parent.is_dir():
        return f'no folder {path.parent}'
    if not os.access(path.parent, os.W_OK):
        return f'folder {path.parent} is not writable'
    return ''


def _load(source: str, seconds: float) -> tuple[Calibration, list[ImuSample | StereoFrame]]:
    from adf_vio.io.source import open_dataset

    dataset = open_dataset(source)
    items: list[ImuSample | StereoFrame] = []
    first: int | None = None
    for item in dataset.stream():
        first = item.stamp_ns if first is None else first
        if (item.stamp_ns - first) * 1e-9 > seconds:
            break
        items.append(item)
    return dataset.calibration, items


def run_paced(
    calibration: Calibration,
    items: list[ImuSample | StereoFrame],
    mode: str,
    *,
    rate: float = 1.0,
    options: Any = None,
    skip: int = SKIP_FRAMES,
) -> dict[str, Any]:
    """Feed ``items`` to a fresh Estimator paced by ``mode``; the per-frame figures [ms]."""
    from adf_vio.io.types import ImuSample
    from adf_vio.vio.estimator import Estimator
    from adf_vio.vio.options import Options

    if mode not in MODES:
        msg = f'mode must be one of {MODES}, got {mode!r}'
        raise ValueError(msg)
    if problem := _rate_problem(rate):
        msg = f'rate {problem}'
        raise ValueError(msg)
    est = Estimator(Options() if options is None else options, calibration)
    wall: list[float] = []
    cpu: list[float] = []
    poses: list[Any] = []
    c_run = time.thread_time()
    t_first = items[0].stamp_ns if items else 0
    waited = wait_cpu = 0.0
    t0 = time.perf_counter()
    for item in items:
        due = t0 + (item.stamp_ns - t_first) * 1e-9 / rate
        before, before_cpu = time.perf_counter(), time.thread_time()
        if mode == 'sleep':
            if due > before:
                time.sleep(due - before)
        elif mode == 'spin':
            while time.perf_counter() < due:
                pass
        waited += time.perf_counter() - before
        wait_cpu += time.thread_time() - before_cpu
        if isinstance(item, ImuSample):
            est.feed_imu(item)
            continue
        w0, c0 = time.perf_counter(), time.thread_time()
        out = est.feed_stereo(item)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.thread_time() - c0)
        if out is not None:
            poses.append(np.concatenate([out.position, out.orientation_wxyz]))
    run_s = time.perf_counter() - t0
    run_cpu_s = time.thread_time() - c_run
    digest = hashlib.sha256(np.asarray(poses, dtype=np.float64).tobytes()).hexdigest()[:16]
    w = np.array(wall[skip:]) * 1e3
    c = np.array(cpu[skip:]) * 1e3
    if w.size == 0:
        msg = f'{len(wall)} stereo frames: no more than the {skip} skipped at the start'
        raise ValueError(msg)
    return {
        'mode': mode,
        'frames': int(w.size),
        'wall_p50_ms': round(float(np.median(w)), 2),
        'wall_p95_ms': round(float(np.percentile(w, 95)), 2),
        'cpu_p50_ms': round(float(np.median(c)), 2),
        'cpu_p95_ms': round(float(np.percentile(c, 95)), 2),
        'wall_s': round(float(w.sum()) / 1e3, 2),
        'cpu_s': round(float(c.sum()) / 1e3, 2),
        'data_s': round((items[-1].stamp_ns - t_first) * 1e-9, 3),
        'run_s': round(run_s, 3),
        'waited_s': round(waited, 3),
        'wait_cpu_s': round(wait_cpu, 3),
        'run_cpu_s': round(run_cpu_s, 3),
        'poses': len(poses),
        'poses_sha256': digest,
        'load': [round(v, 2) for v in os.getloadavg()],
    }


def main(argv: list[str] | None = None) -> int:
    """Run the modes ``--rounds`` times; prints a line per run (and writes --json)."""
    parser = argparse.ArgumentParser(
        prog='python -m adf_vio.benchmarks.pacing', description=__doc__
    )
    parser.add_argument('source', help='ASL folder or ROS bag')
    parser.add_argument('--modes', nargs='+', default=list(MODES), choices=MODES)
    parser.add_argument('--rounds', type=int, default=2, help='rounds of the modes (2)')
    parser.add_argument('--seconds', type=float, default=60.0, help='data to use [s] (60)')
    parser.add_argument('--rate', type=float, default=1.0, help='pace of sleep/spin (1.0)')
    parser.add_argument(
        '--skip-frames', type=int, default=SKIP_FRAMES, metavar='N',
        help=f'frames left out at the start of each run ({SKIP_FRAMES})',
    )  # fmt: skip
    parser.add_argument('--config', type=Path, help='options file (default: the built-in)')
    parser.add_argument('--json', type=Path, help='write the runs here')
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f'--rounds must be at least 1, got {args.rounds}')
    if args.skip_frames < 0:
        parser.error(f'--skip-frames must be at least 0, got {args.skip_frames}')
    if problem := _rate_problem(args.rate):
        parser.error(f'--rate {problem}')
    if args.json is not None and (problem := _json_problem(args.json)):
        parser.error(f'--json {args.json}: {problem}')
    try:
        options = None
        if args.config is not None:
            from adf_vio.vio.options import load_options

            options = load_options(args.config)
        from adf_vio.io.types import StereoFrame

        calibration, items = _load(args.source, args.seconds)
        frames = sum(isinstance(it, StereoFrame) for it in items)
        if frames <= args.skip_frames:
            print(f'error: {args.source}: {frames} stereo frames, need more than '
                  f'{args.skip_frames}', file=sys.stderr)  # fmt: skip
            return 1
        span = (items[-1].stamp_ns - items[0].stamp_ns) * 1e-9
        print(f'{args.source}: {frames} stereo frames, {len(items) - frames} IMU samples, '
              f'{span:.1f} s; a paced run takes {span / args.rate:.0f} s', flush=True)  # fmt: skip
        runs = []
        for r in range(args.rounds):
            modes = args.modes if r % 2 == 0 else args.modes[::-1]
            for mode in modes:
                res = run_paced(
                    calibration, items, mode, rate=args.rate, options=options,
                    skip=args.skip_frames,
                )  # fmt: skip
                runs.append({'round': r + 1, **res})
                print(f"round {r + 1} {mode:5s}: wall p50 {res['wall_p50_ms']:.1f} "
                      f"p95 {res['wall_p95_ms']:.1f} ms, thread CPU p50 {res['cpu_p50_ms']:.1f} "
                      f"p95 {res['cpu_p95_ms']:.1f} ms a frame ({res['frames']} frames); "
                      f"load {' '.join(f'{v:.1f}' for v in res['load'])}; "
                      f"poses {res['poses_sha256']}", flush=True)  # fmt: skip
    except AdfVioError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(runs, indent=1) + '\n')
        except OSError as exc:
            print(f'error: --json {args.json}: {exc.strerror or exc}', file=sys.stderr)
            return 1
    return 0


if __name__ == '__main__':
    if any(name not in os.environ for name in OPENCV_POOL_ENV):
        # adf_vio.eval loaded OpenCV before this line: start again (the same interpreter flags
        # and arguments) with its idle threads asleep, as in adf-vio and vio_node (OpenCV reads
        # the variables once, when it loads); the variables are set now, so this runs once
        quiet_opencv_pool()
        os.execv(sys.executable, sys.orig_argv)
    sys.exit(main())
