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

r"""The control loop: the one ROS-free class that the simulator, the replay and the ROS node call.

Each :meth:`ControlLoop.step` takes the time, the latest measured joint state (any joint order,
or ``None`` when none arrived) and optionally a new goal, and returns a :class:`StepResult`
with the position command in the controller's joint order (the UR driver's), the commanded
velocity and acceleration, the active acceleration bounds and diagnostics:

1. the measurement is put into the controller's joint order by name (extra joints ignored);
2. a new goal (a pose of ``tool0`` in the base frame) starts a spline from the current
   reference (:mod:`joint_limits_qp.motion.trajectory`); a goal in another frame, or non-finite, is
   refused with a warning in the result and not used;
3. the bounds of the selected method are computed at the *commanded* state;
4. the Cartesian QP (31)-(32) (:mod:`joint_limits_qp.motion.cartesian`) gives ``ddq`` within them;
5. eqs. (1)-(2) integrate it into the next commanded velocity and position, the command.

Which state the bounds use. As in the paper's experiment, the QP's accelerations are
"integrated twice to compute joint velocities and positions", and the bounds and the Jacobian
are evaluated at that integrated command ``(q_cmd, dq_cmd)``, not at the measurement: the
measured positions of a position-controlled arm lag the command and carry noise, and bounds at
a noisy state would chatter; the command is what the limits must hold for, since the robot
follows it. The integrated command starts from the first valid measurement (with its velocity
clipped into the velocity limits, or at rest when none is measured).

Lag is not drift. A measurement is compared with the commands *at its stamp* (the commands of
``[stamp - resync_lag, stamp]``, :mod:`joint_limits_qp.checks.command_history`), not with the
newest command: a moving arm's joint state is behind the newest command by its speed times the
latency, which used to be taken for a disagreement. A real disagreement - more than
``resync_threshold`` (rad) in any joint, in ``resync_samples`` consecutive joint states (the
robot did not follow: a protective stop, a controller switch, a push) - makes the command
*converge* to the measurement (status ``resynchronising``): a braking curve per joint within the
method's bounds, so the command stays continuous and inside the limits all along (it used to
jump to the measurement and reset the velocity, a step of up to 8x ``dq_max dt``). Converged,
the reference restarts from the commanded pose: the active goal gets a new spline from there,
or the pose is held. A single joint state beyond the threshold is ignored with a warning.

Safety. Every input is judged before it is used, and every command before it leaves:

- joint states: a joint missing, a non-finite value, or arrays of another length than the names
  are errors (status ``error``: the goal is dropped and the arm brakes); a state outside the
  robot's URDF limits by more than a margin, or implying a velocity no joint can reach
  (:mod:`joint_limits_qp.checks.plausibility`), is refused, counted
  (:attr:`ControlLoop.states_refused`) and not used; no valid joint state for
  ``joint_state_timeout`` s stops the arm (``stopping``);
- goals: in another frame, non-finite, out of reach (:mod:`joint_limits_qp.checks.reach`) or with a
  spline that cannot be timed are refused with a warning;
- the step is bounded: the QP's iterations are capped (:class:`~joint_limits_qp.motion.qp.BoxQP`),
  and a QP that fails, is capped or returns a non-finite value, bounds that fail, or any exception,
  give the braking command (each joint decelerates within the bounds, ``ddq = clip(-dq/dt, b_l,
  b_u)``: the stop the bounds plan for), counted (:attr:`ControlLoop.fallback_count`) and
  reported in :attr:`StepResult.fallback`;
- every command passes :class:`~joint_limits_qp.checks.command_gate.CommandGate` (finite, within
  the acceleration and velocity limits, inside the robot's position limits); one that does not is
  replaced by braking within the acceleration limits.

Until the first goal the loop holds the pose it started at; after an error it holds where the arm
came to rest. :meth:`ControlLoop.brake` is the braking step for a caller whose step raised.

Switching. :meth:`ControlLoop.set_method`, :meth:`ControlLoop.set_gains` and the other setters
take effect at the next step; the commanded state carries over, so the command continues
smoothly: its second difference stays within ``dt^2 ddq_max`` (tested), whatever is switched.

Late ticks. Integration uses the nominal ``dt = 1 / rate`` of the bounds, whatever the spacing
of the ``t`` passed in: the bounds are derived for that ``dt``, and a late step never catches up
by more than one nominal step, so consecutive commands never differ by more than ``dq_max dt``
whatever the timing. A step more than 1.5 periods after the previous one is counted
(:attr:`ControlLoop.late_steps`, :attr:`StepResult.late`). ``t`` times the splines and the
timeout; it must be on the clock of the joint states' stamps.
"""

