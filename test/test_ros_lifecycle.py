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

"""The controller's lifecycle, robot_description, tf_prefix and sim time, with real rclpy.

Each test starts its own nodes in a context of its own (so any test runs alone, in any order):
the controller at 125 Hz, a description publisher (``robot_description``, latched, as
robot_state_publisher) and a driver stand-in that publishes ``/joint_states`` at 125 Hz, either
a fixed pose (an arm someone moved) or the newest command (a position-controlled arm).
Transitions go through the ``/controller/change_state`` service, as ``ros2 lifecycle set``
does (and once through that command itself). Waits are on conditions with generous timeouts.
"""

import math
import os
import shutil
import subprocess
import threading
import time
from xml.etree import ElementTree

import numpy as np
import pytest
from ros_support import domain_id

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from builtin_interfaces.msg import Time  # noqa: E402, I100 (after the importorskip)
from geometry_msgs.msg import PoseStamped  # noqa: E402
from joint_limits_qp.config import (  # noqa: E402
    default_config_path,
    load_config,
    load_task_config,
)
from joint_limits_qp.motion.model import default_urdf_path, RobotModel, UR5E_JOINTS  # noqa: E402
from joint_limits_qp.ros.controller_node import ControllerNode  # noqa: E402
from joint_limits_qp.ros.conversions import DESCRIPTION_QOS  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

pytestmark = pytest.mark.ros

RATE = 125.0
DT = 1.0 / RATE
CONFIG = load_config()
LIMITS = CONFIG.limits
TASK = {w.name: w for w in load_task_config().waypoints}
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
#: The run's DDS domain (ros_support.domain_id).
DOMAIN_ID = domain_id()
SIM_START = 1000.0


def moved_tool_urdf(dz):
    """The package's URDF with tool0 moved ``dz`` m along its parent's z (a calibration)."""
    root = ElementTree.fromstring(default_urdf_path().read_text())
    joint = next(j for j in root.iter('joint') if j.find('child').get('link') == 'tool0')
    origin = joint.find('origin')
    xyz = [float(v) for v in origin.get('xyz').split()]
    xyz[2] += dz
    origin.set('xyz', ' '.join(repr(v) for v in xyz))
    return ElementTree.tostring(root, encoding='unicode')


def prefixed_urdf(prefix):
    """The package's URDF with ``prefix`` on every link and joint name (the driver's tf_prefix)."""
    text = default_urdf_path().read_text()
    root = ElementTree.fromstring(text)
    for element in list(root.iter('link')) + list(root.iter('joint')):
        name = element.get('name')
        text = text.replace(f'"{name}"', f'"{prefix}{name}"')
    return text


