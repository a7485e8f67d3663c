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

It wraps :class:`~joint_limits_qp.harness.fake_hardware.FakeHardware` (section ``fake_hardware`` of
the parameter file: joint names, initial positions, rate, noise, latency) and behaves like the UR
driver's controller manager:

- the command subscription on ``/forward_position_controller/commands`` keeps the newest
  command only (RELIABLE, KEEP_LAST(1), as ros2_control's command subscriber); a command is
  applied at the node's next update, not when it arrives. Commands of the wrong length
  deactivate the fake controller, as the driver's do; NaN commands are dropped (both logged);
- its own timer at ``rate`` (500 Hz) is the update: it steps the fake hardware (the newest
  command, or the previous one held when none new arrived) and publishes ``/joint_states``
  stamped with the update's sampling time, names in alphabetical order like the driver's
  joint_state_broadcaster. A controller out of phase with the updates therefore sees, as on the
  robot, one update that holds and the next that jumps two commands ahead (until this version
  the node queued 100 commands and integrated each on arrival, which hid that);
- with ``command_interface:=trajectory`` it is joint_trajectory_controller instead: plans on
  ``/joint_trajectory_controller/joint_trajectory`` (trajectory_msgs/JointTrajectory, joints by
  name), the newest taken at the next update and sampled at each update's time plus one
  period (:class:`~joint_limits_qp.harness.fake_hardware.FakeHardware`'s trajectory interface); a
  plan JTC would reject is refused and logged;
- the driver's view (:class:`~joint_limits_qp.harness.driver_view.DriverViewMonitor`) of every
  position applied, against ``dq_max`` and ``ddq_max`` (parameters; unset: the velocity and
  acceleration limits of the package's ``config/ur5e.yaml`` controller section): published
  every ``diagnostics_period`` s on ``/diagnostics`` (status ``joint_limits_qp: fake_hardware
  driver view``, WARN once a step exceeded ``dq_max dt``, a protective stop on a UR) and
  logged when the node shuts down;
- with ``record_path`` set, an MCAP bag (:class:`~joint_limits_qp.bag.McapRecorder`) gets
  the joint states it publishes and every command sent (each message as it was, from a
  subscription of its own with a queue of 100, as ``ros2 bag record`` would see them; the
  hardware's own subscription keeps only the newest), plus the goal, ``/diagnostics`` (the
  controller's; the node's own driver's view is logged instead), the bounds and the status of
  the controller. The file is finalised when the node is destroyed: at Ctrl-C (SIGINT) and at
  SIGTERM, so ``ros2 bag info`` and Foxglove open it.

At a stop signal (Ctrl-C, SIGTERM, ``ros2 launch`` ending, which signals every node at once) it
goes on updating while a controller still sends commands, so that a controller stopping at the
same time brakes the fake arm to rest (in the joint states and the bag) as it would the real
one: until the command topic has no publisher any more (the controller released it after its
last command) and that command was applied, or no command came for :data:`DRAIN_QUIET` s; at
most the runner's ``DRAIN_TIMEOUT``.
"""

from pathlib import Path
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from .conversions import (
    BACKLOG_QOS,
    COMMAND_SUBSCRIPTION_QOS,
    COMMAND_TOPIC,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    GOAL_QOS,
    JOINT_STATE_PUBLISHER_QOS,
    JOINT_STATES_TOPIC,
    msg_from_dict,
    msg_to_dict,
    STATUS_QOS,
    TRAJECTORY_TOPIC,
)
from .parameters import (
    DeclaredParameters,
    fake_hardware_config,
    fake_hardware_defaults,
    FAKE_HARDWARE_RANGES,
)
from .runner import run_node
from ..bag import LATCHED, McapRecorder
from ..config import FAKE_HARDWARE_PARAMETERS, load_config, Parameter
from ..errors import ConfigError, InvalidStateError, JointLimitsQPError
from ..harness.fake_hardware import FakeHardware, symmetric_limits
from ..interfaces.messages import diagnostics_to_dict, plan_from_trajectory_msg
from ..interfaces.topics import (
    BOUNDS_TYPE,
    COMMAND_TYPE,
    DIAGNOSTICS_TYPE,
    GOAL_TYPE,
    JOINT_STATE_TYPE,
    STATUS_TYPE,
    TRAJECTORY_TYPE,
)
from ..streaming import COMMAND_INTERFACES, POSITION, TRAJECTORY

#: The name of the node's own status on ``/diagnostics``.
DRIVER_VIEW_STATUS = 'joint_limits_qp: fake_hardware driver view'

#: After a stop signal the node stops once no command came for this long, s (wall clock)...
DRAIN_QUIET = 2.0
#: ... or, once the command topic has no publisher any more, after this many quiet updates.
DRAIN_UPDATES = 3

#: ``std_msgs/msg/String`` of Jazzy, verbatim (used when the installed .msg cannot be read).
STRING_DEFINITION = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
"""

NODE_PARAMETERS = {
    'record_path': Parameter('string', '', 'bag to record to: a .mcap file, or a bag folder '
                             '(NAME/NAME_0.mcap, metadata.yaml); empty: no recording'),
    'goal_topic': Parameter('string', '/controller/goal_pose', 'recorded: the goal topic'),
    'bounds_topic': Parameter('string', '/controller/bounds', 'recorded: the bounds topic'),
    'status_topic': Parameter('string', '/controller/status', 'recorded: the status topic'),
    'dq_max': Parameter('double[]', None, "driver's view: velocity limits, rad/s (unset: the "
                        "package configuration's controller limits)"),
    'ddq_max': Parameter('double[]', None, "driver's view: acceleration limits, rad/s^2 "
                         "(unset: the package configuration's)"),
    'diagnostics_period': Parameter(
        'double', 1.0, "s between the driver's view on /diagnostics"),
    'command_interface': Parameter(
        'string', POSITION, 'position (forward_position_controller) or trajectory '
        '(joint_trajectory_controller), as the controller sends'),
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
        self.command_interface = str(self._declared.extra_value('command_interface'))
        if self.command_interface not in COMMAND_INTERFACES:
            raise ConfigError(f'command_interface must be one of {", ".join(COMMAND_INTERFACES)}'
                              f', got {self.command_interface!r}')
        dq_max, ddq_max = self._driver_view_limits(len(config.joint_names))
        # The hardware's clock counts from a whole second at start: the plans' times stay
        # exact (a float reads 1.7e9 s to 0.24 us).
        self._origin_ns = (self.get_clock().now().nanoseconds // 1_000_000_000) * 1_000_000_000
        try:
            self.hardware = FakeHardware(
                config.joint_names, config.initial_positions, config.dt,
                noise_std=config.noise_std, latency_steps=config.latency_steps,
                seed=config.seed, dq_max=dq_max, ddq_max=ddq_max,
                start_time=self._hardware_time(self.get_clock().now().nanoseconds),
                command_interface=self.command_interface)
        except JointLimitsQPError as err:
            raise ConfigError(f'fake_hardware: {err}') from None
        self.period = config.dt
        diagnostics_period = float(self._declared.extra_value('diagnostics_period'))
        if not diagnostics_period > 0.0:
            raise ConfigError(f'diagnostics_period must be > 0, got {diagnostics_period!r}')
        self._diagnostics_every = max(1, round(diagnostics_period / self.period))
        self._ticks = 0
        self._names = list(self.hardware.state_names)
        self._was_active = True
        self.recorder = None
        self._drain = None     # (commands applied, when, at which update): after a stop

        self._state_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC,
                                                JOINT_STATE_PUBLISHER_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                      DIAGNOSTICS_QOS)
        if self.command_interface == TRAJECTORY:
            self.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, self._on_trajectory,
                                     COMMAND_SUBSCRIPTION_QOS)
            self._command_topic = self.resolve_topic_name(TRAJECTORY_TOPIC)
        else:
            self.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_command,
                                     COMMAND_SUBSCRIPTION_QOS)
            self._command_topic = self.resolve_topic_name(COMMAND_TOPIC)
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

    def _hardware_time(self, nanoseconds: int) -> float:
        """The hardware's clock: the node's, in s after the whole second it started in."""
        return (nanoseconds - self._origin_ns) * 1e-9

    def _driver_view_limits(self, count: int):
        """``dq_max``, ``ddq_max`` of the driver's view: the parameters, else the package's."""
        def given(name):
            parameter = self.get_parameter_or(name, None)
            return [] if parameter is None or parameter.value is None else list(parameter.value)

        dq_max, ddq_max = given('dq_max'), given('ddq_max')
        if not dq_max or not ddq_max:
            try:
                package = symmetric_limits(load_config().limits)
            except JointLimitsQPError as err:
                raise ConfigError(f'dq_max and ddq_max unset, and the package configuration '
                                  f'cannot be read: {err}') from None
            dq_max = dq_max or package[0].tolist()
            ddq_max = ddq_max or package[1].tolist()
        for name, value in (('dq_max', dq_max), ('ddq_max', ddq_max)):
            if len(value) not in (1, count):
                raise ConfigError(f'{name} has {len(value)} values for {count} joints')
        return (dq_max[0] if len(dq_max) == 1 else dq_max,
                ddq_max[0] if len(ddq_max) == 1 else ddq_max)

    # -- recording ---------------------------------------------------------------------------

    def _start_recording(self, path: Path):
        topics = {name: self.resolve_topic_name(self._declared.extra_value(name))
                  for name in ('goal_topic', 'bounds_topic', 'status_topic')}
        self.recorder = McapRecorder(path, goal_topic=topics['goal_topic'],
                                     qos={topics['status_topic']: LATCHED}, metadata={
            'joint_limits_qp': {'node': self.get_fully_qualified_name(),
                                'rate': repr(self.config.rate),
                                'joint_names': ' '.join(self.config.joint_names)}})
        self.recorder.register_type(STATUS_TYPE, string_definition())
        for topic, msg_type, type_name, qos in (
                # Every command as sent, as ``ros2 bag record`` would see it: a subscription of
                # its own, apart from the hardware's, which keeps only the newest.
                (COMMAND_TOPIC, Float64MultiArray, COMMAND_TYPE, BACKLOG_QOS),
                (TRAJECTORY_TOPIC, JointTrajectory, TRAJECTORY_TYPE, BACKLOG_QOS),
                (topics['goal_topic'], PoseStamped, GOAL_TYPE, GOAL_QOS),
                (DIAGNOSTICS_TOPIC, DiagnosticArray, DIAGNOSTICS_TYPE, DIAGNOSTICS_QOS),
                (topics['bounds_topic'], Float64MultiArray, BOUNDS_TYPE, BACKLOG_QOS),
                (topics['status_topic'], String, STATUS_TYPE, STATUS_QOS)):
            self.create_subscription(msg_type, topic, self._recorder_callback(topic, type_name),
                                     qos)

    def _recorder_callback(self, topic: str, type_name: str):
        def record(msg):
            if topic == DIAGNOSTICS_TOPIC and any(
                    status.name == DRIVER_VIEW_STATUS for status in msg.status):
                return   # its own: the bag holds what the controller published
            if self.recorder is not None:
                self.recorder.write(topic, type_name, msg_to_dict(msg), self._now())
        return record

    # -- the hardware ------------------------------------------------------------------------

    def _on_command(self, msg: Float64MultiArray):
        hardware = self.hardware
        if hardware.command(msg.data):
            return      # applied at the next update
        if not hardware.active:
            if self._was_active:
                self.get_logger().error(
                    f'controller deactivated: {hardware.deactivation_reason}; commands are '
                    'ignored (restart the node to activate it again)')
            self._was_active = False
        else:
            self.get_logger().warning(f'command refused: {hardware.last_rejection}',
                                      throttle_duration_sec=1.0)

    def _on_trajectory(self, msg: JointTrajectory):
        try:
            plan = plan_from_trajectory_msg(msg, self.hardware.joint_names, self._origin_ns)
        except InvalidStateError as err:
            self.get_logger().error(f'trajectory refused: {err}', throttle_duration_sec=1.0)
            return
        if not self.hardware.plan(plan):
            self.get_logger().error(f'trajectory refused: {self.hardware.last_rejection}',
                                    throttle_duration_sec=1.0)

    def _tick(self):
        """One update of the driver: apply the newest command (or hold), publish the state."""
        if not self.context.ok():
            return      # Ctrl-C or SIGTERM: the spin is ending
        try:
            self._update()
        except Exception:   # noqa: BLE001 (rclpy's RCLError is private)
            if self.context.ok():
                raise
            # the context was shut down during the update (a signal): nothing to publish to

    def _update(self):
        stamp = self.get_clock().now()
        at = stamp.nanoseconds * 1e-9
        self.hardware.step(self._hardware_time(stamp.nanoseconds))
        sample = self.hardware.joint_state()     # stamped with this update's sampling time
        msg = JointState()
        msg.header.stamp = stamp.to_msg()
        msg.name = self._names
        msg.position = sample.position.tolist()
        msg.velocity = sample.velocity.tolist()
        self._state_pub.publish(msg)
        if self.recorder is not None:
            self.recorder.write(JOINT_STATES_TOPIC, JOINT_STATE_TYPE, msg_to_dict(msg), at)
        self._ticks += 1
        if self._ticks % self._diagnostics_every == 0:
            self.publish_driver_view(at)

    def driver_view_diagnostics(self, t: float) -> dict:
        """The driver's view as a ``diagnostic_msgs/msg/DiagnosticArray`` dict."""
        view = self.hardware.driver_view
        stats = self.hardware.stats
        level = 1 if view.steps_over or view.second_differences_over or view.non_finite else 0
        message = (f'{view.samples} updates: {view.steps_over} steps over dq_max dt, '
                   f'{view.second_differences_over} second differences over ddq_max dt^2')
        values = [('samples', view.samples), ('steps_over', view.steps_over),
                  ('second_differences_over', view.second_differences_over),
                  ('share_second_differences_over', view.share_second_differences_over),
                  ('worst_step_ratio', view.worst_step_ratio),
                  ('worst_second_difference_ratio', view.worst_second_difference_ratio),
                  ('non_finite', view.non_finite),
                  ('commands_applied', stats.commands_applied),
                  ('updates_without_command', stats.steps_without_command),
                  ('commands_overwritten', stats.commands_overwritten),
                  ('commands_rejected', stats.commands_rejected)]
        return diagnostics_to_dict(t, DRIVER_VIEW_STATUS, message, values, level=level)

    def publish_driver_view(self, t: float):
        """Publish the driver's view on ``/diagnostics`` (not recorded: see the module)."""
        self._diagnostics_pub.publish(msg_from_dict(DiagnosticArray,
                                                    self.driver_view_diagnostics(t)))

    def driver_view_text(self) -> str:
        """One line: the driver's view of the run so far."""
        view = self.hardware.driver_view
        return (f"driver's view: {view.samples} updates, worst step {view.worst_step_ratio:.3g}"
                f' x dq_max dt ({view.steps_over} over), worst second difference '
                f'{view.worst_second_difference_ratio:.3g} x ddq_max dt^2 '
                f'({view.second_differences_over} over, '
                f'{view.share_second_differences_over:.2%}); '
                f'{self.hardware.stats.commands_overwritten} commands overwritten')

    def keep_spinning_after_stop(self) -> bool:
        """After a stop signal: while a controller still sends commands (braking to rest).

        True while the command topic has a publisher and a new command was applied within
        :data:`DRAIN_QUIET` s of the wall clock (a loaded machine stalls the controller for
        a few hundred milliseconds); once the publisher is gone (the controller released it
        after its last command), for :data:`DRAIN_UPDATES` updates more, so that the last
        command is applied and published. Called by the runner between callbacks.
        """
        now = time.monotonic()
        if self.command_interface == TRAJECTORY:
            # joint_trajectory_controller plays the last plan to its end, the controller gone
            # or not: on while the arm moves (the plan's braking), or a publisher still sends.
            if float(abs(self.hardware.velocity).max()) > 0.0:
                return True
        applied = self.hardware.stats.commands_applied
        if self._drain is None or applied != self._drain[0]:
            self._drain = (applied, now, self._ticks)
        if self.count_publishers(self._command_topic) == 0:
            # Counted in updates, not seconds: a stalled process must still take what came.
            return self._ticks - self._drain[2] < DRAIN_UPDATES
        return now - self._drain[1] < DRAIN_QUIET

    def destroy_node(self):
        """Log the driver's view, finalise the bag (if recording), then destroy the node."""
        self._say(self.driver_view_text())
        self.close_recording()
        return super().destroy_node()

    def _say(self, text: str):
        if self.context.ok():
            self.get_logger().info(text)
        else:   # after Ctrl-C or SIGTERM the logger can no longer reach /rosout
            print(f'[fake_hardware] {text}', file=sys.stderr, flush=True)

    def close_recording(self):
        """Finalise the bag now (safe to call twice)."""
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            recorder.close()
            counts = ', '.join(f'{topic} {count}' for topic, count in
                               sorted(recorder.counts.items()))
            self._say(f'recorded {recorder.path}: {counts}')


def main(args=None):
    sys.exit(run_node(FakeHardwareNode, args))


__all__ = ['COMMAND_SUBSCRIPTION_QOS', 'DRAIN_QUIET', 'DRAIN_UPDATES', 'DRIVER_VIEW_STATUS',
           'FakeHardwareNode', 'main']

if __name__ == '__main__':
    main()
