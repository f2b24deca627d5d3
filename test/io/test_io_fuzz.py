"""Bounded fuzzing (hypothesis) of the readers: any input gives a result or a DataError.

Each test is limited by ``max_examples`` so the whole file stays within a few seconds.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adf_vio.errors import DataError
from adf_vio.io import (
    AslWriter,
    BagWriter,
    DefectReport,
    ImuSample,
    StereoFrame,
    default_calibration,
    image_msg_to_mono8,
    load_calibration_yaml,
    load_sensor_yaml,
    open_dataset,
    read_euroc_state_csv,
    read_tum,
)
from adf_vio.io.asl import read_camera_csv, read_imu_csv

FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,
    database=None,
)

# Text made of the characters CSV and YAML readers care about, plus some noise.
csv_text = st.text(alphabet='0123456789,.-+eE naNInf#\n\t:x[]{}', max_size=400)
yaml_text = st.text(alphabet='abcdefgiklmnoprstuwy_0123456789:.,-[]{} \n#%!&*', max_size=300)


@pytest.fixture(scope='module')
def scratch() -> Iterator[Path]:
    path = Path(tempfile.mkdtemp(prefix='adf_vio_fuzz_'))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@FUZZ
@given(text=csv_text)
def test_arbitrary_imu_csv_text_gives_rows_or_a_data_error(scratch: Path, text: str) -> None:
    path = scratch / 'imu.csv'
    path.write_text(text)
    defects = DefectReport(str(path))
    try:
        stamps, values = read_imu_csv(path, defects)
    except DataError as err:
        error = str(err)
    else:
        error = ''
    if error:
        assert error.startswith(str(path))
        return
    assert values.shape == (stamps.shape[0], 6)
    assert np.all(np.diff(stamps) > 0)
    assert np.all(np.isfinite(values))


@FUZZ
@given(text=csv_text)
def test_arbitrary_camera_csv_text_gives_rows_or_a_data_error(scratch: Path, text: str) -> None:
    (scratch / 'cam' / 'data').mkdir(parents=True, exist_ok=True)
    (scratch / 'cam' / 'data.csv').write_text(text)
    try:
        rows = read_camera_csv(scratch / 'cam', DefectReport('fuzz'))
    except DataError:
        return
    assert all(p.is_file() for _, p in rows)


@FUZZ
@given(text=csv_text)
def test_arbitrary_trajectory_text_gives_a_trajectory_or_a_data_error(
    scratch: Path, text: str
) -> None:
    path = scratch / 'traj.txt'
    path.write_text(text)
    for reader in (read_tum, read_euroc_state_csv):
        try:
            traj = reader(path, DefectReport(str(path)))
        except DataError:
            continue
        assert np.all(np.diff(traj.stamps_ns) > 0)
        np.testing.assert_allclose(np.linalg.norm(traj.orientations_wxyz, axis=1), 1.0)


@FUZZ
@given(text=yaml_text)
def test_arbitrary_yaml_text_gives_a_calibration_or_a_data_error(scratch: Path, text: str) -> None:
    path = scratch / 'sensor.yaml'
    path.write_text(text)
    for loader in (load_sensor_yaml, load_calibration_yaml):
        try:
            loader(path)
        except DataError as err:
            error = str(err)
        else:
            error = ''
        assert '\n' not in error


IMU_KEYS = [
    'gyroscope_noise_density',
    'gyroscope_random_walk',
    'accelerometer_noise_density',
    'accelerometer_random_walk',
]
values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-5, 5),
    st.text(max_size=5),
    st.none(),
    st.lists(st.floats(-2, 2), max_size=17),
)


@FUZZ
@given(fields=st.dictionaries(st.sampled_from([*IMU_KEYS, 'rate_hz', 'T_BS']), values))
def test_imu_yaml_with_arbitrary_values_gives_positive_noise_or_a_data_error(
    scratch: Path, fields: dict[str, Any]
) -> None:
    import yaml

    path = scratch / 'imu.yaml'
    path.write_text('%YAML:1.0\nsensor_type: imu\n' + yaml.safe_dump(fields))
    try:
        imu = load_sensor_yaml(path)
    except DataError:
        return
    for name in ('gyro_noise_density', 'gyro_random_walk', 'accel_noise_density'):
        assert getattr(imu, name) > 0.0


@dataclass
class FakeImage:
    """The fields of a sensor_msgs/Image that the conversion reads."""

    height: int
    width: int
    step: int
    encoding: str
    is_bigendian: int
    data: np.ndarray


image_msgs = st.builds(
    FakeImage,
    height=st.integers(-2, 6),
    width=st.integers(-2, 6),
    step=st.integers(-2, 30),
    encoding=st.sampled_from(['mono8', 'mono16', 'rgb8', 'bgr8', 'bgra8', '8UC3', '']),
    is_bigendian=st.integers(0, 1),
    data=st.integers(0, 80).map(lambda n: np.arange(n, dtype=np.uint8)),
)


@FUZZ
@given(msg=image_msgs)
def test_image_messages_with_arbitrary_fields_convert_or_raise_value_error(msg: FakeImage) -> None:
    try:
        img = image_msg_to_mono8(msg)
    except ValueError:
        return
    assert img.shape == (msg.height, msg.width)
    assert img.dtype == np.uint8


@pytest.fixture(scope='module')
def small_bags(scratch: Path) -> dict[str, bytes]:
    """The storage file bytes of one small bag per format."""
    rng = np.random.default_rng(5)
    out = {}
    for kind in ('sqlite3', 'mcap', 'ros1'):
        path = scratch / ('orig.bag' if kind == 'ros1' else f'orig_{kind}')
        storage = 'mcap' if kind == 'mcap' else 'sqlite3'
        with BagWriter(path, storage=storage, ros1=kind == 'ros1') as w:
            for k in range(30):
                w.write_imu(ImuSample(10**9 + k * 5_000_000, rng.normal(size=3), np.ones(3)))
                if k % 10 == 0:
                    img = rng.integers(0, 256, (8, 8), dtype=np.uint8)
                    w.write_stereo(StereoFrame(10**9 + k * 5_000_000, img, img))
        data_file = (
            path
            if kind == 'ros1'
            else next(path.glob(f'*.{"db3" if kind == "sqlite3" else "mcap"}'))
        )
        out[kind] = data_file.read_bytes()
        if kind != 'ros1':
            out[f'{kind}_metadata'] = (path / 'metadata.yaml').read_bytes()
    return out


@settings(FUZZ, max_examples=40)
@given(
    kind=st.sampled_from(['sqlite3', 'mcap', 'ros1']),
    flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), max_size=6),
    cut=st.one_of(st.none(), st.floats(0, 1)),
)
def test_bags_with_flipped_or_cut_bytes_stream_or_raise_a_data_error(
    scratch: Path,
    small_bags: dict[str, bytes],
    kind: str,
    flips: list[tuple[float, int]],
    cut: float | None,
) -> None:
    data = bytearray(small_bags[kind])
    for where, xor in flips:
        data[int(where * len(data))] ^= xor
    if cut is not None:
        data = data[: int(cut * len(data))]
    if kind == 'ros1':
        path = scratch / 'fuzz.bag'
        path.write_bytes(bytes(data))
    else:
        path = scratch / f'fuzz_{kind}'
        shutil.rmtree(path, ignore_errors=True)
        path.mkdir()
        (path / f'orig_{kind}.{"db3" if kind == "sqlite3" else "mcap"}').write_bytes(bytes(data))
        (path / 'metadata.yaml').write_bytes(small_bags[f'{kind}_metadata'])
    try:
        ds = open_dataset(path, calibration=default_calibration())
        items = list(ds.stream())
    except DataError as err:
        error = str(err)
    else:
        error = ''
    if error:
        assert str(path) in error
        assert '\n' not in error
        return
    assert len(items) <= 33
    stamps = [x.stamp_ns for x in items]
    assert stamps == sorted(stamps)


def test_the_asl_writer_output_survives_the_fuzzed_readers_unchanged(scratch: Path) -> None:
    # Guards the fuzz tests above against passing vacuously: valid files must parse.
    with AslWriter(scratch / 'asl', default_calibration(), overwrite=True) as w:
        for k in range(5):
            w.write_imu(ImuSample(k + 1, np.zeros(3), np.ones(3)))
    stamps, _ = read_imu_csv(scratch / 'asl' / 'mav0' / 'imu0' / 'data.csv', DefectReport())
    assert stamps.tolist() == [1, 2, 3, 4, 5]