class Driver:
    """``/joint_states`` at 125 Hz: ``position`` as it is, or the newest command (``follow``).

    Also the test's eyes: every command with its arrival time, the statuses, the controller's
    log, a goal publisher, the lifecycle service and a ``/clock`` for sim time.
    """

    def __init__(self, node, names=UR5E_JOINTS, sim_time=False):
        self.node = node
        self.names = list(names)
        self.position = HOME.copy()
        self.follow = False
        self.publishing = True
        self.sim_time = SIM_START if sim_time else None
        self.wall_stamps = False
        self.lock = threading.Lock()
        self.commands = []
        self.statuses = []
        self.logs = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(Float64MultiArray, '/forward_position_controller/commands',
                                 self._on_command, deep)
        node.create_subscription(String, '/controller/status', self._on_status, latched)
        node.create_subscription(Log, '/rosout', self._on_log, deep)
        self._states = node.create_publisher(JointState, '/joint_states', 10)
        self._clock = node.create_publisher(Clock, '/clock', 10)
        self.goal_pub = node.create_publisher(PoseStamped, '/controller/goal_pose', 10)
        self.description_pub = node.create_publisher(String, '/robot_description',
                                                     DESCRIPTION_QOS)
        self.lifecycle = node.create_client(ChangeState, '/controller/change_state')
        node.create_timer(DT, self._tick)

    def _sim_stamp(self):
        nanoseconds = int(round(self.sim_time * 1e9))
        return Time(sec=nanoseconds // 10**9, nanosec=nanoseconds % 10**9)

    def _stamp(self):
        if self.sim_time is not None and not self.wall_stamps:
            return self._sim_stamp()
        return self.node.get_clock().now().to_msg()     # the wall clock: no use_sim_time here

    def _tick(self):
        if self.sim_time is not None:
            self.sim_time += DT
            self._clock.publish(Clock(clock=self._sim_stamp()))
        if not self.publishing:
            return
        with self.lock:
            if self.follow and self.commands:
                self.position = self.commands[-1][1].copy()
            position = self.position.tolist()
        msg = JointState()
        msg.header.stamp = self._stamp()
        msg.name = self.names
        msg.position = position
        msg.velocity = [0.0] * len(position)
        self._states.publish(msg)

    def _on_command(self, msg):
        with self.lock:
            self.commands.append((time.monotonic(), np.array(msg.data)))

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append((time.monotonic(), msg.data))

    def _on_log(self, msg):
        if msg.name == 'controller':
            with self.lock:
                self.logs.append((time.monotonic(), msg.msg))

    @property
    def status(self):
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None

    def commands_since(self, t0):
        with self.lock:
            return np.array([q for t, q in self.commands if t >= t0]).reshape(-1, 6)

    def logged(self, needle, since=0.0):
        with self.lock:
            return [text for t, text in self.logs if t >= since and needle in text]

    def wait(self, condition, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return
            time.sleep(0.01)
        raise AssertionError(f'{what} not within {timeout} s (status {self.status!r}; the '
                             f'log: {[text for _, text in self.logs][-5:]})')

    def wait_status(self, wanted, timeout=20.0):
        self.wait(lambda: self.status in wanted, timeout, f'status in {wanted}')

    def send_goal(self, position, quaternion, frame='base_link'):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self._stamp()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
            float(v) for v in position)
        (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
         msg.pose.orientation.w) = (float(v) for v in quaternion)
        self.goal_pub.publish(msg)

    def transition(self, transition_id, timeout=20.0):
        """``ros2 lifecycle set /controller ...``: the ChangeState service; its success."""
        assert self.lifecycle.wait_for_service(timeout_sec=timeout)
        future = self.lifecycle.call_async(ChangeState.Request(
            transition=Transition(id=transition_id)))
        self.wait(future.done, timeout, f'the answer to transition {transition_id}')
        return future.result().success


class System:
    """The controller (and the test's driver node) spinning in a context of their own."""

    def __init__(self, *controller_args, names=UR5E_JOINTS, sim_time=False):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.helper = rclpy.create_node('test_driver', context=self.context)
        self.driver = Driver(self.helper, names, sim_time)
        # state.timeout 0.5 s instead of 0.1: on a loaded machine the in-process driver
        # stalls past 0.1 s now and then, and the loop (rightly) stops the arm and drops the
        # goal; these tests are about the lifecycle, the timeout's braking is tested elsewhere.
        args = ['--ros-args', '--params-file', str(default_config_path()),
                '-p', f'rate:={RATE}', '-p', 'state.timeout:=0.5']
        for arg in controller_args:
            args += ['-p', arg]
        self.controller = ControllerNode(context=self.context, cli_args=args)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.controller)
        self.executor.add_node(self.helper)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self):
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=5.0)          # no callback runs while the nodes go
        self.controller.destroy_node()
        self.helper.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def make_system():
    systems = []

    def make(*args, **kwargs):
        systems.append(System(*args, **kwargs))
        return systems[-1]
    yield make
    for system in systems:
        system.close()


