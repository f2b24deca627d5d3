"""The real EuRoC V1_01_easy snippet (../shared/data) through the ASL reader and a bag."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from adf_vio.io import (
    BagWriter,
    ImuSample,
    StereoFrame,
    load_calibration_dir,
    open_dataset,
    read_euroc_state_csv,
    read_trajectory,
    read_tum,
)


def test_the_real_snippet_has_950_imu_samples_and_95_stereo_pairs(euroc_micro: Path) -> None:
    ds = open_dataset(euroc_micro)
    assert ds.name == 'V1_01_easy_micro'
    assert (ds.counts.imu, ds.counts.stereo) == (950, 95)
    items = list(ds.stream())
    frames = [x for x in items if isinstance(x, StereoFrame)]
    imu = [x for x in items if isinstance(x, ImuSample)]
    assert (len(imu), len(frames)) == (950, 95)
    assert frames[0].left.shape == (480, 752)
    assert frames[0].left.dtype == np.uint8
    assert frames[0].stamp_ns == 1403715273262142976
    # Gravity dominates the pre-take-off specific force (IMU x axis points up on EuRoC).
    accel = np.mean([s.accel for s in imu], axis=0)
    assert np.linalg.norm(accel) == pytest.approx(9.81, abs=0.1)
    assert ds.duration_s == pytest.approx(4.745, abs=1e-3)


def test_the_real_snippet_has_no_stamp_or_file_defects(euroc_micro: Path) -> None:
    # ../shared/data/README.md says cam1/data.csv lists 99 stamps for 95 images; the copy on
    # disk lists 95 rows, all with files, so a correct reader reports nothing here. The
    # missing-image path is exercised on a copy with files removed (next test).
    ds = open_dataset(euroc_micro)
    list(ds.stream())
    assert ds.defects.counts == {}


def test_cam1_images_missing_from_a_copy_of_the_snippet_are_reported_and_skipped(
    euroc_micro: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = tmp_path / 'V1_01_easy_micro'
    shutil.copytree(euroc_micro, root)
    images = sorted((root / 'mav0' / 'cam1' / 'data').iterdir())
    for image in images[10:14]:
        image.unlink()
    with caplog.at_level(logging.WARNING):
        ds = open_dataset(root)
        frames = [x for x in ds.stream() if isinstance(x, StereoFrame)]
    assert ds.defects.counts == {'missing_image': 4, 'unpaired_frame': 4}
    assert len(frames) == ds.counts.stereo == 91
    assert images[10].name in caplog.text
    assert '8 defects: missing_image=4, unpaired_frame=4' in caplog.text


def test_the_snippet_calibration_matches_its_sensor_yaml_files(euroc_micro: Path) -> None:
    cal = load_calibration_dir(euroc_micro / 'mav0')
    np.testing.assert_allclose(cal.cam0.intrinsics, [458.654, 457.296, 367.215, 248.375])
    np.testing.assert_allclose(cal.cam1.distortion[0], -0.28368365)
    assert (cal.cam0.width, cal.cam0.height, cal.cam0.rate_hz) == (752, 480, 20.0)
    assert cal.imu.gyro_noise_density == pytest.approx(1.6968e-04)
    assert cal.imu.accel_random_walk == pytest.approx(3.0e-3)
    np.testing.assert_allclose(
        cal.cam0.T_BS[:3, 3], [-0.0216401454975, -0.064676986768, 0.00981073058949]
    )


def test_the_snippet_ground_truth_is_read_at_the_camera_stamps(euroc_micro: Path) -> None:
    gt = open_dataset(euroc_micro).groundtruth
    assert gt is not None
    assert len(gt) == 96
    assert gt.stamps_ns[0] == 1403715273262142976
    np.testing.assert_allclose(gt.positions[0], [0.878895, 2.1834, 0.948427])
    np.testing.assert_allclose(np.linalg.norm(gt.orientations_wxyz, axis=1), 1.0)
    assert gt.velocities is not None


def test_the_snippet_through_a_ros2_bag_gives_the_same_stream(
    euroc_micro: Path, tmp_path: Path
) -> None:
    ds = open_dataset(euroc_micro)
    items = list(ds.stream())
    with BagWriter(tmp_path / 'bag', storage='mcap', calibration=ds.calibration) as w:
        for item in items:
            if isinstance(item, ImuSample):
                w.write_imu(item)
            else:
                w.write_stereo(item)
    back = list(open_dataset(tmp_path / 'bag').stream())
    assert [x.stamp_ns for x in back] == [x.stamp_ns for x in items]
    frame_pairs = [(a, b) for a, b in zip(back, items, strict=True) if isinstance(a, StereoFrame)]
    for a, b in frame_pairs[::20]:
        assert isinstance(b, StereoFrame)
        np.testing.assert_array_equal(a.right, b.right)


def test_the_real_ground_truth_files_read_in_both_formats(groundtruth_dir: Path) -> None:
    tum = read_tum(groundtruth_dir / 'MH_01_easy.txt')
    assert tum.stamps_ns[0] == 1403636580838560000
    assert len(tum) > 30000
    assert tum.velocities is None
    csv = read_euroc_state_csv(groundtruth_dir / 'V1_02_medium.csv')
    assert csv.velocities is not None
    assert np.all(np.diff(csv.stamps_ns) > 0)
    auto = read_trajectory(groundtruth_dir / 'V1_02_medium.csv')
    np.testing.assert_array_equal(auto.positions, csv.positions)