import math
import time
from typing import Iterator, NamedTuple, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from .checks.command_gate import CommandGate
from .checks.command_history import CommandHistory
from .checks.plausibility import StatePlausibility
from .checks.reach import ReachCheck
from .checks.validation import positive_number
from .constraints import TorqueLimits
from .errors import InvalidParameterError, InvalidStateError
from .interfaces.state import goal_values, JointOrder, JointStateSample, PoseGoal
from .limits import JointLimits, make
from .motion.cartesian import CartesianController, CartesianGains, Regularisation
from .motion.integration import integrate
from .motion.model import RobotModel
from .motion.qp import QPSolution
from .motion.trajectory import SplineParameters
from .teleop.commands import CommandRefused
from .teleop.selector import ReferenceSelector, TWIST
from .teleop.twist import TwistCommand, TwistParameters

#: Status values of :class:`StepResult`.
WAITING = 'waiting'      # no valid joint state yet: no command
HOLDING = 'holding'      # no goal yet (or dropped): holding the pose
TRACKING = 'tracking'    # following a goal's spline
REACHED = 'reached'      # the latest goal was reached; holding it
STOPPING = 'stopping'    # joint states timed out: coming to rest
ERROR = 'error'          # the joint state this step was unusable: coming to rest
RESYNCHRONISING = 'resynchronising'  # the command converges to a disagreeing measurement
TELEOP_TWIST = 'teleop_twist'  # following a twist stream (until it is at rest)


def diagnostic_level(status: str) -> int:
    """The ``diagnostic_msgs/DiagnosticStatus`` level of a status.

    OK (0) while holding, tracking, reached or teleoperated (``teleop_twist``), ERROR (2) for
    ``error``, WARN (1) otherwise
    (waiting, stopping, re-synchronising, and the node's own states).
    """
    return _LEVELS.get(status, 1)


_LEVELS = {HOLDING: 0, TRACKING: 0, REACHED: 0, TELEOP_TWIST: 0, ERROR: 2}

#: Gain (1/s) of the convergence to the measurement after a real disagreement, near it.
CONVERGENCE_GAIN = 10.0
#: Share of the acceleration limit that convergence plans its braking with.
CONVERGENCE_ACCELERATION = 0.5


class StepResult(NamedTuple):
    r"""What one step produced. Arrays are in the controller's joint order.

    A named tuple, immutable: built every 2 ms, it costs ~0.8 us where a frozen dataclass of
    these twenty fields costs ~3.3 us.

    Attributes:
        t: the step's time, s.
        status: one of ``waiting``, ``holding``, ``tracking``, ``reached``,
            ``teleop_twist``, ``stopping``, ``resynchronising``, ``error``.
        command: position command ``q_cmd`` (rad), ``None`` while ``waiting``.
        velocity: commanded velocity ``dq_cmd`` after the step.
        acceleration: the step's acceleration ``ddq``.
        lower: the active lower acceleration bounds.
        upper: the active upper acceleration bounds.
        solution: the QP's result (``None`` when the QP was not solved: waiting or stopping).
        solve_time_us: the QP's solve time, microseconds (0 without a QP).
        step_time_us: the whole step's wall time, microseconds.
        method: the bound method's name.
        warnings: messages about refused input, re-synchronisation, solver trouble.
        goal_active: a goal is being tracked and not yet reached.
        goal_reached: the latest goal was reached (until a new goal is accepted).
        tracking_error: ``x_ref \ominus x`` (6) of the reference and the commanded pose.
        resynchronised: the command finished converging to the measurement this step.
        fallback: ``''``, or why this step's command is the braking command instead of the
            QP's (the QP failed or was capped, a non-finite value, a command the gate refused,
            an exception).
        late: the step came more than 1.5 periods after the previous one.
        rows: the constraints' rows of this step's QP (:class:`~.constraints.ConstraintRows`,
            at the commanded state the step started from); empty without constraints or
            without a QP.
        slack_used: the rows whose slack the QP used (not met as written: the joint bounds
            won); each is named in ``warnings``.
    """

    t: float
    status: str
    command: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    acceleration: Optional[np.ndarray] = None
    lower: Optional[np.ndarray] = None
    upper: Optional[np.ndarray] = None
    solution: Optional[QPSolution] = None
    solve_time_us: float = 0.0
    step_time_us: float = 0.0
    method: str = ''
    warnings: Tuple[str, ...] = ()
    goal_active: bool = False
    goal_reached: bool = False
    tracking_error: Optional[np.ndarray] = None
    resynchronised: bool = False
    fallback: str = ''
    late: bool = False
    rows: Tuple = ()
    slack_used: int = 0


def goal_pose(goal: PoseGoal) -> pin.SE3:
    """The ``pin.SE3`` of a goal, its quaternion normalised.

    Raises:
        InvalidStateError: as :func:`~joint_limits_qp.interfaces.state.goal_values`.
    """
    position, quaternion = goal_values(goal.position, goal.quaternion_xyzw)
    return pin.SE3(pin.Quaternion(quaternion).toRotationMatrix(), position)


