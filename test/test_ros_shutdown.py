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

"""Ctrl-C, SIGINT and SIGTERM brake the arm to rest before the nodes exit (real rclpy).

The controller and the fake hardware run as processes of their own (``python -m
joint_limits_qp.ros.controller_node`` / ``fake_hardware_node``, 125 Hz) on the run's DDS
domain; the test's node records every command and joint state, sends the pick goal and,
once the arm moves fast, signals the controller (or both processes at once, as ``ros2
launch`` does when it ends). The recorded commands must come to rest with every step within
the velocity and acceleration limits, and the processes must exit (code 0) within a generous
timeout, also with no joint states at all.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from ros_support import domain_id

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from geometry_msgs.msg import PoseStamped  # noqa: E402, I100 (after the importorskip)
from joint_limits_qp.config import (  # noqa: E402
    default_config_path,
    load_config,
    load_task_config,
)
from joint_limits_qp.motion.model import UR5E_JOINTS  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
RATE = 125.0
DT = 1.0 / RATE
LIMITS = load_config().limits
PICK = {w.name: w for w in load_task_config().waypoints}['pick']
#: Seconds a signalled process may take to exit: braking takes under 1 s, start-up more.
EXIT_TIMEOUT = 30.0


DOMAIN_ID = domain_id()


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)   # a shell may start tests with it ignored


def _start(module, *parameters):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHONPATH=str(ROOT) + os.pathsep
               + os.environ.get('PYTHONPATH', ''))
    arguments = ['--ros-args', '--params-file', str(default_config_path()),
                 '-p', f'rate:={RATE}']
    for parameter in parameters:
        arguments += ['-p', parameter]
    return subprocess.Popen([sys.executable, '-m', f'joint_limits_qp.ros.{module}', *arguments],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, preexec_fn=_default_sigint)


def _controller(*parameters):
    # state.timeout 0.5 s: a loaded machine's stalls must not end the motion before the signal.
    return _start('controller_node', 'autostart:=true', 'robot_description_source:=file',
                  'state.timeout:=0.5', *parameters)


def _exit(process, timeout=EXIT_TIMEOUT):
    """The process's exit code and output; fails (after killing it) if it does not exit."""
    try:
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
        raise AssertionError(f'no exit within {timeout} s after the signal:\n{output}') from None
    return process.returncode, output


