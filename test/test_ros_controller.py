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

"""The controller and fake-hardware nodes in one process, with real rclpy, over real topics.

Both nodes run in a SingleThreadedExecutor on a background thread, on a DDS domain of their
own. They run at 125 Hz (the UR CB3's rate; ``rate`` of both nodes) so that one Python process
carries both nodes, a relay and the observers on a shared laptop; test_ros_launch.py runs the
launch file at 500 Hz. The controller's ``/joint_states`` is remapped to a relay that forwards
the fake hardware's states, so a test can stop them or corrupt them. The tests share the
running nodes and run in file order; each leaves the arm at rest.
"""

import math
import threading
import time

import numpy as np
import pytest
from ros_support import domain_id, spin_in_background

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402, I100 (after the skip)
from joint_limits_qp.config import (  # noqa: E402
    default_config_path,
    load_config,
    load_task_config,
)
from joint_limits_qp.motion.model import RobotModel  # noqa: E402
from joint_limits_qp.ros.controller_node import ControllerNode  # noqa: E402
from joint_limits_qp.ros.description_node import DescriptionNode  # noqa: E402
from joint_limits_qp.ros.fake_hardware_node import FakeHardwareNode  # noqa: E402
from rcl_interfaces.msg import Log, Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

pytestmark = pytest.mark.ros

RATE = 125.0
DT = 1.0 / RATE
CONFIG = load_config()
LIMITS = CONFIG.limits
TASK = {w.name: w for w in load_task_config().waypoints}
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
RELAY = '/test_relay/joint_states'
#: The run's DDS domain (ros_support.domain_id).
DOMAIN_ID = domain_id()


class Relay:
    """Forwards ``/joint_states`` to the controller; can stop or corrupt them."""

    def __init__(self, node):
        self.mode = 'forward'
        self._pub = node.create_publisher(JointState, RELAY, 10)
        node.create_subscription(JointState, '/joint_states', self._forward, 10)

    def _forward(self, msg):
        if self.mode == 'block':
            return
        if self.mode == 'nan':
            msg.position = [math.nan] + list(msg.position)[1:]
        elif self.mode == 'incomplete':
            msg.name, msg.position, msg.velocity = (list(msg.name)[1:], list(msg.position)[1:],
                                                    list(msg.velocity)[1:])
        self._pub.publish(msg)


class Observer:
    """Everything the controller publishes, as received, with arrival times."""

    def __init__(self, node):
        self.node = node
        self.lock = threading.Lock()
        self.commands = []
        self.statuses = []
        self.logs = []
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(Float64MultiArray, '/forward_position_controller/commands',
                                 self._on_command, deep)
        node.create_subscription(String, '/controller/status', self._on_status, latched)
        node.create_subscription(Log, '/rosout', self._on_log, deep)
        self.goal_pub = node.create_publisher(PoseStamped, '/controller/goal_pose', 10)
        self.twist_pub = node.create_publisher(TwistStamped, '/controller/twist_cmd', 10)
        self.set_client = node.create_client(SetParameters, '/controller/set_parameters')

    def _on_command(self, msg):
        with self.lock:
            self.commands.append((time.monotonic(), np.array(msg.data)))

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append((time.monotonic(), msg.data))

    def _on_log(self, msg):
        if msg.name == 'controller':
            with self.lock:
                self.logs.append((time.monotonic(), msg.level, msg.msg))

    @property
    def status(self):
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None

    def commands_since(self, t0):
        with self.lock:
            return np.array([q for t, q in self.commands if t >= t0]).reshape(-1, 6)

    def wait_commands(self, t0, count, timeout=20.0):
        """At least ``count`` commands since ``t0`` (waited for, generously); all of them."""
        end = time.monotonic() + timeout
        while len(self.commands_since(t0)) < count and time.monotonic() < end:
            time.sleep(0.01)
        q = self.commands_since(t0)
        assert len(q) >= count, f'{len(q)} commands in {timeout} s, expected {count}'
        return q

    def logs_since(self, t0, needle):
        with self.lock:
            return [text for t, _, text in self.logs if t >= t0 and needle in text]

    def wait_status(self, wanted, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.status in wanted:
                return self.status
            time.sleep(0.01)
        raise AssertionError(f'status {self.status!r} after {timeout} s, expected {wanted}')

    def seen_status(self, wanted, since, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if any(t >= since and s == wanted for t, s in self.statuses):
                    return
            time.sleep(0.01)
        raise AssertionError(f'no status {wanted!r} within {timeout} s')

    def send_goal(self, position, quaternion, frame='base_link'):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
            float(v) for v in position)
        (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
         msg.pose.orientation.w) = (float(v) for v in quaternion)
        self.goal_pub.publish(msg)

    def send_twist(self, linear, angular=(0.0, 0.0, 0.0), frame='base_link'):
        msg = TwistStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in linear)
        msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (
            float(v) for v in angular)
        self.twist_pub.publish(msg)

    def set_parameter(self, name, value):
        """``ros2 param set``: the SetParameters service; returns the SetParametersResult."""
        if isinstance(value, str):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_STRING,
                                             string_value=value)
        elif isinstance(value, list):
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                             double_array_value=value)
        else:
            parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                             double_value=value)
        assert self.set_client.wait_for_service(timeout_sec=5.0)
        future = self.set_client.call_async(SetParameters.Request(
            parameters=[Parameter(name=name, value=parameter_value)]))
        end = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < end:
            time.sleep(0.005)
        assert future.done(), f'no answer to setting {name}'
        return future.result().results[0]


