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

"""launch_testing of ``ur5e_mock.launch.py command_interface:=trajectory`` against the real JTC.

ros2_control's controller manager at 500 Hz with mock hardware and joint_trajectory_controller,
started as the UR driver starts them (only the update loop real-time), the controller streaming
a plan a step, the goal sender playing the four pick-and-place goals. The test listens to the
broadcaster's ``/joint_states`` (what the hardware applied at each update) and to the plans
the controller published, and asserts, whatever the load:

- the four goals reached, every position inside the limits;
- no update stepping more than ``dq_max dt`` (a UR's protective stop) in what was played, at
  most 0.1 % of the updates while moving without a new position (a hold);
- what JTC wrote equals the published plans: each applied position is one of the last plans
  sampled at a time within a millisecond of the previous update's stamp plus a period (fitted
  per update: JTC samples by the controller manager's clock, whose wake-ups jitter), to 1e-6 rad.

A step over ``dq_max dt`` right after a late update of the controller manager itself (its
thread stalled: JTC samples by clock time, so the hardware gets the stall's motion in one
update; the fitted sample times show it) is no fault of the plans: counted and printed apart
(``streaming.played``).

It prints the driver's view by update index too (second differences over ``ddq_max dt^2``,
which the update-time jitter makes of a smooth plan). Skipped where rclpy, launch_testing,
controller_manager, ur_description or xacro is missing, or the package is not installed.
"""

import json
import os
import tempfile
import threading
import unittest

import numpy as np
import pytest
from ros_support import domain_id, goal_sender, loaded_machine_parameters

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')
launch_testing = pytest.importorskip('launch_testing', reason='launch_testing is not available')

from joint_limits_qp.config import load_config  # noqa: E402
from joint_limits_qp.harness.timing import applied_motion  # noqa: E402
from joint_limits_qp.interfaces.messages import plan_from_trajectory_msg  # noqa: E402
from joint_limits_qp.streaming.played import fit_states, played_view  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription, SetEnvironmentVariable  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
import launch_testing.actions  # noqa: E402, F811
import launch_testing.asserts  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from test_ros_launch_mock import Listener, SHARE, wait_for  # noqa: E402, I100, I202
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

pytestmark = pytest.mark.ros

DOMAIN_ID = domain_id()
CONFIG = load_config()
LIMITS = CONFIG.limits
#: Share of the updates while moving that may get no new position (a hold), %.
MAX_HELD = 0.1
#: What JTC wrote against the published plans, rad.
MATCH = 1e-6
#: How far inside a step the default method may pass a position limit, rad.
IN_STEP = 1e-6
#: s around the time JTC sampled a joint state at (the previous stamp plus a period, up to its
#: own stamp after a stall) where it is looked for: the update's wake-up jitter.
WINDOW = 1e-3


@pytest.mark.launch_test
def generate_test_description():
    params = loaded_machine_parameters(SHARE, tempfile.mkdtemp(prefix='joint_limits_qp_jtc_'))
    pick_and_place = goal_sender(SHARE)
    return LaunchDescription([
        SetEnvironmentVariable('ROS_DOMAIN_ID', str(DOMAIN_ID)),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(SHARE / 'launch' / 'ur5e_mock.launch.py')),
            launch_arguments={'command_interface': 'trajectory', 'log_level': 'warn',
                              'params_file': str(params)}.items()),
        pick_and_place,
        launch_testing.actions.ReadyToTest(),
    ]), {'pick_and_place': pick_and_place}


