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
``/controller/goal_pose`` and follows the controller's latched ``/controller/status``:

- ``tracking`` means the goal was accepted; without it within ``accept_timeout`` s the goal was
  refused (the controller's log says why: wrong frame, out of reach, no valid joint state) and
  the node stops;
- ``reached`` held for ``settle_time`` s: the next goal is sent;
- ``stopping`` or ``error``: the controller dropped the goal (bad or missing joint states) and
  the node stops; a goal not reached within ``goal_timeout`` s is given up and the next one
  sent (as the simulator does).

It exits with 0 when every goal was reached, 1 otherwise. Remap the two topics to drive a
controller of another name. Every wait is on the node's clock (sim time with
``use_sim_time``).
"""

import sys
from typing import List, Optional

from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String

from .conversions import GOAL_QOS, msg_from_dict, STATUS_QOS
from .parameters import (
    DeclaredParameters,
    task_config,
    task_defaults,
    TASK_RANGES,
    waypoint_parameters,
)
from ..config import Parameter, TASK_PARAMETERS
from ..control_loop import ERROR, HOLDING, REACHED, STOPPING, TRACKING
from ..errors import JointLimitsQPError
from ..messages import pose_goal_to_dict
from ..state import PoseGoal

GOAL_TOPIC = '/controller/goal_pose'
STATUS_TOPIC = '/controller/status'

#: The controller's statuses in which it takes a first goal: active, with joint states.
READY = (HOLDING, REACHED)

NODE_PARAMETERS = {
    'accept_timeout': Parameter('double', 2.0, 'longest wait for a goal to be accepted, s'),
}


class GoalOutcome:
    """One goal: when it was sent, accepted and reached (seconds since the first goal)."""

    def __init__(self, name: str, sent: float):
        self.name = name
        self.sent = sent
        self.accepted: Optional[float] = None
        self.reached: Optional[float] = None
        self.failure = ''

    def __repr__(self):
        return (f'GoalOutcome({self.name!r}, sent={self.sent:.3f}, accepted={self.accepted}, '
                f'reached={self.reached}, failure={self.failure!r})')


class PickAndPlaceNode(Node):
    """The goal sender (see the module).

    Args:
        node_name: ``pick_and_place`` (the parameter file's section).
        **kwargs: passed to ``rclpy.node.Node``.

    Attributes:
        done: a future that gets the list of :class:`GoalOutcome` when the sequence ends.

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
        self.done = Future()
        self.outcomes: List[GoalOutcome] = []
        self.status: Optional[str] = None
        self._index = -1
        self._reached_since: Optional[float] = None
        self._start = None
        self._publisher = self.create_publisher(PoseStamped, GOAL_TOPIC, GOAL_QOS)
        self.create_subscription(String, STATUS_TOPIC, self._on_status, STATUS_QOS)
        self._timer = self.create_timer(0.02, self._tick)
        self.get_logger().info(
            f'{len(self.task.waypoints)} goals in {self.task.frame_id!r}: '
            f'{", ".join(w.name for w in self.task.waypoints)}; waiting for the controller on '
            f'{self._publisher.topic_name}')

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_status(self, msg: String):
        self.status = msg.data
        outcome = self.outcomes[-1] if self.outcomes else None
        if outcome is None or outcome.failure or outcome.reached is not None:
            return
        now = self._now() - self._start
        if msg.data == TRACKING and outcome.accepted is None:
            outcome.accepted = now
        if msg.data == REACHED and outcome.accepted is not None:
            self._reached_since = self._now()
        else:
            self._reached_since = None

    def _send(self, index: int):
        waypoint = self.task.waypoints[index]
        stamp = self.get_clock().now().nanoseconds * 1e-9
        goal = PoseGoal(stamp, self.task.frame_id, waypoint.position, waypoint.quaternion_xyzw)
        if self._start is None:
            self._start = self._now()
        self._index = index
        self._reached_since = None
        self.outcomes.append(GoalOutcome(waypoint.name, self._now() - self._start))
        self._publisher.publish(msg_from_dict(PoseStamped, pose_goal_to_dict(goal)))
        self.get_logger().info(
            f'goal {index + 1}/{len(self.task.waypoints)} {waypoint.name!r}: position '
            f'{waypoint.position.tolist()}, orientation {waypoint.quaternion_xyzw.tolist()}')

    def _finish(self):
        self._timer.cancel()
        reached = sum(o.reached is not None for o in self.outcomes)
        self.get_logger().info(f'{reached}/{len(self.task.waypoints)} goals reached')
        self.done.set_result(self.outcomes)

    def _tick(self):
        if self.done.done():
            return
        if self._index < 0:
            if self._publisher.get_subscription_count() > 0 and self.status in READY:
                self._send(0)
            return
        outcome = self.outcomes[-1]
        now = self._now()
        elapsed = now - self._start - outcome.sent
        if outcome.accepted is None:
            if elapsed > self.accept_timeout:
                self._fail(outcome, f'not accepted within {self.accept_timeout:g} s (status '
                                    f"{self.status!r}; see the controller's log)")
            return
        if self.status in (STOPPING, ERROR):
            self._fail(outcome, f'dropped by the controller (status {self.status!r})')
            return
        if (self._reached_since is not None
                and now - self._reached_since >= self.task.settle_time):
            outcome.reached = self._reached_since - self._start
            self.get_logger().info(
                f'{outcome.name!r} reached after {outcome.reached - outcome.sent:.2f} s')
            self._next()
        elif elapsed > self.task.goal_timeout:
            outcome.failure = f'not reached within {self.task.goal_timeout:g} s'
            self.get_logger().warning(f'{outcome.name!r}: {outcome.failure}; next goal')
            self._next()

    def _next(self):
        if self._index + 1 < len(self.task.waypoints):
            self._send(self._index + 1)
        else:
            self._finish()

    def _fail(self, outcome: GoalOutcome, reason: str):
        outcome.failure = reason
        self.get_logger().error(f'{outcome.name!r}: {reason}; stopping')
        self._finish()


def main(args=None):
    rclpy.init(args=args)
    node = None
    code = 1
    try:
        node = PickAndPlaceNode()
        rclpy.spin_until_future_complete(node, node.done)
        if node.done.done():
            outcomes = node.done.result()
            code = 0 if outcomes and all(o.reached is not None for o in outcomes) and len(
                outcomes) == len(node.task.waypoints) else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (JointLimitsQPError, ParameterException) as exc:
        print(f'pick_and_place: {exc}', file=sys.stderr)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


__all__ = ['GoalOutcome', 'PickAndPlaceNode', 'main']
