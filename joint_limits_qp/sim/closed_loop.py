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

"""The closed loop in simulated time: :class:`ControlLoop` driving :class:`FakeHardware`.

Each tick at ``t_k = k dt`` (the controller's period):

1. the fake hardware publishes its joint state (alphabetical names, as the UR driver does);
2. the control loop steps with it (and the goal sent this tick, if any);
3. its command goes to the fake hardware: with ``command_interface='position'`` the position
   (forward_position_controller), with ``'trajectory'`` the step's plan with its braking
   continuation (:class:`~joint_limits_qp.streaming.PlanStream`, joint_trajectory_controller);
4. the fake hardware's next update applies the newest command that reached it.

With a :class:`~joint_limits_qp.sim.latency.Latency` the commands travel with delays, losses
and the controller's stalls, and the updates jitter; without one every command is in time for
the next update (lockstep).

Everything the ROS node would publish is recorded to an optional
:class:`~joint_limits_qp.bag.McapRecorder`: ``/joint_states`` and the command every tick,
the goals when sent, the bounds every tick and ``/diagnostics`` every ``diagnostics_period``
(and whenever the status changes or a warning appears). The trajectories are kept in memory
for the summary and the figure (:class:`Trace`).
"""

from dataclasses import dataclass
import math
import time
from typing import List, Optional, Sequence

import numpy as np

from .latency import Latency, Wire
from ..config import Waypoint
from ..control_loop import ControlLoop, diagnostic_level, StepResult
from ..errors import InvalidParameterError, InvalidStateError
from ..harness.fake_hardware import FakeHardware
from ..harness.goal_sequence import ACCEPT_TIMEOUT, GoalOutcome, GoalSequence
from ..interfaces.state import PoseGoal
from ..streaming import JointPlan, PlanStream, POSITION, TRAJECTORY


