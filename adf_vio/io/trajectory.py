"""Ground-truth and estimated trajectories: EuRoC state CSV and TUM text files (evo).

- EuRoC state CSV (``state_groundtruth_estimate0/data.csv``): ``t[ns], p xyz [m],
  q wxyz, v xyz [m/s], b_w xyz, b_a xyz`` (biases ignored).
- TUM (evo): ``t[s] x y z qx qy qz qw``, space separated, ``#`` comments; quaternion xyzw
  on disk, wxyz in :class:`~adf_vio.io.types.Trajectory`.

Malformed rows and decreasing stamps are skipped, counted in a
:class:`~adf_vio.io.defects.DefectReport` and logged; a file with no valid row is an error.
A row repeating the previous row's stamp is skipped and counted too, unless the caller keeps
repeats (``keep_repeated=True``, as evo does: ``adf-vio eval`` reads estimates that way).
"""

from __future__ import annotations

import decimal
from collections.abc import Callable
from pathlib import Path

import numpy as np

from adf_vio.errors import DataError
from adf_vio.io.defects import DefectReport
from adf_vio.io.types import Trajectory

_NS_PER_S = 10**9


def seconds_to_ns(text: str) -> int:
    """Parse a decimal seconds string exactly into integer nanoseconds (rounded half-even).

    Args:
        text: Seconds, e.g. ``'1403636580.83856'`` or ``'1.2e3'``.

    Returns:
        The stamp [ns].

    Raises:
        ValueError: ``text`` is not a finite number.
    """
    try:
        value = decimal.Decimal(text.strip())
    except decimal.InvalidOperation:
        msg = f'not a number: {text!r}'
        raise ValueError(msg) from None
    if not value.is_finite():
        msg = f'not a finite number: {text!r}'
        raise ValueError(msg)
    return int((value * _NS_PER_S).to_integral_value(rounding=decimal.ROUND_HALF_EVEN))


def ns_to_seconds_str(stamp_ns: int) -> str:
    """Format integer nanoseconds as seconds with exactly 9 decimals (lossless)."""
    sign = '-' if stamp_ns < 0 else ''
    s, ns = divmod(abs(int(stamp_ns)), _NS_PER_S)
    return f'{sign}{s}.{ns:09d}'


def _read_lines(path: Path) -> list[str]:
    if not path.exists():
        msg = f'{path}: file not found'
        raise DataError(msg)
    if path.is_dir():
        msg = f'{path}: is a folder, expected a trajectory file'
        raise DataError(msg)
    try:
        return path.read_text(encoding='utf-8').splitlines()
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read ({err})'
        raise DataError(msg) from None


def _build(
    path: Path,
    rows: list[tuple[int, list[float]]],
    quat_xyzw: bool,
    with_velocity: bool,
    defects: DefectReport,
    *,
    keep_repeated: bool,
) -> Trajectory:
    kept: list[tuple[int, list[float]]] = []
    for stamp, vals in rows:
        repeated = bool(kept) and stamp == kept[-1][0]
        if kept and stamp <= kept[-1][0] and not (repeated and keep_repeated):
            kind = 'duplicate_stamp' if stamp == kept[-1][0] else 'out_of_order_stamp'
            defects.add(kind, f'{path}: stamp {stamp} not after {kept[-1][0]}; row skipped')
            continue
        kept.append((stamp, vals))
    if not kept:
        msg = f'{path}: no valid trajectory rows'
        raise DataError(msg)
    stamps = np.array([s for s, _ in kept], dtype=np.int64)
    width = 10 if with_velocity else 7
    table = np.array([v[:width] for _, v in kept], dtype=np.float64)
    q = table[:, [6, 3, 4, 5]] if quat_xyzw else table[:, 3:7]
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    vel = table[:, 7:10].copy() if with_velocity else None
    return Trajectory(
        stamps_ns=stamps, positions=table[:, 0:3].copy(), orientations_wxyz=q, velocities=vel
    )


def _check_values(vals: list[float]) -> str | None:
    arr = np.asarray(vals)
    if not np.all(np.isfinite(arr)):
        return 'non-finite value'
    if np.linalg.norm(arr[3:7]) < 1e-6:
        return 'zero quaternion'
    return None


def _read_rows(
    path: Path, defects: DefectReport, parse: Callable[[str], tuple[int, list[float]]]
) -> list[tuple[int, list[float]]]:
    """The valid rows of a trajectory text file; malformed ones are skipped and counted.

    Args:
        path: The file (blank and ``#`` lines are skipped).
        defects: Report to count skipped rows in.
        parse: One stripped line -> ``(stamp_ns, [p xyz, q (4), ...])``; raises ValueError.

    Returns:
        ``(stamp_ns, values)`` per valid row, in file order.
    """
    rows: list[tuple[int, list[float]]] = []
    for lineno, line in enumerate(_read_lines(path), start=1):
        text = line.strip()
        if not text or text.startswith('#'):
            continue
        try:
            stamp, vals = parse(text)
        except ValueError as err:
            defects.add('malformed_row', f'{path}:{lineno}: malformed row skipped ({err})')
            continue
        problem = _check_values(vals)
        if problem:
            defects.add('malformed_row', f'{path}:{lineno}: {problem}; row skipped')
            continue
        rows.append((stamp, vals))
    return rows


def _parse_euroc_row(text: str) -> tuple[int, list[float]]:
    fields = [f.strip() for f in text.split(',')]
    if len(fields) < 8:
        raise ValueError(f'{len(fields)} columns, expected at least 8')
    return int(fields[0]), [float(f) for f in fields[1:11]]