class Plans:
    """The plans the controller published, with their arrival here."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.plans = []     # the messages, in order
        node.create_subscription(JointTrajectory, '/joint_trajectory_controller/joint_trajectory',
                                 self._on_plan,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def _on_plan(self, msg):
        with self.lock:
            self.plans.append(msg)


class TestPickAndPlaceThroughJTC(unittest.TestCase):

    def test_goals_reached_the_driver_view_and_the_plans_played(self, proc_info,
                                                               pick_and_place):
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=DOMAIN_ID)
        node = rclpy.create_node('jtc_launch_test', context=context)
        listener = Listener(node)
        plans = Plans(node)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        try:
            self.assertTrue(wait_for(lambda: listener.states, 120.0),
                            'no /joint_states from the broadcaster')
            self.assertTrue(wait_for(lambda: listener.first('tracking') is not None, 120.0),
                            'no goal accepted')
            # The goal sender exits once the last goal is reached (its exit code says how
            # many were: the test after shutdown); a quick reached -> tracking can pass this
            # listener's latched depth-1 status subscription unseen.
            proc_info.assertWaitForShutdown(process=pick_and_place, timeout=300.0)
            reached = listener.reached()
            self.assertTrue(reached, 'no goal reached')
            start, end = listener.first('tracking'), reached[-1]
        finally:
            executor.shutdown(timeout_sec=2.0)
            node.destroy_node()
            rclpy.shutdown(context=context)
            spinner.join(timeout=2.0)
        with listener.lock:
            states = list(listener.states)
        with plans.lock:
            messages = list(plans.plans)
        every = np.array([q for _, _, q in states])
        excess = np.maximum(LIMITS.q_min - every, every - LIMITS.q_max).max()
        # JTC samples the plans between the control steps, where the default method
        # (invariance, p = 2) has no guarantee: inside a step the parabola may pass a limit by
        # up to |ddq| dt^2 / 32 = 6e-7 rad (p = 1's bound; 3e-7 measured). viability keeps it.
        self.assertLessEqual(excess, IN_STEP, 'a joint state outside the position limits')

        moving = [(stamp, q) for t, stamp, q in states if start <= t <= end]
        view = applied_motion(np.array([q for _, q in moving]), LIMITS.dq_max,
                              LIMITS.ddq_max, CONFIG.dt, stamps=[s for s, _ in moving])
        stamps = np.array([s for s, _ in moving])
        spacing = np.diff(stamps)
        jitter = np.abs(np.diff(stamps, 2))[(spacing[1:] < 1.5 * CONFIG.dt)
                                           & (spacing[:-1] < 1.5 * CONFIG.dt)]

        # What JTC wrote against what was published: the plans as seconds after a whole
        # second (exact), each state fitted to the recent plans at the time JTC sampled it.
        origin_ns = int(stamps[0]) * 1_000_000_000
        decoded = [plan_from_trajectory_msg(msg, CONFIG.joint_names, origin_ns)
                   for msg in messages]
        local = stamps - origin_ns * 1e-9
        positions = np.array([q for _, q in moving])
        # A seventh of the updates: enough to judge the match.
        residuals = fit_states(decoded, local, positions, CONFIG.dt, every=7, window=WINDOW)
        # The steps over dq_max dt, told apart: the controller manager's own late updates
        # (JTC samples by clock time: after a stall of its thread the hardware gets the
        # stall's motion in one update, whatever was published) and jumps of what was played.
        played = played_view(decoded, local, positions, LIMITS.dq_max, CONFIG.dt,
                             window=WINDOW)
        # A state no recent plan fits (the listener's copy of the plans lost one on a loaded
        # machine): counted and printed, not judged.
        unmatched = int(np.count_nonzero(~np.isfinite(residuals)))
        residuals = residuals[np.isfinite(residuals)]
        held_share = 100.0 * view['held_while_moving'] / max(view['samples'], 1)
        print(f"\ndriver view (trajectory interface), {view['samples']} updates while moving: "
              f"{view['steps_over']} over dq_max dt (worst {view['worst_step_ratio']:.3g}; "
              f"{played['steps_over_late_update']} after a late update of the controller "
              f"manager, worst {played['worst_late_update'] * 1e3:.1f} ms between two samples, "
              f"{played['steps_over_in_plans']} in what was played), "
              f"{view['held_while_moving']} without a new position ({held_share:.3f} %), "
              f"{view['share_second_differences_over']:.2f} % over ddq_max dt^2 by update "
              f"index (worst {view['worst_second_difference_ratio']:.3g} x; update-time "
              f'second differences p99 {np.percentile(jitter, 99) * 1e6:.0f} us), '
              f"{view['gaps']} lost; {len(messages)} plans; JTC's positions against the plans "
              f'(fitted sample time): worst {residuals.max():.2g} rad over '
              f'{residuals.size} updates ({unmatched} without a plan in reach)')
        report = os.environ.get('JOINT_LIMITS_QP_DRIVER_VIEW_REPORT')
        if report:
            with open(report, 'a') as out:
                out.write(json.dumps(dict(view, trigger='trajectory', realtime=False,
                                          plan_residual=float(residuals.max()),
                                          **played)) + '\n')
        self.assertGreater(view['samples'], 1000)
        self.assertEqual(played['steps_over_in_plans'], 0, (view, played))
        self.assertLessEqual(held_share, MAX_HELD, view)
        self.assertGreater(residuals.size, 100)
        self.assertLess(unmatched, 0.01 * (residuals.size + unmatched))
        self.assertLessEqual(float(residuals.max()), MATCH)


@launch_testing.post_shutdown_test()
class TestAfterShutdown(unittest.TestCase):

    def test_the_goal_sender_reached_every_goal(self, proc_info, pick_and_place):
        launch_testing.asserts.assertExitCodes(proc_info, process=pick_and_place)
