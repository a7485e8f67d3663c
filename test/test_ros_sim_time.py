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

"""The controller on sim time in front of ``ros2 bag play --clock 500``, with real rclpy.

Runs where ROS 2 Jazzy with rosbag2 is sourced (``ros2 bag`` on the PATH); skipped elsewhere.
A bag of ``/joint_states`` at 500 Hz, stamped (and logged) from 1000 s on, far from the wall
clock's 1.8e9 s, is played by ``ros2 bag play --clock 500`` (the default 40 Hz clock would tick
once per 12 steps of a 500 Hz loop) to the controller at 500 Hz with ``use_sim_time``:

- while the bag plays, the steps' time and the ``/diagnostics`` stamps are ``/clock``'s, no
  joint state is refused as stale (their ``header.stamp`` is judged against ``/clock``) and the
  controller holds the measured pose;
- while the player is paused (its ``pause`` service) for several times ``state.timeout`` of wall
  time, sim time stands still and so does the loop: no step, no stale-state braking; after
  ``resume`` it steps on from where it stood;
- when the bag has ended and ``/clock`` moves on without joint states (the test publishes it),
  the loop brakes (``stopping``) after ``state.timeout`` of sim time.
"""

import math
import os
import random
import shutil
import subprocess
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')
rosbag2_srv = pytest.importorskip('rosbag2_interfaces.srv',
                                  reason='rosbag2_interfaces is not available (no rosbag2)')

from builtin_interfaces.msg import Time  # noqa: E402, I100 (after the importorskip)
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from joint_limits_qp.bag import McapRecorder  # noqa: E402
from joint_limits_qp.config import default_config_path  # noqa: E402
from joint_limits_qp.interfaces.state import JointStateSample  # noqa: E402
from joint_limits_qp.motion.model import default_urdf_path, UR5E_JOINTS  # noqa: E402
from joint_limits_qp.ros.controller_node import ControllerNode  # noqa: E402
from joint_limits_qp.ros.conversions import DESCRIPTION_QOS  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

pytestmark = pytest.mark.ros

_DOMAIN = os.environ.get('ROS_DOMAIN_ID', '')
#: The run's DDS domain: ROS_DOMAIN_ID (one per test process), else a random one in 0-101.
DOMAIN_ID = int(_DOMAIN) if _DOMAIN.isdigit() else random.randint(0, 101)
RATE = 500.0
DT = 1.0 / RATE
#: The bag's first stamp and its length, s (sim time).
BAG_START = 1000.0
BAG_LENGTH = 12.0
#: state.timeout, s: 0.5 instead of 0.1, so that a loaded machine's stalls of the in-process
#: executor do not brake; still far below the pause (PAUSE) that would trip a wall-clock timeout.
STATE_TIMEOUT = 0.5
PAUSE = 2.0
#: stamp_tolerance, s: 0.25 instead of 0.05. With a one-core hog the controller's executor now
#: and then takes the played /clock later than the joint state stamped after it, which is then
#: ahead of the node's clock by more than 0.05 s (refused, rightly: that is what the tolerance
#: is for); the wall clock is 1.8e9 s away, so a clock mix-up still fails.
STAMP_TOLERANCE = 0.25
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])


def _ros2_bag() -> bool:
    if shutil.which('ros2') is None:
        return False
    done = subprocess.run(['ros2', 'bag', '--help'], capture_output=True, text=True,
                          timeout=60)
    return done.returncode == 0


if not _ros2_bag():
    pytest.skip('ros2 bag (rosbag2) is not available', allow_module_level=True)