@pytest.fixture(scope='module')
def system():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    # state.timeout 0.5 s instead of 0.1, as in the other node tests: on a loaded machine the
    # in-process fake hardware stalls past 0.1 s now and then, and the loop (rightly) stops the
    # arm and drops the goal; the stale-state test blocks the states for far longer.
    params = ['--ros-args', '--params-file', str(default_config_path()),
              '-p', f'rate:={RATE}', '-p', 'state.timeout:=0.5']
    # The model from /robot_description (the package's URDF, published as
    # robot_state_publisher does); configured and activated by autostart.
    description = DescriptionNode(context=context)
    controller = ControllerNode(context=context, cli_args=params + [
        '-p', 'step_trigger:=joint_state', '-p', 'autostart:=true',
        '-r', f'/joint_states:={RELAY}'])
    hardware = FakeHardwareNode(context=context, cli_args=params)
    helper = rclpy.create_node('test_helper', context=context)
    relay = Relay(helper)
    relay.mode = 'block'
    observer = Observer(helper)
    stop = spin_in_background(context, (description, controller, hardware, helper))
    end = time.monotonic() + 30.0
    while controller.lifecycle_state != 'active' and time.monotonic() < end:
        time.sleep(0.01)
    try:
        yield controller, hardware, relay, observer
    finally:
        stop()


@pytest.fixture
def running(system):
    """The system with the joint states flowing and the controller holding (any test order)."""
    controller, hardware, relay, observer = system
    relay.mode = 'forward'
    observer.wait_status(('holding', 'reached'), 30.0)
    return system


def check_commands(q, dt=DT, tol=1e-6, positions=True):
    """Commands within the position limits, their differences within dq_max and ddq_max."""
    assert q.shape[1] == 6
    assert np.isfinite(q).all()
    if positions:
        excess = np.maximum(LIMITS.q_min - q, q - LIMITS.q_max).max(axis=0)
        assert (excess <= 1e-9).all(), f'position limits exceeded by {excess.tolist()} rad'

    velocity = np.diff(q, axis=0) / dt
    assert (np.abs(velocity) <= LIMITS.dq_max * (1 + tol)).all()
    # Eqs. (1)-(2): q_{k+1} - 2 q_k + q_{k-1} = dt^2 (ddq_k + ddq_{k-1}) / 2.
    second = np.abs(np.diff(q, 2, axis=0)) / dt**2
    worst = float((second / LIMITS.ddq_max).max()) if len(second) else 0.0
    assert worst <= 1 + tol, f'a command jumps: {worst:.4g} x ddq_max dt^2'
    return worst


