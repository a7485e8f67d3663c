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

"""The ``controller`` lifecycle node: the :class:`~joint_limits_qp.control_loop.ControlLoop`.

``ros2 run joint_limits_qp controller --ros-args --params-file config/ur5e.yaml -p
autostart:=true`` (the launch files set ``autostart``; without it the node waits, unconfigured,
for ``ros2 lifecycle set /controller configure`` and ``activate``).

The lifecycle (a managed node, rclpy.lifecycle):

- ``configure``: the robot's model and the parameters. The URDF comes from the
  ``robot_description`` topic (std_msgs/String, reliable + transient local, as
  robot_state_publisher and the UR driver publish it, with the robot's calibration), the
  node logs that it waits for it; with ``robot_description_source:=file`` it is the ``urdf``
  parameter's file (empty: the package's ``urdf/ur5e.urdf``). The robot's position and
  velocity limits are the URDF's; the parameter file adds the task's. ``tf_prefix`` is put on
  every joint and frame name. The publishers, subscriptions and timers are created here.
- ``activate``: a fresh loop, whose commanded state starts at the first valid joint state
  received after the activation (its position, its velocity clipped into the limits: at rest
  from rest), so the first command is the measured pose, whatever the arm did while inactive
  (freedrive, another controller). With ``switch_controller`` set, the node first asks the
  controller manager to activate that controller (controller_manager_msgs/SwitchController,
  deactivating ``switch_from``) and sends nothing until the switch succeeded.
- ``deactivate``: brakes from the commanded state to rest, each joint within the method's
  acceleration bounds (:meth:`ControlLoop.brake`), one command per period, then stops
  publishing commands; the transition returns once at rest. The arm holds the last command.
- ``cleanup`` / ``shutdown``: the loop, the model, the publishers, subscriptions, timers and
  clients are released (``shutdown`` from ``active`` brakes first). Ctrl-C, SIGINT and
  SIGTERM (``ros2 launch`` ending) take the ``shutdown`` transition too, before the process
  exits (:mod:`joint_limits_qp.ros.runner`): from ``active`` the arm is braked to rest.

With ``autostart`` the node configures and activates itself as soon as it can (the URDF
received). The status (``~/status``) is ``unconfigured`` / ``inactive`` outside ``active``.

Each step hands the newest ``/joint_states`` (or none) and the newest accepted goal to
:meth:`ControlLoop.step`, with the time on the node's clock (sim time with ``use_sim_time``;
the clock of the joint states' stamps), and publishes what it returns:
the position command on ``/forward_position_controller/commands`` (six values in the order of
``joint_names``, the driver's), the active acceleration bounds on ``~/bounds``, the status on
``~/status`` when it changes. Everything the arm does is decided by the loop: it sends nothing
before a complete, finite joint state, then holds; it brakes within the acceleration limits and
holds when the joint states are incomplete, non-finite or older than ``state.timeout``, and
resumes on fresh data; it refuses non-finite goals, goals in another frame and goals out of
reach (:class:`~joint_limits_qp.checks.reach.ReachCheck`), as in the simulator and the replay. This
node adds the refusal of joint states whose ``header.stamp`` is older than ``state.timeout +
stamp_tolerance`` or ahead of the clock by more than ``stamp_tolerance``
(:class:`~joint_limits_qp.supervision.stamp_age.StampAge`).

When a step runs (``step_trigger``; the decision is
:class:`~joint_limits_qp.supervision.step_scheduler.StepScheduler`'s, ROS-free):

- ``joint_state`` (default): in the ``/joint_states`` callback. joint_state_broadcaster publishes
  once per controller-manager update, so each update gets exactly one command, computed from
  that update's state, in phase with the hardware. A timer at ``rate`` is the watchdog: when no
  joint state triggered a step for more than 1.5 periods it steps without a measurement, so the
  command stream never stops and the loop's stale-state braking still runs. A joint state that
  comes less than half a period after the previous step (a late one, or one right after a
  watchdog step) does not step: the hardware would apply only the newer of the two commands,
  a double step. The next step uses it. Its command reaches the hardware a chain of latencies
  after the update (the broadcaster's publisher thread, DDS, the step, DDS, the controller
  manager's executor), which under load can cross the next update.
- ``timer``: a timer at ``rate`` steps with the newest joint state since the previous tick.
  Against ros2_control it runs at the controller manager's rate on the same clock, so their
  phase stays where the start-up put it: a lottery. Where it is close to the update instant,
  the jitter makes updates that get no new command and updates that get two (the hardware
  holds one cycle and jumps the next). Measured in docs/ros.md.

Every time the node judges (the watchdog, the half-period rule, the loop's timeouts and
splines) is on the node's clock; only the timing statistics (step durations, CPU time) are
wall-clock measurements.

A step never raises: an exception from the loop (or from publishing) is caught, the loop's
braking step (:meth:`ControlLoop.brake`, within the acceleration limits) is published instead (or
the last command again where the loop has none), the status becomes ``error`` and the traceback
is logged (once per second at most).

Topics (remappable): subscribes ``/joint_states`` (sensor_msgs/JointState, best effort: matches
joint_state_broadcaster), ``~/goal_pose`` (geometry_msgs/PoseStamped) and ``robot_description``;
publishes ``/forward_position_controller/commands`` (std_msgs/Float64MultiArray, reliable),
``~/bounds`` (std_msgs/Float64MultiArray, 6 lower then 6 upper, rad/s^2), ``~/status``
(std_msgs/String, latched) and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray,
``diagnostics_rate`` Hz: method, bounds, solve and step times, deadline misses, the measured
step period and jitter, watchdog steps, exceptions and braking fallbacks). ``~/bounds`` comes
at ``bounds_rate`` (Hz, default 50: every tenth step at 500 Hz; 0: every step); the command
every step.

Parameters: those of ``config/ur5e.yaml``'s ``controller`` section (see
:mod:`joint_limits_qp.ros.parameters`). ``method``, the methods' parameters, the gains, the
regularisation, the trajectory speeds, the tolerances, the state thresholds and the walls
can be changed at run time (``ros2 param set /controller method viability``): the new values
are validated by building the configuration with the core against the model configured (no
URDF is parsed; a refusal carries its message as the reason), and take effect at the next
step; the commanded state carries over, so the command does not jump. A wall changed or added
while streaming must be keepable from the commanded state, else it is refused (docs/walls.md);
a new wall's keys are set first (``wall.NAME.normal``, ``wall.NAME.offset``: taken as
undeclared parameters of that form only), then ``walls``.
"""

