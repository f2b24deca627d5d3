"""Launch vio_node, and RViz on request (``ros2 launch adf_vio vio.launch.py [rviz:=true]``).

Arguments (``name:=value``):
    params_file: the node's parameter file (default: the installed config/ros.yaml).
    use_sim_time: ``true`` to follow /clock (bag_replay publishes it).
    imu_topic, left_topic, right_topic: remap the node's inputs (default /imu0,
        /cam0/image_raw, /cam1/image_raw); CameraInfo is read beside the remapped images.
    namespace: the node's namespace (its outputs become <namespace>/vio/...).
    rviz: ``true`` also starts rviz2 with rviz_config (checked first: without rviz2 the launch
        stops with one error line and starts nothing).
    rviz_config: the RViz layout (default: the installed config/adf_vio.rviz).
    log_level: the node's log level (debug, info, warn, error).
"""

import os

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from adf_vio.ros.launch_check import rviz_problem

#: (name, default, description) of every launch argument.
ARGUMENTS = (
    ('params_file', 'ros.yaml', 'vio_node parameter file'),
    ('use_sim_time', 'false', 'follow /clock (bag replay)'),
    ('imu_topic', '/imu0', 'sensor_msgs/Imu input'),
    ('left_topic', '/cam0/image_raw', 'left (cam0) image input'),
    ('right_topic', '/cam1/image_raw', 'right (cam1) image input'),
    ('namespace', '', 'namespace of the node and its outputs'),
    ('rviz', 'false', 'also start rviz2'),
    ('rviz_config', 'adf_vio.rviz', 'RViz layout'),
    ('log_level', 'info', 'vio_node log level'),
)


def generate_launch_description() -> LaunchDescription:
    """vio_node with the package's parameter file, remappable inputs, RViz on request."""
    config = os.path.join(get_package_share_directory('adf_vio'), 'config')
    files = {'ros.yaml', 'adf_vio.rviz'}
    actions = [
        DeclareLaunchArgument(
            name,
            default_value=os.path.join(config, default) if default in files else default,
            description=text,
        )
        for name, default, text in ARGUMENTS
    ]
    actions.append(OpaqueFunction(function=_checked_actions))
    return LaunchDescription(actions)


def _checked_actions(context: LaunchContext) -> list[Node]:
    """vio_node and rviz2, once the rviz check passed (else an error and nothing started)."""
    problem = rviz_problem(LaunchConfiguration('rviz').perform(context), get_package_prefix)
    if problem is not None:
        raise RuntimeError(problem)  # launch: one "[ERROR] [launch]: ..." line, exit 1
    arg = LaunchConfiguration
    return [
        Node(
            package='adf_vio',
            executable='vio_node',
            name='vio_node',
            namespace=arg('namespace'),
            output='screen',
            parameters=[arg('params_file'), {'use_sim_time': arg('use_sim_time')}],
            remappings=[
                ('/imu0', arg('imu_topic')),
                ('/cam0/image_raw', arg('left_topic')),
                ('/cam1/image_raw', arg('right_topic')),
            ],
            ros_arguments=['--log-level', arg('log_level')],
        ),
        Node(
            package='rviz2',
            executable='rviz2',
            name='rviz2',
            output='screen',
            arguments=['-d', arg('rviz_config')],
            parameters=[{'use_sim_time': arg('use_sim_time')}],
            condition=IfCondition(arg('rviz')),
        ),
    ]
