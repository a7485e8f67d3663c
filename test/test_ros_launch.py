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

"""launch_testing of ``fake.launch.py`` at 500 Hz: the pick-and-place, a live method switch.

The installed launch file (fake hardware + controller, recording on) runs with the
``pick_and_place`` goal sender on a DDS domain of its own. While the goals play, the test
switches ``method`` to ``viability`` through the controller's parameter service (what ``ros2
param set /controller method viability`` does). The goal sender must exit with 0 (all four
goals reached); after the shutdown the bag is read back with rosbags: every command within the
position limits and continuous (second differences within ``dt^2 ddq_max``), four goals reached,
the switch in the diagnostics. Skipped where rclpy or launch_testing is missing, or the package
is not installed (``colcon build``, then ``source install/setup.bash``).
"""

from pathlib import Path
import tempfile
import time
import unittest

import numpy as np
import pytest
from ros_support import domain_id, goal_sender, loaded_machine_parameters

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')
launch_testing = pytest.importorskip('launch_testing', reason='launch_testing is not available')

from ament_index_python.packages import (  # noqa: E402, I100 (after the importorskip)
    get_package_share_directory,
    PackageNotFoundError,
)
from joint_limits_qp.config import load_config  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription, SetEnvironmentVariable  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
import launch_testing.actions  # noqa: E402, F811
import launch_testing.asserts  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from std_msgs.msg import String  # noqa: E402

try:
    SHARE = Path(get_package_share_directory('joint_limits_qp'))
except PackageNotFoundError:
    pytest.skip('joint_limits_qp is not installed (colcon build; source install/setup.bash)',
                allow_module_level=True)

pytestmark = pytest.mark.ros

#: The run's DDS domain (ros_support.domain_id).
DOMAIN_ID = domain_id()
CONFIG = load_config()
LIMITS = CONFIG.limits


@pytest.mark.launch_test
def generate_test_description():
    folder = Path(tempfile.mkdtemp(prefix='joint_limits_qp_launch_'))
    bag = folder / 'session.mcap'
    params = loaded_machine_parameters(SHARE, folder)
    pick_and_place = goal_sender(SHARE)
    return LaunchDescription([
        SetEnvironmentVariable('ROS_DOMAIN_ID', str(DOMAIN_ID)),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(SHARE / 'launch' / 'fake.launch.py')),
            # SCHED_FIFO where permitted (as on a robot PC): on a loaded machine the fake
            # hardware otherwise falls behind its command backlog and the controller
            # re-synchronises to its lagging state (a jump in the commands).
            launch_arguments={'record': 'true', 'record_path': str(bag),
                              'realtime_priority': '30', 'params_file': str(params)}.items()),
        pick_and_place,
        launch_testing.actions.ReadyToTest(),
    ]), {'pick_and_place': pick_and_place, 'bag': bag}


class TestPickAndPlace(unittest.TestCase):

    def test_goals_reached_with_a_method_switch(self, proc_info, pick_and_place):
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=DOMAIN_ID)
        node = rclpy.create_node('launch_test', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            statuses = []
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            node.create_subscription(String, '/controller/status',
                                     lambda msg: statuses.append(msg.data), latched)
            client = node.create_client(SetParameters, '/controller/set_parameters')
            end = time.monotonic() + 120.0
            while statuses.count('reached') < 1 and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            self.assertEqual(statuses.count('reached'), 1, statuses)
            self.assertTrue(client.wait_for_service(timeout_sec=10.0))
            future = client.call_async(SetParameters.Request(parameters=[Parameter(
                name='method', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                    string_value='viability'))]))
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            self.assertTrue(future.result().results[0].successful)
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.shutdown(context=context)
        proc_info.assertWaitForShutdown(process=pick_and_place, timeout=300.0)


@launch_testing.post_shutdown_test()
class TestAfterShutdown(unittest.TestCase):

    def test_every_process_exited_cleanly(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)   # pick_and_place: all reached

    def test_the_bag_reads_back_and_the_commands_kept_the_limits(self, bag):
        self.assertTrue(bag.is_file(), bag)
        commands, statuses, diagnostics, goals = [], [], [], 0
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            topics = {c.topic for c in reader.connections}
            for connection, _, raw in reader.messages():
                msg = reader.deserialize(raw, connection.msgtype)
                if connection.topic == '/forward_position_controller/commands':
                    commands.append(np.array(msg.data))
                elif connection.topic == '/controller/status':
                    statuses.append(msg.data)
                elif connection.topic == '/diagnostics':
                    diagnostics.append({kv.key: kv.value for kv in msg.status[0].values})
                elif connection.topic == '/controller/goal_pose':
                    goals += 1
        self.assertLessEqual({'/joint_states', '/forward_position_controller/commands',
                              '/controller/goal_pose', '/controller/bounds', '/diagnostics',
                              '/controller/status'}, topics)
        self.assertEqual(goals, 4)
        self.assertEqual(statuses.count('reached'), 4, statuses)
        q = np.array(commands)
        self.assertEqual(q.shape[1], 6)
        excess = np.maximum(LIMITS.q_min - q, q - LIMITS.q_max).max()
        self.assertLessEqual(excess, 1e-9)
        dt = CONFIG.dt
        second = np.abs(np.diff(q, 2, axis=0)) / dt**2 / LIMITS.ddq_max
        self.assertLessEqual(second.max(), 1 + 1e-6)
        self.assertEqual(diagnostics[0]['method'], 'invariance')
        self.assertEqual(diagnostics[-1]['method'], 'viability')
        last = diagnostics[-1]
        summary = ', '.join(f'{key} {float(last[key]):.0f}' for key in (
            'steps', 'deadline_misses', 'late_ticks', 'timer_period_p50_us',
            'timer_period_p99_us', 'timer_jitter_p99_us', 'callback_duration_p50_us',
            'callback_duration_p99_us'))
        print(f'\n500 Hz controller, last diagnostics: {summary}; {len(q)} commands')