import functools
import gc
import math
import sys
import time
import traceback
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter as RosParameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from .conversions import (
    bounds_message,
    BOUNDS_QOS,
    BOUNDS_TOPIC,
    COMMAND_QOS,
    COMMAND_TOPIC,
    DESCRIPTION_QOS,
    DESCRIPTION_TOPIC,
    diagnostics_msg,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    Float64Message,
    GOAL_QOS,
    GOAL_TOPIC,
    JOINT_STATE_SUBSCRIPTION_QOS,
    JOINT_STATES_TOPIC,
    STATUS_QOS,
    STATUS_TOPIC,
    TRAJECTORY_QOS,
    TRAJECTORY_TOPIC,
    TWIST_QOS,
    TWIST_TOPIC,
)
from .parameters import (
    controller_config,
    controller_defaults,
    CONTROLLER_RANGES,
    CONTROLLER_READ_ONLY,
    DeclaredParameters,
    typed_empty_arrays,
    wall_changes,
    wall_values,
)
from .runner import run_node
from .switching import ControllerSwitch
from ..bag.layouts import JointStateDecoder, TrajectoryLayout
from ..config import (
    CONTROLLER_PARAMETERS,
    ControllerConfig,
    is_wall_key,
    Parameter,
    update_config,
    wall_parameters,
)
from ..config.apply import apply_to_loop, check_walls_at_state
from ..control_loop import ControlLoop, diagnostic_level, ERROR, StepResult, WAITING
from ..errors import ConfigError, InvalidStateError, JointLimitsQPError
from ..harness.timing import TimingStats
from ..interfaces.messages import (
    diagnostics_to_dict,
    joint_state_from_msg,
    pose_goal_from_msg,
    twist_command_from_msg,
)
from ..motion.model import parse_urdf_string
from ..streaming import PlanStream, TRAJECTORY
from ..supervision.receiver_watch import BACK, ReceiverWatch
from ..supervision.stamp_age import CLOCK_NOT_STARTED, StampAge
from ..supervision.step_scheduler import STEP_TRIGGERS, StepScheduler
from ..supervision.throttle import MessageThrottle
from ..teleop.commands import CommandRefused

#: ``~/bounds`` messages per second by default. The bounds are for people and plots: they are
#: a function of the commanded state, which the commands carry every step, and the replay
#: recomputes them exactly; ``/diagnostics`` has the newest at 10 Hz. A publish with a
#: subscriber costs 30-60 us of the step's CPU (``bench-node --breakdown``), so every step
#: only on request (``bounds_rate:=0.0``).
BOUNDS_RATE = 50.0

#: The node's own parameters (not in the parameter file, which the simulator reads too).
NODE_PARAMETERS = {
    'autostart': Parameter(
        'bool', False, 'configure and activate at start (as soon as the URDF is there)'),
    'robot_description_source': Parameter(
        'string', 'topic', 'where the URDF comes from: topic (robot_description, the '
        "default) or file (the urdf parameter; empty: the package's urdf/ur5e.urdf)"),
    'stamp_tolerance': Parameter(
        'double', 0.05, 'joint states stamped more than state.timeout + this in the past, or '
        'this in the future, are refused, s (clock offset between machines and latency)'),
    'switch_controller': Parameter(
        'string', '', 'on activate, ask the controller manager to activate this controller '
        '(forward_position_controller) and stream only once it is active (empty: do not)'),
    'switch_from': Parameter(
        'string', '', 'controllers the switch deactivates, comma-separated '
        '(scaled_joint_trajectory_controller; empty: none)'),
    'controller_manager': Parameter(
        'string', '/controller_manager', "the controller manager's node (for the switch)"),
    'diagnostics_rate': Parameter('double', 10.0, '/diagnostics messages per second'),
    'step_trigger': Parameter(
        'string', 'joint_state',
        'when a step runs: joint_state (on each /joint_states message, the default; a timer at '
        'rate steps only when none came for 1.5 periods) or timer (a timer at rate)'),
    'bounds_rate': Parameter(
        'double', BOUNDS_RATE, '~/bounds messages per second (0: every step; the default, '
        'a tenth of the steps at 500 Hz, is for monitoring: the replay recomputes the bounds '
        'of every step from the recorded states)'),
    'min_step_interval': Parameter(
        'double', 0.5, 'step_trigger joint_state: a joint state this many periods or less '
        'after the previous step does not step (kept for the next step; 0: every state steps)'),
    'gc_rate': Parameter(
        'double', 0.0, 'run the garbage collector (young generations) this often, Hz, with '
        'its automatic collections off, so none lands inside a step (0: automatic)'),
    'timing_window': Parameter(
        'integer', 5000, 'steps kept for the timing percentiles in /diagnostics'),
    'raw_joint_states': Parameter(
        'bool', True, '/joint_states taken as CDR bytes and decoded straight into the sample '
        "(an rclpy raw subscription; false: rclpy's message objects, converted by field)"),
}

