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

"""The whole loop on a laptop: fake hardware + controller (+ an MCAP recording, + the goals).

``ros2 launch joint_limits_qp fake.launch.py [method:=viability] [record:=true
record_path:=run.mcap] [pick_and_place:=true] [use_sim_time:=true]``

The package's ``robot_description`` node publishes ``urdf/ur5e.urdf`` on ``/robot_description``
(as robot_state_publisher would), the controller takes its model from there and is configured
and activated at start (``autostart:=false``: ``ros2 lifecycle set /controller configure``,
then ``activate``). ``use_sim_time:=true`` puts every node on ``/clock``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    params_file = LaunchConfiguration('params_file')
    method = LaunchConfiguration('method')
    record = LaunchConfiguration('record')
    record_path = LaunchConfiguration('record_path')
    log_level = LaunchConfiguration('log_level')
    ros_arguments = ['--log-level', log_level]
    arguments = ['--realtime-priority', LaunchConfiguration('realtime_priority')]
    sim_time = {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool)}
    interface = {'command_interface': LaunchConfiguration('command_interface')}
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('joint_limits_qp'), 'config', 'ur5e.yaml']),
            description='ROS 2 parameter file with the controller, fake_hardware and '
                        'pick_and_place sections'),
        DeclareLaunchArgument(
            'method', default_value='invariance',
            description='bound method: naive, psap, cbf, invariance or viability (overrides '
                        'the parameter file; changeable later with ros2 param set)'),
        DeclareLaunchArgument(
            'step_trigger', default_value='timer',
            description='when the controller steps: timer (the default here: the fake hardware '
                        'integrates each command when it arrives and publishes its joint states '
                        'on a timer of its own) or joint_state'),
        DeclareLaunchArgument(
            'command_interface', default_value='position',
            description='position (the fake forward_position_controller) or trajectory (the '
                        'fake joint_trajectory_controller: plans with their braking '
                        'continuation)'),
        DeclareLaunchArgument(
            'record', default_value='false',
            description='record an MCAP bag of the session (fake_hardware record_path)'),
        DeclareLaunchArgument(
            'record_path', default_value='fake_session.mcap',
            description='the MCAP file written when record is true (relative: to the '
                        'current directory)'),
        DeclareLaunchArgument(
            'pick_and_place', default_value='false',
            description='also start the goal sender, which plays the pick_and_place goals'),
        DeclareLaunchArgument(
            'realtime_priority', default_value='0',
            description='run the fake hardware and the controller SCHED_FIFO at this priority '
                        '(0: no; needs the permission)'),
        DeclareLaunchArgument(
            'autostart', default_value='true',
            description='configure and activate the controller at start (false: ros2 '
                        'lifecycle set /controller configure, then activate)'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='every node on /clock (a /clock publisher, or ros2 bag play --clock '
                        '500; the nodes wait for it)'),
        DeclareLaunchArgument(
            'urdf_file', default_value=PathJoinSubstitution(
                [FindPackageShare('joint_limits_qp'), 'urdf', 'ur5e.urdf']),
            description="the URDF published on /robot_description (the controller's model)"),
        DeclareLaunchArgument(
            'log_level', default_value='info', description='log level of the nodes'),
        Node(
            package='joint_limits_qp', executable='robot_description',
            name='robot_description_publisher', output='screen',
            parameters=[{'urdf_file': LaunchConfiguration('urdf_file')}, sim_time],
            ros_arguments=ros_arguments),
        Node(
            package='joint_limits_qp', executable='fake_hardware', name='fake_hardware',
            parameters=[params_file, {'record_path': record_path}, interface, sim_time],
            arguments=arguments, ros_arguments=ros_arguments, output='screen',
            condition=IfCondition(record)),
        Node(
            package='joint_limits_qp', executable='fake_hardware', name='fake_hardware',
            parameters=[params_file, interface, sim_time], arguments=arguments,
            ros_arguments=ros_arguments, output='screen', condition=UnlessCondition(record)),
        Node(
            package='joint_limits_qp', executable='controller', name='controller',
            parameters=[params_file, {
                'method': method, 'step_trigger': LaunchConfiguration('step_trigger'),
                'autostart': ParameterValue(LaunchConfiguration('autostart'), value_type=bool)},
                interface, sim_time],
            arguments=arguments, ros_arguments=ros_arguments, output='screen'),
        Node(
            package='joint_limits_qp', executable='pick_and_place', name='pick_and_place',
            parameters=[params_file, sim_time], ros_arguments=ros_arguments, output='screen',
            condition=IfCondition(LaunchConfiguration('pick_and_place'))),
    ])
