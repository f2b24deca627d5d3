"""Calibration from sensor_msgs/CameraInfo (issue 13): real node process, live rclpy topics."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo
from test_ros_node_streams import MS, T0, NodeProcess, Peer, _texture, _wait

from adf_vio.errors import DataError
from adf_vio.io.calibration import default_calibration
from adf_vio.io.types import CameraCalibration
from adf_vio.ros.camera_info import camera_from_info, differences, info_topic
from adf_vio.ros.qos import sensor_qos

pytestmark = pytest.mark.ros


def _info(cam: CameraCalibration, model: str = 'plumb_bob', k3: float = 0.0) -> CameraInfo:
    msg = CameraInfo()
    msg.width, msg.height = int(cam.width), int(cam.height)
    fu, fv, cu, cv = (float(v) for v in cam.intrinsics)
    msg.k = [fu, 0.0, cu, 0.0, fv, cv, 0.0, 0.0, 1.0]
    msg.distortion_model = model
    d = [float(v) for v in cam.distortion]
    msg.d = [*d, k3] if model == 'plumb_bob' else d
    return msg


def test_camera_info_topics_and_conversion() -> None:
    assert info_topic('/cam0/image_raw') == '/cam0/camera_info'
    assert info_topic('/cam0/image_raw/compressed') == '/cam0/camera_info'
    assert info_topic('/stereo/left/image_rect') == '/stereo/left/camera_info'
    assert info_topic('image') == 'camera_info'
    cam = default_calibration().cam0
    for model in ('plumb_bob', 'radtan'):
        got = camera_from_info(_info(cam, model), cam)
        assert differences(got, cam) == []
        assert np.array_equal(got.T_BS, cam.T_BS)
    with pytest.raises(DataError, match='k3 must be 0'):
        camera_from_info(_info(cam, k3=0.01), cam)
    with pytest.raises(DataError, match="model 'equidistant' not supported"):
        camera_from_info(_info(cam, 'equidistant'), cam)
    other = camera_from_info(_info(cam), cam)
    other = CameraCalibration(
        640, 480, other.intrinsics + np.array([2.0, 0, 0, 0]), cam.distortion, cam.T_BS
    )
    assert differences(other, cam) == ['size 640x480 vs 752x480', 'fu 460.654 vs 458.654']


class InfoPeer(Peer):
    """The streams tests' peer plus CameraInfo publishers beside the image topics."""

    def __init__(self) -> None:
        super().__init__()
        qos = sensor_qos(True, 10)
        self.infos = [
            self.node.create_publisher(CameraInfo, f'/cam{i}/camera_info', qos) for i in (0, 1)
        ]

    def send_infos(self, cams: list[CameraCalibration], stamp_ns: int, **kw: float) -> None:
        for pub, cam in zip(self.infos, cams, strict=True):
            msg = _info(cam, **kw)  # type: ignore[arg-type]
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            pub.publish(msg)


@pytest.fixture
def info_peer(ros_domain: int) -> Iterator[InfoPeer]:
    p = InfoPeer()
    yield p
    p.close()


def _wait_infos_matched(peer: InfoPeer) -> None:
    assert _wait(lambda: all(p.get_subscription_count() for p in peer.infos), 15.0)


def test_a_camera_info_that_differs_from_the_calibration_is_logged_once(
    info_peer: InfoPeer, tmp_path: Path
) -> None:
    calib = default_calibration()
    wrong = CameraCalibration(
        752,
        480,
        calib.cam0.intrinsics + np.array([1.5, 0, 0, 0]),
        calib.cam0.distortion,
        calib.cam0.T_BS,
    )
    node = NodeProcess(tmp_path / 'node.log')
    try:
        info_peer.wait_matched()
        _wait_infos_matched(info_peer)
        for k in range(10):
            info_peer.send_infos([wrong, calib.cam1], T0 + k * 50 * MS)
            time.sleep(0.05)
        assert node.wait_for('/cam0/camera_info: CameraInfo differs'), node.text()
        time.sleep(0.5)
    finally:
        code = node.stop()
    text = node.text()
    assert code == 0, text
    assert text.count('CameraInfo differs') == 1
    assert (
        '/cam0/camera_info: CameraInfo differs from the packaged EuRoC calibration: '
        'fu 460.154 vs 458.654; using the calibration'
    ) in text
    assert '/cam1/camera_info: CameraInfo differs' not in text


def test_camera_info_use_takes_the_intrinsics_and_the_extrinsics_from_parameters(
    info_peer: InfoPeer, tmp_path: Path
) -> None:
    calib = default_calibration()
    cams = [
        CameraCalibration(
            640, 400, np.array([400.0, 401.0, 320.0, 200.0]), c.distortion * 0.5, c.T_BS
        )
        for c in (calib.cam0, calib.cam1)
    ]
    T_cam1 = np.eye(4)
    T_cam1[:3, 3] = [0.1, 0.0, 0.0]
    node = NodeProcess(
        tmp_path / 'node.log',
        camera_info='use',
        max_pending_frames=100,
        **{
            'calib.cam0.T_BS': str(np.eye(4).reshape(-1).tolist()),
            'calib.cam1.T_BS': str(T_cam1.reshape(-1).tolist()),
        },
    )
    img = [_texture(j)[:400, :640] for j in range(30)]
    try:
        info_peer.wait_matched()
        _wait_infos_matched(info_peer)
        for j in range(3):  # frames before any CameraInfo wait (dropped, counted)
            info_peer.send_stereo(T0 + j * 50 * MS, img[j])
        assert node.wait_for('waiting for CameraInfo on /cam0/camera_info and /cam1/camera_info')
        stamp = T0 + 200 * MS
        deadline = time.monotonic() + 15
        while 'cameras from CameraInfo' not in node.text():
            assert time.monotonic() < deadline, node.text()
            info_peer.send_infos(cams, stamp)
            time.sleep(0.1)
        for k in range(150):
            info_peer.send_imu(stamp)
            if k % 10 == 0:
                info_peer.send_infos(cams, stamp)  # as drivers do, with every frame
                info_peer.send_stereo(stamp, img[k // 10])
            stamp += 5 * MS
            time.sleep(0.003)
        last = stamp - 10 * 5 * MS
        assert _wait(lambda: any(s['stamp_ns'] == last for s in info_peer.status), 30.0), (
            node.text()
        )
    finally:
        code = node.stop()
    text = node.text()
    assert code == 0, text
    assert 'cameras from CameraInfo: cam0 640x400 fu 400 fv 401 cu 320 cv 200' in text
    assert 'T_BS and IMU from the calib.* parameters' in text
    assert 'not given: calib.cam0.rate_hz' in text  # the rest from the packaged calibration
    assert 'CameraInfo differs' not in text  # no calibration was given for the cameras
    last_status = info_peer.status[-1]
    # The 3 frames before CameraInfo waited, counted per image (an image whose callback ran
    # after the CameraInfo one is paired instead, or counted unpaired); none is lost.
    counts, drops = last_status['counts'], last_status['drops']
    assert 1 <= drops['no_camera_info'] <= 6
    unpaired = drops.get('unpaired_left', 0) + drops.get('unpaired_right', 0)
    images = counts['left_in'] + counts['right_in']
    assert images == 36
    assert images == drops['no_camera_info'] + unpaired + 2 * counts['frames_in'], (counts, drops)
    assert counts['frames_processed'] == counts['frames_in'] >= 15
    assert 'bad_size' not in drops
    assert 'Traceback' not in text
