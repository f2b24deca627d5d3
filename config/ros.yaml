# ROS parameters for vio_node (ros2 run adf_vio vio_node --ros-args --params-file config/ros.yaml)
vio_node:
  ros__parameters:
    imu_topic: /imu0
    left_topic: /cam0/image_raw
    right_topic: /cam1/image_raw
    odom_frame: odom
    base_frame: base_link
