"""Launch vio_node with config/euroc.yaml (``ros2 launch adf_vio vio.launch.py``)."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Start vio_node with the package's parameter file (override with params_file:=...)."""
    default_params = os.path.join(get_package_share_directory('adf_vio'), 'config', 'ros.yaml')
    return LaunchDescription(
        [
            DeclareLaunchArgument('params_file', default_value=default_params),
            DeclareLaunchArgument('use_sim_time', default_value='false'),
            Node(
                package='adf_vio',
                executable='vio_node',
                name='vio_node',
                output='screen',
                parameters=[
                    LaunchConfiguration('params_file'),
                    {'use_sim_time': LaunchConfiguration('use_sim_time')},
                ],
            ),
        ]
    )