def _parse_tum_row(text: str) -> tuple[int, list[float]]:
    fields = text.replace(',', ' ').split()
    if len(fields) != 8:
        raise ValueError(f'{len(fields)} columns, expected 8')
    return seconds_to_ns(fields[0]), [float(f) for f in fields[1:8]]


def read_euroc_state_csv(
    path: str | Path, defects: DefectReport | None = None, keep_repeated: bool = False
) -> Trajectory:
    """Read a EuRoC state CSV (``state_groundtruth_estimate0/data.csv`` layout).

    Args:
        path: The CSV: ``t[ns], p xyz, q wxyz[, v xyz[, b_w xyz, b_a xyz]]``.
        defects: Report to count skipped rows in (a new one when None).
        keep_repeated: Keep rows repeating the previous stamp (evo does) instead of skipping
            and counting them.

    Returns:
        The trajectory (velocities when every row has them).

    Raises:
        DataError: The file is missing or has no valid row.
    """
    path = Path(path)
    defects = defects if defects is not None else DefectReport(str(path))
    rows = _read_rows(path, defects, _parse_euroc_row)
    with_velocity = all(len(vals) >= 10 for _, vals in rows)
    return _build(path, rows, False, with_velocity, defects, keep_repeated=keep_repeated)


def read_tum(
    path: str | Path, defects: DefectReport | None = None, keep_repeated: bool = False
) -> Trajectory:
    """Read a TUM trajectory file (``t[s] x y z qx qy qz qw``, as written by evo).

    Args:
        path: The text file; ``#`` lines are comments, commas are accepted as separators.
        defects: Report to count skipped rows in (a new one when None).
        keep_repeated: Keep rows repeating the previous stamp (evo does) instead of skipping
            and counting them.

    Returns:
        The trajectory (no velocities).

    Raises:
        DataError: The file is missing or has no valid row.
    """
    path = Path(path)
    defects = defects if defects is not None else DefectReport(str(path))
    rows = _read_rows(path, defects, _parse_tum_row)
    return _build(path, rows, True, False, defects, keep_repeated=keep_repeated)


def read_trajectory(
    path: str | Path, defects: DefectReport | None = None, keep_repeated: bool = False
) -> Trajectory:
    """Read a TUM file or a EuRoC state CSV, chosen by content (commas and ns stamps).

    Args:
        path: ``.txt``/``.tum`` TUM file or EuRoC ``.csv``; an ASL folder (``mav0`` or its
            parent) reads ``state_groundtruth_estimate0/data.csv``.
        defects: Report to count skipped rows in (a new one when None).
        keep_repeated: Keep rows repeating the previous stamp (evo does) instead of skipping
            and counting them.

    Returns:
        The trajectory.

    Raises:
        DataError: The file is missing or has no valid row.
    """
    p = Path(path)
    if p.is_dir():
        for cand in (p / 'mav0', p):
            csv = cand / 'state_groundtruth_estimate0' / 'data.csv'
            if csv.is_file():
                return read_euroc_state_csv(csv, defects, keep_repeated)
        msg = f'{p}: folder has no state_groundtruth_estimate0/data.csv'
        raise DataError(msg)
    for line in _read_lines(p):
        text = line.strip()
        if text and not text.startswith('#'):
            first = text.split(',')[0].strip()
            if ',' in text and first.isdigit() and len(first) > 12:
                return read_euroc_state_csv(p, defects, keep_repeated)
            break
    return read_tum(p, defects, keep_repeated)


def write_tum(path: str | Path, trajectory: Trajectory) -> None:
    """Write a trajectory in TUM format, readable by evo (``evo_ape tum ...``).

    One line per pose: ``t[s] x y z qx qy qz qw``, t with 9 decimals (exact ns), positions
    and quaternions with 9 decimals.

    Args:
        path: Destination file; parent folders are created.
        trajectory: The poses (body in world; quaternion wxyz in memory).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    p = np.asarray(trajectory.positions, dtype=np.float64)
    q = np.asarray(trajectory.orientations_wxyz, dtype=np.float64)
    lines = ['# timestamp[s] tx ty tz qx qy qz qw']
    for i, stamp in enumerate(np.asarray(trajectory.stamps_ns)):
        x, y, z = p[i]
        qw, qx, qy, qz = q[i]
        lines.append(
            f'{ns_to_seconds_str(int(stamp))} {x:.9f} {y:.9f} {z:.9f} '
            f'{qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}'
        )
    path.write_text('\n'.join(lines) + '\n')


def write_euroc_state_csv(path: str | Path, trajectory: Trajectory) -> None:
    """Write a EuRoC state CSV (``t[ns], p xyz, q wxyz, v xyz, b_w xyz, b_a xyz``).

    Velocities are written when known (zeros otherwise); biases are written as zeros.

    Args:
        path: Destination file; parent folders are created.
        trajectory: The poses.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(trajectory)
    vel = (
        np.asarray(trajectory.velocities, dtype=np.float64)
        if trajectory.velocities is not None
        else np.zeros((n, 3))
    )
    header = (
        '#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], '
        'q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], '
        'b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], '
        'b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]'
    )
    lines = [header]
    for i in range(n):
        vals = [
            *np.asarray(trajectory.positions[i]),
            *np.asarray(trajectory.orientations_wxyz[i]),
            *vel[i],
        ]
        body = ','.join(repr(float(v)) for v in vals)
        lines.append(f'{int(trajectory.stamps_ns[i])},{body},0,0,0,0,0,0')
    path.write_text('\n'.join(lines) + '\n')