class Observer:
    """The test's node: every command and joint state as received, the status, a goal."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node('shutdown_observer', context=self.context)
        self.lock = threading.Lock()
        self.commands = []
        self.states = []
        self.statuses = []
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(Float64MultiArray, '/forward_position_controller/commands',
                                      self._on_command, deep)
        self.node.create_subscription(JointState, '/joint_states', self._on_state,
                                      QoSProfile(depth=10000))
        self.node.create_subscription(String, '/controller/status', self._on_status, latched)
        self.goal = self.node.create_publisher(PoseStamped, '/controller/goal_pose', 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_command(self, msg):
        with self.lock:
            self.commands.append((time.monotonic(), np.array(msg.data)))

    def _on_state(self, msg):
        index = [list(msg.name).index(name) for name in UR5E_JOINTS]
        with self.lock:
            self.states.append(np.array(msg.position)[index])

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append(msg.data)

    def command_array(self, since=0.0):
        with self.lock:
            return np.array([q for t, q in self.commands if t >= since]).reshape(-1, 6)

    def status(self):
        with self.lock:
            return self.statuses[-1] if self.statuses else None

    def wait(self, condition, timeout, what, processes=()):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return
            for process in processes:
                if process.poll() is not None:
                    raise AssertionError(f'a process ended while waiting for {what}:\n'
                                         f'{process.communicate()[0]}')
            time.sleep(0.01)
        raise AssertionError(f'{what} not within {timeout} s (status {self.status()!r})')

    def send_pick(self):
        msg = PoseStamped()
        msg.header.frame_id = 'base_link'
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
            float(v) for v in PICK.position)
        (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
         msg.pose.orientation.w) = (float(v) for v in PICK.quaternion_xyzw)
        self.goal.publish(msg)

    def speed(self):
        q = self.command_array()
        return float(np.abs(q[-1] - q[-2]).max() / DT) if len(q) > 2 else 0.0

    def close(self):
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def observer():
    watcher = Observer()
    yield watcher
    watcher.close()


@pytest.fixture
def processes():
    started = []
    yield started
    for process in started:
        if process.poll() is None:
            process.kill()
            process.communicate()


def check_braked_to_rest(q):
    """Within the limits at every step, and at rest at the end.

    The last step is that of a stop (at most half ``ddq_max dt^2``: the velocity reached zero
    in it). Returns the second differences over ``ddq_max dt^2``.
    """
    assert np.isfinite(q).all()
    assert np.maximum(LIMITS.q_min - q, q - LIMITS.q_max).max() <= 1e-9
    step = (np.abs(np.diff(q, axis=0)) / (LIMITS.dq_max * DT)).max()
    assert step <= 1 + 1e-6, f'a step of {step:.4g} x dq_max dt'
    second = np.abs(np.diff(q, 2, axis=0)) / (LIMITS.ddq_max * DT ** 2)
    assert second.max() <= 1 + 1e-6, f'a second difference of {second.max():.4g} x ddq_max dt^2'
    last = np.abs(q[-1] - q[-2]) / (LIMITS.ddq_max * DT ** 2)
    assert last.max() <= 0.5 + 1e-6, f'the last step {last.max():.4g} x ddq_max dt^2: not at rest'
    return second


def _move_fast(observer, processes):
    """Until the commanded speed is over 0.5 rad/s in some joint (the pick spline's middle)."""
    observer.wait(lambda: observer.status() == 'holding', 60.0, 'holding', processes)
    observer.send_pick()
    observer.wait(lambda: observer.speed() > 0.5, 30.0, 'a speed of 0.5 rad/s', processes)


@pytest.mark.parametrize('signals', [
    (signal.SIGINT,), (signal.SIGTERM,), (signal.SIGINT, signal.SIGINT, signal.SIGTERM)],
    ids=['sigint', 'sigterm', 'repeated'])
def test_a_signal_brakes_the_commands_to_rest_then_the_controller_exits(
        observer, processes, signals):
    processes.append(_start('fake_hardware_node'))
    controller = _controller()
    processes.append(controller)
    _move_fast(observer, processes)
    speed = observer.speed()
    signalled = time.monotonic()
    for number in signals:          # a repeated Ctrl-C does not cut the braking short
        controller.send_signal(number)
        time.sleep(0.02)
    code, output = _exit(controller)
    exited = time.monotonic() - signalled
    assert code == 0, output
    time.sleep(0.5)                 # the last commands delivered
    q = observer.command_array()
    braking = observer.command_array(since=signalled)
    check_braked_to_rest(q)
    # The braking took what the acceleration limits allow (speed / ddq_max), not one step.
    assert len(braking) >= 0.8 * speed / LIMITS.ddq_max.max() / DT
    assert 'shut down from active: braked to rest in' in output, output
    assert exited < EXIT_TIMEOUT
    # The fake hardware, still up, applied the last command: the arm rests there.
    with observer.lock:
        state = observer.states[-1].copy()
    np.testing.assert_allclose(state, q[-1], rtol=0, atol=1e-12)
    if len(signals) > 1:
        assert 'received while shutting down' in output, output


def test_ros2_launch_ending_signals_both_and_the_bag_holds_the_braking(
        observer, processes, tmp_path):
    """SIGINT to the fake hardware and the controller at once (``ros2 launch`` ending).

    The hardware applies the braking before it exits, and its bag records the commands and
    joint states to rest.
    """
    bag = tmp_path / 'shutdown.mcap'
    hardware = _start('fake_hardware_node', f'record_path:={bag}')
    controller = _controller()
    processes += [hardware, controller]
    _move_fast(observer, processes)
    for process in (hardware, controller):
        process.send_signal(signal.SIGINT)
    outputs = []
    for process in (controller, hardware):
        code, output = _exit(process)
        assert code == 0, output
        outputs.append(output)
    print('\n'.join(outputs))      # shown when the checks below fail
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=store) as reader:
        recorded = {}
        for connection, _, raw in reader.messages():
            if connection.topic in ('/forward_position_controller/commands', '/joint_states'):
                recorded.setdefault(connection.topic, []).append(
                    reader.deserialize(raw, connection.msgtype))
    commands = np.array([m.data for m in recorded['/forward_position_controller/commands']])
    check_braked_to_rest(commands)
    np.testing.assert_array_equal(commands[-50:], observer.command_array()[-50:])
    last = recorded['/joint_states'][-1]
    index = [list(last.name).index(name) for name in UR5E_JOINTS]
    # The hardware's last state is the last command: the braking reached the (fake) arm.
    np.testing.assert_allclose(np.array(last.position)[index], commands[-1], rtol=0, atol=1e-12)


def test_without_joint_states_a_signal_ends_it_at_once(observer, processes):
    controller = _controller()
    processes.append(controller)
    observer.wait(lambda: observer.status() == 'waiting', 60.0, 'waiting', processes)
    start = time.monotonic()
    controller.send_signal(signal.SIGINT)
    code, output = _exit(controller)
    assert code == 0, output
    assert time.monotonic() - start < 10.0
    assert observer.command_array().size == 0           # nothing to brake: nothing sent


def test_joint_states_lost_mid_motion_then_a_signal_still_brakes_and_exits(
        observer, processes):
    hardware = _start('fake_hardware_node')
    controller = _controller()
    processes += [hardware, controller]
    _move_fast(observer, processes)
    hardware.kill()                 # the driver gone at once (SIGKILL): no more joint states
    hardware.communicate()
    time.sleep(0.05)
    signalled = time.monotonic()
    controller.send_signal(signal.SIGINT)
    code, output = _exit(controller)
    assert code == 0, output
    assert time.monotonic() - signalled < EXIT_TIMEOUT
    time.sleep(0.5)
    check_braked_to_rest(observer.command_array())


def test_shutdown_signals_complete_the_future_and_restore_the_handlers():
    from joint_limits_qp.ros.runner import ShutdownSignals
    before = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    with ShutdownSignals() as signals:
        assert not signals.stopped.done()
        os.kill(os.getpid(), signal.SIGTERM)          # not the end of the process any more
        end = time.monotonic() + 10.0
        while not signals.stopped.done() and time.monotonic() < end:
            time.sleep(0.01)
        assert signals.stopped.result() == signal.SIGTERM
        os.kill(os.getpid(), signal.SIGINT)            # no KeyboardInterrupt either
        end = time.monotonic() + 10.0
        while len(signals.received) < 2 and time.monotonic() < end:
            time.sleep(0.01)
        assert signals.received == [signal.SIGTERM, signal.SIGINT]
    assert {number: signal.getsignal(number) for number in before} == before
