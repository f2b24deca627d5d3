"""Fuzzed sensor messages through vio_node's own callbacks (issue 33).

sensor_msgs/Image, CompressedImage, Imu and CameraInfo with random sizes, steps, encodings,
formats, NaNs and truncated data, from a seeded generator, are handed to a real
:class:`~adf_vio.ros.node.VioNode` (rclpy, in this process; its worker thread runs). No
exception may escape a callback, and each message counts exactly once: as accepted
(``*_ok``) or as a drop of the cause this test predicts on its own.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from sensor_msgs.msg import CameraInfo, CompressedImage, Image, Imu  # noqa: E402

from adf_vio.ros.qos import ensure_dds_profile  # noqa: E402

pytestmark = pytest.mark.ros
W, H = 752, 480  # the packaged EuRoC calibration
ENCODINGS = ['mono8', 'mono16', 'rgb8', 'bgr8', 'MONO8', 'rgba8', 'yuv422', '8UC1', '', 'bgr8 ']
FORMATS = ['png', 'jpeg', 'jpg', 'mono8; png compressed', '', 'bmp', 'compressedDepth png']
MODELS = ['plumb_bob', 'radtan', '', 'equidistant', 'rational_polynomial', 'PLUMB_BOB']
SIZES = {'mono8': 1, 'mono16': 2, 'rgb8': 3, 'bgr8': 3}
IMAGE_CAUSES = ('bad_encoding', 'image_truncated', 'bad_size', 'bad_message')


@pytest.fixture
def node(ros_domain: int) -> Iterator[Any]:
    from adf_vio.ros.node import VioNode

    ensure_dds_profile()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = VioNode(context=ctx)
    yield n
    n.shutdown()
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _size(rng: np.random.Generator) -> tuple[int, int]:
    if rng.random() < 0.1:
        return W, H
    return int(rng.integers(0, 12)), int(rng.integers(0, 12))


def _image(rng: np.random.Generator) -> tuple[Image, str]:
    """A random Image and the cause it must be dropped for ('' when it is usable)."""
    msg = Image()
    msg.encoding = str(rng.choice(ENCODINGS))
    msg.width, msg.height = _size(rng)
    enc = msg.encoding.lower()
    row = msg.width * SIZES.get(enc, 1)
    msg.step = max(0, row + int(rng.integers(-3, 5)))
    full = msg.step * msg.height
    n = int(rng.choice([full, max(0, full - int(rng.integers(1, 9))), full + 7, 0]))
    msg.is_bigendian = int(rng.integers(0, 2))
    msg.data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    if enc not in SIZES:
        return msg, 'bad_encoding'
    h, w, step = msg.height, msg.width, msg.step
    if h == 0 or w == 0 or step < row or n < step * (h - 1) + row:
        return msg, 'image_truncated'
    return msg, '' if (w, h) == (W, H) else 'bad_size'


def _compressed(rng: np.random.Generator) -> CompressedImage:
    import cv2

    msg = CompressedImage()
    msg.format = str(rng.choice(FORMATS))
    kind = rng.integers(0, 3)
    if kind == 0:  # noise bytes
        data = rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
    else:
        w, h = (
            (W, H) if rng.random() < 0.05 else (int(rng.integers(1, 40)), int(rng.integers(1, 40)))
        )
        img = rng.integers(0, 256, (h, w), dtype=np.uint8)
        ext = '.png' if rng.random() < 0.5 else '.jpg'
        data = cv2.imencode(ext, img)[1].tobytes()
        if kind == 2:  # truncated
            data = data[: int(rng.integers(0, len(data)))]
    msg.data = data
    return msg


def _number(rng: np.random.Generator) -> float:
    r = rng.random()
    if r < 0.03:
        return float('nan')
    if r < 0.05:
        return float(rng.choice([np.inf, -np.inf]))
    return float(rng.normal() * 10.0 ** int(rng.integers(-3, 4)))


def _imu(rng: np.random.Generator) -> tuple[Imu, str]:
    msg = Imu()
    msg.header.stamp.sec = int(rng.integers(-(2**31), 2**31 - 1))
    msg.header.stamp.nanosec = int(rng.integers(0, 1_000_000_000))
    values = [_number(rng) for _ in range(6)]
    g, a = msg.angular_velocity, msg.linear_acceleration
    g.x, g.y, g.z, a.x, a.y, a.z = values
    msg.orientation_covariance = [_number(rng) for _ in range(9)]
    return msg, '' if np.all(np.isfinite(values)) else 'imu_nonfinite'


def _camera_info(rng: np.random.Generator) -> tuple[CameraInfo, str]:
    msg = CameraInfo()
    msg.width, msg.height = _size(rng)
    msg.distortion_model = str(rng.choice(MODELS))
    k = [_number(rng) for _ in range(9)]
    if rng.random() < 0.5:
        k[0], k[4] = abs(k[0]), abs(k[4])
    msg.k = k
    d = [_number(rng) * 0.01 for _ in range(int(rng.choice([0, 4, 5, 5, 8])))]
    if len(d) == 5 and rng.random() < 0.7:
        d[4] = 0.0
    msg.d = d
    model = msg.distortion_model.lower()
    bad = (
        model not in ('plumb_bob', 'radtan', '')
        or len(d) > 5
        or (len(d) == 5 and d[4] != 0.0)
        or not np.all(np.isfinite(k + d))
        or msg.width == 0
        or msg.height == 0
        or not (k[0] > 0 and k[4] > 0)
    )
    return msg, 'camera_info_bad' if bad else ''


def _delta(node: Any, before: tuple[Counter[str], Counter[str]]) -> dict[str, int]:
    counts, drops = before
    out = {k: v - counts.get(k, 0) for k, v in node.counts.items() if v != counts.get(k, 0)}
    out.update({k: v - drops.get(k, 0) for k, v in node.drops.items() if v != drops.get(k, 0)})
    return out


def _snapshot(node: Any) -> tuple[Counter[str], Counter[str]]:
    with node.lock:
        return Counter(node.counts), Counter(node.drops)


def test_fuzzed_messages_never_raise_out_of_a_callback_and_count_once_by_cause(
    node: Any,
) -> None:
    rng = np.random.default_rng(33)
    cases: Counter[str] = Counter()
    t0 = time.perf_counter()
    for i in range(5000):
        key = 'left' if i % 2 else 'right'
        msg, cause = _image(rng)
        before = _snapshot(node)
        node._on_image(key, msg)
        delta = _delta(node, before)
        assert delta.get(f'{key}_in') == 1
        expected = cause or f'{key}_ok'
        assert delta.get(expected) == 1, (msg.encoding, msg.width, msg.height, msg.step, delta)
        assert sum(delta.get(c, 0) for c in (*IMAGE_CAUSES, f'{key}_ok')) == 1, delta
        cases[f'image {cause or "ok"}'] += 1
    for _ in range(2000):
        msg = _compressed(rng)
        before = _snapshot(node)
        node._on_image('left', msg)
        delta = _delta(node, before)
        outcome = [c for c in ('bad_encoding', 'bad_size', 'left_ok') if delta.get(c)]
        assert len(outcome) == 1, (msg.format, len(msg.data), delta)
        assert not delta.get('bad_message'), delta
        cases[f'compressed {outcome[0]}'] += 1
    for _ in range(5000):
        msg, cause = _imu(rng)
        before = _snapshot(node)
        node._on_imu(msg)
        delta = _delta(node, before)
        assert delta.get(cause or 'imu_ok') == 1, delta
        assert not delta.get('bad_message'), delta
        cases[f'imu {cause or "ok"}'] += 1
    for i in range(2000):
        key = 'left' if i % 2 else 'right'
        msg, cause = _camera_info(rng)
        before = _snapshot(node)
        node._on_camera_info(key, msg)
        delta = _delta(node, before)
        assert delta.get(cause or 'camera_info_ok') == 1, (list(msg.k), list(msg.d), delta)
        assert not delta.get('bad_message'), delta
        cases[f'camera_info {cause or "ok"}'] += 1
    elapsed = time.perf_counter() - t0
    total = sum(cases.values())
    print(f'\nfuzz: {total} messages in {elapsed:.1f} s: {dict(sorted(cases.items()))}')
    assert total == 14000
    # every kind of outcome came up (the generator reaches each branch)
    for outcome in (
        'image ok', 'image bad_encoding', 'image image_truncated', 'image bad_size',
        'compressed bad_encoding', 'compressed bad_size', 'imu ok', 'imu imu_nonfinite',
        'camera_info ok', 'camera_info camera_info_bad',
    ):  # fmt: skip
        assert cases[outcome] > 0, cases
    assert node.worker.is_alive()