def test_sends_nothing_without_a_complete_joint_state_then_holds(system):
    controller, hardware, relay, observer = system
    observer.wait_status(('waiting',), 20.0)     # configured and activated: no state yet
    assert controller.lifecycle_state == 'active'
    time.sleep(0.5)
    assert observer.status == 'waiting'
    assert observer.commands_since(0.0).size == 0
    relay.mode = 'incomplete'          # five of six joints
    time.sleep(0.3)
    assert observer.commands_since(0.0).size == 0
    assert observer.logs_since(0.0, 'lacks joint')
    relay.mode = 'nan'
    time.sleep(0.3)
    assert observer.commands_since(0.0).size == 0
    relay.mode = 'forward'
    observer.wait_status(('holding',), 5.0)
    t0 = time.monotonic()
    q = observer.wait_commands(t0, int(0.5 * RATE))
    # The hold is the measured (initial) pose; the command goes in the driver's order.
    np.testing.assert_allclose(q, np.tile(HOME, (len(q), 1)), atol=1e-9)


def test_goal_is_reached_within_the_limits(running):
    controller, hardware, relay, observer = running
    pick = TASK['pick']
    t0 = time.monotonic()
    observer.send_goal(pick.position, pick.quaternion_xyzw)
    observer.wait_status(('tracking',), 2.0)
    observer.wait_status(('reached',), 40.0)
    q = observer.commands_since(t0)
    check_commands(q)
    assert np.abs(q[-1] - q[0]).max() > 0.5          # the joints moved
    # On the way to the pick pose the elbow reaches its upper limit (Fig. 3) and stays there.
    assert LIMITS.q_max[2] - q[:, 2].max() < 1e-3
    model = RobotModel.from_urdf()
    reached = model.pose(hardware.hardware.position)
    assert np.linalg.norm(reached.translation - pick.position) < 2e-3
    # The hardware applies the newest command at its next update (the driver's rule), so it
    # may be one command behind the observer's newest: wait for them to agree.
    end = time.monotonic() + 5.0
    while time.monotonic() < end and not np.allclose(
            hardware.hardware.position, observer.commands_since(t0)[-1], rtol=0, atol=1e-6):
        time.sleep(0.002)
    np.testing.assert_allclose(hardware.hardware.position, observer.commands_since(t0)[-1],
                               rtol=0, atol=1e-6)


def test_method_switches_at_run_time_without_a_jump(running):
    controller, hardware, relay, observer = running
    home = TASK['home']
    t0 = time.monotonic()
    observer.send_goal(home.position, home.quaternion_xyzw)
    observer.wait_status(('tracking',), 2.0)
    # Between the guaranteed methods, on the way back from the limits of the pick pose.
    switched = []
    for name, value in (('method', 'viability'), ('method', 'invariance'),
                        ('invariance.p', 1.5), ('method', 'viability'),
                        ('gains.stiffness', [20.0] * 6), ('method', 'invariance')):
        time.sleep(0.5)
        result = observer.set_parameter(name, value)
        assert result.successful, result.reason
        switched.append((controller.loop.method, controller.loop.method_params))
    assert switched == [('viability', {}), ('invariance', {'p': 2.0}), ('invariance', {'p': 1.5}),
                        ('viability', {}), ('viability', {}), ('invariance', {'p': 1.5})]
    np.testing.assert_allclose(controller.loop.gains.stiffness, 20.0)
    observer.wait_status(('reached',), 40.0)
    q = observer.commands_since(t0)
    assert len(q) > 2.5 * RATE
    check_commands(q)
    assert controller.get_parameter('method').value == 'invariance'
    diagnostics = dict(controller.diagnostics_values())
    assert diagnostics['method'] == 'invariance'
    assert diagnostics['method_parameters'] == repr({'p': 1.5})


