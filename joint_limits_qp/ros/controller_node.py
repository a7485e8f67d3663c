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

"""The ``controller`` node: :class:`~joint_limits_qp.control_loop.ControlLoop` at ``rate`` Hz.

``ros2 run joint_limits_qp controller --ros-args --params-file config/ur5e.yaml``

Each step hands the newest ``/joint_states`` (or none) and the newest accepted goal to
:meth:`ControlLoop.step`, with the time on the node's clock (the clock of the joint states'
stamps), and publishes what it returns:
the position command on ``/forward_position_controller/commands`` (six values in the order of
``joint_names``, the driver's), the active acceleration bounds on ``~/bounds``, the status on
``~/status`` when it changes. Everything the arm does is decided by the loop: it sends nothing
before a complete, finite joint state, then holds; it brakes within the acceleration limits and
holds when the joint states are incomplete, non-finite or older than ``state.timeout``, and
resumes on fresh data; it refuses non-finite goals and goals in another frame. This node adds
the refusal of goals out of reach (:class:`~joint_limits_qp.ros.reach.ReachCheck`).

When a step runs (``step_trigger``):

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

A step never raises: an exception from the loop (or from publishing) is caught, the loop's
braking step (:meth:`ControlLoop.brake`, within the acceleration limits) is published instead (or
the last command again where the loop has none), the status becomes ``error`` and the traceback
is logged (once per second at most).

Topics (remappable): subscribes ``/joint_states`` (sensor_msgs/JointState, best effort: matches
joint_state_broadcaster) and ``~/goal_pose`` (geometry_msgs/PoseStamped); publishes
``/forward_position_controller/commands`` (std_msgs/Float64MultiArray, reliable), ``~/bounds``
(std_msgs/Float64MultiArray, 6 lower then 6 upper, rad/s^2), ``~/status`` (std_msgs/String,
latched) and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, ``diagnostics_rate`` Hz: method,
bounds, solve and step times, deadline misses, the measured step period and jitter, watchdog
steps, exceptions and braking fallbacks). ``bounds_rate`` (Hz, default ``rate``) thins
``~/bounds`` out.

Parameters: those of ``config/ur5e.yaml``'s ``controller`` section (see
:mod:`joint_limits_qp.ros.parameters`). ``method``, the methods' parameters, the gains, the
regularisation, the trajectory speeds, the tolerances and the state thresholds can be changed
at run time (``ros2 param set /controller method viability``): the new values are validated by
building the configuration with the core (a refusal carries its message as the reason), and
take effect at the next step; the commanded state carries over, so the command does not jump.
"""

import gc
import math
import re
import sys
import time
import traceback
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from .conversions import (
    bounds_msg,
    BOUNDS_QOS,
    BOUNDS_TOPIC,
    COMMAND_QOS,
    COMMAND_TOPIC,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    GOAL_QOS,
    GOAL_TOPIC,
    JOINT_STATE_SUBSCRIPTION_QOS,
    JOINT_STATES_TOPIC,
    msg_from_dict,
    STATUS_QOS,
    STATUS_TOPIC,
)
from .parameters import (
    controller_config,
    controller_defaults,
    CONTROLLER_RANGES,
    CONTROLLER_READ_ONLY,
    DeclaredParameters,
)
from .reach import ReachCheck
from .runner import run_node
from .timing import TimingStats
from ..config import CONTROLLER_PARAMETERS, ControllerConfig, Parameter
from ..control_loop import ControlLoop, ERROR, HOLDING, REACHED, StepResult, TRACKING, WAITING
from ..errors import ConfigError, InvalidStateError, JointLimitsQPError
from ..limits import METHODS
from ..messages import diagnostics_to_dict, joint_state_from_msg, pose_goal_from_msg

