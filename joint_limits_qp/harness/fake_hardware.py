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

r"""A position-commanded robot without ROS: the UR driver's forward_position_controller, faked.

The controller sends a position command once per step, the position that eqs. (1)-(2) give
for its acceleration. :class:`FakeHardware` applies it as the mock hardware the UR driver
starts (ros2_control's ``mock_components/GenericSystem`` with ``calculate_dynamics``, as
ur_description configures it) does: the position becomes the command, and the reported velocity
is the step's backward difference, what an encoder's position difference gives,

.. math::

    q_k = q^{cmd}_k, \qquad \dot q_k = \frac{q_k - q_{k-1}}{dt}.

By eq. (1) that difference is :math:`\dot q^{cmd}_{k-1} + \ddot q_k\,dt/2`, the mean velocity
over the step: it lags the controller's integrated velocity (eq. (2)) by half a step of its
acceleration, and it never oscillates. (An earlier model integrated (1)-(2) with the
acceleration recovered from eq. (2); after a hold that recovery reported up to 4x the commanded
velocity and then alternated in sign, which no encoder does.)

Steps without a new command. When no command arrives during a step (dropped, late), a real
position-controlled joint keeps servoing to its last setpoint: the ros2_control command
interface keeps the last value, the UR's servo loop holds the joint there, and the joint comes to
rest. Eqs. (1)-(2) applied to the repeated setpoint would instead give :math:`\dot q_k = -\dot
q_{k-1}` (the double integrator reverses to stay on the point) and oscillate, which no joint does.
The fake hardware therefore holds the last commanded position with zero velocity: the idealised
limit of a stiff servo, which stops within the step (a real drive spreads the stop over a few
milliseconds of its own dynamics, not modelled here). The command after a hold moves the joint
two steps' worth in one: its difference reports that (twice the commanded velocity, the joint's
true mean velocity over the step), no more. A command equal to the previous one is a new
command, applied like any other. The model assumes the controller commands once per
``dt`` (the 500 Hz of the UR e-series, as the controller runs).

Rejected commands, as the Jazzy forward_position_controller (forward_command_controller
``ForwardControllersBase``, ros2_controllers 4.29 and later) and controller_manager do:

- a command with as many values as joints and finite: accepted, the latest of a step is used;
- a non-empty command of another length: the controller's ``update`` returns ``ERROR`` and the
  controller_manager deactivates the controller. The hardware holds its last state and ignores
  commands until :meth:`FakeHardware.activate` (``ros2 control switch_controllers --activate``);
- an empty command: ``update`` treats it like "no command received yet" and returns ``OK``: it is
  ignored, the controller stays active;
- a command with a NaN or inf: the subscriber drops it with a warning (``non_finite='drop'``,
  the default, the driver's behaviour) and the controller stays active;
  ``non_finite='deactivate'`` deactivates instead, for a stricter test set-up.

The driver's clock. Like the controller manager, the fake hardware applies commands at its
own updates, not when they arrive: :meth:`FakeHardware.command` only keeps the newest accepted
command (a queue of depth 1; a second command before the next update replaces the first, and
``commands_overwritten`` counts it), and each :meth:`FakeHardware.step` (one update, every
``dt`` on its own clock) applies that command, or holds the previous one when none new arrived.
A caller that steps once per command (the simulator's lockstep) sees no difference; a caller
whose commands arrive out of phase with the updates (a ROS node with its own timer) sees what the
robot would: one update that holds and the next that jumps two commands ahead. Before this, the
ROS node integrated every command as it arrived, from a queue of 100, which hid exactly that.

The trajectory interface (``command_interface='trajectory'``): joint_trajectory_controller
instead of forward_position_controller, as ros2_controllers' JTC runs it. :meth:`FakeHardware.plan`
keeps the newest plan (:class:`~joint_limits_qp.streaming.plan.JointPlan`, in the command
order) until the next update, which replaces the running one with it; each update reports the
position written by the previous update (the mock hardware's read) and writes the running plan
sampled at the update's time plus one period (JTC's cubic Hermite,
:func:`~joint_limits_qp.streaming.plan.hermite`): a plan that does not come in time is played on,
never held. The reported velocity is the plan's at that time (an encoder's, not a difference
across a hold). A plan JTC would reject is rejected and counted, the running one goes on:
non-finite, times not increasing, another number of joints, or ending before the update's
time ("ends in the past"). Until the first plan the position is held.

Measurements: :meth:`FakeHardware.joint_state` gives the names in alphabetical order (the UR
driver's ``/joint_states`` order, whatever the command order), optionally with seeded Gaussian
noise and a latency of whole steps. It is stamped, by default, with the sampling time: the time
of the update that produced it (:attr:`FakeHardware.sample_time`, ``start_time + steps * dt``
or the instant passed to :meth:`FakeHardware.step`), as the driver's joint_state_broadcaster
stamps a state with the update that read it. The latency is the sensor's and, as on the
driver, does not show in the stamp.

The driver's view. With ``dq_max`` and ``ddq_max`` given (``from_config`` passes the enforced
limits), a :class:`~joint_limits_qp.harness.driver_view.DriverViewMonitor` watches every position
the hardware applied, the initial one included (the position interface holds it at activation):
:attr:`FakeHardware.driver_view` counts the updates whose step exceeds ``dq_max dt`` (a UR's
protective stop) and whose second difference exceeds ``ddq_max dt^2``.
"""

