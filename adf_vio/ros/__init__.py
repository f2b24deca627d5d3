"""The ROS 2 adapter: the only part of adf_vio that imports rclpy."""
