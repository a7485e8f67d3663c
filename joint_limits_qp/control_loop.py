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
   reference (:mod:`joint_limits_qp.trajectory`); a goal in another frame, or non-finite, is
   refused with a warning in the result and not used;
3. the bounds of the selected method are computed at the *commanded* state;
4. the Cartesian QP (31)-(32) (:mod:`joint_limits_qp.cartesian`) gives ``ddq`` within them;
5. eqs. (1)-(2) integrate it into the next commanded velocity and position, the command.

Which state the bounds use. As in the paper's experiment, the QP's accelerations are
"integrated twice to compute joint velocities and positions", and the bounds and the Jacobian
are evaluated at that integrated command ``(q_cmd, dq_cmd)``, not at the measurement: the
measured positions of a position-controlled arm lag the command and carry noise, and bounds at
a noisy state would chatter; the command is what the limits must hold for, since the robot
follows it. The integrated command starts from the first valid measurement (with its velocity,
or at rest when none is measured). It is *re-synchronised* to the measurement (its position,
at rest) when they drift apart by more than ``resync_threshold`` (rad) in any joint, in
``resync_samples`` consecutive joint states: the robot did not follow (a protective stop, a
controller switch, an external push), and commanding from a state the robot is not in would
make the next command jump by the whole drift. Then the reference restarts from the measured
pose: the active goal gets a new spline from there, or the measured pose is held. A single
joint state beyond the threshold (an encoder glitch) is ignored with a warning: re-synchronising
to it would command the arm to the glitch, past a limit if the glitch is. The re-synchronised
state is at rest: a robot that did not follow (stopped, switched) is at rest, and after a
discrepancy the measured velocity is suspect (a late joint state, a glitch, a velocity spike
after a jump): adopting it could make the state non-viable, or start a spline at that speed
(``sim faults``: late joint states then threw the arm about for seconds). The initial velocity
is the measured one clipped into the velocity limits: beyond them it is a glitch, or a state
the bounds could only slowly bring back (at the acceleration limits), commanding the arm
onwards meanwhile.

Safety. A joint state that lacks one of our joints or has a non-finite value in one, and no
valid joint state for ``joint_state_timeout`` s, are errors: the goal is dropped and the arm is
brought to rest as fast as the bounds allow (``ddq = clip(-dq/dt, b_l, b_u)``), so it moves
towards no limit; it then holds until a new goal. Until the first goal the loop holds the pose
it started at.

Switching. :meth:`ControlLoop.set_method`, :meth:`ControlLoop.set_gains` and the other setters
take effect at the next step; the commanded state carries over, so the command continues
smoothly: its second difference stays within ``dt^2 ddq_max`` (tested), whatever is switched.

Integration uses the nominal ``dt = 1 / rate`` of the bounds, whatever the spacing of the
``t`` passed in: the bounds are derived for that ``dt``. ``t`` times the splines and the timeout.
"""

from dataclasses import dataclass, fields, MISSING
import math
import time
from typing import Optional, Tuple

import numpy as np
import pinocchio as pin

from .cartesian import CartesianController, CartesianGains, Regularisation
from .errors import InvalidParameterError, InvalidStateError
from .integration import integrate
from .limits import JointLimits, make
from .messages import JointOrder
from .model import RobotModel
from .qp import QPSolution
from .state import JointStateSample, PoseGoal
from .trajectory import CartesianReference, SplineParameters
from .validation import positive_number

#: Status values of :class:`StepResult`.
WAITING = 'waiting'      # no valid joint state yet: no command
HOLDING = 'holding'      # no goal yet (or dropped): holding the pose
TRACKING = 'tracking'    # following a goal's spline
REACHED = 'reached'      # the latest goal was reached; holding it
STOPPING = 'stopping'    # joint states timed out: coming to rest
ERROR = 'error'          # the joint state this step was unusable: coming to rest


@dataclass(frozen=True)
class StepResult:
    r"""What one step produced. Arrays are in the controller's joint order.

    Attributes:
        t: the step's time, s.
        status: one of ``waiting``, ``holding``, ``tracking``, ``reached``, ``stopping``,
            ``error``.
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
        resynchronised: the commanded state was re-synchronised to the measurement this step.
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


#: StepResult's defaults, for :meth:`ControlLoop._result`.
_RESULT_DEFAULTS = {f.name: f.default for f in fields(StepResult) if f.default is not MISSING}


