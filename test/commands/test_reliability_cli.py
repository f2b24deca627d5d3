"""Issue 8, bad files end to end through the real ``adf-vio`` executable (a subprocess).

Each bad input must give exactly one ERROR line naming the file and the problem, a non-zero
exit code and no traceback (unless ``--debug``); partial defects of an ASL folder are skipped,
counted and reported at the end of ``adf-vio run``, which still succeeds.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_io_errors import raw_bag, small_stream, storage_file, write_asl, write_bag

_EXE = Path(sys.executable).with_name('adf-vio')
ADF_VIO = [str(_EXE)] if _EXE.is_file() else [sys.executable, '-m', 'adf_vio.cli']


def adf_vio(*args: str | Path, debug: bool = False) -> subprocess.CompletedProcess[str]:
    """Run ``adf-vio [-q|--debug] ARGS`` and capture its output (60 s at most)."""
    flag = '--debug' if debug else '-q'
    return subprocess.run(
        [*ADF_VIO, flag, *map(str, args)], capture_output=True, text=True, timeout=60, check=False
    )


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Non-zero exit, no traceback, exactly one ERROR line holding every needle; returns it."""
    text = proc.stdout + proc.stderr
    assert proc.returncode != 0, text
    assert 'Traceback' not in text, text
    errors = [line for line in proc.stderr.splitlines() if line.startswith('ERROR')]
    assert len(errors) == 1, text
    for needle in needles:
        assert needle in errors[0], errors[0]
    return errors[0]


def run_args(source: Path, tmp_path: Path, *extra: str) -> list[str | Path]:
    return ['run', source, '--out', tmp_path / 'out.tum', '--no-progress', *extra]


@pytest.mark.slow
def test_a_missing_path_is_one_error_line_and_debug_shows_the_traceback(tmp_path: Path) -> None:
    missing = tmp_path / 'no_such_dataset'
    proc = adf_vio(*run_args(missing, tmp_path))
    assert_one_line_error(proc, str(missing), 'no such file or folder')
    assert not (tmp_path / 'out.tum').exists()
    debug = adf_vio(*run_args(missing, tmp_path), debug=True)
    assert debug.returncode != 0
    assert 'Traceback' in debug.stderr
    assert 'DataError' in debug.stderr


def test_an_empty_folder_is_one_error_line_naming_it(tmp_path: Path) -> None:
    empty = tmp_path / 'empty'
    empty.mkdir()
    assert_one_line_error(adf_vio(*run_args(empty, tmp_path)), str(empty), 'empty')


@pytest.mark.slow
@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
@pytest.mark.parametrize('fraction', [0.3, 0.95])
def test_a_truncated_bag_is_one_error_line_naming_it(
    tmp_path: Path, storage: str, fraction: float
) -> None:
    bag = write_bag(tmp_path / 'bag', small_stream(200), storage=storage)
    data_file = storage_file(bag)
    data = data_file.read_bytes()
    data_file.write_bytes(data[: int(len(data) * fraction)])
    assert_one_line_error(adf_vio(*run_args(bag, tmp_path)), str(bag), 'corrupt or truncated')


@pytest.mark.slow
@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_a_bag_with_corrupt_bytes_is_one_error_line_naming_it(
    tmp_path: Path, storage: str
) -> None:
    bag = write_bag(tmp_path / 'bag', small_stream(200), storage=storage)
    data_file = storage_file(bag)
    data = bytearray(data_file.read_bytes())
    data[:64] = b'\xa5' * 64
    data_file.write_bytes(bytes(data))
    assert_one_line_error(adf_vio(*run_args(bag, tmp_path)), str(bag), 'corrupt or truncated')


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_a_bag_without_the_expected_topics_lists_the_topics_it_has(
    tmp_path: Path, storage: str
) -> None:
    from test_io_errors import imu_msg, mono

    bag = raw_bag(
        tmp_path / 'bag',
        [('/imu', 10, imu_msg(10)), ('/camera/left', 20, mono(20))],
        storage=storage,
    )
    line = assert_one_line_error(adf_vio(*run_args(bag, tmp_path)), str(bag), 'not found')
    assert '/imu (sensor_msgs/msg/Imu)' in line
    assert '/camera/left (sensor_msgs/msg/Image)' in line