def test_every_method_can_be_switched_to_while_moving(running):
    # naive, psap and cbf do not guarantee the position limits (the paper's point), so this
    # runs away from them, 10 cm around home; the command stays continuous whatever is active.
    controller, hardware, relay, observer = running
    home = TASK['home']
    t0 = time.monotonic()
    observer.send_goal(home.position - np.array([0.0, 0.0, 0.1]), home.quaternion_xyzw)
    observer.wait_status(('tracking',), 2.0)
    for method in ('psap', 'cbf', 'naive', 'viability', 'invariance'):
        time.sleep(0.2)
        result = observer.set_parameter('method', method)
        assert result.successful, result.reason
        assert controller.loop.method == method
    observer.wait_status(('reached',), 20.0)
    q = observer.commands_since(t0)
    assert np.abs(q[-1] - q[0]).max() > 0.05
    check_commands(q)


@pytest.mark.parametrize('name, value, needle', [
    ('method', 'bogus', 'bogus'),
    ('psap.p', 0.5, 'psap.p'),
    ('invariance.p', math.nan, 'invariance.p'),
    ('cbf.alpha', 0.0, 'alpha'),
    ('gains.stiffness', [-1.0] * 6, 'gains.stiffness'),
    ('gains.damping', [math.nan] * 6, 'gains.damping'),
    ('gains.stiffness', [1.0] * 5, 'gains.stiffness'),
    ('state.timeout', -1.0, 'state.timeout'),
    ('rate', 100.0, 'read-only'),
    ('limits.q_max', [1.0] * 6, 'read-only'),
])
def test_invalid_parameters_are_refused_and_the_node_keeps_running(
        running, name, value, needle):
    controller, hardware, relay, observer = running
    before = controller.get_parameter(name).value
    method = controller.loop.method
    result = observer.set_parameter(name, value)
    assert not result.successful
    assert needle in result.reason
    after = controller.get_parameter(name).value
    assert np.array_equal(np.asarray(after), np.asarray(before))
    assert controller.loop.method == method
    observer.wait_commands(time.monotonic(), int(0.2 * RATE))     # the commands keep coming
    assert observer.status in ('holding', 'reached')


def test_cbf_alphas_are_set_one_by_one(running):
    controller, hardware, relay, observer = running
    for name, value in (('cbf.alpha1', 5.0), ('cbf.alpha2', 20.0), ('cbf.alpha3', 30.0)):
        result = observer.set_parameter(name, value)
        assert result.successful, result.reason
    assert controller.config.method_parameters['cbf'] == {
        'alpha': 15.0, 'alpha1': 5.0, 'alpha2': 20.0, 'alpha3': 30.0}
    result = observer.set_parameter('cbf.alpha2', -1.0)      # out of its range
    assert not result.successful
    result = observer.set_parameter('method', 'cbf')
    assert result.successful, result.reason
    assert controller.loop.method_params == {'alpha1': 5.0, 'alpha2': 20.0, 'alpha3': 30.0}
    for name in ('cbf.alpha1', 'cbf.alpha2', 'cbf.alpha3'):
        assert observer.set_parameter(name, 0.0).successful     # 0: back to cbf.alpha
    assert observer.set_parameter('method', 'invariance').successful
    assert controller.config.method_parameters['cbf'] == {'alpha': 15.0}


