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

"""The ``fake_hardware`` node: the UR5e behind its forward_position_controller, faked.

``ros2 run joint_limits_qp fake_hardware --ros-args --params-file config/ur5e.yaml``

It wraps :class:`~joint_limits_qp.fake_hardware.FakeHardware` (section ``fake_hardware`` of the
parameter file: joint names, initial positions, rate, noise, latency):

- each command on ``/forward_position_controller/commands`` is integrated over one period when
  it arrives (eq. (2) solved for the acceleration, then (1)-(2)), as in the simulator's
  lockstep: the controller sends one command per period, and two timers in two processes
  drift in phase, which would otherwise show as a period with two commands and one without.
  Commands of the wrong length deactivate the fake controller, as the driver's do; NaN
  commands are dropped (both logged);
- ``/joint_states`` is published every period (``rate``), names in alphabetical order like the
  driver's joint_state_broadcaster. Without a command for ``hold_timeout`` s (20 ms) the joints
  hold their position (zero velocity), as the robot's servo holds the last setpoint; shorter
  gaps, which a busy laptop's scheduler makes, leave the state as the last command put it
  (else the next command, integrated from rest, would show twice its velocity);
- with ``record_path`` set, an MCAP bag (:class:`~joint_limits_qp.recording.McapRecorder`) gets
  the joint states it publishes and the commands it receives (each message as it was), plus
  the goal, ``/diagnostics``, the bounds and the status of the controller. The file is
  finalised when the node is destroyed: at Ctrl-C (SIGINT) and at SIGTERM (rclpy's signal
  handlers end the spin), so ``ros2 bag info`` and Foxglove open it.
"""

from pathlib import Path
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from .conversions import (
    BACKLOG_QOS,
    COMMAND_TOPIC,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    GOAL_QOS,
    JOINT_STATE_PUBLISHER_QOS,
    JOINT_STATES_TOPIC,
    msg_to_dict,
    STATUS_QOS,
)
from .parameters import (
    DeclaredParameters,
    fake_hardware_config,
    fake_hardware_defaults,
    FAKE_HARDWARE_RANGES,
)
from .runner import run_node
from ..config import FAKE_HARDWARE_PARAMETERS, Parameter
from ..errors import ConfigError
from ..fake_hardware import FakeHardware
from ..recording import (
    BOUNDS_TYPE,
    COMMAND_TYPE,
    DIAGNOSTICS_TYPE,
    GOAL_TYPE,
    JOINT_STATE_TYPE,
    McapRecorder,
)

STATUS_TYPE = 'std_msgs/msg/String'

#: ``std_msgs/msg/String`` of Jazzy, verbatim (used when the installed .msg cannot be read).
STRING_DEFINITION = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
"""

NODE_PARAMETERS = {
    'record_path': Parameter('string', '', 'MCAP file to record to; empty: no recording'),
    'goal_topic': Parameter('string', '/controller/goal_pose', 'recorded: the goal topic'),
    'bounds_topic': Parameter('string', '/controller/bounds', 'recorded: the bounds topic'),
    'status_topic': Parameter('string', '/controller/status', 'recorded: the status topic'),
    'hold_timeout': Parameter(
        'double', 0.02, 's without a command after which the joints hold (zero velocity)'),
}


def string_definition() -> str:
    """The installed ``std_msgs/msg/String.msg`` (as ``ros2 bag record`` stores it)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory('std_msgs')) / 'msg' / 'String.msg'
        return path.read_text()
    except (ImportError, LookupError, OSError, ValueError):
        return STRING_DEFINITION


