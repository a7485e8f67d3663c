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

"""The controller against ros2_control's mock hardware, set up as the Universal Robots driver.

``ros2 launch joint_limits_qp ur5e_mock.launch.py [step_trigger:=timer]
[pick_and_place:=true]``

- the UR5e of ur_description's ``ur_mocked.urdf.xacro`` (``ur_type:=ur5e``; its ros2_control tag
  selects ``mock_components/GenericSystem``, which applies each command as the next state),
  starting at home (``config/ur5e_mock_initial_positions.yaml``);
- its URDF on ``/robot_description`` (std_msgs/String, reliable + transient local), published by
  the package's ``robot_description`` node, for the controller manager;
- ``ros2_control_node`` at 500 Hz with ``joint_state_broadcaster`` and
  ``forward_position_controller`` (``config/ur5e_mock_controllers.yaml``), both started by the
  controller manager's ``spawner``, as the driver starts them with
  ``initial_joint_controller:=forward_position_controller``; with
  ``command_interface:=trajectory``, ``joint_trajectory_controller`` instead, and the
  controller streams plans to it;
- the ``controller`` (``config/ur5e.yaml``), its model and limits from the same
  ``/robot_description``, configured and activated at start (``autostart``); with
  ``switch_controller:=forward_position_controller`` its activation asks the controller
  manager for that controller (already active here: the switch is checked, not needed) and,
  with ``pick_and_place:=true``, the goal sender.

Needs ros2_control (controller_manager, mock_components, joint_state_broadcaster,
position_controllers), xacro and ur_description: ``ros-jazzy-ros2-control``,
``ros-jazzy-ros2-controllers``, ``ros-jazzy-xacro`` and ``ros-jazzy-ur-description``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, LaunchConfigurationEquals
from launch.substitutions import Command, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    share = FindPackageShare('joint_limits_qp')
    params_file = LaunchConfiguration('params_file')
    log_level = LaunchConfiguration('log_level')
    robot_description = Command([
        'xacro ',
        PathJoinSubstitution([FindPackageShare('ur_description'), 'urdf',
                              'ur_mocked.urdf.xacro']),
        ' ur_type:=', LaunchConfiguration('ur_type'), ' name:=ur',
        ' initial_positions_file:=', LaunchConfiguration('initial_positions_file')])
    return LaunchDescription([
        DeclareLaunchArgument(
            'ur_type', default_value='ur5e',
            description='ur_description robot type (the controller is set up for the ur5e)'),
        DeclareLaunchArgument(
            'initial_positions_file',
            default_value=PathJoinSubstitution([share, 'config',
                                                'ur5e_mock_initial_positions.yaml']),
            description='initial joint positions of the mock hardware (joint: position)'),
        DeclareLaunchArgument(
            'controllers_file',
            default_value=PathJoinSubstitution([share, 'config', 'ur5e_mock_controllers.yaml']),
            description='controller manager parameters (update_rate, the controllers)'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([share, 'config', 'ur5e.yaml']),
            description='ROS 2 parameter file with the controller and pick_and_place sections'),
        DeclareLaunchArgument(
            'method', default_value='invariance',
            description='bound method: naive, psap, cbf, invariance or viability'),
        DeclareLaunchArgument(
            'command_interface', default_value='position',
            description='position (forward_position_controller) or trajectory '
                        '(joint_trajectory_controller: plans with their braking continuation)'),
        DeclareLaunchArgument(
            'latency_margin', default_value='0.004',
            description='trajectory interface: how late (s) a plan may reach the controller '
                        'manager and change nothing already played'),
        DeclareLaunchArgument(
            'command_topic', default_value='/forward_position_controller/commands',
            description="the controller's position commands (remapped; bench-node puts its "
                        'fault relay between)'),
        DeclareLaunchArgument(
            'trajectory_topic', default_value='/joint_trajectory_controller/joint_trajectory',
            description="the controller's plans (remapped, as command_topic)"),
        DeclareLaunchArgument(
            'step_trigger', default_value='joint_state',
            description='when the controller steps: joint_state (on each /joint_states of the '
                        'broadcaster, the default) or timer (a timer at rate)'),
        DeclareLaunchArgument(
            'bounds_rate', default_value='50.0',
            description='~/bounds messages per second (0.0: every step)'),
        DeclareLaunchArgument(
            'timing_window', default_value='5000',
            description="steps in the controller's timing percentiles (/diagnostics)"),
        DeclareLaunchArgument(
            'min_step_interval', default_value='0.5',
            description='joint_state trigger: a joint state this many periods or less after '
                        'the previous step waits for the next step (0.0: every state steps)'),
        DeclareLaunchArgument(
            'gc_rate', default_value='0.0',
            description="the controller's garbage collections per second, automatic ones off "
                        '(0.0: automatic)'),
        DeclareLaunchArgument(
            'realtime_priority', default_value='0',
            description='run the controller SCHED_FIFO at this priority (0: no; needs the '
                        'permission)'),
        DeclareLaunchArgument(
            'cpus', default_value='',
            description='pin the controller to these cores (comma-separated; empty: no)'),
        DeclareLaunchArgument(
            'controller', default_value='true',
            description='start the joint_limits_qp controller'),
        DeclareLaunchArgument(
            'pick_and_place', default_value='false',
            description='also start the goal sender, which plays the pick_and_place goals'),
        DeclareLaunchArgument(
            'autostart', default_value='true',
            description='configure and activate the controller at start (false: ros2 '
                        'lifecycle set /controller configure, then activate)'),
        DeclareLaunchArgument(
            'switch_controller', default_value='',
            description='on activate, ask the controller manager to activate this controller '
                        '(forward_position_controller) and stream once it is active'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='the joint_limits_qp nodes on /clock'),
        DeclareLaunchArgument(
            'log_level', default_value='info', description='log level of the nodes'),
        Node(
            package='joint_limits_qp', executable='robot_description',
            name='robot_description_publisher', output='screen',
            parameters=[{'robot_description': ParameterValue(robot_description,
                                                             value_type=str)}],
            ros_arguments=['--log-level', log_level]),
        Node(
            package='controller_manager', executable='ros2_control_node',
            parameters=[LaunchConfiguration('controllers_file')], output='screen',
            ros_arguments=['--log-level', log_level]),
        Node(
            package='controller_manager', executable='spawner', output='screen',
            arguments=['joint_state_broadcaster', 'forward_position_controller',
                       '--controller-manager', '/controller_manager'],
            condition=LaunchConfigurationEquals('command_interface', 'position')),
        Node(
            package='controller_manager', executable='spawner', output='screen',
            arguments=['joint_state_broadcaster', 'joint_trajectory_controller',
                       '--controller-manager', '/controller_manager'],
            condition=LaunchConfigurationEquals('command_interface', 'trajectory')),
        Node(
            package='joint_limits_qp', executable='controller', name='controller',
            parameters=[params_file, {
                'method': LaunchConfiguration('method'),
                'command_interface': LaunchConfiguration('command_interface'),
                'command.latency_margin': ParameterValue(LaunchConfiguration('latency_margin'),
                                                         value_type=float),
                'step_trigger': LaunchConfiguration('step_trigger'),
                'bounds_rate': ParameterValue(LaunchConfiguration('bounds_rate'),
                                              value_type=float),
                'timing_window': ParameterValue(LaunchConfiguration('timing_window'),
                                                value_type=int),
                'gc_rate': ParameterValue(LaunchConfiguration('gc_rate'), value_type=float),
                'min_step_interval': ParameterValue(LaunchConfiguration('min_step_interval'),
                                                    value_type=float),
                'autostart': ParameterValue(LaunchConfiguration('autostart'), value_type=bool),
                'switch_controller': ParameterValue(LaunchConfiguration('switch_controller'),
                                                    value_type=str),
                'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                               value_type=bool)}],
            remappings=[
                ('/forward_position_controller/commands', LaunchConfiguration('command_topic')),
                ('/joint_trajectory_controller/joint_trajectory',
                 LaunchConfiguration('trajectory_topic'))],
            arguments=['--realtime-priority', LaunchConfiguration('realtime_priority'),
                       '--cpus', LaunchConfiguration('cpus')],
            ros_arguments=['--log-level', log_level], output='screen',
            condition=IfCondition(LaunchConfiguration('controller'))),
        Node(
            package='joint_limits_qp', executable='pick_and_place', name='pick_and_place',
            parameters=[params_file, {'use_sim_time': ParameterValue(
                LaunchConfiguration('use_sim_time'), value_type=bool)}],
            ros_arguments=['--log-level', log_level],
            output='screen', condition=IfCondition(LaunchConfiguration('pick_and_place'))),
    ])
