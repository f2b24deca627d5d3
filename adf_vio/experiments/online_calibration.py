"""Online calibration benchmark (issue #34): the rendered flights with a time offset or an
extrinsic error, estimation off and on, both predictions.

Each flight is an ASL folder without error (``FLIGHTS/<name>``, e.g. the bench's 60 s
renders) and its variants ``VARIANTS/<name>_td15`` (``time_offset_s`` 0.015 in its
``sim.json``) and ``VARIANTS/<name>_ext`` (``extrinsic_error``), made by
:func:`adf_vio.experiments.sequences.generate` from the same images. Per run: RMS ATE,
position and orientation NEES, and the calibration errors after 30 s of flight (counted
from the ground truth's take-off: :func:`flight_start_ns`) and at the end (the offset
against the ``sim.json``'s, the cam0 ``T_BS`` against the flight's own). ::

    python -m adf_vio.experiments.online_calibration --flights FLIGHTS --variants VARIANTS \\
        [--names MH_01_easy ...] [--predictions ukf ekf] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from adf_vio.vio.options import OnlineCalibrationOptions, Options

NAMES = ('MH_01_easy', 'V1_02_medium', 'V2_01_easy')
#: The estimation settings per variant: off, both estimates on, and the one for its error.
CONFIGS = {'plain': ('off', 'both'), 'td15': ('off', 'both', 'td'), 'ext': ('off', 'both', 'ext')}
_SWITCHES = {
    'off': (False, False),
    'both': (True, True),
    'td': (True, False),
    'ext': (False, True),
}
#: Seconds of flight after which the estimates are compared with the truth.
AFTER_S = 30.0
#: Ground-truth speed over the next second above which the body counts as flying [m/s].
FLIGHT_SPEED = 0.1


def flight_start_ns(stamps_ns: np.ndarray, positions: np.ndarray) -> int:
    """The first ground-truth stamp from which the body moves faster than ``FLIGHT_SPEED``
    over the next second: a flight that starts on the ground (the MH_01 window sits there for
    its first 23 s) has not flown yet. The first stamp when it never does."""
    t = np.asarray(stamps_ns, dtype=np.int64)
    j = np.searchsorted(t, t + 1_000_000_000)
    ok = j < len(t)
    j = np.minimum(j, len(t) - 1)
    dt = np.maximum((t[j] - t) * 1e-9, 1e-9)
    speed = np.linalg.norm(positions[j] - positions, axis=1) / dt
    moving = np.nonzero(ok & (speed > FLIGHT_SPEED))[0]
    return int(t[moving[0]]) if len(moving) else int(t[0])


def _errors(
    est: Any, true_td: float, true_T: np.ndarray, written_T: np.ndarray, flight_ns: int
) -> dict[str, float]:
    """The calibration errors of an estimator's history after ``AFTER_S`` s of flight (from
    ``flight_ns``, or from the first estimate if later) and at the end."""
    from adf_vio.vio.calib import rotvec_to_matrix

    hist = est.calibration_history
    lay = est.calib
    out: dict[str, float] = {}
    if not hist:
        return out
    t_at = max(int(hist[0][0]), flight_ns) + round(AFTER_S * 1e9)
    at = next((h for h in hist if h[0] >= t_at), hist[-1])
    for tag, (_, mean, var) in (('30s', at), ('end', hist[-1])):
        i = 0
        if lay.td >= 0:
            out[f'td_err_ms_{tag}'] = (float(mean[0]) - true_td) * 1e3
            out[f'td_std_ms_{tag}'] = math.sqrt(float(var[0])) * 1e3
            i = 1
        if lay.ext >= 0:
            D = np.eye(4)
            D[:3, :3] = rotvec_to_matrix(mean[i : i + 3])
            D[:3, 3] = mean[i + 3 : i + 6]
            T = D @ written_T
            dR = T[:3, :3] @ true_T[:3, :3].T
            c = float(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0))
            out[f'rot_err_deg_{tag}'] = math.degrees(math.acos(c))
            out[f'trans_err_m_{tag}'] = float(np.linalg.norm(T[:3, 3] - true_T[:3, 3]))
    return out


def run_one(folder: Path, plain: Path, options: Options) -> dict[str, Any]:
    """One run of ``folder`` (its calibration errors against ``plain``'s calibration)."""
    from adf_vio.eval.metrics import ate, gauge_nees
    from adf_vio.io import open_dataset
    from adf_vio.run.runner import groundtruth_of, run_dataset
    from adf_vio.vio.estimator import Estimator

    ds = open_dataset(folder)
    est = Estimator(options, ds.calibration)
    c0 = time.process_time()
    res = run_dataset(ds, options, progress=False, estimator=est)
    cpu = time.process_time() - c0
    gt = groundtruth_of(ds)
    assert gt is not None
    a = ate(gt, res.trajectory)
    n_p, n_o = gauge_nees(a, res.trajectory, res.covariances)
    sim = json.loads((folder / 'sim.json').read_text()) if (folder / 'sim.json').is_file() else {}
    true_T = open_dataset(plain).calibration.cam0.T_BS
    row: dict[str, Any] = {
        'source': str(folder),
        'prediction': options.prediction,
        'config': next(
            k
            for k, v in _SWITCHES.items()
            if v
            == (
                options.online_calibration.estimate_time_offset,
                options.online_calibration.estimate_extrinsics,
            )
        ),
        'ate_rmse_m': a.stats.rmse,
        'nees_position': n_p.mean,
        'nees_orientation': n_o.mean if n_o is not None else float('nan'),
        'resets': len(res.resets),
        'cpu_s': cpu,
    }
    flight_ns = flight_start_ns(gt.stamps_ns, gt.positions)
    t_first = int(res.trajectory.stamps_ns[0])
    row['flight_start_s'] = max(flight_ns - t_first, 0) * 1e-9
    row |= _errors(
        est, float(sim.get('time_offset_s', 0.0)), true_T, ds.calibration.cam0.T_BS, flight_ns
    )
    return row


def main(argv: list[str] | None = None) -> int:
    """The table: one line per flight, variant, prediction and estimation off / on."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--flights', type=Path, required=True, help='folder of the plain flights')
    parser.add_argument('--variants', type=Path, required=True, help='folder of the variants')
    parser.add_argument('--names', nargs='+', default=list(NAMES))
    parser.add_argument('--predictions', nargs='+', default=['ukf', 'ekf'])
    parser.add_argument('--kinds', nargs='+', default=['plain', 'td15', 'ext'])
    parser.add_argument('--json', type=Path, help='append every row here (JSON lines)')
    args = parser.parse_args(argv)
    for pred in args.predictions:
        for name in args.names:
            plain = args.flights / name
            for kind in args.kinds:
                folder = plain if kind == 'plain' else args.variants / f'{name}_{kind}'
                for config in CONFIGS[kind]:
                    td, ext = _SWITCHES[config]
                    calib = OnlineCalibrationOptions(
                        estimate_time_offset=td, estimate_extrinsics=ext
                    )
                    opts = dataclasses.replace(Options(prediction=pred), online_calibration=calib)
                    row = run_one(folder, plain, opts) | {'flight': name, 'kind': kind}
                    print(_line(row), flush=True)
                    if args.json:
                        with args.json.open('a') as f:
                            f.write(json.dumps(row) + '\n')
    return 0


def _line(r: dict[str, Any]) -> str:
    """One printed row."""
    cal = ' '.join(
        f'{k}={v:.3f}' for k, v in r.items() if k.endswith(('_30s', '_end')) and 'std' not in k
    )
    return (
        f'{r["flight"]:13s} {r["kind"]:5s} {r["prediction"]} {r["config"]:4s}'
        f' ATE {r["ate_rmse_m"]:.4f} m NEES p {r["nees_position"]:.2f} o '
        f'{r["nees_orientation"]:.2f} resets {r["resets"]} cpu {r["cpu_s"]:.0f} s'
        f' flying from {r["flight_start_s"]:.1f} s {cal}'
    )


if __name__ == '__main__':
    raise SystemExit(main())