class FakeHardwareNode(Node):
    """The fake hardware (see the module).

    Args:
        node_name: the node's name (``fake_hardware``; the parameter file's section).
        **kwargs: passed to ``rclpy.node.Node``.

    Raises:
        ConfigError: an invalid parameter value (named).
        BagError: the bag cannot be created.
    """

    def __init__(self, node_name: str = 'fake_hardware', **kwargs):
        super().__init__(node_name, **kwargs)
        self._declared = DeclaredParameters(
            self, FAKE_HARDWARE_PARAMETERS, fake_hardware_defaults(),
            read_only=FAKE_HARDWARE_PARAMETERS, ranges=FAKE_HARDWARE_RANGES,
            extra=NODE_PARAMETERS, extra_read_only=NODE_PARAMETERS)
        config = fake_hardware_config(self._declared.values())
        self.config = config
        self.hardware = FakeHardware.from_config(config)
        self.period = config.dt
        self._hold_after = float(self._declared.extra_value('hold_timeout'))
        if not self._hold_after > 0.0:
            raise ConfigError(f'hold_timeout must be > 0, got {self._hold_after!r}')
        self._last_command = -float('inf')
        self._names = list(self.hardware.state_names)
        self._was_active = True
        self.recorder = None

        self._state_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC,
                                                JOINT_STATE_PUBLISHER_QOS)
        self.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_command,
                                 BACKLOG_QOS)
        record_path = self._declared.extra_value('record_path')
        if record_path:
            self._start_recording(Path(record_path))
        self._timer = self.create_timer(self.period, self._tick)
        self.get_logger().info(
            f'{config.rate:g} Hz, joints {list(config.joint_names)} at '
            f'{config.initial_positions.tolist()}'
            + (f'; recording to {self.recorder.path}' if self.recorder else ''))

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -- recording ---------------------------------------------------------------------------

    def _start_recording(self, path: Path):
        topics = {name: self.resolve_topic_name(self._declared.extra_value(name))
                  for name in ('goal_topic', 'bounds_topic', 'status_topic')}
        self.recorder = McapRecorder(path, goal_topic=topics['goal_topic'], metadata={
            'joint_limits_qp': {'node': self.get_fully_qualified_name(),
                                'rate': repr(self.config.rate),
                                'joint_names': ' '.join(self.config.joint_names)}})
        self.recorder.register_type(STATUS_TYPE, string_definition())
        for topic, msg_type, type_name, qos in (
                (topics['goal_topic'], PoseStamped, GOAL_TYPE, GOAL_QOS),
                (DIAGNOSTICS_TOPIC, DiagnosticArray, DIAGNOSTICS_TYPE, DIAGNOSTICS_QOS),
                (topics['bounds_topic'], Float64MultiArray, BOUNDS_TYPE, BACKLOG_QOS),
                (topics['status_topic'], String, STATUS_TYPE, STATUS_QOS)):
            self.create_subscription(msg_type, topic, self._recorder_callback(topic, type_name),
                                     qos)

    def _recorder_callback(self, topic: str, type_name: str):
        def record(msg):
            if self.recorder is not None:
                self.recorder.write(topic, type_name, msg_to_dict(msg), self._now())
        return record

    # -- the hardware ------------------------------------------------------------------------

    def _on_command(self, msg: Float64MultiArray):
        if self.recorder is not None:
            self.recorder.write(COMMAND_TOPIC, COMMAND_TYPE, msg_to_dict(msg), self._now())
        hardware = self.hardware
        if hardware.command(msg.data):
            hardware.step()
            self._last_command = time.perf_counter()
            return
        if not hardware.active:
            if self._was_active:
                self.get_logger().error(
                    f'controller deactivated: {hardware.deactivation_reason}; commands are '
                    'ignored (restart the node to activate it again)')
            self._was_active = False
        else:
            self.get_logger().warning(f'command refused: {hardware.last_rejection}',
                                      throttle_duration_sec=1.0)

    def _tick(self):
        if time.perf_counter() - self._last_command > self._hold_after:
            self.hardware.step()   # no command: hold
        stamp = self.get_clock().now()
        sample = self.hardware.joint_state(stamp.nanoseconds * 1e-9)
        msg = JointState()
        msg.header.stamp = stamp.to_msg()
        msg.name = self._names
        msg.position = sample.position.tolist()
        msg.velocity = sample.velocity.tolist()
        self._state_pub.publish(msg)
        if self.recorder is not None:
            self.recorder.write(JOINT_STATES_TOPIC, JOINT_STATE_TYPE, msg_to_dict(msg),
                                stamp.nanoseconds * 1e-9)

    def destroy_node(self):
        """Finalise the bag (if recording), then destroy the node."""
        self.close_recording()
        return super().destroy_node()

    def close_recording(self):
        """Finalise the bag now (safe to call twice)."""
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            recorder.close()
            counts = ', '.join(f'{topic} {count}' for topic, count in
                               sorted(recorder.counts.items()))
            text = f'recorded {recorder.path}: {counts}'
            if self.context.ok():
                self.get_logger().info(text)
            else:   # after Ctrl-C or SIGTERM the logger can no longer reach /rosout
                print(f'[fake_hardware] {text}', file=sys.stderr, flush=True)


def main(args=None):
    sys.exit(run_node(FakeHardwareNode, args))


__all__ = ['FakeHardwareNode', 'main']

if __name__ == '__main__':
    main()
