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

"""The trajectory interface with real rclpy: plans to the fake JTC, and commands that go nowhere.

The controller, the fake hardware and the description node in one process at 125 Hz (as
test_ros_controller.py), on a DDS domain of their own. With ``command_interface:=trajectory`` on
both, a goal is reached through the plans, and what the fake trajectory controller applied
keeps the limits; with the fake hardware left on ``position`` nobody subscribes to the plans:
the controller says so (ERROR status and diagnostics naming the topic) and holds, and starts
again from the measured state once a subscriber is there.
"""

import math
import time

import numpy as np
import pytest
from ros_support import domain_id, spin_in_background

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402, I100 (after the importorskip)
from geometry_msgs.msg import PoseStamped  # noqa: E402
from joint_limits_qp.config import default_config_path, load_task_config  # noqa: E402
from joint_limits_qp.ros.controller_node import ControllerNode  # noqa: E402
from joint_limits_qp.ros.description_node import DescriptionNode  # noqa: E402
from joint_limits_qp.ros.fake_hardware_node import FakeHardwareNode  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

pytestmark = pytest.mark.ros

RATE = 125.0
DOMAIN_ID = domain_id()
TASK = {w.name: w for w in load_task_config().waypoints}


def wait_for(condition, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.02)
    return bool(condition())


def goal_msg(name):
    """The pick-and-place waypoint ``name`` as a goal in base_link."""
    goal = PoseStamped()
    goal.header.frame_id = 'base_link'
    waypoint = TASK[name]
    (goal.pose.position.x, goal.pose.position.y,
     goal.pose.position.z) = (float(v) for v in waypoint.position)
    (goal.pose.orientation.x, goal.pose.orientation.y, goal.pose.orientation.z,
     goal.pose.orientation.w) = (float(v) for v in waypoint.quaternion_xyzw)
    return goal


def start(hardware_interface):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    params = ['--ros-args', '--params-file', str(default_config_path()),
              '-p', f'rate:={RATE}', '-p', 'state.timeout:=0.5']
    description = DescriptionNode(context=context)
    controller = ControllerNode(context=context, cli_args=params + [
        '-p', 'autostart:=true', '-p', 'command_interface:=trajectory'])
    hardware = FakeHardwareNode(context=context, cli_args=params + [
        '-p', f'command_interface:={hardware_interface}'])
    helper = rclpy.create_node('test_helper', context=context)
    stop = spin_in_background(context, (description, controller, hardware, helper))
    return controller, hardware, helper, stop


def test_a_goal_is_reached_through_the_plans_within_the_limits():
    controller, hardware, helper, stop = start('trajectory')
    plans = []
    try:
        helper.create_subscription(
            JointTrajectory, '/joint_trajectory_controller/joint_trajectory', plans.append,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        goals = helper.create_publisher(PoseStamped, '/controller/goal_pose', 10)
        assert wait_for(lambda: controller.status == 'holding', 30.0), controller.status
        goal = goal_msg('place')
        assert wait_for(lambda: (goals.publish(goal) or True) and controller.status in (
            'tracking', 'reached'), 10.0)
        assert wait_for(lambda: controller.status == 'reached', 60.0), controller.status
        view = hardware.hardware.driver_view
        assert view.steps_over == 0
        assert hardware.hardware.stats.commands_rejected == 0
        assert plans and all(p.points[-1].velocities.tolist() == [0.0] * 6 for p in plans)
        assert controller.diagnostics_values()   # the trajectory keys are there
        keys = dict(controller.diagnostics_values())
        assert keys['command_interface'] == 'trajectory' and keys['command_subscribers'] >= 1
    finally:
        stop()


def test_commands_that_go_nowhere_are_named_and_the_arm_held():
    controller, hardware, helper, stop = start('position')    # nobody takes the plans
    diagnostics = []
    try:
        helper.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        assert wait_for(lambda: controller.receiver_missing, 30.0)
        assert wait_for(lambda: controller.status == 'error', 5.0)
        assert '/joint_trajectory_controller/joint_trajectory' in controller._last_exception
        steps = controller.timing.steps
        time.sleep(0.5)
        assert controller.timing.steps == steps          # held: no step, no resync loop

        def named():
            for msg in list(diagnostics):
                for status in msg.status:
                    if (status.name == 'joint_limits_qp: controller' and status.level == b'\x02'
                            and 'no subscriber on /joint_trajectory_controller' in
                            status.message):
                        return True
            return False
        assert wait_for(named, 10.0)
        # A subscriber comes: the controller starts from the measured state again.
        helper.create_subscription(JointTrajectory,
                                   '/joint_trajectory_controller/joint_trajectory',
                                   lambda msg: None, 1)
        assert wait_for(lambda: not controller.receiver_missing, 10.0)
        assert wait_for(lambda: controller.status in ('waiting', 'holding'), 10.0)
        assert wait_for(lambda: controller.loop.initialised, 10.0)
        assert math.isfinite(float(np.asarray(controller.loop.commanded_state[0]).sum()))
    finally:
        stop()


def test_an_arm_that_does_not_follow_is_named_and_held():
    # The plans have a subscriber, but the fake controller is switched off (as a JTC that is
    # loaded but not driving the arm): the measurement stays where it was while the commands
    # move, the loop re-synchronises to it again and again, and the node says so and holds.
    controller, hardware, helper, stop = start('trajectory')
    try:
        goals = helper.create_publisher(PoseStamped, '/controller/goal_pose', 10)
        assert wait_for(lambda: controller.status == 'holding', 30.0), controller.status
        hardware.hardware.deactivate('switched off by the test')
        goal = goal_msg('pick')
        assert wait_for(lambda: controller.not_following or (
            goals.publish(goal) or False), 60.0), controller.diagnostics_values()
        assert wait_for(lambda: controller.status == 'error', 5.0)
        assert 'does not follow' in controller._last_exception
        steps = controller.timing.steps
        time.sleep(0.5)
        assert controller.timing.steps == steps           # held
    finally:
        stop()
