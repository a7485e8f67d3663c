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

"""The fake_hardware node as its own process (real rclpy): updates, rejection, driver's view, bag.

The node runs with ``python -m joint_limits_qp.ros.fake_hardware_node`` on a DDS domain of its
own (``ROS_DOMAIN_ID`` when set, else a random one in 0-101) and records to a temporary MCAP
file; the test publishes the commands, a goal, the diagnostics, the bounds and the status as the
controller would, stops the node with SIGINT (Ctrl-C) or SIGTERM, and reads the bag back with
rosbags, an independent reader.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from ros_support import domain_id

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402, I100 (after the importorskip)
from geometry_msgs.msg import PoseStamped  # noqa: E402
from joint_limits_qp.config import load_fake_hardware_config  # noqa: E402
from joint_limits_qp.interfaces.messages import diagnostics_from_msg, diagnostics_to_dict  # noqa: E402
from joint_limits_qp.ros.conversions import (  # noqa: E402
    bounds_msg,
    msg_from_dict,
    STATUS_QOS,
)
from joint_limits_qp.ros.fake_hardware_node import (  # noqa: E402
    COMMAND_SUBSCRIPTION_QOS,
    DRIVER_VIEW_STATUS,
)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import HistoryPolicy, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0
HARDWARE = load_fake_hardware_config()
NAMES = HARDWARE.joint_names
HOME = HARDWARE.initial_positions


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)   # a shell may start tests with it ignored


class Peer:
    """The controller's side of the topics, in the test process."""

    def __init__(self, domain_id):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('fake_hardware_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states = []
        self.driver_views = []
        node = self.node
        node.create_subscription(JointState, '/joint_states', self.states.append, 100)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)
        self.command = node.create_publisher(Float64MultiArray,
                                             '/forward_position_controller/commands', 100)
        self.goal = node.create_publisher(PoseStamped, '/controller/goal_pose', 10)
        self.diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.bounds = node.create_publisher(Float64MultiArray, '/controller/bounds', 100)
        self.status = node.create_publisher(String, '/controller/status', STATUS_QOS)

    def _on_diagnostics(self, msg):
        view = diagnostics_from_msg(msg).get(DRIVER_VIEW_STATUS)
        if view is not None:
            self.driver_views.append(view)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)

    def wait(self, condition, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return
            self.executor.spin_once(timeout_sec=0.01)
        raise AssertionError(f'timed out waiting for {what}')

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _positions(state):
    """A JointState's positions in the command order (by name)."""
    index = [list(state.name).index(name) for name in NAMES]
    return np.array(state.position)[index]


def _start(domain_id, *parameters):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONPATH=str(ROOT) + os.pathsep
               + os.environ.get('PYTHONPATH', ''))
    arguments = []
    for parameter in parameters:
        arguments += ['-p', parameter]
    return subprocess.Popen(
        [sys.executable, '-m', 'joint_limits_qp.ros.fake_hardware_node', '--ros-args',
         '-p', f'rate:={RATE}', *arguments],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=_default_sigint)


def _stop(process, stop_signal=signal.SIGINT) -> str:
    process.send_signal(stop_signal)
    try:
        output, _ = process.communicate(timeout=20.0)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
    assert process.returncode == 0, output
    return output