#: The node's own parameters (not in the parameter file, which the simulator reads too).
NODE_PARAMETERS = {
    'diagnostics_rate': Parameter('double', 10.0, '/diagnostics messages per second'),
    'step_trigger': Parameter(
        'string', 'joint_state',
        'when a step runs: joint_state (on each /joint_states message, the default; a timer at '
        'rate steps only when none came for 1.5 periods) or timer (a timer at rate)'),
    'bounds_rate': Parameter(
        'double', 0.0, '~/bounds messages per second (0: every step)'),
    'min_step_interval': Parameter(
        'double', 0.5, 'step_trigger joint_state: a joint state this many periods or less '
        'after the previous step does not step (kept for the next step; 0: every state steps)'),
    'gc_rate': Parameter(
        'double', 0.0, 'run the garbage collector (young generations) this often, Hz, with '
        'its automatic collections off, so none lands inside a step (0: automatic)'),
    'timing_window': Parameter(
        'integer', 5000, 'steps kept for the timing percentiles in /diagnostics'),
}

#: The values of ``step_trigger``.
STEP_TRIGGERS = ('joint_state', 'timer')

#: Periods without a joint-state-triggered step before the watchdog steps.
WATCHDOG_PERIODS = 1.5

#: ``DiagnosticStatus.level`` per loop status (as the simulator records it).
_LEVELS = {HOLDING: 0, TRACKING: 0, REACHED: 0, ERROR: 2}

#: Parameter groups and the loop setter that applies them.
_METHOD_KEYS = frozenset(['method'] + [key for key in CONTROLLER_PARAMETERS
                                       if key.split('.')[0] in METHODS])

#: Seconds between repeated warnings of the same kind (a stale state warns every step).
WARN_PERIOD = 1.0
_NUMBERS = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|nan|inf')