@dataclass
class Trace:
    """Per-tick arrays of a run (controller joint order), filled by :class:`Simulator`.

    ``q`` and ``dq`` are the fake hardware's true state after the tick; ``ddq`` the commanded
    acceleration of the tick; ``position_error`` (m) and ``orientation_error`` (rad) the norms
    of the loop's tracking error (reference against the commanded pose); times in seconds,
    computation times in microseconds.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    step_time_us: np.ndarray
    solve_time_us: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    status: List[str]


class Simulator:
    """Controller + fake hardware at the controller's rate, recorded.

    Args:
        loop: the control loop.
        hardware: the fake hardware (same joint names, same ``dt``).
        recorder: an open :class:`~joint_limits_qp.bag.McapRecorder`, or ``None``.
        diagnostics_period: seconds between ``/diagnostics`` messages.
        capacity: ticks to preallocate (grows when exceeded).
        latency: the controller's output (:class:`~joint_limits_qp.sim.latency.Latency`);
            ``None``: lockstep.
        margin: the trajectory interface's latency margin, s
            (:class:`~joint_limits_qp.streaming.PlanStream`).

    The command interface is the hardware's (``hardware.command_interface``).

    Raises:
        InvalidParameterError: the loop and the hardware disagree on joints or period.
    """

    def __init__(self, loop: ControlLoop, hardware: FakeHardware, recorder=None,
                 diagnostics_period: float = 0.1, capacity: int = 20000,
                 latency: Optional[Latency] = None, margin: float = 0.004):
        if tuple(hardware.joint_names) != tuple(loop.joint_names):
            raise InvalidParameterError(
                f"hardware joints {list(hardware.joint_names)} differ from the controller's "
                f'{list(loop.joint_names)}')
        if not math.isclose(hardware.dt, loop.dt, rel_tol=1e-12):
            raise InvalidParameterError(
                f'hardware dt {hardware.dt} differs from the controller dt {loop.dt}')
        self.loop = loop
        self.hardware = hardware
        self.recorder = recorder
        self.dt = loop.dt
        self.k = 0
        self.command_interface = getattr(hardware, 'command_interface', POSITION)
        self.stream = (PlanStream(loop.limits, loop.dt, margin, jerk=loop.jerk_limited)
                       if self.command_interface == TRAJECTORY else None)
        self.wire = Wire(latency if latency is not None else Latency())
        self._lockstep = self.wire.latency.lockstep
        self._stalled_goal: Optional[PoseGoal] = None
        #: Ticks whose step the controller did not run (a stall, or ahead of its plan).
        self.steps_missed = 0
        #: The plan the last tick published (the trajectory interface), or ``None``.
        self.last_plan: Optional[JointPlan] = None
        self._diagnostics_every = max(1, round(diagnostics_period / self.dt))
        self._last_status = None
        n = loop.n
        self._n = n
        self._size = 0
        self._arrays = {name: np.empty((capacity, n)) for name in
                        ('q', 'dq', 'ddq', 'lower', 'upper')}
        self._scalars = {name: np.empty(capacity) for name in
                         ('t', 'step_time_us', 'solve_time_us', 'position_error',
                          'orientation_error')}
        self._status: List[str] = []
        self._last_result: Optional[StepResult] = None
        self.wall_time = 0.0

    @property
    def t(self) -> float:
        """The simulated time of the next tick, s."""
        return self.k * self.dt

    def _grow(self):
        for store in (self._arrays, self._scalars):
            for name, array in store.items():
                store[name] = np.concatenate((array, np.empty_like(array)))

    def tick(self, goal: Optional[PoseGoal] = None) -> StepResult:
        """One controller period: measure, step the loop, command, integrate, record.

        During a stall of the latency model the loop does not step: the result is the
        previous one, and a goal sent then goes with the next step.
        """
        start = time.perf_counter()
        t = self.t
        hardware = self.hardware
        lockstep = self._lockstep
        measured = hardware.joint_state(t) if lockstep else hardware.joint_state()
        if self._stalled_goal is not None and goal is None:
            goal, self._stalled_goal = self._stalled_goal, None
        result = plan = None
        self.last_plan = None
        if self.wire.latency.stalled(t):
            self._stalled_goal = goal
        elif self.stream is not None:
            planned = self.stream.step(self.loop, t, measured, goal)
            result, plan = planned.result, planned.plan
            if plan is not None:
                self.wire.send(t, plan)
                self.last_plan = plan
        else:
            result = self.loop.step(t, measured, goal)
            if result.command is not None:
                self.wire.send(t, result.command)
        if result is None:          # no step this tick
            self.steps_missed += 1
            result = self._last_result if self._last_result is not None else StepResult(
                t=t, status='waiting')
        else:
            self._last_result = result
        update = math.inf if lockstep else self.wire.update_time(self.k + 1, self.dt)
        for message in self.wire.deliver(update):
            if self.stream is not None:
                hardware.plan(message)
            else:
                hardware.command(message)
        if lockstep:
            hardware.step()
        else:
            hardware.step(update)
        recorder = self.recorder
        if recorder is not None:
            recorder.write_joint_state(t, measured)
            if goal is not None and self._stalled_goal is None:
                recorder.write_goal(t, goal)
            if plan is not None:
                recorder.write_trajectory(t, plan, self.loop.joint_names)
            elif result.command is not None and self.stream is None and result.t == t:
                recorder.write_command(t, result.command)
            # /diagnostics comes with the bounds; between them the bounds come alone.
            if (self.k % self._diagnostics_every == 0 or result.warnings
                    or result.status != self._last_status):
                self._write_diagnostics(t, result)
            elif result.lower is not None:
                recorder.write_bounds(t, result.lower, result.upper)
        self._last_status = result.status
        self._store(t, result)
        self.k += 1
        self.wall_time += time.perf_counter() - start
        return result

    def _write_diagnostics(self, t, result: StepResult):
        if result.lower is None:     # waiting: no bounds to report yet
            return
        level = diagnostic_level(result.status)
        extra = {'goal_active': result.goal_active, 'goal_reached': result.goal_reached,
                 'step_time_us': result.step_time_us}
        if result.warnings:
            extra['warnings'] = ' | '.join(result.warnings)
        self.recorder.write_diagnostics(t, result.method, result.solve_time_us, result.lower,
                                        result.upper, status=result.status, extra=extra,
                                        level=level)

    def _store(self, t, result: StepResult):
        i = self._size
        if i == self._scalars['t'].shape[0]:
            self._grow()
        arrays, scalars = self._arrays, self._scalars
        arrays['q'][i] = self.hardware.position
        arrays['dq'][i] = self.hardware.velocity
        if result.acceleration is not None:
            arrays['ddq'][i] = result.acceleration
            arrays['lower'][i] = result.lower
            arrays['upper'][i] = result.upper
        else:
            for name in ('ddq', 'lower', 'upper'):
                arrays[name][i] = math.nan
        scalars['t'][i] = t
        scalars['step_time_us'][i] = result.step_time_us
        scalars['solve_time_us'][i] = result.solve_time_us
        error = result.tracking_error
        if error is not None:
            scalars['position_error'][i] = math.sqrt(error[:3].dot(error[:3]))
            scalars['orientation_error'][i] = math.sqrt(error[3:].dot(error[3:]))
        else:
            scalars['position_error'][i] = scalars['orientation_error'][i] = math.nan
        self._status.append(result.status)
        self._size = i + 1

    def trace(self) -> Trace:
        """The run so far, as arrays (copies)."""
        size = self._size
        return Trace(
            t=self._scalars['t'][:size].copy(), q=self._arrays['q'][:size].copy(),
            dq=self._arrays['dq'][:size].copy(), ddq=self._arrays['ddq'][:size].copy(),
            lower=self._arrays['lower'][:size].copy(),
            upper=self._arrays['upper'][:size].copy(),
            step_time_us=self._scalars['step_time_us'][:size].copy(),
            solve_time_us=self._scalars['solve_time_us'][:size].copy(),
            position_error=self._scalars['position_error'][:size].copy(),
            orientation_error=self._scalars['orientation_error'][:size].copy(),
            status=list(self._status))

    def run_sequence(self, sequence: GoalSequence) -> List[GoalOutcome]:
        """Run the goals of ``sequence`` to its end, as the ``pick_and_place`` node sends them.

        One data path with the node: after each step the loop's status goes to
        :meth:`GoalSequence.on_status` when it changed or a goal was taken (the node's latched
        status topic) and
        :meth:`GoalSequence.tick` decides at the step's time, with ``send_at`` the next
        step's: the goal it hands out (stamped then) goes with that step. The first goal
        goes with the first step, with the first joint state (``sequence`` is made with
        ``wait_for_ready=False``: the simulated controller is up from the start). Each
        outcome's ``position_error`` / ``orientation_error`` is that of the hardware's
        position when the sequence moves on from it (NaN while the loop took no goal).

        Returns:
            ``sequence.outcomes``: one :class:`GoalOutcome` per goal sent.

        Raises:
            InvalidParameterError: ``sequence`` waits for a ready status.
        """
        if sequence.wait_for_ready:
            raise InvalidParameterError(
                'the simulator sends the first goal with its first step: make the '
                'GoalSequence with wait_for_ready=False')
        outcomes = sequence.outcomes
        goal, _ = sequence.tick(self.t, send_at=self.t)
        measured = 0            # outcomes whose final errors are filled in
        while not sequence.done:
            taken = self.loop.goals_accepted
            result = self.tick(goal)
            # As the node publishes it: on a change, and again for a goal taken while tracking.
            if result.status != sequence.status or self.loop.goals_accepted != taken:
                sequence.on_status(result.status, result.t)
            goal, _ = sequence.tick(result.t, send_at=self.t)
            finished = len(outcomes) if sequence.done else len(outcomes) - 1
            for outcome in outcomes[measured:finished]:
                try:
                    outcome.position_error, outcome.orientation_error = self.loop.goal_error(
                        self.hardware.position)
                except InvalidStateError:
                    pass    # the loop took no goal yet (it refused this one): NaN, unmeasured
            measured = max(measured, finished)
        return outcomes

    def run_goals(self, goals: Sequence, timeout: float, settle_time: float = 0.0,
                  names: Optional[Sequence[str]] = None,
                  accept_timeout: float = ACCEPT_TIMEOUT) -> List[GoalOutcome]:
        """Send each goal once the previous one is reached (held ``settle_time`` s).

        :meth:`run_sequence` with a :class:`GoalSequence` of these goals: a goal not reached
        within ``timeout`` s is given up and the next is sent; one not accepted within
        ``accept_timeout`` s ends the run; one dropped by the loop (``stopping``, ``error``) is
        sent again once it holds (:data:`~joint_limits_qp.harness.goal_sequence.RESENDS` times).

        Args:
            goals: :class:`~joint_limits_qp.interfaces.state.PoseGoal` s, all in one frame (their
                ``stamp`` is replaced by the send time).
            timeout: longest wait for one goal, s.
            settle_time: how long the loop must report the goal reached before the next.
            names: a name per goal, for the outcomes.
            accept_timeout: longest wait for the loop to take a goal, s.

        Returns:
            One :class:`GoalOutcome` per goal sent.

        Raises:
            InvalidParameterError: goals in more than one frame, no goals, a bad time.
        """
        names = list(names) if names is not None else [f'goal_{i}' for i in range(len(goals))]
        frames = {goal.frame_id for goal in goals}
        if len(frames) > 1:
            raise InvalidParameterError(f'goals in more than one frame: {sorted(frames)}')
        waypoints = [Waypoint(name, np.asarray(goal.position, dtype=float),
                              np.asarray(goal.quaternion_xyzw, dtype=float))
                     for name, goal in zip(names, goals, strict=True)]
        sequence = GoalSequence(waypoints, frames.pop() if frames else '', accept_timeout,
                                timeout, settle_time, wait_for_ready=False)
        return self.run_sequence(sequence)


__all__ = ['GoalOutcome', 'GoalSequence', 'Simulator', 'Trace']
