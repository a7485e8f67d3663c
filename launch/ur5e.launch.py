# Copyright 2026 The joint_limits_qp Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The controller alone, next to the Universal Robots ROS 2 driver.

Start the driver first (its own launch: robot_ip, ur_type, ...) with
``initial_joint_controller:=forward_position_controller``, or switch to it with
``ros2 control switch_controllers --deactivate scaled_joint_trajectory_controller --activate
forward_position_controller``; then ``ros2 launch joint_limits_qp ur5e.launch.py``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('joint_limits_qp'), 'config', 'ur5e.yaml']),
            description='ROS 2 parameter file with the controller section (joint names, '
                        'limits, gains, method)'),
        DeclareLaunchArgument(
            'method', default_value='invariance',
            description='bound method: naive, psap, cbf, invariance or viability (overrides '
                        'the parameter file; changeable later with ros2 param set)'),
        DeclareLaunchArgument(
            'joint_states_topic', default_value='/joint_states',
            description="the driver's joint states (sensor_msgs/msg/JointState)"),
        DeclareLaunchArgument(
            'command_topic', default_value='/forward_position_controller/commands',
            description='the position command (std_msgs/msg/Float64MultiArray) of the '
                        "driver's forward_position_controller"),
        DeclareLaunchArgument(
            'goal_topic', default_value='/controller/goal_pose',
            description='the goal poses (geometry_msgs/msg/PoseStamped in base_link)'),
        DeclareLaunchArgument(
            'log_level', default_value='info', description='log level of the controller'),
        Node(
            package='joint_limits_qp', executable='controller', name='controller',
            parameters=[LaunchConfiguration('params_file'),
                        {'method': LaunchConfiguration('method')}],
            remappings=[
                ('/joint_states', LaunchConfiguration('joint_states_topic')),
                ('/forward_position_controller/commands', LaunchConfiguration('command_topic')),
                ('~/goal_pose', LaunchConfiguration('goal_topic')),
            ],
            ros_arguments=['--log-level', LaunchConfiguration('log_level')],
            output='screen', emulate_tty=True),
    ])