class ControlLoop:
    """The Cartesian controller of Section 4 around the bound methods, one step at a time.

    Args:
        model: the robot (joints in the command order, base and tool frames).
        limits: the enforced joint limits, in the model's joint order.
        dt: control period, s (``1 / rate``).
        method: bound method name (see :data:`joint_limits_qp.limits.METHODS`).
        method_params: its parameters (e.g. ``{'p': 2.0}``).
        gains: ``K``, ``D`` of eq. (32).
        regularisation: the QP's regularisation.
        spline: the goal splines' speed parameters.
        position_tolerance: a goal is reached within this distance (m) once its spline ended.
        orientation_tolerance: ... and this angle (rad).
        resync_threshold: drift (rad) between measurement and command that re-synchronises.
        resync_samples: ... when it is seen in this many consecutive valid joint states.
        joint_state_timeout: s without a valid joint state before the arm is stopped.
        resync_lag: s of commands before a joint state's stamp that it may lag (see
            :mod:`joint_limits_qp.checks.command_history`).
        plausibility: the physics checks of joint states (default: the model's URDF limits,
            see :mod:`joint_limits_qp.checks.plausibility`).
        constraints: constraints whose rows join the Cartesian QP
            (:mod:`joint_limits_qp.constraints`, e.g. virtual walls), built for this ``model``
            and ``dt``.
        twist: the limits of twist streams
            (:class:`~joint_limits_qp.teleop.twist.TwistParameters`: speeds, the reference's
            accelerations, the command timeout).

    Raises:
        InvalidParameterError, InvalidLimitsError: an invalid argument (named).
    """

    def __init__(self, model: RobotModel, limits: JointLimits, dt: float,
                 method: str = 'invariance', method_params: Optional[dict] = None,
                 gains: Optional[CartesianGains] = None,
                 regularisation: Optional[Regularisation] = None,
                 spline: Optional[SplineParameters] = None, position_tolerance: float = 1e-3,
                 orientation_tolerance: float = 1e-2, resync_threshold: float = 0.05,
                 joint_state_timeout: float = 0.1, resync_samples: int = 3,
                 resync_lag: float = 0.05, plausibility: Optional[StatePlausibility] = None,
                 constraints: Sequence = (), twist: Optional[TwistParameters] = None):
        if limits.n != model.n:
            raise InvalidParameterError(f'{limits.n} joint limits for a {model.n}-joint model')
        if limits.names is not None and tuple(limits.names) != model.joint_names:
            raise InvalidParameterError(
                f'limits are for joints {list(limits.names)}, the model has '
                f'{list(model.joint_names)}')
        self.model = model
        self.limits = limits
        self.dt = positive_number('dt', dt)
        self.n = model.n
        self.joint_names = model.joint_names
        self.base_frame = model.base_frame
        self._order = JointOrder(model.joint_names)
        self._controller = CartesianController(model, gains, regularisation, constraints)
        self._bounds = make(method, limits, self.dt, **(method_params or {}))
        self.spline = spline if spline is not None else SplineParameters()
        if twist is not None and not isinstance(twist, TwistParameters):
            raise InvalidParameterError(f'twist must be TwistParameters, got {twist!r}')
        self.twist = twist if twist is not None else TwistParameters()
        self.position_tolerance = positive_number('position_tolerance', position_tolerance)
        self.orientation_tolerance = positive_number('orientation_tolerance',
                                                     orientation_tolerance)
        self.resync_threshold = positive_number('resync_threshold', resync_threshold)
        self.joint_state_timeout = positive_number('joint_state_timeout', joint_state_timeout)
        if isinstance(resync_samples, bool) or not isinstance(resync_samples, int) or (
                resync_samples < 1):
            raise InvalidParameterError(
                f'resync_samples must be an integer >= 1, got {resync_samples!r}')
        self.resync_samples = resync_samples
        self.resync_lag = positive_number('resync_lag', resync_lag)
        self._drift_count = 0
        self._dq_limits = (limits.dq_min, limits.dq_max)
        self._acc_limits = (limits.ddq_min, limits.ddq_max)
        self._plausibility = (plausibility if plausibility is not None
                              else StatePlausibility.for_model(model))
        self._gate = CommandGate.for_loop(model, limits)
        self._reach = ReachCheck(model)
        # Longer than the lag allowed and than the joint-state timeout (a late state is
        # compared with the commands of its own time), at most 2 s (a state that late says
        # nothing of now), and at least a few periods.
        self._history = CommandHistory(self.n, self.dt, max(
            min(max(0.5, 2.0 * self.resync_lag, 2.0 * self.joint_state_timeout), 2.0),
            4.0 * self.dt))
        self._q = None            # commanded state (q_cmd, dq_cmd) and the last acceleration
        self._dq = None
        self._ddq = None
        self._converging: Optional[np.ndarray] = None   # the measurement being converged to
        self._goal_values = None   # (position, quaternion) of the goal last accepted
        self._reference: Optional[ReferenceSelector] = None
        self._last_valid = -math.inf
        self._t_last = -math.inf
        self.goal_active = False
        self.goal_reached = False
        #: Real disagreements with the measurement (each followed by a convergence).
        self.resync_count = 0
        #: Steps whose command is the braking fallback (QP failure, gate, exception).
        self.fallback_count = 0
        #: Goals taken since start-up (a re-sent goal it already tracks counts): a caller sees
        #: from it whether the goal it handed to a step was accepted or refused.
        self.goals_accepted = 0
        #: Joint states refused as implausible (outside the robot's limits, too fast).
        self.states_refused = 0
        #: Steps that came more than 1.5 periods after the previous one.
        self.late_steps = 0
        #: Steps whose QP used the slack of a constraint row (the joint bounds won).
        self.slack_steps = 0
        #: Twist commands taken and refused (too fast, stamps, no valid joint state).
        self.twists_accepted = 0
        self.twists_refused = 0
        #: Rows whose slack was used, summed over the steps.
        self.slack_rows = 0

    @classmethod
    def from_config(cls, config, model: Optional[RobotModel] = None) -> 'ControlLoop':
        """A loop from a :class:`~joint_limits_qp.config.ControllerConfig`.

        Args:
            config: the validated configuration.
            model: the robot; by default loaded from ``config.urdf`` (or the package's UR5e).
        """
        if model is None:
            model = RobotModel.from_urdf(config.urdf or None, joint_names=config.joint_names,
                                         base_frame=config.base_frame,
                                         tool_frame=config.tool_frame,
                                         payload=getattr(config, 'payload', None))
        payload = getattr(config, 'payload', None)
        if payload is not None and model.payload != payload:
            if model.payload is not None:
                raise InvalidParameterError(
                    f'the model carries the payload {model.payload}, the configuration '
                    f'{payload}')
            model = RobotModel(model.model, model.joint_names, model.base_frame,
                               model.tool_frame, payload)
        constraints = [wall.build(model, config.dt) for wall in getattr(config, 'walls', ())]
        if getattr(config, 'torque_limits', None) is not None:
            constraints.append(TorqueLimits(model, config.torque_limits))
        if getattr(config, 'collision', None) is not None:
            constraints.append(config.collision.build(model, config.dt))
        return cls(model, config.limits, config.dt, method=config.method,
                   method_params=config.params_for(), gains=config.gains,
                   regularisation=config.regularisation, spline=config.spline,
                   twist=getattr(config, 'twist', None),
                   position_tolerance=config.position_tolerance,
                   orientation_tolerance=config.orientation_tolerance,
                   resync_threshold=config.resync_threshold,
                   joint_state_timeout=config.joint_state_timeout, constraints=constraints)

    # -- run-time changes -------------------------------------------------------------------

    @property
    def method(self) -> str:
        return self._bounds.name

    @property
    def method_params(self) -> dict:
        return self._bounds.params

    @property
    def jerk_limited(self) -> bool:
        """Whether the bound method limits the jerk (its braking ramps the acceleration)."""
        return bool(self._bounds.uses_previous_acceleration)

    @property
    def gains(self) -> CartesianGains:
        return self._controller.gains

    @property
    def initialised(self) -> bool:
        """Whether the commanded state exists (a valid joint state has been received)."""
        return self._q is not None

    @property
    def commanded_state(self):
        """``(q_cmd, dq_cmd)`` copies, or ``None`` before the first valid joint state."""
        return None if self._q is None else (self._q.copy(), self._dq.copy())

    def measured_positions(self, measured) -> Optional[np.ndarray]:
        """The positions of a joint state in the loop's joint order, or ``None`` (never raises)."""
        try:
            return self._order.order(measured)[0]
        except Exception:   # noqa: B902 - any malformed sample is the step's to judge
            return None

    def continue_from(self, t: float, q, dq, ddq) -> bool:
        """Take ``(q, dq, ddq)`` as the commanded state: where the arm is on the braking plan.

        For the trajectory interface (:mod:`joint_limits_qp.streaming`): after a late step the
        arm has followed the last plan's braking continuation, and the next command must start
        from there, not from where the loop stopped. The state is the loop's own braking, so it
        is inside the limits; a state that is not finite, or outside the velocity or
        acceleration limits (rounding aside), is refused and the loop keeps its own.

        Returns:
            Whether the state was taken (``False`` also before the first joint state).
        """
        if self._q is None:
            return False
        q = np.array(q, dtype=float)
        dq = np.array(dq, dtype=float)
        ddq = np.array(ddq, dtype=float)
        if q.shape != (self.n,) or dq.shape != (self.n,) or ddq.shape != (self.n,):
            return False
        if self._gate.check(self._q, q, dq, np.zeros(self.n)) is not None:
            return False
        ddq = np.minimum(np.maximum(ddq, self._acc_limits[0]), self._acc_limits[1])
        self._q, self._dq, self._ddq = q, dq, ddq
        self._history.append(t, q)
        return True

    def set_method(self, name: str, **params):
        """Switch the bound method from the next step on; the commanded state carries over.

        Raises:
            InvalidParameterError: unknown method or parameter (the old method stays).
        """
        self._bounds = make(name, self.limits, self.dt, **params)

    def set_gains(self, stiffness=None, damping=None):
        """New ``K`` and/or ``D`` of eq. (32). A new ``K`` alone gets ``D = 2 sqrt(K)``.

        Raises:
            InvalidParameterError: a negative or non-finite gain (the old gains stay).
        """
        old = self._controller.gains
        if stiffness is None:
            stiffness = old.stiffness
            damping = old.damping if damping is None else damping
        self._controller.set_gains(CartesianGains(stiffness, damping))

    def set_regularisation(self, regularisation: Regularisation):
        self._controller.set_regularisation(regularisation)

    @property
    def constraints(self) -> tuple:
        """The constraints whose rows are in the Cartesian QP."""
        return self._controller.constraints

    def set_constraints(self, constraints: Sequence):
        """New constraints (e.g. walls) from the next step on; the commanded state carries over.

        A constraint the current state already violates, or cannot keep with its braking, is
        not refused: its rows brake along it as hard as the joint bounds allow, with the slack
        used and reported each step until it is kept again.

        Raises:
            InvalidParameterError: not a constraint (the old constraints stay).
        """
        self._controller.set_constraints(constraints)

    def set_spline_parameters(self, spline: SplineParameters):
        """Speed parameters for the goals sent from now on."""
        if not isinstance(spline, SplineParameters):
            raise InvalidParameterError(f'spline must be SplineParameters, got {spline!r}')
        self.spline = spline
        if self._reference is not None:
            self._reference.set_parameters(spline)

    # -- the step -------------------------------------------------------------------------

    def _result(self, t, status, start, warnings, **values) -> StepResult:
        return StepResult(
            t=t, status=status, method=self._bounds.name, warnings=tuple(warnings),
            goal_active=self.goal_active, goal_reached=self.goal_reached,
            step_time_us=(time.perf_counter() - start) * 1e6, **values)

    def _measured_velocity(self, dq):
        if dq is None:
            return np.zeros(self.n)
        return np.minimum(np.maximum(dq, self._dq_limits[0]), self._dq_limits[1])

    def _start(self, t, q, dq):
        """The commanded state starts at the first usable measurement."""
        self._q = q.copy()
        self._dq = self._measured_velocity(dq)
        self._ddq = np.zeros(self.n)
        self._history.clear()
        self._reference = ReferenceSelector(self.model.pose(self._q), self.spline, self.twist, t)

    def _measurement(self, t, measured, warnings):
        """``(q, dq, error)`` of a joint state: ordered, finite and plausible, or refused."""
        try:
            q, dq = self._order.order(measured)
        except InvalidStateError as exc:
            error = f'joint state refused: {exc}'
            warnings.append(error)
            return None, None, error
        except (AttributeError, TypeError, IndexError, ValueError) as exc:
            error = f'joint state refused: malformed sample ({exc})'
            warnings.append(error)
            return None, None, error
        stamp = getattr(measured, 'stamp', None)
        stamp = float(stamp) if isinstance(stamp, (int, float)) and math.isfinite(stamp) else t
        reason = self._plausibility.check(q, dq, stamp, t)
        if reason is not None:
            # Not used, not an error: the loop carries on from its commanded state, and a
            # stream of such states stops the arm after the joint-state timeout.
            self.states_refused += 1
            warnings.append(f'joint state refused: {reason}')
            return None, None, None
        return q, dq, None

    def _drift(self, q_meas, stamp, t, warnings) -> bool:
        """Whether the measurement disagrees with the command (see the module); counts it."""
        difference = q_meas - self._q
        threshold = self.resync_threshold
        # The quick test against the newest command: the largest drift exceeds the threshold
        # only if the sum of squares does (one dot product in the common case).
        if difference.dot(difference) <= threshold * threshold:
            self._drift_count = 0
            return False
        if not (isinstance(stamp, (int, float)) and math.isfinite(stamp)):
            stamp = t
        drift = self._history.drift(q_meas, stamp, self.resync_lag)
        largest = 0.0 if drift is None else float(drift.max())
        if largest <= threshold:
            self._drift_count = 0      # lag, not drift: it lies on the commands' path
            return False
        self._drift_count += 1
        if self._drift_count < self.resync_samples:
            warnings.append(
                f'joint state {largest:.4g} rad from the commands at its stamp (> '
                f'{threshold:g}): ignored unless it persists ({self._drift_count}/'
                f'{self.resync_samples})')
            return False
        self._drift_count = 0
        warnings.append(
            f'joint state {largest:.4g} rad from the commands at its stamp (> {threshold:g}) '
            f'in {self.resync_samples} states: the command converges to the measurement within '
            'the limits')
        return True

    def _converge(self, target, q, dq, lower, upper):
        r"""The acceleration that brings the command to ``target`` within the bounds.

        A braking curve per joint: the desired velocity towards the target is
        :math:`\min(k|e|, \sqrt{2 a |e|})` (:math:`k` = :data:`CONVERGENCE_GAIN`, :math:`a` a
        share of the acceleration limit), reached in one step if the bounds allow: fast far
        away, exponential near the target, and always within ``[lower, upper]``, so the command
        stays continuous and inside every limit the bounds keep.
        """
        error = target - q
        magnitude = np.abs(error)
        braking = CONVERGENCE_ACCELERATION * np.where(error >= 0.0, self._acc_limits[1],
                                                       -self._acc_limits[0])
        speed = np.minimum(CONVERGENCE_GAIN * magnitude, np.sqrt(2.0 * braking * magnitude))
        desired = np.copysign(speed, error)
        return np.minimum(np.maximum((desired - dq) / self.dt, lower), upper)

    def _converged(self, target, q, dq) -> bool:
        tolerance = 0.1 * self.resync_threshold
        return bool(np.abs(target - q).max() <= tolerance
                    and np.abs(dq).max() <= 2.0 * CONVERGENCE_GAIN * tolerance)

    def _safe_bounds(self, q, dq, warnings):
        """The method's bounds, or the acceleration limits if they fail (never raises)."""
        try:
            lower, upper = self._bounds.bounds(q, dq, self._ddq)   # the jerk methods use it
        except Exception as exc:   # noqa: B902 - the 2 ms path must never raise
            warnings.append(f'bounds failed ({type(exc).__name__}: {exc}): acceleration limits')
            return self.limits.ddq_min, self.limits.ddq_max, 'bounds failed'
        if np.count_nonzero(np.isfinite(lower)) + np.count_nonzero(np.isfinite(upper)) != (
                2 * self.n):
            warnings.append('bounds not finite: acceleration limits')
            return self.limits.ddq_min, self.limits.ddq_max, 'bounds not finite'
        return lower, upper, ''

    def _braking(self, q, dq, lower, upper):
        """Each joint decelerates as fast as the bounds allow (``clip(-dq/dt, b_l, b_u)``)."""
        return np.minimum(np.maximum(-dq / self.dt, lower), upper)

    def _commit(self, q, dq, ddq, lower, upper, warnings):
        """Integrate ``ddq``; pass the command through the gate, or brake. ``(fallback)``."""
        q_next, dq_next = integrate(q, dq, ddq, self.dt)
        reason = self._gate.check(q, q_next, dq_next, ddq)
        fallback = ''
        if reason is not None:
            fallback = f'command refused by the gate ({reason})'
            warnings.append(f'{fallback}: braking')
            ddq = self._braking(q, dq, self.limits.ddq_min, self.limits.ddq_max)
            q_next, dq_next = integrate(q, dq, ddq, self.dt)
            with np.errstate(over='ignore', invalid='ignore'):
                finite = math.isfinite(float(q_next.dot(q_next) + dq_next.dot(dq_next)))
            if not finite:    # cannot happen from a finite state; hold rather than send it
                q_next, dq_next, ddq = q.copy(), np.zeros(self.n), np.zeros(self.n)
        self._q, self._dq, self._ddq = q_next, dq_next, ddq
        self._history.append(self._t_last, q_next)
        return fallback

    def step(self, t: float, measured: Optional[JointStateSample] = None,
             goal: Optional[PoseGoal] = None,
             twist: Optional[TwistCommand] = None) -> StepResult:
        """One control step at time ``t`` (s): see the module's description.

        Args:
            t: the loop's time, s (monotonic; the clock of the joint states' stamps).
            measured: the latest joint state, or ``None`` when no new one arrived.
            goal: a new goal, or ``None``.
            twist: a new twist command (:class:`~joint_limits_qp.teleop.twist.TwistCommand`),
                or ``None``: the twist reference takes over from the active reference, until
                a goal takes over from it (with both in one step the twist, taken second,
                wins). Status ``teleop_twist`` while it moves.

        Returns:
            The :class:`StepResult`; ``command`` is ``None`` until a valid joint state arrived.
        """
        start = time.perf_counter()
        warnings = []
        late = (t - self._t_last) > 1.5 * self.dt
        if late and self._t_last > -math.inf:
            self.late_steps += 1
        else:
            late = False
        self._t_last = t
        q_meas = dq_meas = error = None
        if measured is not None:
            q_meas, dq_meas, error = self._measurement(t, measured, warnings)
        resynchronised = False
        if q_meas is not None:
            self._last_valid = t
            if self._q is None:
                self._start(t, q_meas, dq_meas)
            elif self._converging is not None:
                self._converging = q_meas        # follow the measurement while converging
            elif self._drift(q_meas, getattr(measured, 'stamp', t), t, warnings):
                self.resync_count += 1
                self._converging = q_meas
        if self._q is None:
            if goal is not None:
                warnings.append('goal ignored: no valid joint state yet')
            return self._result(t, ERROR if error else WAITING, start, warnings, late=late)

        stale = (t - self._last_valid) > self.joint_state_timeout
        if error is None and stale:
            error_status = STOPPING
            warnings.append(
                f'no valid joint state for {t - self._last_valid:.3g} s '
                f'(> {self.joint_state_timeout:g}): stopping')
        else:
            error_status = ERROR if error else None

        if goal is not None:
            self._accept_goal(t, goal, error_status, warnings)
        if twist is not None:
            self._accept_twist(t, twist, error_status, warnings)

        q, dq = self._q, self._dq
        lower, upper, fallback = self._safe_bounds(q, dq, warnings)
        if error_status is not None:
            self.goal_active = False
            self._converging = None
            fallback = self._commit(q, dq, self._braking(q, dq, lower, upper), lower, upper,
                                    warnings) or fallback
            # Hold where the arm comes to rest, not where the error began.
            self._reference.hold(self.model.pose(self._q))
            return self._finish(t, error_status, start, warnings, lower, upper, fallback,
                                late=late, resynchronised=resynchronised)

        if self._converging is not None:
            target = self._converging
            ddq = self._converge(target, q, dq, lower, upper)
            fallback = self._commit(q, dq, ddq, lower, upper, warnings) or fallback
            if self._converged(target, self._q, self._dq):
                self._converging = None
                resynchronised = True
                kinematics = self.model.kinematics(self._q, self._dq)
                self._reference.restart(t, kinematics.pose,
                                        kinematics.jacobian.dot(self._dq))
                warnings.append('the command has converged to the measurement')
            return self._finish(t, RESYNCHRONISING if self._converging is not None else (
                self._status(t)), start, warnings, lower, upper, fallback, late=late,
                resynchronised=resynchronised)

        solution = None
        try:
            point = self._reference.sample(t)
            solution = self._controller.solve(q, dq, point, lower, upper)
            ddq = solution.ddq
            finite = np.count_nonzero(np.isfinite(ddq)) == self.n
            if not solution.qp.solved or not finite:
                fallback = (f'QP {solution.qp.status} after {solution.qp.iterations} '
                            'iterations' if not solution.qp.solved else 'QP solution not finite')
        except Exception as exc:   # noqa: B902 - the 2 ms path must never raise
            fallback = f'QP step failed ({type(exc).__name__}: {exc})'
        if fallback:
            warnings.append(f'{fallback}: braking')
            ddq = self._braking(q, dq, lower, upper)
        fallback = self._commit(q, dq, ddq, lower, upper, warnings) or fallback
        if solution is not None and not fallback and self.goal_active and (
                self._reference.finished(t)):
            goal_error = self._goal_error(solution.kinematics.pose)
            if (goal_error[0] <= self.position_tolerance
                    and goal_error[1] <= self.orientation_tolerance):
                self.goal_active = False
                self.goal_reached = True
        values = {}
        if solution is not None:
            values = {'solution': solution.qp, 'solve_time_us': solution.qp.solve_time_us,
                          'tracking_error': solution.error}
            if solution.rows:
                values['rows'] = solution.rows
                if solution.slack_used and solution.qp.solved:
                    self.slack_steps += 1
                    self.slack_rows += solution.slack_used
                    values['slack_used'] = solution.slack_used
                    warnings.append('constraint rows not met, the joint bounds win: ' + ', '.join(
                        f'{label} (slack {slack:.3g})' for label, slack in solution.used_slacks()))
        return self._finish(t, self._status(t), start, warnings, lower, upper, fallback,
                            late=late, resynchronised=resynchronised, **values)

    def _status(self, t):
        if self.goal_active:
            return TRACKING
        if self.goal_reached:
            return REACHED
        reference = self._reference
        if reference is not None and reference.source == TWIST and not reference.finished(t):
            return TELEOP_TWIST
        return HOLDING

    def _finish(self, t, status, start, warnings, lower, upper, fallback, **values):
        if fallback:
            self.fallback_count += 1
        return self._result(t, status, start, warnings, command=self._q, velocity=self._dq,
                            acceleration=self._ddq, lower=lower, upper=upper,
                            fallback=fallback, **values)

    def _accept_goal(self, t, goal, error_status, warnings):
        if error_status is not None:
            warnings.append('goal ignored: the joint state is not valid')
            return
        if getattr(goal, 'frame_id', None) != self.base_frame:
            warnings.append(
                f'goal ignored: frame {getattr(goal, "frame_id", None)!r} is not the base '
                f'frame {self.base_frame!r}')
            return
        try:
            values = (tuple(goal.position), tuple(goal.quaternion_xyzw))
        except TypeError:
            values = None
        tracking = self._reference.goal is not None and (self.goal_active or self.goal_reached)
        if tracking and values is not None and values == self._goal_values:
            self.goals_accepted += 1
            return    # the goal it is already tracking (a planner re-sending it): no re-plan
        try:
            pose = goal_pose(goal)
            self._reach.check(pose.translation)
            self._reference.set_goal(t, pose)
        except (InvalidStateError, InvalidParameterError) as exc:
            warnings.append(f'goal ignored: {exc}')
            return
        self._goal_values = values
        self.goal_active = True
        self.goal_reached = False
        self.goals_accepted += 1

    def _accept_twist(self, t, twist, error_status, warnings):
        if error_status is not None:
            self.twists_refused += 1
            warnings.append('twist ignored: the joint state is not valid')
            return
        try:
            self._reference.command_twist(t, twist)
        except CommandRefused as exc:
            self.twists_refused += 1
            warnings.append(f'twist refused: {exc}')
            return
        self.goal_active = False
        self.goal_reached = False
        self._goal_values = None
        self.twists_accepted += 1

    def set_twist_parameters(self, twist: TwistParameters):
        """New limits of twist streams, from the next step on."""
        if not isinstance(twist, TwistParameters):
            raise InvalidParameterError(f'twist must be TwistParameters, got {twist!r}')
        self.twist = twist
        if self._reference is not None:
            self._reference.set_twist_parameters(twist)

    def brake(self, t: float, reason: str) -> StepResult:
        """A braking step from the commanded state, for a caller whose step failed.

        Each joint decelerates within the bounds (the acceleration limits if the bounds fail);
        the goal is dropped and the reached pose held. Never raises: the caller (the ROS node's
        timer) uses it when :meth:`step` raised. Before the first joint state it returns a
        ``waiting`` result without a command.
        """
        start = time.perf_counter()
        warnings = [f'braking: {reason}']
        self._t_last = t
        if self._q is None:
            return self._result(t, WAITING, start, warnings, fallback=reason)
        try:
            q, dq = self._q, self._dq
            lower, upper, _ = self._safe_bounds(q, dq, warnings)
            self.goal_active = False
            self._converging = None
            self._commit(q, dq, self._braking(q, dq, lower, upper), lower, upper, warnings)
            try:
                self._reference.hold(self.model.pose(self._q))
            except Exception:   # noqa: B902 - braking must not fail on the pose
                pass
            return self._finish(t, ERROR, start, warnings, lower, upper, reason)
        except Exception as exc:   # noqa: B902
            self.fallback_count += 1
            return self._result(t, ERROR, start, warnings + [f'braking failed: {exc}'],
                                command=self._q, velocity=self._dq, fallback=reason)

    def brake_to_rest(self, t: float, reason: str) -> Iterator[StepResult]:
        """Braking steps from the commanded state until it is at rest, one a period after ``t``.

        :meth:`brake` at ``t + dt``, ``t + 2 dt``, ... (MoveIt Servo's ``smoothHalt`` habit: the
        caller sends each result's command, one per period, and is done when the iterator
        ends): it ends after the first command at rest, before a step without a command (no
        joint state yet), or after a budget of ``ceil(max|dq| / (A dt)) + 10`` steps with ``A``
        the smallest deceleration limit (each joint sheds at least ``A dt`` a step; more where
        the position bounds plan their stop within the limits: a few periods more), capped at
        10 s of steps, so that a caller's transition is bounded whatever happens.
        """
        if self._q is None:
            return
        limits = self.limits
        slowest = float(min(limits.ddq_max.min(), (-limits.ddq_min).min()))
        steps = min(int(math.ceil(float(abs(self._dq).max()) / (slowest * self.dt))) + 10,
                    int(10.0 / self.dt))
        for _ in range(steps):
            t += self.dt
            result = self.brake(t, reason)
            if result.command is None:
                return
            yield result
            if not float(abs(result.velocity).max()) > 0.0:
                return

    def _goal_error(self, pose: pin.SE3):
        goal = self._reference.goal
        position = float(np.linalg.norm(goal.translation - pose.translation))
        rotation = float(np.linalg.norm(pin.log3(goal.rotation @ pose.rotation.T)))
        return position, rotation

    def goal_error(self, q) -> Tuple[float, float]:
        """Distance (m) and angle (rad) from the tool at ``q`` to the latest goal.

        Raises:
            InvalidStateError: no goal was accepted yet.
        """
        if self._reference is None or self._reference.goal is None:
            raise InvalidStateError('no goal has been accepted yet')
        return self._goal_error(self.model.pose(q))


__all__ = ['ControlLoop', 'ERROR', 'HOLDING', 'REACHED', 'STOPPING', 'StepResult',
           'TELEOP_TWIST', 'TRACKING', 'WAITING', 'goal_pose']