def record_joint_states(path):
    """``/joint_states`` at HOME, 500 Hz, stamped and logged from BAG_START for BAG_LENGTH."""
    with McapRecorder(path) as bag:
        for k in range(int(BAG_LENGTH * RATE)):
            t = BAG_START + k * DT
            bag.write_joint_state(t, JointStateSample(t, UR5E_JOINTS, HOME, np.zeros(6)))


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class Observer:
    """The test's eyes: ``/clock``, ``/diagnostics``, the commands and the status.

    Also publishes ``robot_description`` and, once the bag has ended, ``/clock`` itself.
    """

    def __init__(self, node):
        self.node = node
        self.lock = threading.Lock()
        self.clock = None                # the newest /clock, s
        self.diagnostics = []            # (its header.stamp, the newest /clock then), s
        self.commands = []               # wall time (monotonic) of each command
        self.command = None              # the newest command
        self.statuses = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        # Best effort, as the player publishes /clock (and rclpy's time source listens).
        node.create_subscription(Clock, '/clock', self._on_clock, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, deep)
        node.create_subscription(Float64MultiArray, '/forward_position_controller/commands',
                                 self._on_command, deep)
        node.create_subscription(String, '/controller/status', self._on_status, latched)
        self.description_pub = node.create_publisher(String, '/robot_description',
                                                     DESCRIPTION_QOS)
        self.clock_pub = node.create_publisher(Clock, '/clock', 10)
        self.pause = node.create_client(rosbag2_srv.Pause, '/rosbag2_player/pause')
        self.resume = node.create_client(rosbag2_srv.Resume, '/rosbag2_player/resume')
        self.is_paused = node.create_client(rosbag2_srv.IsPaused, '/rosbag2_player/is_paused')

    def _on_clock(self, msg):
        with self.lock:
            self.clock = _seconds(msg.clock)

    def _on_diagnostics(self, msg):
        if any(status.name.endswith('controller') for status in msg.status):
            with self.lock:
                self.diagnostics.append((_seconds(msg.header.stamp), self.clock))

    def _on_command(self, msg):
        with self.lock:
            self.commands.append(time.monotonic())
            self.command = np.array(msg.data)

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append(msg.data)

    def commands_between(self, t0, t1):
        with self.lock:
            return sum(t0 <= t < t1 for t in self.commands)

    def statuses_since(self, index):
        with self.lock:
            return list(self.statuses[index:])

    def call(self, client, request, timeout=30.0):
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not offered'
        future = client.call_async(request)
        wait(future.done, timeout, f'the answer of {client.srv_name}')
        return future.result()


def refusal(controller):
    return dict(controller.diagnostics_values()).get('last_joint_state_refusal')


def wait(condition, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        time.sleep(0.01)
    raise AssertionError(f'{what} not within {timeout} s')


@pytest.fixture
def system(tmp_path):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    helper = rclpy.create_node('test_sim_time_observer', context=context)
    observer = Observer(helper)
    args = ['--ros-args', '--params-file', str(default_config_path()),
            '-p', f'rate:={RATE}', '-p', f'state.timeout:={STATE_TIMEOUT}',
            '-p', f'stamp_tolerance:={STAMP_TOLERANCE}',
            '-p', 'autostart:=true', '-p', 'use_sim_time:=true']
    controller = ControllerNode(context=context, cli_args=args)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(controller)
    executor.add_node(helper)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    bag = tmp_path / 'joint_states.mcap'
    record_joint_states(bag)
    player = None

    def play():
        nonlocal player
        player = subprocess.Popen(
            ['ros2', 'bag', 'play', str(bag), '--clock', str(int(RATE)), '--topics',
             '/joint_states', '--disable-keyboard-controls'],
            env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID)), stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        return player
    try:
        yield controller, observer, play
    finally:
        if player is not None and player.poll() is None:
            player.terminate()
            try:
                player.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                player.kill()
        executor.shutdown(timeout_sec=5.0)
        thread.join(timeout=5.0)
        controller.destroy_node()
        helper.destroy_node()
        rclpy.shutdown(context=context)