def test_parameters_have_descriptors():
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        # Another name: a second 'controller' would take over the first one's /rosout logger.
        node = ControllerNode('descriptor_test', context=context)
        described = {d.name: d for d in node.describe_parameters(
            ['rate', 'joint_names', 'limits.q_min', 'method', 'psap.p', 'cbf.alpha',
             'gains.stiffness'])}
        assert described['rate'].read_only and described['joint_names'].read_only
        assert described['limits.q_min'].read_only
        assert not described['method'].read_only
        assert 'invariance' in described['method'].description
        assert described['psap.p'].floating_point_range[0].from_value == 1.0
        assert described['cbf.alpha'].floating_point_range[0].from_value == 0.0
        assert not described['gains.stiffness'].read_only
        # Defaults are the package's config/ur5e.yaml.
        assert list(node.get_parameter('limits.q_max').value) == CONFIG.limits.q_max.tolist()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.parametrize('frame, position, needle', [
    ('world', None, "frame 'world'"),
    ('base_link', (math.nan, 0.0, 0.3), 'non-finite'),
    ('base_link', (3.0, 0.0, 0.3), 'out of reach'),
])
def test_bad_goals_are_refused_with_a_warning(running, frame, position, needle):
    controller, hardware, relay, observer = running
    goal = TASK['pick']
    t0 = time.monotonic()
    observer.send_goal(goal.position if position is None else position,
                       goal.quaternion_xyzw, frame=frame)
    time.sleep(1.0)
    assert observer.status in ('holding', 'reached')
    assert observer.logs_since(t0, needle), observer.logs_since(t0, '')
    q = observer.commands_since(t0)
    assert np.abs(q - q[0]).max() < 1e-4     # holding (settling by microradians), not moving