from collections import deque
import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .driver_view import DriverView, DriverViewMonitor
from ..errors import InvalidLimitsError, InvalidParameterError, InvalidStateError
from ..interfaces.state import JointStateSample
from ..streaming import COMMAND_INTERFACES, hermite, JointPlan, POSITION, TRAJECTORY

NON_FINITE_POLICIES = ('drop', 'deactivate')


def symmetric_limits(limits) -> Tuple[np.ndarray, np.ndarray]:
    """``(dq_max, ddq_max)`` of a driver's view: per joint the larger magnitude of each pair.

    Args:
        limits: a :class:`~joint_limits_qp.limits.base.JointLimits` (``dq_min``, ``dq_max``,
            ``ddq_min``, ``ddq_max``).
    """
    return (np.maximum(np.abs(limits.dq_min), np.abs(limits.dq_max)),
            np.maximum(np.abs(limits.ddq_min), np.abs(limits.ddq_max)))


class FakeHardwareStats(NamedTuple):
    """Counters of a :class:`FakeHardware` run.

    Attributes:
        steps: steps taken.
        commands_applied: steps that applied a new command.
        steps_without_command: steps that held the position (no command, or inactive).
        commands_rejected: commands refused (wrong length, empty, non-finite, inactive).
        commands_overwritten: accepted commands replaced by a later one in the same step.
        deactivations: times the controller was deactivated.
    """

    steps: int
    commands_applied: int
    steps_without_command: int
    commands_rejected: int
    commands_overwritten: int
    deactivations: int