def test_the_loop_runs_on_the_played_clock_and_stands_still_when_it_does(system):
    controller, observer, play = system
    observer.description_pub.publish(String(data=default_urdf_path().read_text()))
    wait(lambda: controller.lifecycle_state == 'active', 30.0, 'the activation')
    player = play()
    wait(lambda: controller.status == 'holding' and controller.last_result is not None
         and controller.last_result.t > BAG_START + 1.0, 60.0,
         'holding on the joint states of the bag for 1 s of sim time')
    first_status = len(observer.statuses)

    # Playing: the steps' time is /clock's (1000 s on), not the wall clock's.
    t = controller.last_result.t
    assert BAG_START < t < BAG_START + BAG_LENGTH, t
    with observer.lock:
        clock = observer.clock
    assert abs(t - clock) < 1.0, (t, clock)
    # /diagnostics are stamped on the same clock (10 Hz on sim time).
    count = len(observer.diagnostics)
    wait(lambda: len(observer.diagnostics) >= count + 3, 30.0, 'three more /diagnostics')
    with observer.lock:
        stamps = [(stamp, seen) for stamp, seen in observer.diagnostics[count:]]
    for stamp, seen in stamps:
        assert BAG_START < stamp < BAG_START + BAG_LENGTH, stamps
        assert abs(stamp - seen) < 1.0, stamps
    assert controller.joint_states_refused == 0, refusal(controller)
    playing = time.monotonic()
    wait(lambda: observer.commands_between(playing, math.inf) >= 50, 30.0, '50 commands')
    with observer.lock:
        command = observer.command
    np.testing.assert_allclose(command, HOME, atol=1e-9)     # it holds the played pose

    # Paused: sim time stands still, and so does the loop (no step, no stale-state braking),
    # for PAUSE s of wall time, four times state.timeout.
    assert observer.call(observer.pause, rosbag2_srv.Pause.Request()) is not None
    assert observer.call(observer.is_paused, rosbag2_srv.IsPaused.Request()).paused
    time.sleep(0.5)                          # what was under way when the pause came
    paused_at = controller.last_result.t
    paused = time.monotonic()
    time.sleep(PAUSE)
    assert observer.commands_between(paused, math.inf) <= 2, 'the loop stepped while paused'
    assert controller.last_result.t - paused_at < 0.05, (paused_at, controller.last_result.t)
    assert controller.status == 'holding', controller.diagnostics_values()
    assert 'stopping' not in observer.statuses_since(first_status), observer.statuses
    assert controller.joint_states_refused == 0, refusal(controller)

    # Resumed: it steps on from where it stood (no jump of sim time, nothing judged stale).
    assert observer.call(observer.resume, rosbag2_srv.Resume.Request()) is not None
    resumed = time.monotonic()
    wait(lambda: observer.commands_between(resumed, math.inf) >= 50, 30.0,
         '50 commands after the resume')
    assert paused_at < controller.last_result.t < paused_at + 5.0, (
        paused_at, controller.last_result.t)
    assert controller.status == 'holding', controller.diagnostics_values()
    assert 'stopping' not in observer.statuses_since(first_status), observer.statuses
    assert controller.joint_states_refused == 0, refusal(controller)

    # The bag ends: /clock stops with it, and the loop stands still again.
    output, _ = player.communicate(timeout=120.0)
    assert player.returncode == 0, output
    ended = controller.last_result.t
    assert ended < BAG_START + BAG_LENGTH + 0.1, ended
    time.sleep(1.0)
    assert controller.status == 'holding', controller.diagnostics_values()

    # /clock moves on without joint states: state.timeout of sim time later, the loop brakes.
    sim = BAG_START + BAG_LENGTH
    end = time.monotonic() + 60.0
    while controller.status != 'stopping' and time.monotonic() < end:
        sim += DT
        nanoseconds = int(round(sim * 1e9))
        observer.clock_pub.publish(Clock(clock=Time(sec=nanoseconds // 10**9,
                                                    nanosec=nanoseconds % 10**9)))
        time.sleep(DT)
    assert controller.status == 'stopping', controller.diagnostics_values()
    # state.timeout after the last joint state (the played clock ran a few ms past it), not
    # at once and not much later.
    last_state = BAG_START + BAG_LENGTH - DT
    stopped = controller.last_result.t
    assert STATE_TIMEOUT - 2 * DT <= stopped - last_state < STATE_TIMEOUT + 0.5, (
        ended, stopped)
