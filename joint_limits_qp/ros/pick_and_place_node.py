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

"""The ``pick_and_place`` node: sends the Section 4 goals, each once the previous is reached.

``ros2 run joint_limits_qp pick_and_place [--ros-args --params-file config/ur5e.yaml]``

The goals are the ``pick_and_place`` section of the parameter file (``waypoints``, each with
``NAME.position`` and ``NAME.orientation`` in ``frame_id``), validated by
:func:`~joint_limits_qp.config.load_task_config`'s code. The node waits until the controller
subscribes to the goal topic and reports ``holding`` or ``reached`` (it is active and has joint
states), then for each waypoint publishes a ``geometry_msgs/msg/PoseStamped`` on
``/controller/goal_pose`` and follows the controller's latched ``/controller/status``, as
:class:`~joint_limits_qp.harness.goal_sequence.GoalSequence` (the ROS-free logic, tested without
ROS) decides: the next goal once one is ``reached`` for ``settle_time`` s; stop when a goal is not
accepted (``tracking``) within ``accept_timeout`` s or the controller drops it (``stopping``,
``error``); give up a goal not reached within ``goal_timeout`` s (as the simulator does).

It exits with 0 when every goal was reached, 1 otherwise. Remap the two topics to drive a
controller of another name. Every wait is on the node's clock (sim time with
``use_sim_time``).
"""

import sys
from typing import List, Optional

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String

from .conversions import GOAL_QOS, msg_from_dict, STATUS_SUBSCRIPTION_QOS
from .parameters import (
    DeclaredParameters,
    task_config,
    task_defaults,
    TASK_RANGES,
    waypoint_parameters,
)
from .runner import run_node
from ..config import Parameter, TASK_PARAMETERS
from ..harness.goal_sequence import ACCEPT_TIMEOUT, GoalOutcome, GoalSequence
from ..interfaces.messages import pose_goal_to_dict
from ..interfaces.topics import GOAL_TOPIC, STATUS_TOPIC

NODE_PARAMETERS = {
    'accept_timeout': Parameter('double', ACCEPT_TIMEOUT,
                                'longest wait for a goal to be accepted, s'),
}


class PickAndPlaceNode(Node):
    """The goal sender (see the module): the wiring of a :class:`GoalSequence`.

    Args:
        node_name: ``pick_and_place`` (the parameter file's section).
        **kwargs: passed to ``rclpy.node.Node``.

    Attributes:
        done: a future that gets the list of :class:`GoalOutcome` when the sequence ends.
        sequence: the :class:`~joint_limits_qp.harness.goal_sequence.GoalSequence`.

    Raises:
        ConfigError: invalid goals (named).
    """

    def __init__(self, node_name: str = 'pick_and_place', **kwargs):
        super().__init__(node_name, **kwargs)
        defaults = task_defaults()
        base = DeclaredParameters(self, TASK_PARAMETERS, defaults, read_only=TASK_PARAMETERS,
                                  ranges=TASK_RANGES, extra=NODE_PARAMETERS,
                                  extra_read_only=NODE_PARAMETERS)
        names = base.values()['waypoints']
        table = waypoint_parameters(names)
        goals = DeclaredParameters(self, table, defaults, read_only=table)
        values = base.values()
        values.update(goals.values())
        self.task = task_config(values)
        self.accept_timeout = float(base.extra_value('accept_timeout'))
        self.sequence = GoalSequence(self.task.waypoints, self.task.frame_id,
                                     self.accept_timeout, self.task.goal_timeout,
                                     self.task.settle_time)
        self.done = Future()
        self._publisher = self.create_publisher(PoseStamped, GOAL_TOPIC, GOAL_QOS)
        self.create_subscription(String, STATUS_TOPIC, self._on_status,
                                 STATUS_SUBSCRIPTION_QOS)
        self._timer = self.create_timer(0.02, self._tick)
        self.get_logger().info(
            f'{len(self.task.waypoints)} goals in {self.task.frame_id!r}: '
            f'{", ".join(w.name for w in self.task.waypoints)}; waiting for the controller on '
            f'{self._publisher.topic_name}')

    @property
    def outcomes(self) -> List[GoalOutcome]:
        return self.sequence.outcomes

    @property
    def status(self) -> Optional[str]:
        return self.sequence.status

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_status(self, msg: String):
        self.sequence.on_status(msg.data, self._now())

    def _tick(self):
        if self.done.done():
            return
        goal, messages = self.sequence.tick(self._now(),
                                            self._publisher.get_subscription_count() > 0)
        if goal is not None:    # stamped now, on the node's clock
            self._publisher.publish(msg_from_dict(PoseStamped, pose_goal_to_dict(goal)))
        logger = self.get_logger()
        for level, text in messages:
            # One call site per severity: rclpy refuses another severity from the same line.
            if level == 'error':
                logger.error(text)
            elif level == 'warning':
                logger.warning(text)
            else:
                logger.info(text)
        if self.sequence.done:
            self._timer.cancel()
            self.done.set_result(self.sequence.outcomes)


def exit_code(node: PickAndPlaceNode) -> int:
    """0 when every goal was reached, 1 otherwise (stopped before the end, a goal missed)."""
    outcomes = node.done.result() if node.done.done() else []
    return 0 if outcomes and len(outcomes) == len(node.task.waypoints) and all(
        o.reached for o in outcomes) else 1


def main(args=None):
    sys.exit(run_node(PickAndPlaceNode, args, until=lambda node: node.done,
                      exit_code=exit_code))


__all__ = ['GoalOutcome', 'PickAndPlaceNode', 'main']
