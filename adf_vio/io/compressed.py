"""sensor_msgs/CompressedImage (PNG, JPEG) to mono8, decoded with OpenCV.

Camera drivers and ``image_transport`` publish ``<image topic>/compressed`` with ``format``
strings such as ``jpeg``, ``png``, ``mono8; jpeg compressed mono8`` or ``rgb8; jpeg
compressed bgr8``: the payload is a complete PNG or JPEG file, whose colour images are BGR
(what ``cv2.imdecode`` returns). ``compressedDepth`` (depth images) is rejected.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from adf_vio.io.asl import to_mono8

COMPRESSED_IMAGE_TYPE = 'sensor_msgs/msg/CompressedImage'

#: Suffix that image_transport appends to an image topic for its compressed form.
COMPRESSED_SUFFIX = '/compressed'


def decode_compressed(data: Any, fmt: str = '') -> NDArray[np.uint8]:
    """Decode a PNG or JPEG payload to a mono8 image.

    Args:
        data: The compressed bytes (bytes, memoryview, array or a numpy uint8 array).
        fmt: The message's ``format`` (checked for ``compressedDepth`` and for a
            codec other than png / jpeg).

    Returns:
        Shape (H, W), uint8 (16-bit PNGs keep their high byte, colour becomes grey).

    Raises:
        ValueError: Unsupported format, or bytes that OpenCV cannot decode.
    """
    low = fmt.lower()
    if 'compresseddepth' in low:
        msg = f'unsupported compressed format {fmt!r} (compressedDepth: depth images)'
        raise ValueError(msg)
    codecs = ('png', 'jpeg', 'jpg')
    if low.strip() and not any(c in low for c in codecs):
        msg = f'unsupported compressed format {fmt!r} (expected png or jpeg)'
        raise ValueError(msg)
    buf = np.frombuffer(memoryview(data).cast('B'), dtype=np.uint8)
    if buf.size == 0:
        msg = 'empty compressed image'
        raise ValueError(msg)
    # OpenCV would print two lines of its own for each broken image; ours says it once.
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    finally:
        cv2.utils.logging.setLogLevel(level)
    if img is None:
        msg = f'cannot decode {buf.size} bytes of compressed image (format {fmt!r})'
        raise ValueError(msg)
    return to_mono8(img, 'compressed image')


def compressed_msg_to_mono8(msg: Any) -> NDArray[np.uint8]:
    """A sensor_msgs/CompressedImage (rosbags or rclpy object) to mono8; see above.

    Raises:
        ValueError: As :func:`decode_compressed`.
    """
    data = msg.data
    if isinstance(data, list):  # rclpy gives a list for some sequence types
        data = bytes(data)
    return decode_compressed(data, str(msg.format))


def encode_compressed(image: NDArray[np.uint8], codec: str, quality: int = 95) -> bytes:
    """Encode a mono8 image as PNG or JPEG (for writing test bags and tools).

    Args:
        image: Shape (H, W), uint8.
        codec: ``'png'`` or ``'jpeg'``.
        quality: JPEG quality, 0..100.

    Raises:
        ValueError: Unknown codec or encoder failure.
    """
    if codec not in ('png', 'jpeg'):
        msg = f'unknown codec {codec!r} (expected png or jpeg)'
        raise ValueError(msg)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if codec == 'jpeg' else []
    ok, buf = cv2.imencode('.png' if codec == 'png' else '.jpg', image, params)
    if not ok:
        msg = f'cannot encode a {image.shape} image as {codec}'
        raise ValueError(msg)
    return bytes(buf.tobytes())