def check_commands(q, tol=1e-6):
    """Within the position limits; differences within dq_max dt and ddq_max dt^2."""
    assert np.isfinite(q).all()
    excess = np.maximum(LIMITS.q_min - q, q - LIMITS.q_max).max()
    assert excess <= 1e-9, f'position limits exceeded by {excess} rad'
    step = (np.abs(np.diff(q, axis=0)) / (LIMITS.dq_max * DT)).max(initial=0.0)
    assert step <= 1 + tol, f'a step of {step:.4g} x dq_max dt'
    second = (np.abs(np.diff(q, 2, axis=0)) / (LIMITS.ddq_max * DT ** 2)).max(initial=0.0)
    assert second <= 1 + tol, f'a second difference of {second:.4g} x ddq_max dt^2'
    return second


def test_it_waits_for_robot_description_and_configure_fails_without_it(make_system):
    system = make_system('autostart:=false')
    driver = system.driver
    driver.wait(lambda: driver.logged('waiting for the URDF on /robot_description'), 20.0,
                'the waiting log line')
    assert driver.status == 'unconfigured'
    assert not driver.transition(Transition.TRANSITION_CONFIGURE)
    assert driver.logged('no URDF received on /robot_description yet')
    assert system.controller.lifecycle_state == 'unconfigured'
    driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    driver.wait(lambda: system.controller.descriptions_received > 0, 20.0, 'the description')
    assert driver.transition(Transition.TRANSITION_CONFIGURE)
    assert driver.status == 'inactive'
    time.sleep(0.3)
    assert driver.commands_since(0.0).size == 0          # configured, not active: silent
    assert driver.transition(Transition.TRANSITION_ACTIVATE)
    driver.wait_status(('holding',))
    driver.wait(lambda: len(driver.commands_since(0.0)) > 0, 10.0, 'a command')
    np.testing.assert_array_equal(driver.commands_since(0.0)[0], HOME)


def test_activation_starts_at_the_measured_state_without_a_jump(make_system):
    system = make_system('autostart:=true')
    driver = system.driver
    driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    driver.wait_status(('holding',))
    assert driver.transition(Transition.TRANSITION_DEACTIVATE)
    # While inactive the arm is moved (freedrive, another controller) by 0.04 rad a joint:
    # less than the re-synchronisation threshold (0.05), which used to let the old command
    # state stand and step the arm by that much in one period.
    moved = HOME + np.array([0.04, -0.04, 0.04, -0.04, 0.04, -0.04])
    with driver.lock:
        driver.position = moved
    time.sleep(0.2)
    t0 = time.monotonic()
    assert driver.transition(Transition.TRANSITION_ACTIVATE)
    driver.wait(lambda: len(driver.commands_since(t0)) > 20, 20.0, '20 commands')
    q = driver.commands_since(t0)
    np.testing.assert_array_equal(q[0], moved)           # the measured state, exactly
    check_commands(q)
    assert np.abs(q - moved).max() < 1e-9                # and it holds there, from rest


def test_deactivation_brakes_within_the_limits_then_sends_nothing(make_system):
    system = make_system('autostart:=true')
    driver = system.driver
    driver.follow = True
    driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    driver.wait_status(('holding',))
    pick = TASK['pick']
    t0 = time.monotonic()
    driver.send_goal(pick.position, pick.quaternion_xyzw)
    driver.wait_status(('tracking',))
    # Until the arm moves fast (the spline's middle): at least 0.5 rad/s in some joint.
    driver.wait(lambda: len(driver.commands_since(t0)) > 2 and np.abs(
        np.diff(driver.commands_since(t0)[-2:], axis=0)).max() / DT > 0.5, 30.0,
        'a speed of 0.5 rad/s')
    assert driver.transition(Transition.TRANSITION_DEACTIVATE)
    assert system.controller.lifecycle_state == 'inactive' and driver.status == 'inactive'
    time.sleep(1.0)       # the braking commands, published during the transition, delivered
    q = driver.commands_since(t0)
    check_commands(q)                                    # braked within ddq_max
    position, velocity = system.controller.loop.commanded_state
    assert np.abs(velocity).max() == 0.0                 # to rest: the last command's velocity
    np.testing.assert_array_equal(q[-1], position)       # the last command sent
    assert np.abs(q[-1] - q[-2]).max() <= LIMITS.ddq_max.max() * DT ** 2
    time.sleep(0.5)
    assert len(driver.commands_since(t0)) == len(q)      # and nothing since
    # The braking took what the acceleration limits allow, not one step.
    assert system.controller.braking_commands > 5


