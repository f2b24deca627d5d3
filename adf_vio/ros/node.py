"""The ``vio_node`` executable: an rclpy node around the ROS-free estimator."""

from __future__ import annotations

import sys
from collections.abc import Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

#: ROS parameter name -> default.
PARAMETERS: dict[str, object] = {
    'imu_topic': '/imu0',
    'left_topic': '/cam0/image_raw',
    'right_topic': '/cam1/image_raw',
    'odom_frame': 'odom',
    'base_frame': 'base_link',
}


class VioNode(Node):
    """Subscribes to IMU + stereo, publishes odometry (filled in by the node issue)."""

    def __init__(self) -> None:
        super().__init__('vio_node')
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        for name in PARAMETERS:
            value = self.get_parameter(name).value
            self.get_logger().info(f'parameter {name} = {value!r}')


def main(argv: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT; returns 0 on a clean shutdown."""
    rclpy.init(args=list(argv) if argv is not None else sys.argv)
    try:
        node = VioNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