class ControllerNode(Node):
    """The controller (see the module).

    Args:
        node_name: the node's name (``controller``; the parameter file's section).
        **kwargs: passed to ``rclpy.node.Node`` (``context``, ``cli_args``,
            ``parameter_overrides``, ...).

    Raises:
        ConfigError: an invalid parameter value (named).
    """

    def __init__(self, node_name: str = 'controller', **kwargs):
        super().__init__(node_name, **kwargs)
        self._declared = DeclaredParameters(
            self, CONTROLLER_PARAMETERS, controller_defaults(), CONTROLLER_READ_ONLY,
            CONTROLLER_RANGES, extra=NODE_PARAMETERS, extra_read_only=NODE_PARAMETERS)
        self.config: ControllerConfig = controller_config(self._declared.values())
        diagnostics_rate = float(self._declared.extra_value('diagnostics_rate'))
        if not diagnostics_rate > 0.0:
            raise ConfigError(f'diagnostics_rate must be > 0, got {diagnostics_rate!r}')
        self.step_trigger = str(self._declared.extra_value('step_trigger'))
        if self.step_trigger not in STEP_TRIGGERS:
            raise ConfigError(f'step_trigger must be one of {", ".join(STEP_TRIGGERS)}, got '
                              f'{self.step_trigger!r}')
        bounds_rate = float(self._declared.extra_value('bounds_rate'))
        if not (bounds_rate >= 0.0 and math.isfinite(bounds_rate)):
            raise ConfigError(f'bounds_rate must be >= 0, got {bounds_rate!r}')
        self.loop = ControlLoop.from_config(self.config)
        self._reach = ReachCheck(self.loop.model)
        self.period = self.config.dt
        self.timing = TimingStats(self.period,
                                  int(self._declared.extra_value('timing_window')))
        self._bounds_every = (1 if bounds_rate == 0.0 else
                              max(1, round(self.config.rate / bounds_rate)))
        self._watchdog_after = WATCHDOG_PERIODS * self.period
        self._min_interval = (float(self._declared.extra_value('min_step_interval'))
                              * self.period)
        self._last_triggered = -math.inf   # perf_counter of the last valid joint state
        self._last_step = -math.inf        # perf_counter of the last step
        self.watchdog_steps = 0
        self.joint_states_deferred = 0
        self.step_exceptions = 0
        self._last_exception = ''

        self._measured = None
        self._goal = None
        self._pending: Optional[ControllerConfig] = None
        self.status = WAITING
        self.last_result: Optional[StepResult] = None
        self.goals_accepted = 0
        self.goals_refused = 0
        self.joint_states_refused = 0
        self._last_warning = ''
        self._warned = {}

        self._command = Float64MultiArray()
        self._bounds = bounds_msg(self.loop.n)
        self._command_pub = self.create_publisher(Float64MultiArray, COMMAND_TOPIC, COMMAND_QOS)
        self._bounds_pub = self.create_publisher(Float64MultiArray, BOUNDS_TOPIC, BOUNDS_QOS)
        self._status_pub = self.create_publisher(String, STATUS_TOPIC, STATUS_QOS)
        self._diagnostics_pub = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_joint_state,
                                 JOINT_STATE_SUBSCRIPTION_QOS)
        self.create_subscription(PoseStamped, GOAL_TOPIC, self._on_goal, GOAL_QOS)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._status_pub.publish(String(data=self.status))
        self._status_msg = String()
        self._timer = self.create_timer(self.period, self._on_timer)
        self._diagnostics_timer = self.create_timer(1.0 / diagnostics_rate,
                                                    self._publish_diagnostics)
        gc_rate = float(self._declared.extra_value('gc_rate'))
        if gc_rate > 0.0:
            gc.disable()   # the process's collector: the node runs in a process of its own
            self._gc_timer = self.create_timer(1.0 / gc_rate, self._collect_garbage)
        self.get_logger().info(
            f'{self.config.rate:g} Hz, step on {self.step_trigger}, method {self.loop.method} '
            f'{self.loop.method_params}, '
            f'joints {list(self.loop.joint_names)}, goals in {self.loop.base_frame!r} on '
            f'{self.resolve_topic_name(GOAL_TOPIC)}; waiting for '
            f'{self.resolve_topic_name(JOINT_STATES_TOPIC)}')

    # -- input -------------------------------------------------------------------------------

    def _on_joint_state(self, msg: JointState):
        try:
            measured = joint_state_from_msg(msg)
        except InvalidStateError as exc:
            # Not passed on: without a valid state the loop stops after state.timeout.
            self.joint_states_refused += 1
            self._warn(f'joint state refused: {exc}', throttle=True)
            return
        if self.step_trigger == 'joint_state':
            now = time.perf_counter()
            self._last_triggered = now
            if now - self._last_step >= self._min_interval:
                self._measured = None
                self._step(measured)
                return
            self.joint_states_deferred += 1
        self._measured = measured

    def _on_timer(self):
        if (self.step_trigger == 'timer'
                or time.perf_counter() - self._last_triggered > self._watchdog_after):
            if self.step_trigger != 'timer':
                self.watchdog_steps += 1
            measured, self._measured = self._measured, None
            self._step(measured)

    def _on_goal(self, msg: PoseStamped):
        try:
            goal = pose_goal_from_msg(msg)
            if goal.frame_id == self.loop.base_frame:   # other frames: the loop refuses them
                self._reach.check(goal.position)
        except InvalidStateError as exc:
            self.goals_refused += 1
            self._warn(f'goal refused: {exc}')
            return
        self._goal = goal

    # -- the step ----------------------------------------------------------------------------

    def _step(self, measured):
        start = self._last_step = time.perf_counter()
        cpu_start = time.thread_time()
        goal, self._goal = self._goal, None
        t = self.get_clock().now().nanoseconds * 1e-9
        try:
            self._publish(self.loop.step(t, measured, goal), goal)
        except Exception:   # noqa: BLE001 (the 2 ms path must never raise)
            self._on_step_exception(t)
        self.timing.record(start, time.perf_counter(), time.thread_time() - cpu_start)

    def _publish(self, result: StepResult, goal):
        if result.command is not None:
            command = self._command
            command.data = result.command.tolist()
            self._command_pub.publish(command)
        if result.lower is not None and self.timing.steps % self._bounds_every == 0:
            bounds = self._bounds
            bounds.data = result.lower.tolist() + result.upper.tolist()
            self._bounds_pub.publish(bounds)
        if goal is not None:
            if result.goal_active:
                self.goals_accepted += 1
            else:
                self.goals_refused += 1
        if result.warnings:
            for warning in result.warnings:
                # A goal's refusal once; a bad or stale state would warn every step.
                self._warn(warning, throttle=goal is None)
        self._set_status(result.status)
        self.last_result = result

    def _set_status(self, status: str):
        if status != self.status:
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
        try:
            if not self._throttled(f'step raised {self._last_exception}'):
                self.get_logger().error(f'the step raised; braking instead:\n{details}')
            result = self.loop.brake(t, f'the step raised {self._last_exception}')
            if result.command is not None:
                self._command.data = result.command.tolist()
                self.last_result = result
            if self._command.data is not None and len(self._command.data):
                self._command_pub.publish(self._command)   # the braking step, or the last one
            self._set_status(ERROR)
        except Exception:   # noqa: BLE001 (the braking step failed too: hold, stay up)
            self.step_exceptions += 1
            text = traceback.format_exc()
            if not self._throttled(f'braking raised {text.strip().splitlines()[-1]}'):
                self.get_logger().error(f'the braking step raised too:\n{text}')
            try:
                if len(self._command.data):
                    self._command_pub.publish(self._command)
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
        # One message of each kind (its text without the numbers) per WARN_PERIOD.
        kind = _NUMBERS.sub('#', text)
        now = time.monotonic()
        if now - self._warned.get(kind, -math.inf) < WARN_PERIOD:
            return True
        if len(self._warned) > 64:
            self._warned.clear()
        self._warned[kind] = now
        return False

    # -- diagnostics -------------------------------------------------------------------------

    def diagnostics_values(self) -> List[tuple]:
        """The key-values of the ``/diagnostics`` status (floats as ``repr`` text)."""
        result = self.last_result
        timing = self.timing.summary()
        values = [('method', self.loop.method),
                  ('method_parameters', repr(self.loop.method_params)),
                  ('status', self.status)]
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
                   ('joint_states_refused', self.joint_states_refused),
                   ('resync_count', self.loop.resync_count),
                   ('goal_active', self.loop.goal_active),
                   ('goal_reached', self.loop.goal_reached)]
        if self._last_warning:
            values.append(('last_warning', self._last_warning))
        return values

    def _publish_diagnostics(self):
        now = self.get_clock().now().nanoseconds * 1e-9
        message = self.status
        level = _LEVELS.get(self.status, 1)
        if self.status == WAITING:
            message = f'waiting for {self.resolve_topic_name(JOINT_STATES_TOPIC)}'
        elif self.status == ERROR and self._last_exception:
            message = f'error: the step raised {self._last_exception}; braking'
        data = diagnostics_to_dict(now, f'joint_limits_qp: {self.get_name()}', message,
                                   self.diagnostics_values(), level=level)
        self._diagnostics_pub.publish(msg_from_dict(DiagnosticArray, data))

    # -- parameters --------------------------------------------------------------------------

    def _validate_parameters(self, parameters: List[RosParameter]) -> SetParametersResult:
        try:
            self._pending = controller_config(self._declared.values(parameters))
        except JointLimitsQPError as exc:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: List[RosParameter]):
        config = self._pending or controller_config(self._declared.values())
        self._pending = None
        old = self.config.parameters
        changed = {key for key, value in config.parameters.items() if old.get(key) != value}
        if not changed:
            return
        loop = self.loop
        if changed & _METHOD_KEYS:
            loop.set_method(config.method, **config.params_for())
        if any(key.startswith('gains.') for key in changed):
            loop.set_gains(config.gains.stiffness, config.gains.damping)
        if any(key.startswith('regularisation.') for key in changed):
            loop.set_regularisation(config.regularisation)
        if any(key.startswith('trajectory.') for key in changed):
            loop.set_spline_parameters(config.spline)
        loop.position_tolerance = config.position_tolerance
        loop.orientation_tolerance = config.orientation_tolerance
        loop.resync_threshold = config.resync_threshold
        loop.joint_state_timeout = config.joint_state_timeout
        self.config = config
        self.get_logger().info(
            'parameters set: ' + ', '.join(f'{key}={config.parameters[key]!r}'
                                           for key in sorted(changed)))


def main(args=None):
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
