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

"""The pick_and_place node against a stand-in controller's status, with real rclpy.

The node publishes the goals and follows ``/controller/status``; here a test node plays the
controller: it subscribes to the goals and answers with statuses. Each test has its own context.
"""

import threading
import time

import pytest
from ros_support import domain_id

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from geometry_msgs.msg import PoseStamped  # noqa: E402, I100 (after the importorskip)
from joint_limits_qp.config import default_config_path  # noqa: E402
from joint_limits_qp.ros.conversions import STATUS_QOS  # noqa: E402
from joint_limits_qp.ros.pick_and_place_node import PickAndPlaceNode  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import String  # noqa: E402

pytestmark = pytest.mark.ros

#: The run's DDS domain (ros_support.domain_id).
DOMAIN_ID = domain_id()


class StandIn:
    """The controller's side: goals in, statuses out (``answer`` maps a goal to statuses)."""

    def __init__(self, node, answer):
        self.goals = []
        self.answer = answer
        self._pending = []
        self._status = node.create_publisher(String, '/controller/status', STATUS_QOS)
        node.create_subscription(PoseStamped, '/controller/goal_pose', self._on_goal, 10)
        node.create_timer(0.1, self._next)       # one status per 0.1 s, as a controller would
        self.publish('holding')

    def publish(self, status):
        self._status.publish(String(data=status))

    def _next(self):
        if self._pending:
            self.publish(self._pending.pop(0))

    def _on_goal(self, msg):
        self.goals.append(msg)
        self._pending.extend(self.answer(len(self.goals)))


def run(answer, *args, timeout=60.0):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    helper = rclpy.create_node('stand_in', context=context)
    stand_in = StandIn(helper, answer)
    node = PickAndPlaceNode(context=context, cli_args=[
        '--ros-args', '--params-file', str(default_config_path()), '-p', 'settle_time:=0.05',
        *[item for arg in args for item in ('-p', arg)]])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(helper)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        end = time.monotonic() + timeout
        while not node.done.done() and time.monotonic() < end:
            time.sleep(0.01)
        assert node.done.done(), 'the sequence did not end'
        return node.done.result(), stand_in
    finally:
        executor.shutdown(timeout_sec=5.0)
        thread.join(timeout=5.0)
        node.destroy_node()
        helper.destroy_node()
        rclpy.shutdown(context=context)


def test_every_goal_sent_once_the_previous_is_reached():
    outcomes, stand_in = run(lambda count: ('tracking', 'reached'))
    assert [o.name for o in outcomes] == ['pick', 'intermediate', 'place', 'home']
    assert all(o.reached for o in outcomes) and len(stand_in.goals) == 4
    assert stand_in.goals[0].header.frame_id == 'base_link'


def test_a_goal_never_accepted_ends_it_with_the_reason_logged():
    # Every severity is logged from the node (error here, info before): rclpy refuses a
    # second severity from one call site, which used to kill the node on its first failure.
    outcomes, stand_in = run(lambda count: () if count == 2 else ('tracking', 'reached'),
                             'accept_timeout:=0.5')
    assert [o.reached for o in outcomes] == [True, False]
    assert 'not accepted within 0.5 s' in outcomes[1].failure


def test_a_goal_not_reached_in_time_is_given_up_with_a_warning():
    outcomes, stand_in = run(lambda count: ('tracking',) if count == 1 else (
        'tracking', 'reached'), 'goal_timeout:=0.5')
    assert not outcomes[0].reached and outcomes[0].failure == 'not reached within 0.5 s'
    assert all(o.reached for o in outcomes[1:]) and len(outcomes) == 4
