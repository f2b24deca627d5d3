"""Benchmark of the visual front end: ``python -m adf_vio.benchmarks.frontend_bench SOURCE``.

SOURCE is anything :func:`adf_vio.io.source.open_dataset` reads (an ASL folder, a ROS 1/2
bag), or ``sim:SECONDS`` for the procedural synthetic flight (rendered before timing). The
images are decoded before the timed loop; the front end's own ``time_ms`` (wall clock) and
the process CPU time per frame are reported, with the track counts.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from adf_vio.errors import AdfVioError
from adf_vio.io.types import Calibration, StereoFrame
from adf_vio.vio.frontend import FrontEnd
from adf_vio.vio.options import FrontEndOptions


def _load(source: str, max_frames: int) -> tuple[Calibration, list[StereoFrame]]:
    if source.startswith('sim:'):
        from adf_vio.sim.sequence import make_sequence

        seq = make_sequence(None, duration=float(source[4:]), seed=3)
        n = min(max_frames, seq.frame_stamps_ns.shape[0])
        return seq.calibration, [seq.render_frame(j) for j in range(n)]
    from adf_vio.io.source import open_dataset

    dataset = open_dataset(source)
    frames = []
    for item in dataset.stream():
        if isinstance(item, StereoFrame):
            frames.append(item)
            if len(frames) >= max_frames:
                break
    return dataset.calibration, frames


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; prints one summary (and --json) to stdout.

    Returns:
        The exit code.
    """
    parser = argparse.ArgumentParser(prog='python -m adf_vio.benchmarks.frontend_bench')
    parser.add_argument('source', help='ASL folder, ROS bag, or sim:SECONDS')
    parser.add_argument('--max-frames', type=int, default=2000, help='frames to load (2000)')
    parser.add_argument('--repeat', type=int, default=3, help='timed passes over the frames')
    parser.add_argument('--threads', type=int, default=None, help='cv2.setNumThreads(N)')
    parser.add_argument('--no-stereo', action='store_true', help='cam0 tracking only')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    args = parser.parse_args(argv)
    import cv2

    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    try:
        calibration, frames = _load(args.source, args.max_frames)
    except AdfVioError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    if not frames:
        print(f'error: {args.source}: no stereo frames', file=sys.stderr)
        return 1
    options = FrontEndOptions(stereo=not args.no_stereo)
    wall: list[float] = []
    cpu: list[float] = []
    stats: list[dict[str, float]] = []
    for _ in range(max(1, args.repeat)):
        front = FrontEnd(calibration, options)
        stats = []
        c0 = time.process_time()
        for frame in frames:
            stats.append(front.process(frame).stats)
        cpu.append((time.process_time() - c0) * 1e3 / len(frames))
        wall.extend(s['time_ms'] for s in stats)
    ms = np.array(wall)

    def mean(key: str) -> float:
        return float(np.mean([s[key] for s in stats]))

    summary = {
        'source': args.source,
        'frames': len(frames),
        'size': f'{calibration.cam0.width}x{calibration.cam0.height}',
        'cv2_threads': cv2.getNumThreads(),
        'wall_ms_median': float(np.median(ms)),
        'wall_ms_mean': float(ms.mean()),
        'wall_ms_p95': float(np.percentile(ms, 95)),
        'wall_ms_max': float(ms.max()),
        'cpu_ms_per_frame': float(np.median(cpu)),
        'track_ms_median': float(np.median([s['track_ms'] for s in stats])),
        'detect_ms_median': float(np.median([s['detect_ms'] for s in stats])),
        'stereo_ms_median': float(np.median([s['stereo_ms'] for s in stats])),
        'tracks_mean': mean('n_features'),
        'tracks_min': float(min(s['n_features'] for s in stats)),
        'frames_below_100_tracks': [i for i, s in enumerate(stats) if s['n_features'] < 100],
        'stereo_mean': mean('n_stereo'),
        'new_per_frame': mean('n_new'),
        'ransac_rejected_per_frame': mean('n_ransac_rejected'),
        'parallax_px_median': float(np.median([s['parallax_px'] for s in stats[1:]] or [0.0])),
        'mean_track_length_last': stats[-1]['mean_track_length'],
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for key, value in summary.items():
            print(f'{key:28s} {value:.2f}' if isinstance(value, float) else f'{key:28s} {value}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
