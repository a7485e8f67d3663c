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

"""launch_testing of ``ur5e.launch.py``: the controller alone, its topics and method by argument.

The test plays the UR driver: it publishes ``sensor_msgs/msg/JointState`` in the driver's
alphabetical order (with an extra joint, as a gripper would add) on the remapped joint-state
topic and listens to the remapped command topic. Skipped where rclpy or launch_testing is
missing, or the package is not installed.
"""

import time
import unittest

import numpy as np
import pytest
from ros_support import domain_id

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')
launch_testing = pytest.importorskip('launch_testing', reason='launch_testing is not available')

from ament_index_python.packages import (  # noqa: E402, I100 (after the importorskip)
    get_package_share_directory,
    PackageNotFoundError,
)
from geometry_msgs.msg import PoseStamped  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription, SetEnvironmentVariable  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
import launch_ros.actions  # noqa: E402
import launch_testing.actions  # noqa: E402, F811
import launch_testing.asserts  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

try:
    SHARE = get_package_share_directory('joint_limits_qp')
except PackageNotFoundError:
    pytest.skip('joint_limits_qp is not installed (colcon build; source install/setup.bash)',
                allow_module_level=True)

pytestmark = pytest.mark.ros

#: The run's DDS domain (ros_support.domain_id).
DOMAIN_ID = domain_id()
COMMAND_ORDER = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
                 'wrist_2_joint', 'wrist_3_joint']
Q = np.array([0.1, -1.5, 1.4, -1.6, -1.5, 0.2])      # a pose within the task limits


@pytest.mark.launch_test
def generate_test_description():
    return LaunchDescription([
        SetEnvironmentVariable('ROS_DOMAIN_ID', str(DOMAIN_ID)),
        # The driver's /robot_description (here the package's URDF, as robot_state_publisher
        # would publish it): the controller's model.
        launch_ros.actions.Node(package='joint_limits_qp', executable='robot_description',
                                output='screen'),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(f'{SHARE}/launch/ur5e.launch.py'),
            launch_arguments={'method': 'viability', 'joint_states_topic': '/ur/joint_states',
                              'command_topic': '/ur/commands',
                              'goal_topic': '/ur/goal'}.items()),
        launch_testing.actions.ReadyToTest(),
    ])


class TestControllerNextToTheDriver(unittest.TestCase):

    def test_topics_method_and_hold(self):
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=DOMAIN_ID)
        node = rclpy.create_node('driver', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        commands, statuses = [], []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(Float64MultiArray, '/ur/commands',
                                 lambda m: commands.append(np.array(m.data)), 1000)
        node.create_subscription(String, '/controller/status',
                                 lambda m: statuses.append(m.data), latched)
        states = node.create_publisher(JointState, '/ur/joint_states', 10)
        goals = node.create_publisher(PoseStamped, '/ur/goal', 10)
        names = sorted(COMMAND_ORDER + ['gripper_joint'])
        by_name = dict(zip(COMMAND_ORDER + ['gripper_joint'], list(Q) + [0.7], strict=True))

        def publish_state():
            msg = JointState()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.name = names
            msg.position = [float(by_name[n]) for n in names]
            msg.velocity = [0.0] * len(names)
            states.publish(msg)

        node.create_timer(0.01, publish_state)
        try:
            end = time.monotonic() + 30.0
            while time.monotonic() < end and len(commands) < 50:
                executor.spin_once(timeout_sec=0.01)
            self.assertGreaterEqual(len(commands), 50)
            self.assertTrue(all(c.shape == (6,) for c in commands))
            np.testing.assert_allclose(commands[-1], Q, atol=1e-6)   # holds, driver's order
            self.assertEqual(statuses[-1], 'holding')

            client = node.create_client(GetParameters, '/controller/get_parameters')
            self.assertTrue(client.wait_for_service(timeout_sec=10.0))
            future = client.call_async(GetParameters.Request(names=['method']))
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            self.assertEqual(future.result().values[0].string_value, 'viability')

            goal = PoseStamped()
            goal.header.frame_id = 'base_link'
            goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = 0.4, 0.1, 0.4
            goal.pose.orientation.x = goal.pose.orientation.w = 0.5 ** 0.5   # tool0 down
            goals.publish(goal)
            end = time.monotonic() + 5.0
            while time.monotonic() < end and 'tracking' not in statuses:
                executor.spin_once(timeout_sec=0.01)
            self.assertIn('tracking', statuses)
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.shutdown(context=context)


@launch_testing.post_shutdown_test()
class TestAfterShutdown(unittest.TestCase):

    def test_exit_code(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
