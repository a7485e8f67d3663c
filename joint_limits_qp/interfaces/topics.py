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

"""The session's topic names, message types and publishers' QoS: one place, no ROS needed.

The recorder (:mod:`joint_limits_qp.bag`), replay (:mod:`joint_limits_qp.replay`) and the ROS
nodes (:mod:`joint_limits_qp.ros`) all name the topics from here. The controller's own topics
are relative to its node name (``~/goal_pose``); ``GOAL_TOPIC`` and the others are what they
resolve to for the node ``/controller``, as a bag records them. :data:`OFFERED_QOS` is the QoS
each topic's publisher offers, with the policy names rmw and rosbag2 use
(:class:`QosProfile`): the ROS nodes build their rclpy profiles from it
(:mod:`joint_limits_qp.ros.conversions`) and the recorder writes it into a bag's metadata.
"""

from dataclasses import dataclass
from typing import Any, Dict, Mapping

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
NODE_TWIST_TOPIC = '~/twist_cmd'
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

#: RMW_DURATION_INFINITE as rosbag2 writes it: ``{sec: 9223372036, nsec: 854775807}``.
INFINITE = (9223372036, 854775807)

_HISTORIES = ('unknown', 'keep_last', 'keep_all', 'system_default')
_RELIABILITIES = ('reliable', 'best_effort', 'system_default', 'best_available', 'unknown')
_DURABILITIES = ('volatile', 'transient_local', 'system_default', 'best_available', 'unknown')
_LIVELINESSES = ('automatic', 'manual_by_topic', 'system_default', 'best_available', 'unknown')


@dataclass(frozen=True)
class QosProfile:
    """One publisher's QoS as rosbag2 records it (policy names as rmw spells them).

    Durations are ``(sec, nsec)``; :data:`INFINITE` for none.
    """

    reliability: str = 'reliable'
    durability: str = 'volatile'
    history: str = 'keep_last'
    depth: int = 10
    deadline: tuple = INFINITE
    lifespan: tuple = INFINITE
    liveliness: str = 'automatic'
    liveliness_lease_duration: tuple = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self):
        for name, allowed in (('history', _HISTORIES), ('reliability', _RELIABILITIES),
                              ('durability', _DURABILITIES), ('liveliness', _LIVELINESSES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f'QoS {name} {getattr(self, name)!r}: expected one of '
                                 f'{", ".join(allowed)}')

    def as_dict(self) -> Dict[str, Any]:
        """The profile as rosbag2 serialises it (its keys in its order)."""
        def duration(value):
            return {'sec': int(value[0]), 'nsec': int(value[1])}

        return {'history': self.history, 'depth': int(self.depth),
                'reliability': self.reliability, 'durability': self.durability,
                'deadline': duration(self.deadline), 'lifespan': duration(self.lifespan),
                'liveliness': self.liveliness,
                'liveliness_lease_duration': duration(self.liveliness_lease_duration),
                'avoid_ros_namespace_conventions': bool(self.avoid_ros_namespace_conventions)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'QosProfile':
        """A profile from rosbag2's serialisation (of version 9: policies by name)."""
        def duration(value):
            return (int(value['sec']), int(value['nsec']))

        return cls(reliability=str(data['reliability']), durability=str(data['durability']),
                   history=str(data['history']), depth=int(data['depth']),
                   deadline=duration(data['deadline']), lifespan=duration(data['lifespan']),
                   liveliness=str(data['liveliness']),
                   liveliness_lease_duration=duration(data['liveliness_lease_duration']),
                   avoid_ros_namespace_conventions=bool(
                       data['avoid_ros_namespace_conventions']))


#: Reliable, volatile, depth 10: the package's publishers but the status and the plans.
RELIABLE = QosProfile()
#: Reliable, transient local ("latched"), depth 1: the controller's ``~/status``.
LATCHED = QosProfile(durability='transient_local', depth=1)

#: What the package's publishers offer on the session's topics (the fake hardware's and the
#: driver's ``/joint_states``, the controller's commands or plans (depth 1, as
#: joint_trajectory_controller's subscription), bounds, diagnostics and latched status, the goal
#: sender's goals): the ROS nodes' publishers are made from these, and the recorder writes
#: these unless told otherwise.
OFFERED_QOS: Dict[str, QosProfile] = {
    JOINT_STATES_TOPIC: RELIABLE,
    COMMAND_TOPIC: RELIABLE,
    TRAJECTORY_TOPIC: QosProfile(depth=1),
    GOAL_TOPIC: RELIABLE,
    DIAGNOSTICS_TOPIC: RELIABLE,
    BOUNDS_TOPIC: RELIABLE,
    STATUS_TOPIC: LATCHED,
}