def goal_pose(goal: PoseGoal) -> pin.SE3:
    """The ``pin.SE3`` of a goal, its quaternion normalised.

    Raises:
        InvalidStateError: non-finite values, a wrong shape or a (near) zero quaternion.
    """
    position = np.asarray(goal.position, dtype=float)
    quaternion = np.asarray(goal.quaternion_xyzw, dtype=float)
    if position.shape != (3,) or quaternion.shape != (4,):
        raise InvalidStateError(
            f'goal has position shape {position.shape}, quaternion shape {quaternion.shape}')
    if not (np.isfinite(position).all() and np.isfinite(quaternion).all()):
        raise InvalidStateError(
            f'goal is not finite: position {position.tolist()}, '
            f'quaternion {quaternion.tolist()}')
    norm = float(np.linalg.norm(quaternion))
    if norm < 1e-6:
        raise InvalidStateError(f'goal quaternion {quaternion.tolist()} has zero norm')
    rotation = pin.Quaternion(quaternion / norm).toRotationMatrix()
    return pin.SE3(rotation, position.copy())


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

    Raises:
        InvalidParameterError, InvalidLimitsError: an invalid argument (named).
    """

    def __init__(self, model: RobotModel, limits: JointLimits, dt: float,
                 method: str = 'invariance', method_params: Optional[dict] = None,
                 gains: Optional[CartesianGains] = None,
                 regularisation: Optional[Regularisation] = None,
                 spline: Optional[SplineParameters] = None, position_tolerance: float = 1e-3,
                 orientation_tolerance: float = 1e-2, resync_threshold: float = 0.05,
                 joint_state_timeout: float = 0.1, resync_samples: int = 3):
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
        self._controller = CartesianController(model, gains, regularisation)
        self._bounds = make(method, limits, self.dt, **(method_params or {}))
        self.spline = spline if spline is not None else SplineParameters()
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
        self._drift_count = 0
        self._dq_limits = (limits.dq_min, limits.dq_max)
        self._acc_limits = (limits.ddq_min, limits.ddq_max)
        self._q = None            # commanded state (q_cmd, dq_cmd)
        self._dq = None
        self._reference: Optional[CartesianReference] = None
        self._last_valid = -math.inf
        self.goal_active = False
        self.goal_reached = False
        self.resync_count = 0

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
                                         tool_frame=config.tool_frame)
        return cls(model, config.limits, config.dt, method=config.method,
                   method_params=config.params_for(), gains=config.gains,
                   regularisation=config.regularisation, spline=config.spline,
                   position_tolerance=config.position_tolerance,
                   orientation_tolerance=config.orientation_tolerance,
                   resync_threshold=config.resync_threshold,
                   joint_state_timeout=config.joint_state_timeout)

    # -- run-time changes -------------------------------------------------------------------

    @property
    def method(self) -> str:
        return self._bounds.name

    @property
    def method_params(self) -> dict:
        return self._bounds.params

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

    def set_spline_parameters(self, spline: SplineParameters):
        """Speed parameters for the goals sent from now on."""
        if not isinstance(spline, SplineParameters):
            raise InvalidParameterError(f'spline must be SplineParameters, got {spline!r}')
        self.spline = spline
        if self._reference is not None:
            self._reference.set_parameters(spline)

    # -- the step -------------------------------------------------------------------------

    def _result(self, t, status, start, warnings, **values):
        # The frozen dataclass's __init__ sets its 16 fields one object.__setattr__ at a time
        # (~2.5 us a step); filling the new instance's __dict__ gives the same object in less
        # than half of that.
        result = object.__new__(StepResult)
        attributes = result.__dict__
        attributes.update(_RESULT_DEFAULTS)
        attributes.update(values)
        attributes.update(
            t=t, status=status, method=self._bounds.name, warnings=tuple(warnings),
            goal_active=self.goal_active, goal_reached=self.goal_reached,
            step_time_us=(time.perf_counter() - start) * 1e6)
        return result

    def _measured_velocity(self, dq):
        if dq is None:
            return np.zeros(self.n)
        return np.minimum(np.maximum(dq, self._dq_limits[0]), self._dq_limits[1])

    def _resynchronise(self, t, q):
        self._q = q.copy()
        self._dq = np.zeros(self.n)
        self.resync_count += 1
        pose = self.model.pose(self._q)
        if not self.goal_active:
            self._reference.hold(pose)
        else:
            self._reference.restart(t, pose)

    def step(self, t: float, measured: Optional[JointStateSample] = None,
             goal: Optional[PoseGoal] = None) -> StepResult:
        """One control step at time ``t`` (s): see the module's description.

        Args:
            t: the loop's time, s (monotonic).
            measured: the latest joint state, or ``None`` when no new one arrived.
            goal: a new goal, or ``None``.

        Returns:
            The :class:`StepResult`; ``command`` is ``None`` until a valid joint state arrived.
        """
        start = time.perf_counter()
        warnings = []
        q_meas = dq_meas = None
        error = None
        if measured is not None:
            try:
                q_meas, dq_meas = self._order.order(measured)
            except InvalidStateError as exc:
                error = f'joint state refused: {exc}'
                warnings.append(error)
            except (AttributeError, TypeError, IndexError, ValueError) as exc:
                error = f'joint state refused: malformed sample ({exc})'
                warnings.append(error)
        resynchronised = False
        if q_meas is not None:
            self._last_valid = t
            if self._q is None:
                self._q = q_meas.copy()
                self._dq = self._measured_velocity(dq_meas)
                self._reference = CartesianReference(self.model.pose(self._q), self.spline, t)
            else:
                difference = q_meas - self._q
                # The largest drift exceeds the threshold only if the sum of squares does:
                # one dot product (~0.3 us) instead of two reductions (~3 us) in the common
                # case.
                threshold = self.resync_threshold
                drift = 0.0
                if difference.dot(difference) > threshold * threshold:
                    drift = max(difference.max(), -difference.min())
                if drift <= threshold:
                    self._drift_count = 0
                elif self._drift_count + 1 < self.resync_samples:
                    self._drift_count += 1
                    warnings.append(
                        f'joint state {drift:.4g} rad from the command (> {threshold:g}): '
                        f'ignored unless it persists ({self._drift_count}/'
                        f'{self.resync_samples})')
                else:
                    self._drift_count = 0
                    self._resynchronise(t, q_meas)
                    resynchronised = True
                    warnings.append(
                        f'commanded state re-synchronised to the measurement at rest (drift '
                        f'{drift:.4g} rad > {self.resync_threshold:g})')
        if self._q is None:
            if goal is not None:
                warnings.append('goal ignored: no valid joint state yet')
            return self._result(t, ERROR if error else WAITING, start, warnings)

        stale = (t - self._last_valid) > self.joint_state_timeout
        if error is None and stale:
            error_status = STOPPING
            warnings.append(
                f'no valid joint state for {t - self._last_valid:.3g} s '
                f'(> {self.joint_state_timeout:g}): stopping')
        else:
            error_status = ERROR if error else None

        if goal is not None:
            if error_status is not None:
                warnings.append('goal ignored: the joint state is not valid')
            elif getattr(goal, 'frame_id', None) != self.base_frame:
                warnings.append(
                    f'goal ignored: frame {getattr(goal, "frame_id", None)!r} is not the base '
                    f'frame {self.base_frame!r}')
            else:
                try:
                    pose = goal_pose(goal)
                except InvalidStateError as exc:
                    warnings.append(f'goal ignored: {exc}')
                else:
                    self._reference.set_goal(t, pose)
                    self.goal_active = True
                    self.goal_reached = False

        q, dq = self._q, self._dq
        lower, upper = self._bounds.bounds(q, dq)
        if error_status is not None:
            self.goal_active = False
            ddq = np.clip(-dq / self.dt, lower, upper)
            self._q, self._dq = integrate(q, dq, ddq, self.dt)
            # Hold where the arm comes to rest, not where the error began.
            self._reference.hold(self.model.pose(self._q))
            return self._result(
                t, error_status, start, warnings, command=self._q, velocity=self._dq,
                acceleration=ddq, lower=lower, upper=upper, resynchronised=resynchronised)

        point = self._reference.sample(t)
        solution = self._controller.solve(q, dq, point, lower, upper)
        if not solution.qp.solved:
            warnings.append(f'QP: {solution.qp.status} after {solution.qp.iterations} '
                            'iterations (solution clipped into the bounds)')
        ddq = solution.ddq
        self._q, self._dq = integrate(q, dq, ddq, self.dt)
        if self.goal_active and self._reference.finished(t):
            goal_error = self._goal_error(solution.kinematics.pose)
            if (goal_error[0] <= self.position_tolerance
                    and goal_error[1] <= self.orientation_tolerance):
                self.goal_active = False
                self.goal_reached = True
        status = TRACKING if self.goal_active else REACHED if self.goal_reached else HOLDING
        return self._result(
            t, status, start, warnings, command=self._q, velocity=self._dq, acceleration=ddq,
            lower=lower, upper=upper, solution=solution.qp,
            solve_time_us=solution.qp.solve_time_us, tracking_error=solution.error,
            resynchronised=resynchronised)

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


__all__ = ['ControlLoop', 'ERROR', 'HOLDING', 'REACHED', 'STOPPING', 'StepResult', 'TRACKING',
           'WAITING', 'goal_pose']