def test_ros2_lifecycle_set_deactivates_it(make_system):
    ros2 = shutil.which('ros2')
    if ros2 is None:
        pytest.skip('the ros2 command is not on PATH')
    system = make_system('autostart:=true')
    driver = system.driver
    driver.follow = True
    driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    driver.wait_status(('holding',))
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID))
    done = subprocess.run([ros2, 'lifecycle', 'set', '--no-daemon', '--spin-time', '5',
                           '/controller', 'deactivate'], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'Transitioning successful' in done.stdout
    driver.wait_status(('inactive',), 5.0)
    time.sleep(1.0)       # the braking commands delivered
    count = len(driver.commands_since(0.0))
    time.sleep(0.5)
    assert len(driver.commands_since(0.0)) == count      # nothing since


def test_a_calibrated_tool0_changes_the_commands(make_system):
    # The robot's description moves tool0 by 5 mm: the controller reaches the goal with the
    # calibrated tool, so the nominal model puts the tool 5 mm off, where the package's URDF
    # would have put it on the goal.
    system = make_system('autostart:=true')
    driver = system.driver
    driver.follow = True
    driver.description_pub.publish(String(data=moved_tool_urdf(0.005)))
    driver.wait_status(('holding',))
    goal = TASK['home']
    position = goal.position - np.array([0.0, 0.0, 0.05])
    driver.send_goal(position, goal.quaternion_xyzw)
    driver.wait_status(('tracking',))
    driver.wait_status(('reached',), 40.0)
    q = driver.commands_since(0.0)[-1]
    calibrated = RobotModel.from_urdf_string(moved_tool_urdf(0.005))
    nominal = RobotModel.from_urdf()
    assert np.linalg.norm(calibrated.pose(q).translation - position) < 1.5e-3
    off = np.linalg.norm(nominal.pose(q).translation - position)
    assert 3.5e-3 < off < 6.5e-3, off


def test_tf_prefix_end_to_end(make_system):
    names = ['ur_' + name for name in UR5E_JOINTS]
    system = make_system('autostart:=true', 'tf_prefix:=ur_', names=names)
    driver = system.driver
    driver.follow = True
    driver.description_pub.publish(String(data=prefixed_urdf('ur_')))
    driver.wait_status(('holding',))
    assert system.controller.loop.joint_names == tuple(names)
    goal = TASK['home']
    t0 = time.monotonic()
    driver.send_goal(goal.position, goal.quaternion_xyzw, frame='base_link')
    driver.wait(lambda: "frame 'base_link' is not the base frame 'ur_base_link'" in dict(
        system.controller.diagnostics_values()).get('last_warning', ''), 10.0,
        'the refusal of an unprefixed frame')
    driver.send_goal(goal.position - np.array([0.0, 0.0, 0.05]), goal.quaternion_xyzw,
                     frame='ur_base_link')
    driver.wait_status(('tracking',))
    driver.wait_status(('reached',), 40.0)
    check_commands(driver.commands_since(t0))


def test_walls_of_the_parameters_are_built_into_the_qp_and_judged_live(make_system):
    # The walls' keys are declared from ``walls``: a file's walls are never ignored.
    system = make_system('autostart:=true', "walls:=['ceiling']",
                         'wall.ceiling.normal:=[0.0, 0.0, 1.0]', 'wall.ceiling.offset:=1.2')
    driver = system.driver
    driver.follow = True
    driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    driver.wait_status(('holding',))
    walls = system.controller.config.walls
    assert [(w.name, w.normal, w.offset) for w in walls] == [('ceiling', (0.0, 0.0, 1.0), 1.2)]
    assert [c.name for c in system.controller.loop.constraints] == ['ceiling']
    result = system.controller.set_parameters(
        [rclpy.parameter.Parameter('wall.ceiling.offset', value=0.3)])[0]
    # Below tool0 (z = 0.4879): refused (test_ros_walls_live.py changes walls that fit).
    assert not result.successful and 'beyond the plane' in result.reason
    assert system.controller.config.walls[0].offset == 1.2


def test_use_sim_time_runs_the_loop_and_the_staleness_on_clock(make_system):
    system = make_system('autostart:=true', 'use_sim_time:=true', sim_time=True)
    driver = system.driver
    driver.follow = True
    driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    driver.wait_status(('holding',))
    controller = system.controller
    # The steps' time is /clock's (1000 s on), not the wall clock's (1.8e9 s).
    driver.wait(lambda: controller.last_result is not None, 10.0, 'a step')
    t = controller.last_result.t
    assert SIM_START < t < SIM_START + 600.0, t
    goal = TASK['home']
    t0 = time.monotonic()
    driver.send_goal(goal.position - np.array([0.0, 0.0, 0.05]), goal.quaternion_xyzw)
    driver.wait_status(('tracking',))
    driver.wait_status(('reached',), 40.0)
    check_commands(driver.commands_since(t0))
    # Joint states stamped on the wall clock are 1.8e9 s ahead of /clock: refused, so the
    # arm stops after state.timeout.
    driver.wall_stamps = True
    driver.wait_status(('stopping',), 10.0)
    refusal = dict(controller.diagnostics_values())['last_joint_state_refusal']
    assert 'ahead of the clock' in refusal, refusal
    driver.wall_stamps = False
    driver.wait_status(('holding', 'reached'), 10.0)


class FakeControllerManager:
    """``/controller_manager``'s switch and list services; ``works`` says if a switch works."""

    def __init__(self, node, works=True):
        from controller_manager_msgs.msg import ControllerState
        from controller_manager_msgs.srv import ListControllers, SwitchController
        self.state_type = ControllerState
        self.works = works
        self.states = {'forward_position_controller': 'inactive',
                       'scaled_joint_trajectory_controller': 'active'}
        self.requests = []
        node.create_service(SwitchController, '/controller_manager/switch_controller',
                            self._switch)
        node.create_service(ListControllers, '/controller_manager/list_controllers', self._list)

    def _switch(self, request, response):
        self.requests.append((list(request.activate_controllers),
                              list(request.deactivate_controllers), request.strictness))
        if self.works:
            for name in request.deactivate_controllers:
                self.states[name] = 'inactive'
            for name in request.activate_controllers:
                self.states[name] = 'active'
        response.ok = self.works
        return response

    def _list(self, request, response):
        response.controller = [self.state_type(name=name, state=state)
                               for name, state in self.states.items()]
        return response


@pytest.mark.parametrize('works', [True, False])
def test_activation_switches_the_controller_manager_first(make_system, works):
    pytest.importorskip('controller_manager_msgs', reason='no controller_manager_msgs')
    system = make_system('autostart:=true', 'switch_controller:=forward_position_controller',
                         'switch_from:=scaled_joint_trajectory_controller')
    manager = FakeControllerManager(system.helper, works)
    driver = system.driver
    driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    if works:
        driver.wait_status(('holding',))
        assert manager.requests == [(['forward_position_controller'],
                                     ['scaled_joint_trajectory_controller'], 1)]
        assert manager.states['forward_position_controller'] == 'active'
        # The status and the commands come on two topics: the first command may follow the
        # status that it moved the loop to.
        driver.wait(lambda: len(driver.commands_since(0.0)) > 0, 10.0, 'a command')
    else:
        driver.wait_status(('error',))
        assert system.controller.lifecycle_state == 'active'
        time.sleep(0.5)
        assert driver.commands_since(0.0).size == 0      # refuses to stream
        assert [s for _, s in driver.statuses][-2:] == ['switching', 'error']