def test_command_subscription_keeps_the_newest_command_reliably():
    assert COMMAND_SUBSCRIPTION_QOS.depth == 1
    assert COMMAND_SUBSCRIPTION_QOS.history == HistoryPolicy.KEEP_LAST
    assert COMMAND_SUBSCRIPTION_QOS.reliability == ReliabilityPolicy.RELIABLE


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM])
def test_applies_commands_at_its_updates_and_records_a_complete_bag(tmp_path, stop_signal):
    domain = domain_id()
    bag = tmp_path / 'session.mcap'
    process = _start(domain, f'record_path:={bag}', 'diagnostics_period:=0.2')
    peer = Peer(domain)
    try:
        peer.wait(lambda: len(peer.states) > 5, 30.0, 'joint states')
        for publisher in (peer.command, peer.goal, peer.diagnostics, peer.bounds, peer.status):
            peer.wait(lambda p=publisher: p.get_subscription_count() > 0, 10.0,
                      f'a subscriber on {publisher.topic_name}')
        first = peer.states[-1]
        assert list(first.name) == sorted(NAMES)             # the driver's order
        np.testing.assert_array_equal(_positions(first), HOME)
        assert np.array_equal(first.velocity, np.zeros(6))

        # The hardware's subscription and the recorder's: both reliable.
        infos = peer.node.get_subscriptions_info_by_topic('/forward_position_controller/commands')
        assert len(infos) == 2
        assert all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)

        # Commands, one per period: the newest is applied at each update (position = command).
        sent = [HOME + 1e-3 * k * np.arange(1, 7) for k in range(1, 41)]
        for q in sent:
            peer.command.publish(Float64MultiArray(data=q.tolist()))
            peer.spin(1.0 / RATE)
        peer.spin(0.1)
        np.testing.assert_allclose(_positions(peer.states[-1]), sent[-1], rtol=0, atol=1e-12)

        goal = PoseStamped()
        goal.header.frame_id = 'base_link'
        goal.pose.position.x, goal.pose.orientation.w = 0.4, 1.0
        peer.goal.publish(goal)
        diagnostics = msg_from_dict(DiagnosticArray, diagnostics_to_dict(
            1.0, 'joint_limits_qp: controller', 'holding', [('method', 'invariance')], level=1))
        peer.diagnostics.publish(diagnostics)
        bounds = bounds_msg(6)
        bounds.data = [-5.0] * 6 + [5.0] * 6
        peer.bounds.publish(bounds)
        peer.status.publish(String(data='holding'))

        # A command of the wrong length deactivates the controller, as the driver's does.
        peer.command.publish(Float64MultiArray(data=[0.0] * 5))
        peer.spin(0.1)
        peer.command.publish(Float64MultiArray(data=HOME.tolist()))
        peer.spin(0.3)
        np.testing.assert_allclose(_positions(peer.states[-1]), sent[-1], rtol=0, atol=1e-12)
        assert np.array_equal(peer.states[-1].velocity, np.zeros(6))   # holding
        peer.wait(lambda: peer.driver_views, 10.0, "the driver's view on /diagnostics")
    finally:
        peer.close()
        output = _stop(process, stop_signal)
    assert 'controller deactivated: command size (5)' in output
    assert 'recorded' in output
    assert "driver's view: " in output and 'x dq_max dt (0 over)' in output

    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=store) as reader:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        messages = {}
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    assert topics['/forward_position_controller/commands'] == (
        'std_msgs/msg/Float64MultiArray', len(sent) + 2)
    recorded = messages['/forward_position_controller/commands']
    for q, msg in zip(sent, recorded, strict=False):
        np.testing.assert_array_equal(msg.data, q)
    assert len(recorded[-2].data) == 5
    assert topics['/joint_states'][0] == 'sensor_msgs/msg/JointState'
    states = messages['/joint_states']
    assert len(states) > 1.0 * RATE                 # every period, for more than 1.3 s
    assert all(list(s.name) == sorted(NAMES) for s in states)
    stamps = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states])
    assert (np.diff(stamps) > 0).all()
    assert [p.pose.position.x for p in messages['/controller/goal_pose']] == [0.4]
    # The bag holds the controller's diagnostics only (the node's own driver's view is logged).
    assert all(m.status[0].name != DRIVER_VIEW_STATUS for m in messages['/diagnostics'])
    (status,) = messages['/diagnostics'][0].status
    assert (status.level, status.values[0].key, status.values[0].value) == (1, 'method',
                                                                            'invariance')
    assert [m.data for m in messages['/controller/status']] == ['holding']
    np.testing.assert_array_equal(messages['/controller/bounds'][0].data, bounds.data)
    assert [d.label for d in messages['/controller/bounds'][0].layout.dim] == ['bound', 'joint']


def test_states_are_stamped_at_the_updates_and_a_jump_shows_in_the_drivers_view():
    domain = domain_id()
    process = _start(domain, 'diagnostics_period:=0.05', 'dq_max:=[3.14159]',
                     'ddq_max:=[10.0]')
    peer = Peer(domain)
    try:
        peer.wait(lambda: len(peer.states) > 20, 30.0, 'joint states')
        peer.wait(lambda: peer.command.get_subscription_count() > 0, 10.0, 'the subscriber')
        stamps = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec
                           for s in peer.states])
        # One state per update, stamped at the update: the stamps step by about one period.
        assert np.median(np.diff(stamps)) == pytest.approx(1.0 / RATE, rel=0.2)
        before = peer.driver_views[-1] if peer.driver_views else None
        assert before is None or before['steps_over'] == '0'
        target = HOME.copy()
        target[0] += 0.1      # 0.1 rad in one 10 ms update: 10 rad/s, 3.2 x dq_max dt
        peer.command.publish(Float64MultiArray(data=target.tolist()))
        peer.wait(lambda: np.allclose(_positions(peer.states[-1]), target, atol=1e-12), 10.0,
                  'the jump applied')
        peer.wait(lambda: peer.driver_views and int(peer.driver_views[-1]['steps_over']) >= 1,
                  10.0, "the jump in the driver's view")
        view = peer.driver_views[-1]
        assert float(view['worst_step_ratio']) == pytest.approx(0.1 / (3.14159 / RATE))
        assert int(view['second_differences_over']) >= 1 and view['non_finite'] == '0'
    finally:
        peer.close()
        output = _stop(process)
    assert "driver's view: " in output and '(1 over)' in output
