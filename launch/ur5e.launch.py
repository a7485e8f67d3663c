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

Start the driver first (its own launch: robot_ip, ur_type, ...); it publishes the robot's URDF
(with its factory calibration) on ``/robot_description``, which the controller takes its model
and limits from. Then the commands need ``forward_position_controller`` active, one of two ways:

1. by hand: start the driver with ``initial_joint_controller:=forward_position_controller``, or
   ``ros2 control switch_controllers --deactivate scaled_joint_trajectory_controller --activate
   forward_position_controller``; then ``ros2 launch joint_limits_qp ur5e.launch.py``;
2. by the controller: ``ros2 launch joint_limits_qp ur5e.launch.py
   switch_controller:=forward_position_controller`` - its ``activate`` transition asks the
   controller manager to activate it (and deactivate ``switch_from``,
   scaled_joint_trajectory_controller by default) and streams only once it is active.

With ``command_interface:=trajectory`` the controller streams plans (the committed motion and
its braking continuation, trajectory_msgs/JointTrajectory) to the driver's default
``scaled_joint_trajectory_controller`` (``trajectory_topic``), which the driver starts with: no
switch is needed, and a late message is played on along the last plan instead of held. The
driver's speed slider scales the played time: below 100 % the arm follows the plans slower than
they were made, behind the committed commands (see docs/ros.md).

The controller is a lifecycle node, configured and activated at start (``autostart:=false``:
``ros2 lifecycle set /controller configure``, then ``activate``); ``ros2 lifecycle set
/controller deactivate`` brakes the arm to rest within the limits and stops the commands.
With ``tf_prefix:=ur_`` (the driver's) every joint and frame name gets the prefix.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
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
            'autostart', default_value='true',
            description='configure and activate the controller at start (false: ros2 '
                        'lifecycle set /controller configure, then activate)'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='run on /clock (a simulator, or ros2 bag play --clock 500)'),
        DeclareLaunchArgument(
            'tf_prefix', default_value='',
            description="the driver's tf_prefix, put in front of every joint and frame name"),
        DeclareLaunchArgument(
            'robot_description_source', default_value='topic',
            description="where the URDF comes from: topic (/robot_description, the driver's) "
                        'or file (the urdf parameter of the parameter file)'),
        DeclareLaunchArgument(
            'switch_controller', default_value='',
            description='on activate, ask the controller manager to activate this controller '
                        '(forward_position_controller) first; empty: switch yourself'),
        DeclareLaunchArgument(
            'switch_from', default_value='scaled_joint_trajectory_controller',
            description='the controllers that switch deactivates (comma-separated)'),
        DeclareLaunchArgument(
            'command_interface', default_value='position',
            description='position (forward_position_controller) or trajectory (plans with '
                        "their braking continuation for the driver's "
                        'scaled_joint_trajectory_controller)'),
        DeclareLaunchArgument(
            'latency_margin', default_value='0.004',
            description='trajectory interface: how late (s) a plan may reach the driver and '
                        'change nothing already played'),
        DeclareLaunchArgument(
            'trajectory_topic',
            default_value='/scaled_joint_trajectory_controller/joint_trajectory',
            description='the plans (trajectory_msgs/msg/JointTrajectory) of the trajectory '
                        'interface'),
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
            parameters=[LaunchConfiguration('params_file'), {
                'method': LaunchConfiguration('method'),
                'command_interface': LaunchConfiguration('command_interface'),
                'command.latency_margin': ParameterValue(LaunchConfiguration('latency_margin'),
                                                         value_type=float),
                'autostart': ParameterValue(LaunchConfiguration('autostart'), value_type=bool),
                'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool),
                'tf_prefix': ParameterValue(LaunchConfiguration('tf_prefix'), value_type=str),
                'robot_description_source': LaunchConfiguration('robot_description_source'),
                'switch_controller': ParameterValue(LaunchConfiguration('switch_controller'),
                                                    value_type=str),
                'switch_from': ParameterValue(LaunchConfiguration('switch_from'),
                                              value_type=str)}],
            remappings=[
                ('/joint_states', LaunchConfiguration('joint_states_topic')),
                ('/forward_position_controller/commands', LaunchConfiguration('command_topic')),
                ('/joint_trajectory_controller/joint_trajectory',
                 LaunchConfiguration('trajectory_topic')),
                ('~/goal_pose', LaunchConfiguration('goal_topic')),
            ],
            ros_arguments=['--log-level', LaunchConfiguration('log_level')],
            output='screen', emulate_tty=True),
    ])