def wait_still(observer, timeout=20.0):
    """Until the commands of the last 0.2 s moved less than 1e-6 rad (the arm settled)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        q = observer.commands_since(time.monotonic() - 0.2)
        if len(q) > 10 and np.abs(q - q[-1]).max() < 1e-6:
            return
        time.sleep(0.05)
    raise AssertionError(f'the commands did not settle within {timeout} s')


def test_a_twist_stream_moves_the_tool_and_stops_when_it_stops(running):
    controller, hardware, relay, observer = running
    model = RobotModel.from_urdf()
    start = model.pose(hardware.hardware.position).translation.copy()
    t0 = time.monotonic()
    # 0.5 s of a 0.05 m/s twist along -z at 100 Hz (a joystick driver's rate).
    while time.monotonic() < t0 + 0.5:
        observer.send_twist((0.0, 0.0, -0.05))
        time.sleep(0.01)
    observer.seen_status('teleop_twist', t0, 5.0)
    # The stream stopped: the reference ramps to rest after twist.timeout, the status says so.
    observer.wait_status(('holding',), 10.0)
    q = observer.commands_since(t0)
    check_commands(q)
    moved = model.pose(hardware.hardware.position).translation - start
    assert -0.04 < moved[2] < -0.005 and np.abs(moved[:2]).max() < 2e-3, moved
    values = dict(controller.diagnostics_values())
    assert values['twists_accepted'] >= 10, values


@pytest.mark.parametrize('frame, linear, needle', [
    ('world', (0.0, 0.0, 0.01), "frame 'world'"),
    ('base_link', (0.0, 0.0, 1e300), 'speed'),
    ('base_link', (math.nan, 0.0, 0.0), 'not finite'),
])
def test_bad_twists_are_refused_with_a_warning(running, frame, linear, needle):
    controller, hardware, relay, observer = running
    wait_still(observer)
    refused = dict(controller.diagnostics_values())['twists_refused']
    t0 = time.monotonic()
    observer.send_twist(linear, frame=frame)
    end = time.monotonic() + 10.0
    while time.monotonic() < end and not observer.logs_since(t0, needle):
        time.sleep(0.01)
    assert observer.logs_since(t0, needle), observer.logs_since(t0, '')
    assert dict(controller.diagnostics_values())['twists_refused'] == refused + 1
    time.sleep(0.3)
    assert observer.status in ('holding', 'reached')
    q = observer.commands_since(t0)
    assert np.abs(q - q[0]).max() < 1e-4     # holding, not moving


def test_stale_joint_states_brake_and_hold_then_resume(running):
    controller, hardware, relay, observer = running
    intermediate = TASK['intermediate']
    t0 = time.monotonic()
    observer.send_goal(intermediate.position, intermediate.quaternion_xyzw)
    observer.wait_status(('tracking',), 2.0)
    time.sleep(2.0)
    q = observer.commands_since(t0)
    moving = np.abs(q[-1] - q[-2]).max() / DT
    assert moving > 0.1                                  # rad/s: the arm is moving
    t_block = time.monotonic()
    relay.mode = 'block'
    observer.wait_status(('stopping',), 5.0)
    time.sleep(1.5)                                      # at rest by then (0.63 s at most)
    q = observer.commands_since(t0)
    check_commands(q)                                    # braked within ddq_max
    held = observer.wait_commands(time.monotonic(), int(0.5 * RATE))
    assert np.abs(held - held[0]).max() == 0.0           # and holds
    warnings = observer.logs_since(t_block, 'no valid joint state')
    blocked = time.monotonic() - t_block
    # Throttled: one a second (a stalled machine stretches the window, not the rate).
    assert 1 <= len(warnings) <= 1 + math.ceil(blocked), (len(warnings), blocked)
    relay.mode = 'forward'
    observer.wait_status(('holding',), 2.0)
    assert controller.loop.goal_active is False          # the goal was dropped
    t1 = time.monotonic()
    relay.mode = 'nan'
    observer.seen_status('error', t1, 1.0)
    time.sleep(0.3)
    relay.mode = 'forward'
    observer.wait_status(('holding',), 2.0)
    check_commands(observer.commands_since(t0))
    assert observer.logs_since(t1, 'non-finite position')


def test_an_exception_in_the_step_brakes_and_the_node_keeps_running(running):
    controller, hardware, relay, observer = running
    home = TASK['home']
    observer.send_goal(home.position, home.quaternion_xyzw)
    observer.wait_status(('tracking',), 2.0)
    time.sleep(1.0)

    def broken_step(*args, **kwargs):
        raise RuntimeError('injected fault')

    t0 = time.monotonic()
    controller.loop.step = broken_step           # the instance attribute shadows the method
    try:
        observer.wait_status(('error',), 5.0)
        q = observer.wait_commands(t0, int(1.5 * RATE))    # the command stream never stopped
        assert np.isfinite(q).all()
        if hasattr(type(controller.loop), 'brake'):
            check_commands(q)                         # braking within the limits
            held = observer.wait_commands(time.monotonic(), int(0.3 * RATE))
            assert np.abs(held - held[-1]).max() < 1e-9
        else:                                         # no braking step yet: the last command
            assert np.abs(q - q[-1]).max() == 0.0
        logged = observer.logs_since(t0, 'the step raised')
        elapsed = time.monotonic() - t0
        assert 1 <= len(logged) <= 1 + math.ceil(elapsed)   # throttled: once per second
        assert 'injected fault' in logged[0] and 'Traceback' in logged[0]
        diagnostics = dict(controller.diagnostics_values())
        assert diagnostics['step_exceptions'] >= int(1.5 * RATE)
        assert 'injected fault' in diagnostics['last_exception']
        assert controller.status == 'error'
    finally:
        del controller.loop.step
    observer.wait_status(('tracking', 'reached', 'holding'), 2.0)
    assert controller.step_trigger == 'joint_state'
    assert controller.watchdog_steps > 0          # the stale-state test stepped without states


def test_every_command_and_bounds_message_is_the_loops_own_in_order(running):
    """What is published is the loop's result, bit for bit, six values in the joints' order."""
    controller, hardware, relay, observer = running
    results = []                 # (command, lower + upper) as the loop returned them
    bounds = []
    lock = threading.Lock()

    def on_bounds(msg):
        with lock:
            bounds.append(np.array(msg.data))

    deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    subscription = observer.node.create_subscription(
        Float64MultiArray, '/controller/bounds', on_bounds, deep)
    end = time.monotonic() + 30.0                    # the subscription matched and delivering
    while time.monotonic() < end and not bounds:
        time.sleep(0.02)
    assert bounds, 'no ~/bounds message within 30 s'
    with lock:
        steps_before, received_before = controller.timing.steps, len(bounds)
    step = controller.loop.step

    def recorded_step(*args, **kwargs):
        result = step(*args, **kwargs)
        results.append((None if result.command is None else result.command.copy(),
                        None if result.lower is None else
                        np.concatenate([result.lower, result.upper])))
        return result

    def moving_steps():
        moved = [c for c, _ in list(results) if c is not None]
        return sum(not np.array_equal(a, b) for a, b in zip(moved, moved[1:], strict=False))

    place = TASK['place']
    t0 = time.monotonic()
    controller.loop.step = recorded_step
    try:
        observer.send_goal(place.position, place.quaternion_xyzw)
        observer.wait_status(('tracking',), 2.0)
        end = time.monotonic() + 60.0                    # a second of motion, however loaded
        while moving_steps() < RATE and time.monotonic() < end:
            if observer.status == 'holding':             # a stall dropped the goal: again
                observer.send_goal(place.position, place.quaternion_xyzw)
                time.sleep(0.5)
            time.sleep(0.05)
    finally:
        del controller.loop.step
        with lock:
            received_while_recording = len(bounds)
    commands = [c for c, _ in results if c is not None]
    end = time.monotonic() + 10.0                        # the last recorded one delivered
    while time.monotonic() < end and not any(
            np.array_equal(q, commands[-1]) for q in observer.commands_since(t0)[-200:]):
        time.sleep(0.05)
    time.sleep(0.2)
    published = observer.commands_since(t0 - 1.0)
    # From the first of the loop's commands that was published once (a hold repeats one),
    # the stream is the loop's commands, each exactly (no reordering, truncation, rounding).
    where = {}
    for k, q in enumerate(published):
        where.setdefault(q.tobytes(), []).append(k)
    k0 = next((k for k, c in enumerate(commands) if len(where.get(c.tobytes(), ())) == 1), None)
    assert k0 is not None, "none of the loop's commands was published once"
    commands = commands[k0:]
    start = where[commands[0].tobytes()][0]
    stream = published[start:start + len(commands)]
    assert stream.shape == (len(commands), 6)
    np.testing.assert_array_equal(stream, np.array(commands))
    moving = np.array(commands)
    assert moving_steps() >= RATE                                  # a second of motion
    assert (np.abs(moving[-1] - moving[0]) > 1e-3).sum() >= 3     # several joints moved
    assert np.ptp(moving, axis=1).min() > 0.1                      # and differ from each other
    # The bounds: every one is a step's lower + upper, in order, at bounds_rate (every
    # round(rate / bounds_rate) steps), not every step. Far from the limits every step has the
    # same bounds (the acceleration box), so the order is checked on the values as they change
    # (repeats collapsed), and the rate by counting; where steps' bounds are unique (near a
    # limit, as after the other tests of this module) also message by message.
    with lock:
        steps_after, received = controller.timing.steps, list(bounds)
    observer.node.destroy_subscription(subscription)
    every = max(1, round(RATE / controller._bounds_rate)) if controller._bounds_rate else 1
    assert every > 1                                   # the default: not every step
    assert all(r.shape == (12,) for r in received)
    expected = (steps_after - steps_before) / every
    counted = len(received) - received_before
    assert abs(counted - expected) <= 3 + 0.05 * expected, (counted, expected)

    def collapsed(values):
        return [v for k, v in enumerate(values) if k == 0 or v != values[k - 1]]

    recorded = [b.tobytes() for _, b in results if b is not None]
    known = set(recorded)
    ours = [r.tobytes() for r in received[received_before:received_while_recording]
            if r.tobytes() in known]
    assert len(ours) >= 0.5 * len(recorded) / every    # most of the window's messages are these
    remaining = iter(collapsed(recorded))              # a subsequence: in the steps' order
    assert all(any(value == candidate for candidate in remaining)
               for value in collapsed(ours)), "bounds messages out of the steps' order"
    steps = {}
    for k, value in enumerate(recorded):
        steps.setdefault(value, []).append(k)
    matched = [steps[r][0] for r in ours if len(steps[r]) == 1]
    assert matched == sorted(matched)                  # in order
    if len(matched) >= 10:
        assert np.median(np.diff(matched)) == every
    observer.wait_status(('reached', 'holding'), 40.0)  # the arm at rest for the next test