#: The values of ``robot_description_source`` (``step_trigger``'s: ``step_scheduler``).
DESCRIPTION_SOURCES = ('topic', 'file')

#: Node states in ``~/status`` outside ``active`` (the loop's statuses inside).
UNCONFIGURED = 'unconfigured'
INACTIVE = 'inactive'
SWITCHING = 'switching'

#: Seconds between repeated warnings of the same kind (a stale state warns every step).
WARN_PERIOD = 1.0

_SUCCESS = TransitionCallbackReturn.SUCCESS
_FAILURE = TransitionCallbackReturn.FAILURE


def _transition(callback):
    """A transition callback whose exception is logged with its traceback (rclpy drops it)."""
    @functools.wraps(callback)
    def logged(self, state):
        try:
            return callback(self, state)
        except Exception:   # noqa: BLE001 (rclpy turns it into ERROR without a word)
            self.get_logger().error(
                f'{callback.__name__} raised:\n{traceback.format_exc()}')
            return TransitionCallbackReturn.ERROR
    return logged


class ControllerNode(LifecycleNode):
    """The controller (see the module).

    Args:
        node_name: the node's name (``controller``; the parameter file's section).
        **kwargs: passed to ``rclpy.lifecycle.LifecycleNode`` (``context``, ``cli_args``,
            ``parameter_overrides``, ...).

    Attributes:
        lifecycle_state: ``unconfigured``, ``inactive``, ``active`` or ``finalized``.
        config: the configuration (``None`` while unconfigured).
        loop: the control loop (``None`` while unconfigured).

    Raises:
        ConfigError: an invalid value of one of the node's own parameters (named).
    """

    def __init__(self, node_name: str = 'controller', **kwargs):
        # Undeclared parameters reach _validate_parameters, which takes the keys of walls to be
        # added (wall.NAME.*) and refuses every other name.
        kwargs.setdefault('allow_undeclared_parameters', True)
        super().__init__(node_name, **kwargs)
        # The node's clock (sim time with use_sim_time) read from its rcl clock, as
        # Clock.now() does, without building an rclpy Time: 3.5 against 8-12 us a read here,
        # one or two reads a step (bench-node --breakdown).
        clock = self.get_clock()
        handle = getattr(clock, 'handle', None)
        self._now_ns = ((lambda: handle.get_now().nanoseconds) if hasattr(handle, 'get_now')
                        else (lambda: clock.now().nanoseconds))
        self._declared = DeclaredParameters(
            self, CONTROLLER_PARAMETERS, controller_defaults(), CONTROLLER_READ_ONLY,
            CONTROLLER_RANGES, extra=NODE_PARAMETERS, extra_read_only=NODE_PARAMETERS)
        # The walls' keys depend on the names in ``walls``: declared from it, so that a
        # parameter file's walls are kept and never silently ignored; changed at run time.
        names = DeclaredParameters(self, wall_parameters([]))
        DeclaredParameters(self, wall_parameters(names.values().get('walls', [])))
        extra = self._declared.extra_value
        self._diagnostics_rate = float(extra('diagnostics_rate'))
        if not self._diagnostics_rate > 0.0:
            raise ConfigError(f'diagnostics_rate must be > 0, got {self._diagnostics_rate!r}')
        self.step_trigger = str(extra('step_trigger'))
        if self.step_trigger not in STEP_TRIGGERS:
            raise ConfigError(f'step_trigger must be one of {", ".join(STEP_TRIGGERS)}, got '
                              f'{self.step_trigger!r}')
        self._bounds_rate = float(extra('bounds_rate'))
        if not (self._bounds_rate >= 0.0 and math.isfinite(self._bounds_rate)):
            raise ConfigError(f'bounds_rate must be >= 0, got {self._bounds_rate!r}')
        self.description_source = str(extra('robot_description_source'))
        if self.description_source not in DESCRIPTION_SOURCES:
            raise ConfigError(
                f'robot_description_source must be one of {", ".join(DESCRIPTION_SOURCES)}, '
                f'got {self.description_source!r}')
        self._stamp_tolerance = float(extra('stamp_tolerance'))
        StampAge(1.0, self._stamp_tolerance)   # refuses a bad tolerance now, named
        self.lifecycle_state = UNCONFIGURED
        self.config: Optional[ControllerConfig] = None
        self.loop: Optional[ControlLoop] = None
        self._entities = []          # what configure creates and cleanup destroys
        self._switch: Optional[ControllerSwitch] = None
        self._streaming = False
        self._receiver: Optional[ReceiverWatch] = None   # made with the command publisher
        self._scheduler: Optional[StepScheduler] = None  # made with the period (configure)
        self._stream: Optional[PlanStream] = None    # the trajectory interface's plans
        self._trajectory: Optional[TrajectoryLayout] = None
        self._origin_ns = 0
        self.command_interface = str(CONTROLLER_PARAMETERS['command_interface'].default)
        self.command_topic = ''
        self.command_subscribers = 0     # counted by the 10 Hz receiver check
        self._autostart = bool(extra('autostart'))
        self.braking_commands = 0     # sent by the last deactivation
        self._description: Optional[str] = None    # the newest robot_description text
        self._description_model = None             # its parsed pin.Model (for configure)
        self.descriptions_received = 0
        self._pending: Optional[ControllerConfig] = None
        self._throttle = MessageThrottle(WARN_PERIOD)
        self._reset_counters()
        self._status_pub = self.create_publisher(String, STATUS_TOPIC, STATUS_QOS)
        self._status_msg = String()
        self.status = None
        self._set_status(UNCONFIGURED)
        if self.description_source == 'topic':
            self.create_subscription(String, DESCRIPTION_TOPIC, self._on_description,
                                     DESCRIPTION_QOS)
        self._unknown_parameters: List[str] = []
        self.add_pre_set_parameters_callback(self._prepare_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        gc_rate = float(extra('gc_rate'))
        if gc_rate > 0.0:
            gc.disable()   # the process's collector: the node runs in a process of its own
            self._gc_timer = self.create_timer(1.0 / gc_rate, self._collect_garbage)
        if self.description_source == 'topic':
            self.get_logger().info(
                f'waiting for the URDF on {self.resolve_topic_name(DESCRIPTION_TOPIC)} '
                '(std_msgs/String, transient local; robot_state_publisher or the driver '
                'publish it)' + ('' if self._autostart else
                                 '; then: ros2 lifecycle set /controller configure'))
        if self._autostart and self.description_source == 'file':
            self._autostart_timer = self.create_timer(0.0, self._on_autostart)

    def _reset_counters(self):
        if self._scheduler is not None:
            self._scheduler.reset()
        self.step_exceptions = 0
        self._last_exception = ''
        self._measured = None
        self._goal = None
        self._twist = None
        self.last_result: Optional[StepResult] = None
        self.goals_accepted = 0
        self.goals_refused = 0
        self.twists_refused = 0      # by the node: not streaming, not a twist, another frame
        self.joint_states_refused = 0
        self.joint_states_before_clock = 0     # sim time before the first /clock
        self._last_warning = ''
        self._last_refusal = ''

    def _seconds(self) -> float:
        return self._now_ns() * 1e-9

    # -- lifecycle ---------------------------------------------------------------------------

    def _on_autostart(self):
        self._autostart_timer.cancel()
        self.destroy_timer(self._autostart_timer)
        self._start_up()

    def _start_up(self):
        """``autostart``: configure, then activate (a failed configure waits for the next URDF)."""
        if self.lifecycle_state == UNCONFIGURED:
            self.trigger_configure()
        if self.lifecycle_state == INACTIVE:
            self._autostart = False
            self.trigger_activate()

    def _on_description(self, msg: String):
        self.descriptions_received += 1
        try:
            model = parse_urdf_string(msg.data, self.resolve_topic_name(DESCRIPTION_TOPIC))
        except JointLimitsQPError as exc:
            self.get_logger().error(f'robot_description refused: {exc}')
            return
        self._description, self._description_model = msg.data, model
        self.get_logger().info(
            f'robot_description: {len(msg.data)} characters, {model.nq} joints'
            + ('' if self.lifecycle_state == UNCONFIGURED else
               ' (used from the next configure)'))
        if self._autostart:
            self._start_up()

    def _model_for_configure(self):
        if self.description_source == 'file':
            return None       # controller_config parses the urdf parameter's file
        if self._description_model is None:
            raise ConfigError(
                f'no URDF received on {self.resolve_topic_name(DESCRIPTION_TOPIC)} yet (is '
                'robot_state_publisher or the driver running? or robot_description_source:='
                'file for the urdf parameter)')
        return self._description_model

    @_transition
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            config = controller_config({**self._declared.values(), **wall_values(self)},
                                       self._model_for_configure())
            loop = ControlLoop.from_config(config, model=config.model)
        except JointLimitsQPError as exc:
            self.get_logger().error(f'configure failed: {exc}')
            return _FAILURE
        self.config, self.loop = config, loop
        self._stamp_age = StampAge(config.joint_state_timeout, self._stamp_tolerance)
        self.period = config.dt
        self._period_ns = config.dt * 1e9
        self._timing_window = int(self._declared.extra_value('timing_window'))
        self.timing = TimingStats(self.period, self._timing_window)
        self._bounds_every = (1 if self._bounds_rate == 0.0 else
                              max(1, round(config.rate / self._bounds_rate)))
        self._scheduler = StepScheduler(
            self.step_trigger, self.period,
            float(self._declared.extra_value('min_step_interval')))
        self._reset_counters()
        # Preallocated, refilled in place each step (no list, no setter; see Float64Message).
        self._command = Float64Message(loop.n)
        self._bounds = bounds_message(loop.n)
        self.command_interface = config.command_interface
        if self.command_interface == TRAJECTORY:
            self._trajectory = TrajectoryLayout(loop.joint_names)
            self._command_pub = self.create_publisher(JointTrajectory, TRAJECTORY_TOPIC,
                                                      TRAJECTORY_QOS)
        else:
            self._trajectory = None
            self._command_pub = self.create_publisher(Float64MultiArray, COMMAND_TOPIC,
                                                      COMMAND_QOS)
        self.command_topic = self._command_pub.topic_name
        self._receiver = ReceiverWatch(self.command_topic, self.command_interface)
        self._bounds_pub = self.create_publisher(Float64MultiArray, BOUNDS_TOPIC, BOUNDS_QOS)
        self._diagnostics_pub = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._entities = [
            self._command_pub, self._bounds_pub, self._diagnostics_pub,
            self._joint_state_subscription(),
            self.create_subscription(PoseStamped, GOAL_TOPIC, self._on_goal, GOAL_QOS),
            self.create_subscription(TwistStamped, TWIST_TOPIC, self._on_twist, TWIST_QOS),
            self.create_timer(self.period, self._on_timer),
            self.create_timer(1.0 / self._diagnostics_rate, self._publish_diagnostics)]
        target = str(self._declared.extra_value('switch_controller'))
        self._switch = None
        if target:
            self._switch = ControllerSwitch(
                self, str(self._declared.extra_value('controller_manager')), target,
                [name.strip() for name in str(self._declared.extra_value('switch_from')).split(',')
                 if name.strip()])
        self.lifecycle_state = INACTIVE
        self._set_status(INACTIVE)
        self.get_logger().info(
            f'configured: {config.rate:g} Hz, step on {self.step_trigger}, method '
            f'{loop.method} {loop.method_params}, joints {list(loop.joint_names)}, goals in '
            f'{loop.base_frame!r} on {self.resolve_topic_name(GOAL_TOPIC)}, commands '
            + (f'as plans (latency margin {config.latency_margin * 1e3:g} ms)'
               if self.command_interface == TRAJECTORY else 'as positions')
            + f' on {self.command_topic}, the URDF from '
            + ('robot_description' if self.description_source == 'topic' else
               repr(config.urdf or 'urdf/ur5e.urdf')))
        return _SUCCESS

    @_transition
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            # A fresh loop: its commanded state starts at the next valid joint state.
            self.loop = ControlLoop.from_config(self.config, model=self.config.model)
        except JointLimitsQPError as exc:
            self.get_logger().error(f'activate failed: {exc}')
            return _FAILURE
        self._reset_counters()
        self.timing = TimingStats(self.period, self._timing_window)
        self._stream = (PlanStream(self.loop.limits, self.loop.dt, self.config.latency_margin,
                                   jerk=self.loop.jerk_limited)
                        if self.command_interface == TRAJECTORY else None)
        # The plans' times count from a whole second of the clock at activation, so that
        # they stay exact to picoseconds (see PlanStream.step).
        self._origin_ns = (self._now_ns() // 1_000_000_000) * 1_000_000_000
        self.lifecycle_state = 'active'
        if self._switch is not None:
            self._set_status(SWITCHING)
            self._switch.request(self._on_switched)
            self.get_logger().info(
                f'activating: asked {self._switch.manager} to activate '
                f'{self._switch.target}; streaming once it is active')
        else:
            self._start_streaming()
        return _SUCCESS

    def _on_switched(self, ok: bool, text: str):
        if self.lifecycle_state != 'active':
            return
        if ok:
            self.get_logger().info(text)
            self._start_streaming()
        else:
            self.get_logger().error(f'{text}: not streaming (deactivate, fix, activate)')
            self._set_status(ERROR)

    def _start_streaming(self):
        self._measured = None
        self._goal = None
        self._twist = None
        self._receiver.reset()
        if self._stream is not None:
            self._stream.reset()
        self._command.filled = False   # no "last command" from before: the arm may have moved
        self._streaming = True
        self._set_status(WAITING)
        self.get_logger().info(
            f'active: waiting for {self.resolve_topic_name(JOINT_STATES_TOPIC)}; the '
            'command starts at the measured state')

    def _brake_to_rest(self, reason: str) -> int:
        """Brake from the commanded state to rest within the bounds, one command a period.

        Paced on the wall clock (the executor is busy with this transition). Returns the
        number of braking commands sent.
        """
        loop = self.loop
        if loop is None or not loop.initialised or not self._streaming:
            return 0
        self._streaming = False
        if self._stream is not None:
            return self._stop_plan()
        deadline = time.perf_counter()
        sent = 0
        for result in loop.brake_to_rest(self._seconds(), reason):   # bounded by the loop
            if sent:
                deadline += loop.dt
                pause = deadline - time.perf_counter()
                if pause > 0.0:
                    time.sleep(pause)
            self._command_pub.publish(self._command.fill(result.command))
            sent += 1
        return sent

    def _stop_plan(self) -> int:
        """The trajectory interface's braking: one last plan that ends at rest, played out.

        The trajectory controller plays it to its end whatever happens to this node, so the
        transition only waits (on the wall clock, at most 10 s) until the plan is at rest.
        """
        now_ns = self._now_ns()
        stopped = self._stream.stop((now_ns - self._origin_ns) * 1e-9)
        if stopped is None:
            return 0
        plan, rest = stopped
        self._command_pub.publish(self._trajectory.encode_plan(plan, self._origin_ns))
        wait = min(max(rest - (now_ns - self._origin_ns) * 1e-9, 0.0), 5.0)
        time.sleep(wait + 2.0 * self.loop.dt)
        return 1

    @_transition
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        sent = self.braking_commands = self._brake_to_rest('deactivating')
        self._streaming = False
        if self._switch is not None:
            self._switch.cancel()
        self.lifecycle_state = INACTIVE
        self._set_status(INACTIVE)
        at = ('' if self.loop is None or not self.loop.initialised else
              f' at {[round(v, 6) for v in self.loop.commanded_state[0].tolist()]}')
        self.get_logger().info(f'deactivated: braked to rest in {sent} commands{at}; '
                               'no more commands')
        return _SUCCESS

    def _release(self):
        self._streaming = False
        for entity in self._entities:
            if hasattr(entity, 'cancel'):      # a timer
                entity.cancel()
                self.destroy_timer(entity)
            elif hasattr(entity, 'publish'):
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self._entities = []
        if self._switch is not None:
            self._switch.destroy()
            self._switch = None
        self.config = self.loop = None
        self._pending = None

    @_transition
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self.lifecycle_state = UNCONFIGURED
        self._set_status(UNCONFIGURED)
        self.get_logger().info('cleaned up: unconfigured')
        return _SUCCESS

    @_transition
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        # Also the runner's path at Ctrl-C, SIGINT and SIGTERM (the context still up).
        braked = ''
        if self.lifecycle_state == 'active':
            sent = self.braking_commands = self._brake_to_rest('shutting down')
            braked = f': braked to rest in {sent} commands; no more commands'
        self._release()
        self.lifecycle_state = 'finalized'
        self._set_status('finalized')
        self.get_logger().info(f'shut down from {state.label}{braked}')
        return _SUCCESS

    @_transition
    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f'a transition from {state.label} raised: releasing all')
        self._release()
        self.lifecycle_state = UNCONFIGURED
        self._set_status(UNCONFIGURED)
        return _SUCCESS

    # -- input -------------------------------------------------------------------------------

    def _joint_state_subscription(self):
        if self._declared.extra_value('raw_joint_states'):
            self._joint_state_decoder = JointStateDecoder()
            return self.create_subscription(JointState, JOINT_STATES_TOPIC,
                                            self._on_joint_state_bytes,
                                            JOINT_STATE_SUBSCRIPTION_QOS, raw=True)
        return self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_joint_state,
                                        JOINT_STATE_SUBSCRIPTION_QOS)

    def _on_joint_state_bytes(self, data: bytes):
        if not self._streaming:
            return
        now_ns = self._now_ns()
        try:
            measured = self._joint_state_decoder.decode(data)
        except InvalidStateError as exc:
            # Not passed on: without a valid state the loop stops after state.timeout.
            self._refuse_joint_state(str(exc))
            return
        self._on_sample(measured, now_ns)

    def _on_joint_state(self, msg: JointState):
        if not self._streaming:
            return
        now_ns = self._now_ns()
        try:
            measured = joint_state_from_msg(msg)
        except InvalidStateError as exc:
            self._refuse_joint_state(str(exc))
            return
        self._on_sample(measured, now_ns)

    def _on_sample(self, measured, now_ns: int):
        """A converted joint state, arrived at ``now_ns``: its age judged, then a step or kept."""
        now = now_ns * 1e-9
        stale = self._stamp_age.check(measured.stamp, now)
        if stale is not None:
            if stale is CLOCK_NOT_STARTED:
                self.joint_states_before_clock += 1
                self._warn(f'joint state not used: {stale}', throttle=True)
                return
            self._refuse_joint_state(stale)
            return
        if self._scheduler.on_joint_state(now):
            self._measured = None
            self._step(measured, now, now_ns)   # one clock read per step
            return
        self._measured = measured          # for the next step

    def _refuse_joint_state(self, reason: str):
        self.joint_states_refused += 1
        self._last_refusal = f'joint state refused: {reason}'
        self._warn(self._last_refusal, throttle=True)

    def _on_timer(self):
        if not self._streaming:
            return
        now_ns = self._now_ns()
        now = now_ns * 1e-9
        if self._scheduler.on_timer(now):
            measured, self._measured = self._measured, None
            self._step(measured, now, now_ns)

    def _on_goal(self, msg: PoseStamped):
        if not self._streaming:
            self.goals_refused += 1
            self._warn(f'goal refused: the controller is {self.status}, not streaming')
            return
        try:
            # Frame, finiteness and reach are the loop's to judge (one data path with the
            # simulator and the replay); only what is no goal at all stops here.
            goal = pose_goal_from_msg(msg)
        except InvalidStateError as exc:
            self.goals_refused += 1
            self._warn(f'goal refused: {exc}')
            return
        self._goal = goal

    def _on_twist(self, msg: TwistStamped):
        if not self._streaming:
            self.twists_refused += 1
            self._warn(f'twist refused: the controller is {self.status}, not streaming',
                       throttle=True)
            return
        try:
            # Speeds and stamps are the loop's to judge; only what is no twist stops here.
            self._twist = twist_command_from_msg(msg, self.loop.base_frame,
                                                 self.loop.model.tool_frame)
        except CommandRefused as exc:
            self.twists_refused += 1
            self._warn(f'twist refused: {exc}', throttle=True)

    # -- the step ----------------------------------------------------------------------------

    def _step(self, measured, t: float, t_ns: Optional[int] = None):
        """One step at ``t`` (the node's clock, read once by the callback; ``t_ns`` in ns)."""
        if self._receiver.holding:
            return               # held: see _check_receiver
        start = time.perf_counter()
        cpu_start = time.thread_time()
        goal, self._goal = self._goal, None
        twist, self._twist = self._twist, None
        self._scheduler.stepped(t)
        try:
            taken = self.loop.goals_accepted
            if self._stream is not None:
                if t_ns is None:
                    t_ns = round(t * 1e9)
                planned = self._stream.step(self.loop, t, measured, goal,
                                            plan_time=(t_ns - self._origin_ns) * 1e-9,
                                            twist=twist)
                result = planned.result
                if result is None:        # ahead of its plan: no step, the inputs wait
                    self._goal = goal
                    self._twist = twist
                    return
                if planned.plan is not None:
                    self._command_pub.publish(self._trajectory.encode_plan(planned.plan,
                                                                           self._origin_ns))
            else:
                result = self.loop.step(t, measured, goal, twist)
            self._publish(result, goal, self.loop.goals_accepted != taken)
        except Exception:   # noqa: BLE001 (the 2 ms path must never raise)
            self._on_step_exception(t)
        finally:
            self.timing.record(start, time.perf_counter(), time.thread_time() - cpu_start)

    def _publish(self, result: StepResult, goal, accepted: bool = False):
        # The command every step; the rest only where it says something (no per-step
        # formatting or logging unless a warning is emitted).
        if result.command is not None and self._stream is None:
            self._command_pub.publish(self._command.fill(result.command))
        if result.lower is not None and self.timing.steps % self._bounds_every == 0:
            self._bounds_pub.publish(self._bounds.fill(result.lower, result.upper))
        if goal is not None:
            if accepted:
                self.goals_accepted += 1
            else:
                self.goals_refused += 1
        if result.warnings:
            for warning in result.warnings:
                # A goal's refusal once; a bad or stale state would warn every step.
                self._warn(warning, throttle=goal is None)
        if result.status != self.status:
            self._set_status(result.status)
        elif accepted:
            # A goal taken while tracking another: the status again, so that a goal sender
            # sees its goal accepted (a refused one leaves the status as it was).
            self._set_status(result.status, again=True)
        self.last_result = result

    def _set_status(self, status: str, again: bool = False):
        if again or status != self.status:
            self.status = status
            self._status_msg.data = status
            self._status_pub.publish(self._status_msg)
            text = f'status: {status}'
            if not self._throttled(text):   # a state that is bad every other step flaps
                self.get_logger().info(text)

    def _on_step_exception(self, t: float):
        # Brake from the commanded state within the acceleration limits (the loop's braking
        # step), or hold the last command where the loop cannot brake; never raise.
        self.step_exceptions += 1
        details = traceback.format_exc()
        self._last_exception = details.strip().splitlines()[-1]
        if self._stream is not None:
            # The trajectory controller plays the last plan on, whose end is the braking to
            # rest: publishing nothing is the braking (a new plan would need the failed step).
            if not self._throttled(f'step raised {self._last_exception}'):
                self.get_logger().error(
                    f'the step raised; the last plan brakes to rest:\n{details}')
            try:
                self._set_status(ERROR)
            except Exception:   # noqa: BLE001, S110 (nothing left to do in this step)
                pass
            return
        try:
            if not self._throttled(f'step raised {self._last_exception}'):
                self.get_logger().error(f'the step raised; braking instead:\n{details}')
            result = self.loop.brake(t, f'the step raised {self._last_exception}')
            if result.command is not None:
                self._command.fill(result.command)
                self.last_result = result
            if self._command.filled:
                self._command_pub.publish(self._command.msg)   # the braking step, or the last
            self._set_status(ERROR)
        except Exception:   # noqa: BLE001 (the braking step failed too: hold, stay up)
            self.step_exceptions += 1
            text = traceback.format_exc()
            if not self._throttled(f'braking raised {text.strip().splitlines()[-1]}'):
                self.get_logger().error(f'the braking step raised too:\n{text}')
            try:
                if self._command.filled:
                    self._command_pub.publish(self._command.msg)
            except Exception:   # noqa: BLE001, S110 (nothing left to do in this step)
                pass

    def _collect_garbage(self):
        gc.collect(1)

    def _warn(self, text: str, throttle: bool = False):
        self._last_warning = text
        if throttle and self._throttled(text):
            return
        self.get_logger().warning(text)

    def _throttled(self, text: str) -> bool:
        # One message of each kind (its text without the numbers) per WARN_PERIOD, on the
        # monotonic wall clock (logging is for people: it need not follow sim time).
        return not self._throttle.allow(text, time.monotonic())

    # -- diagnostics -------------------------------------------------------------------------

    def diagnostics_values(self) -> List[tuple]:
        """The key-values of the ``/diagnostics`` status (floats as ``repr`` text)."""
        result = self.last_result
        timing = self.timing.summary()
        values = [('method', self.loop.method),
                  ('method_parameters', repr(self.loop.method_params)),
                  ('status', self.status), ('lifecycle_state', self.lifecycle_state),
                  ('robot_description_source', self.description_source)]
        if result is not None:
            values += [('solve_time_us', result.solve_time_us),
                       ('step_time_us', result.step_time_us)]
            if result.lower is not None:
                values += [('lower', repr(result.lower.tolist())),
                           ('upper', repr(result.upper.tolist()))]
        values += [('deadline_misses', timing.deadline_misses)]
        values += [(f'timer_{key}' if key.startswith(('period', 'jitter')) else
                    f'callback_{key}' if key.startswith(('duration', 'cpu')) else key, value)
                   for key, value in timing.as_dict().items() if key != 'deadline_misses']
        values += [('command_interface', self.command_interface),
                   ('command_topic', self.command_topic),
                   ('command_subscribers', self.command_subscribers)]
        if self._stream is not None:
            values += [('latency_margin_ms', self._stream.margin * 1e3),
                       ('late_takeovers', self._stream.late_takeovers),
                       ('periods_late', self._stream.periods_late),
                       ('steps_ahead', self._stream.skipped),
                       ('plans_seen_late', self._stream.late_seen),
                       ('taken_over_from_played_plan', self._stream.diverged)]
        values += [('step_trigger', self.step_trigger),
                   ('watchdog_steps', self.watchdog_steps),
                   ('joint_states_deferred', self.joint_states_deferred),
                   ('step_exceptions', self.step_exceptions),
                   ('fallback', result.fallback if result is not None else ''),
                   ('fallback_count', self.loop.fallback_count),
                   ('states_refused', self.loop.states_refused),
                   ('late_steps', self.loop.late_steps)]
        if self._last_exception:
            values.append(('last_exception', self._last_exception))
        values += [('rate_hz', self.config.rate),
                   ('goals_accepted', self.goals_accepted),
                   ('goals_refused', self.goals_refused),
                   ('twists_accepted', self.loop.twists_accepted),
                   ('twists_refused', self.twists_refused
                    + self.loop.twists_refused),
                   ('joint_states_refused', self.joint_states_refused),
                   ('joint_states_before_clock', self.joint_states_before_clock),
                   ('resync_count', self.loop.resync_count),
                   ('goal_active', self.loop.goal_active),
                   ('goal_reached', self.loop.goal_reached)]
        if self._last_warning:
            values.append(('last_warning', self._last_warning))
        if self._last_refusal:
            values.append(('last_joint_state_refusal', self._last_refusal))
        return values

    @property
    def watchdog_steps(self) -> int:
        """Steps the watchdog ran (no joint state for 1.5 periods; :mod:`.step_scheduler`)."""
        return 0 if self._scheduler is None else self._scheduler.watchdog_steps

    @property
    def joint_states_deferred(self) -> int:
        """Joint states kept for the next step (too soon after the previous one)."""
        return 0 if self._scheduler is None else self._scheduler.deferred

    @property
    def receiver_missing(self) -> bool:
        """No subscriber on the command topic (or an arm that does not follow): held."""
        return self._receiver is not None and self._receiver.holding

    @property
    def not_following(self) -> bool:
        """The arm did not follow the commands: held until the next activation."""
        return self._receiver is not None and self._receiver.not_following

    def _check_receiver(self, now: float):
        """Commands that go nowhere are named (:mod:`~joint_limits_qp.supervision.receiver_watch`).

        The arm is held meanwhile (no step: nothing could move it, and a loop whose commands
        are not followed would re-synchronise to the measurement over and over); once a
        subscriber is there, the loop starts afresh from the measured state, as at activation.
        """
        self.command_subscribers = self._command_pub.get_subscription_count()
        if not self._streaming:
            return
        event = self._receiver.check(now, self.command_subscribers, self.loop.resync_count)
        if event == BACK:
            self.get_logger().info(
                f'{self.command_topic} has a subscriber again: starting from the measured state')
            self.loop = ControlLoop.from_config(self.config, model=self.config.model)
            self._receiver.restart(self.loop.resync_count)
            if self._stream is not None:
                self._stream.reset()
            self._set_status(WAITING)
        elif event is not None:         # MISSING or NOT_FOLLOWING: said once, held
            self._last_exception = self._receiver.reason
            self.get_logger().error(self._receiver.advice)
            self._set_status(ERROR)

    def _publish_diagnostics(self):
        if self.loop is None:
            return
        now = self._seconds()
        self._check_receiver(now)
        message = self.status
        level = diagnostic_level(self.status)
        if self.status == WAITING:
            message = f'waiting for {self.resolve_topic_name(JOINT_STATES_TOPIC)}'
        elif self.not_following:
            message = f'error: {self._last_exception}; holding'
        elif self.receiver_missing:
            message = f'error: {self._last_exception}: not running or not active; holding'
        elif self.status == ERROR and self._last_exception:
            message = f'error: the step raised {self._last_exception}; braking'
        data = diagnostics_to_dict(now, f'joint_limits_qp: {self.get_name()}', message,
                                   self.diagnostics_values(), level=level)
        self._diagnostics_pub.publish(diagnostics_msg(data))

    # -- parameters --------------------------------------------------------------------------

    def _prepare_parameters(self, parameters: List[RosParameter]) -> List[RosParameter]:
        # A set request's first stage (declarations skip it, so a parameter declared later by
        # rclpy itself is never refused): empty arrays typed, undeclared names noted.
        parameters = typed_empty_arrays(self, parameters)
        self._unknown_parameters = [p.name for p in parameters if not self.has_parameter(
            p.name) and not is_wall_key(p.name)]
        return parameters

    def _validate_parameters(self, parameters: List[RosParameter]) -> SetParametersResult:
        unknown, self._unknown_parameters = self._unknown_parameters, []
        if unknown:
            return SetParametersResult(
                successful=False, reason=f"unknown parameter {unknown[0]!r} (the controller's "
                'are those of its parameter file, and wall.NAME.* for walls)')
        if self.config is None:
            return SetParametersResult(successful=True)   # validated by configure
        try:
            # Only what changed, against the configured model: no URDF parse, no full rebuild.
            changes = wall_changes(self, parameters, self.config)
            self._pending = update_config(self.config, changes)
            if self._streaming:   # inactive, activate starts a fresh loop at the measurement
                check_walls_at_state(self.loop, self.config, self._pending)
        except JointLimitsQPError as exc:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: List[RosParameter]):
        if self.config is None:
            return
        config = self._pending or self.config
        self._pending = None
        changed = apply_to_loop(self.loop, self.config, config)
        if not changed:
            return
        self._stamp_age = StampAge(config.joint_state_timeout, self._stamp_tolerance)
        self.config = config
        self.get_logger().info(
            'parameters set: ' + ', '.join(f'{key}={config.parameters[key]!r}'
                                           for key in sorted(changed)))


def main(args=None):
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
