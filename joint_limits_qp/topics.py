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

"""The session's topic names and message types: one place, no ROS needed.

The recorder (:mod:`joint_limits_qp.bag`), replay (:mod:`joint_limits_qp.replay`) and the ROS
nodes (:mod:`joint_limits_qp.ros`) all name the topics from here. The controller's own topics
are relative to its node name (``~/goal_pose``); ``GOAL_TOPIC`` and the others are what they
resolve to for the node ``/controller``, as a bag records them.
"""

#: The driver's joint states (joint_state_broadcaster on a UR; the fake hardware here).
JOINT_STATES_TOPIC = '/joint_states'
#: The position commands, ros2_control's forward_position_controller input.
COMMAND_TOPIC = '/forward_position_controller/commands'
TRAJECTORY_TOPIC = '/joint_trajectory_controller/joint_trajectory'
#: Diagnostics (diagnostic_aggregator's input).
DIAGNOSTICS_TOPIC = '/diagnostics'
#: The robot's URDF (std_msgs/String, transient-local), as robot_state_publisher and the UR
#: driver publish it; relative, so that a namespace applies.
DESCRIPTION_TOPIC = 'robot_description'

#: The controller's node name, and its topics relative to it.
CONTROLLER_NODE = 'controller'
NODE_GOAL_TOPIC = '~/goal_pose'
NODE_BOUNDS_TOPIC = '~/bounds'
NODE_STATUS_TOPIC = '~/status'

#: The controller's topics, resolved for the node ``/controller``.
GOAL_TOPIC = f'/{CONTROLLER_NODE}/goal_pose'
BOUNDS_TOPIC = f'/{CONTROLLER_NODE}/bounds'
STATUS_TOPIC = f'/{CONTROLLER_NODE}/status'

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
COMMAND_TYPE = 'std_msgs/msg/Float64MultiArray'
TRAJECTORY_TYPE = 'trajectory_msgs/msg/JointTrajectory'
GOAL_TYPE = 'geometry_msgs/msg/PoseStamped'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
BOUNDS_TYPE = 'std_msgs/msg/Float64MultiArray'
STATUS_TYPE = 'std_msgs/msg/String'

#: Topic -> message type of the session's topics (resolved names).
TOPIC_TYPES = {
    JOINT_STATES_TOPIC: JOINT_STATE_TYPE,
    COMMAND_TOPIC: COMMAND_TYPE,
    TRAJECTORY_TOPIC: TRAJECTORY_TYPE,
    GOAL_TOPIC: GOAL_TYPE,
    DIAGNOSTICS_TOPIC: DIAGNOSTICS_TYPE,
    BOUNDS_TOPIC: BOUNDS_TYPE,
    STATUS_TOPIC: STATUS_TYPE,
}