@pytest.mark.parametrize(
    ('sensor', 'edit', 'needle'),
    [
        ('imu0', (r'(?m)^gyroscope_noise_density:.*\n', ''), 'missing key(s) gyroscope_noise'),
        ('cam1', (r'(?m)^intrinsics:.*\n', ''), 'missing key(s) intrinsics'),
        (
            'imu0',
            (r'(?m)^accelerometer_noise_density:.*$', 'accelerometer_noise_density: -0.002'),
            'accelerometer_noise_density must be positive, got -0.002',
        ),
        (
            'imu0',
            (r'(?m)^gyroscope_random_walk:.*$', 'gyroscope_random_walk: 0.0'),
            'gyroscope_random_walk must be positive, got 0.0',
        ),
    ],
)
def test_a_sensor_yaml_with_a_missing_key_or_non_positive_noise_is_one_error_line(
    tmp_path: Path, sensor: str, edit: tuple[str, str], needle: str
) -> None:
    root = write_asl(tmp_path / 'asl', small_stream(40))
    yaml = root / 'mav0' / sensor / 'sensor.yaml'
    text = yaml.read_text()
    new = re.sub(edit[0], edit[1], text)
    assert new != text
    yaml.write_text(new)
    assert_one_line_error(adf_vio(*run_args(root, tmp_path)), str(yaml), needle)


@pytest.mark.slow
def test_a_config_with_an_unknown_key_names_it_and_lists_the_valid_keys(tmp_path: Path) -> None:
    root = write_asl(tmp_path / 'asl', small_stream(40))
    cfg = tmp_path / 'options.yaml'
    cfg.write_text('prediction: ukf\npredicton_typo: ekf\n')
    line = assert_one_line_error(
        adf_vio(*run_args(root, tmp_path, '--config', str(cfg))),
        str(cfg),
        'unknown key(s) predicton_typo',
        'valid keys:',
    )
    valid = line.split('valid keys:')[1]
    for key in ('prediction', 'update', 'visual', 'health'):
        assert key in valid
    nested = tmp_path / 'nested.yaml'
    nested.write_text('health:\n  max_lost: 2.0\n')
    line = assert_one_line_error(
        adf_vio(*run_args(root, tmp_path, '--config', str(nested))), 'max_lost', 'valid keys:'
    )
    assert 'max_lost_s' in line.split('valid keys:')[1]


@pytest.mark.slow
def test_an_asl_folder_with_missing_images_and_bad_rows_runs_and_reports_them_at_the_end(
    euroc_micro: Path, tmp_path: Path
) -> None:
    root = tmp_path / 'micro'
    shutil.copytree(euroc_micro, root)
    mav0 = root / 'mav0'
    images = sorted((mav0 / 'cam0' / 'data').iterdir())
    for img in images[40:43]:
        img.unlink()
    imu_csv = mav0 / 'imu0' / 'data.csv'
    lines = imu_csv.read_text().splitlines(keepends=True)
    lines[100:100] = ['not,a,number,row\n', '1403715273762142976,0.1,0.2\n']
    imu_csv.write_text(''.join(lines))
    cam_csv = mav0 / 'cam1' / 'data.csv'
    lines = cam_csv.read_text().splitlines(keepends=True)
    lines[20:20] = ['garbage row without a comma\n']
    cam_csv.write_text(''.join(lines))
    stats = tmp_path / 'stats.json'
    proc = adf_vio(*run_args(root, tmp_path, '--stats', str(stats)))
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert 'Traceback' not in text
    assert 'ERROR' not in text
    warnings = [line for line in proc.stderr.splitlines() if line.startswith('WARNING')]
    summary = [line for line in warnings if re.search(r': \d+ defects: ', line)]
    assert len(summary) == 1, proc.stderr
    assert warnings.index(summary[0]) > len(warnings) - 3, 'the summary comes at the end'
    counts = dict(re.findall(r'(\w+)=(\d+)', summary[0]))
    assert counts['missing_image'] == '3'
    assert counts['malformed_row'] == '3'
    assert str(mav0) in summary[0]
    assert 'poses:' in proc.stdout
    assert stats.is_file()


@pytest.mark.slow
def test_a_bag_whose_images_do_not_match_the_calibration_is_an_error_naming_the_bag(
    tmp_path: Path,
) -> None:
    bag = write_bag(tmp_path / 'bag', small_stream(200))  # 32x24 images, 752x480 calibration
    assert_one_line_error(adf_vio(*run_args(bag, tmp_path)), str(bag), 'calibration')