class FakeHardware:
    """The UR behind forward_position_controller or joint_trajectory_controller (see the module).

    Args:
        joint_names: joint names in the command order (the driver's: shoulder_pan,
            shoulder_lift, elbow, wrist_1, wrist_2, wrist_3 for the UR5e).
        initial_positions: positions at start, rad, in the command order.
        dt: step length in seconds (0.002 at 500 Hz).
        noise_std: standard deviation of the Gaussian noise on measured positions, rad.
        latency_steps: measurements are this many steps old.
        seed: seed of the noise generator (the same seed gives the same noise).
        initial_velocities: velocities at start, rad/s (default zero).
        velocity_noise_std: standard deviation of the noise on measured velocities, rad/s.
        non_finite: ``'drop'`` (the driver's behaviour) or ``'deactivate'``: what a command
            with NaN or inf does.
        dq_max: velocity limits (rad/s, scalar or per joint, command order) of the driver's
            view; ``None`` (with ``ddq_max``): not monitored.
        ddq_max: acceleration limits (rad/s^2) of the driver's view.
        start_time: the hardware clock at start (the stamp of the initial state), s.
        command_interface: ``'position'`` (forward_position_controller, the default) or
            ``'trajectory'`` (joint_trajectory_controller, see the module); the other
            interface's commands are refused as to an inactive controller.

    Raises:
        InvalidParameterError: bad names, ``dt``, noise, latency, policy, start time or
            command interface; only one of ``dq_max`` and ``ddq_max``.
        InvalidLimitsError: limits of the driver's view not positive, or not one per joint.
        InvalidStateError: initial positions or velocities of the wrong length or non-finite.
    """

    @classmethod
    def from_config(cls, config, dt: Optional[float] = None, limits=None,
                    command_interface: str = POSITION) -> 'FakeHardware':
        """The fake hardware of a :class:`~joint_limits_qp.config.FakeHardwareConfig`.

        Args:
            config: the ``fake_hardware`` section, validated.
            dt: the step, by default the section's own ``1 / rate``.
            limits: the :class:`~joint_limits_qp.limits.base.JointLimits` of the driver's view
                (the controller's, in its joint order, which is the command order); their
                velocity and acceleration limits are made symmetric with
                :func:`symmetric_limits`. ``None``: not monitored.
            command_interface: ``position`` or ``trajectory`` (see the module).
        """
        dq_max = ddq_max = None
        if limits is not None:
            dq_max, ddq_max = symmetric_limits(limits)
        return cls(config.joint_names, config.initial_positions,
                   config.dt if dt is None else dt, noise_std=config.noise_std,
                   latency_steps=config.latency_steps, seed=config.seed,
                   dq_max=dq_max, ddq_max=ddq_max,
                   command_interface=command_interface)

    def __init__(self, joint_names: Sequence[str], initial_positions, dt: float,
                 noise_std: float = 0.0, latency_steps: int = 0, seed: int = 0, *,
                 initial_velocities=None, velocity_noise_std: float = 0.0,
                 non_finite: str = 'drop', dq_max=None, ddq_max=None,
                 start_time: float = 0.0, command_interface: str = POSITION):
        names = tuple(joint_names)
        if not names or any(not isinstance(n, str) or not n for n in names):
            raise InvalidParameterError(f'FakeHardware: joint names {list(names)!r} invalid')
        if len(set(names)) != len(names):
            raise InvalidParameterError(f'FakeHardware: duplicate joint names in {list(names)}')
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise InvalidParameterError(f'FakeHardware: dt={dt!r} must be a positive number')
        for key, value in (('noise_std', noise_std), ('velocity_noise_std', velocity_noise_std)):
            if not (math.isfinite(value) and value >= 0.0):
                raise InvalidParameterError(f'FakeHardware: {key}={value!r} must be >= 0')
        if isinstance(latency_steps, bool) or not isinstance(latency_steps, (int, np.integer)) \
                or latency_steps < 0:
            raise InvalidParameterError(
                f'FakeHardware: latency_steps={latency_steps!r} must be an integer >= 0')
        if non_finite not in NON_FINITE_POLICIES:
            raise InvalidParameterError(
                f'FakeHardware: non_finite={non_finite!r}, expected one of {NON_FINITE_POLICIES}')
        if command_interface not in COMMAND_INTERFACES:
            raise InvalidParameterError(
                f'FakeHardware: command_interface={command_interface!r}, expected one of '
                f'{COMMAND_INTERFACES}')
        if not (isinstance(start_time, (int, float)) and math.isfinite(start_time)):
            raise InvalidParameterError(f'FakeHardware: start_time={start_time!r} not finite')
        if (dq_max is None) != (ddq_max is None):
            raise InvalidParameterError(
                'FakeHardware: give both dq_max and ddq_max for the driver view, or neither')
        count = len(names)
        q = self._initial(initial_positions, count, 'initial_positions')
        dq = np.zeros(count) if initial_velocities is None else self._initial(
            initial_velocities, count, 'initial_velocities')

        self._names = names
        self._dt = float(dt)
        self._count = count
        self._noise_std = float(noise_std)
        self._velocity_noise_std = float(velocity_noise_std)
        self._latency = int(latency_steps)
        self._drop_non_finite = non_finite == 'drop'
        self._rng = np.random.default_rng(seed)
        self._state_names = tuple(sorted(names))
        self._to_state_order = np.array([names.index(n) for n in self._state_names])
        self._zero = np.zeros(count)
        self._zero.setflags(write=False)

        self._q = q
        self._dq = dq
        self._history = deque([(q, dq)], maxlen=self._latency + 1)
        self._pending: Optional[np.ndarray] = None
        self.command_interface = command_interface
        self._pending_plan = None       # the newest plan, taken at the next update
        self._plan = None               # the running plan
        self._written: Optional[tuple] = None   # (q, dq) the last update wrote
        self._active = True
        self._deactivation_reason: Optional[str] = None
        self._last_rejection: Optional[str] = None
        self._steps = 0
        self._applied = 0
        self._held = 0
        self._rejected = 0
        self._overwritten = 0
        self._deactivations = 0
        self._start_time = float(start_time)
        self._sample_time = self._start_time
        self._monitor: Optional[DriverViewMonitor] = None
        if dq_max is not None:
            for what, value in (('dq_max', dq_max), ('ddq_max', ddq_max)):
                if np.ndim(value) != 0 and np.size(value) != count:
                    raise InvalidLimitsError(
                        f'FakeHardware: {what} has {np.size(value)} values for {count} joints')
            self._monitor = DriverViewMonitor(dq_max, ddq_max, self._dt)
            self._monitor.update(q)

    @staticmethod
    def _initial(values, count: int, what: str) -> np.ndarray:
        array = np.array(values, dtype=float).ravel()
        if array.shape != (count,):
            raise InvalidStateError(
                f'FakeHardware: {what} has {array.size} values for {count} joints')
        if not np.isfinite(array).all():
            raise InvalidStateError(f'FakeHardware: {what} {array.tolist()} not finite')
        array.setflags(write=False)
        return array

    # -- the controller's side ----------------------------------------------------------------

    def command(self, positions) -> bool:
        """Send positions to the controller, in the command order; ``True`` when accepted.

        The newest accepted command before an update is the one :meth:`step` applies (depth
        1: an earlier one not yet applied is replaced, counted in ``commands_overwritten``).
        See the module for what happens to commands of the wrong length, empty or non-finite
        ones.

        Raises:
            InvalidStateError: values that are not numbers at all (no ROS message can carry
                them: a programming error, not a fault to model).
        """
        if not self._active or self.command_interface != POSITION:
            return self._reject('controller inactive: command ignored', deactivate=False)
        try:
            cmd = np.array(positions, dtype=float).ravel()
        except (TypeError, ValueError) as err:
            raise InvalidStateError(f'FakeHardware: command is not numbers ({err})') from None
        size = cmd.shape[0]
        if size != self._count:
            if size == 0:
                return self._reject('empty command ignored', deactivate=False)
            return self._reject(
                f'command size ({size}) does not match number of interfaces ({self._count})',
                deactivate=True)
        if not np.isfinite(cmd).all():
            return self._reject(f'non-finite command {cmd.tolist()}',
                                deactivate=not self._drop_non_finite)
        if self._pending is not None:
            self._overwritten += 1
        self._pending = cmd
        return True

    def plan(self, plan) -> bool:
        """Send a plan to the trajectory controller (command order); ``True`` when accepted.

        The newest accepted plan before an update replaces the running one at that update
        (earlier ones not yet taken are overwritten, counted in ``commands_overwritten``). A
        plan is refused, as joint_trajectory_controller refuses it (the running one goes on),
        when it is not finite, its times do not increase, it has another number of joints, or
        it ends before the latest update's time.
        """
        if not self._active or self.command_interface != TRAJECTORY:
            return self._reject('trajectory controller inactive: plan ignored',
                                deactivate=False)
        times, positions, velocities = plan
        times = np.asarray(times, dtype=float)
        positions = np.asarray(positions, dtype=float)
        velocities = np.asarray(velocities, dtype=float)
        if (times.ndim != 1 or times.shape[0] < 2 or positions.shape != (times.shape[0],
                                                                         self._count)
                or velocities.shape != positions.shape):
            return self._reject(
                f'plan of shape {positions.shape} for {self._count} joints', deactivate=False)
        if not (np.isfinite(times).all() and np.isfinite(positions).all()
                and np.isfinite(velocities).all()):
            return self._reject('plan not finite', deactivate=False)
        if times.shape[0] > 1 and not (np.diff(times) > 0.0).all():
            return self._reject('plan times not strictly increasing', deactivate=False)
        if times[-1] < self._sample_time:
            return self._reject(
                f'plan ends in the past ({times[-1]:.6f} < {self._sample_time:.6f})',
                deactivate=False)
        if self._pending_plan is not None:
            self._overwritten += 1
        self._pending_plan = plan if isinstance(plan, JointPlan) else JointPlan(
            times, positions, velocities)
        return True

    def _reject(self, reason: str, deactivate: bool) -> bool:
        self._rejected += 1
        self._last_rejection = reason
        if deactivate:
            self._active = False
            self._pending = None
            self._deactivation_reason = reason
            self._deactivations += 1
        return False

    def activate(self):
        """Re-activate the controller, as ``switch_controllers --activate`` does.

        Like the controller's ``on_activate``, it starts with no command: the joints rest where
        they are until the next command.
        """
        self._active = True
        self._pending = None
        self._pending_plan = self._plan = self._written = None
        self._deactivation_reason = None

    def deactivate(self, reason: str = 'deactivated'):
        """Deactivate the controller (to inject a fault); commands are ignored until activated."""
        if self._active:
            self._deactivations += 1
        self._active = False
        self._pending = None
        self._deactivation_reason = reason

    # -- time ---------------------------------------------------------------------------------

    def step(self, at: Optional[float] = None) -> bool:
        """One update of the driver, ``dt`` after the previous; ``True`` when it applied a command.

        With a command, the position becomes it and the velocity is the step's backward
        difference; without one (or inactive), the position is held and the velocity is zero
        (see the module). The
        applied position goes to the driver's view.

        Args:
            at: the sampling time of this update (the stamp of the states it produces), s;
                default ``start_time + steps * dt`` (the hardware's own clock).
        """
        self._steps += 1
        if self.command_interface == TRAJECTORY:
            return self._trajectory_step(at)
        cmd = self._pending
        self._pending = None
        if cmd is not None:
            q = cmd.copy()
            dq = (q - self._q) / self._dt   # the mock's backward difference, an encoder's
            self._applied += 1
        else:
            q, dq = self._q, self._zero
            self._held += 1
        q.setflags(write=False)
        if dq is not self._zero:
            dq.setflags(write=False)
        self._q, self._dq = q, dq
        self._history.append((q, dq))
        self._sample_time = (self._start_time + self._steps * self._dt if at is None
                             else float(at))
        if self._monitor is not None:
            self._monitor.update(q)
        return cmd is not None

    def _trajectory_step(self, at: Optional[float]) -> bool:
        """One update of joint_trajectory_controller on the mock (see the module)."""
        self._sample_time = (self._start_time + self._steps * self._dt if at is None
                             else float(at))
        if self._written is not None:
            q, dq = self._written
        else:
            q, dq = self._q, self._zero
        took = self._pending_plan is not None and self._active
        if took:
            self._plan, self._pending_plan = self._pending_plan, None
        if self._plan is not None and self._active:
            q_next, dq_next, _ = hermite(self._plan, self._sample_time + self._dt)
            self._written = (q_next, dq_next)
            self._applied += 1
        else:
            self._written = None
            self._held += 1
        q = np.array(q, dtype=float)
        dq = np.array(dq, dtype=float)
        q.setflags(write=False)
        dq.setflags(write=False)
        self._q, self._dq = q, dq
        self._history.append((q, dq))
        if self._monitor is not None:
            self._monitor.update(q)
        return took

    # -- the measurement ----------------------------------------------------------------------

    def joint_state(self, stamp: Optional[float] = None) -> JointStateSample:
        """The measured joint state, names in alphabetical order.

        The state is ``latency_steps`` steps old (the initial state until that many steps have
        passed), with the configured noise drawn from the seeded generator.

        Args:
            stamp: its stamp, s; default the sampling time of the latest update
                (:attr:`sample_time`).
        """
        if stamp is None:
            stamp = self._sample_time
        q, dq = self._history[0]
        q = q[self._to_state_order]
        dq = dq[self._to_state_order]
        if self._noise_std > 0.0:
            q += self._rng.normal(0.0, self._noise_std, self._count)
        if self._velocity_noise_std > 0.0:
            dq += self._rng.normal(0.0, self._velocity_noise_std, self._count)
        return JointStateSample(stamp=float(stamp), names=self._state_names, position=q,
                                velocity=dq)

    # -- inspection ---------------------------------------------------------------------------

    @property
    def active(self) -> bool:
        """Whether the controller accepts commands."""
        return self._active

    @property
    def running_plan(self):
        """The plan the trajectory controller plays (``None`` before the first)."""
        return self._plan

    @property
    def deactivation_reason(self) -> Optional[str]:
        """Why the controller was deactivated, or ``None`` while active."""
        return self._deactivation_reason

    @property
    def last_rejection(self) -> Optional[str]:
        """The reason the latest refused command was refused (``None`` if none was)."""
        return self._last_rejection

    @property
    def position(self) -> np.ndarray:
        """The true (noise- and latency-free) positions, command order, read-only."""
        return self._q

    @property
    def velocity(self) -> np.ndarray:
        """The true velocities, command order, read-only."""
        return self._dq

    @property
    def joint_names(self):
        """Joint names in the command order."""
        return self._names

    @property
    def state_names(self):
        """Joint names in the order of :meth:`joint_state` (alphabetical)."""
        return self._state_names

    @property
    def dt(self) -> float:
        """Step length, seconds."""
        return self._dt

    @property
    def time(self) -> float:
        """Simulated time since the start, ``steps * dt`` seconds."""
        return self._steps * self._dt

    @property
    def sample_time(self) -> float:
        """The sampling time of the latest update (``start_time`` before the first), s."""
        return self._sample_time

    @property
    def driver_view(self) -> Optional[DriverView]:
        """The driver's view of the positions applied so far; ``None`` when not monitored."""
        return None if self._monitor is None else self._monitor.view

    @property
    def stats(self) -> FakeHardwareStats:
        """Counters of the run so far."""
        return FakeHardwareStats(self._steps, self._applied, self._held, self._rejected,
                                 self._overwritten, self._deactivations)
