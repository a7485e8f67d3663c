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

r"""The trajectory command interface: each step a plan that a late message cannot break.

With ``forward_position_controller`` the driver applies the newest position at each update and
*holds* the last one when the controller's command for that update is late: a velocity step to
zero in 2 ms, then a catch-up; above ``dq_max dt`` a UR makes a protective stop. With
joint_trajectory_controller (JTC; the UR driver's ``scaled_joint_trajectory_controller`` takes
the same message) the controller streams instead, every step, a plan
(:class:`~joint_limits_qp.streaming.plan.JointPlan`) that holds

1. what is already committed: the previous plan from now up to the commanded state;
2. the step's new commanded state, one period later (the control loop's eqs. (1)-(2));
3. the braking continuation from there to rest inside every limit
   (:mod:`~joint_limits_qp.streaming.braking`), and a rest point a second later. Each joint
   first keeps its velocity for up to :data:`COAST` s where its braking still fits before
   its limit: a step a few periods late then finds the arm where the QP would have had it
   but for the acceleration, instead of braked (measured on the mock: without the coast a
   loaded machine's late callbacks braked the arm so often that a goal took 11.5 s instead of
   8). The last plan a controller sends when it stops (:meth:`PlanStream.stop`) brakes at once.

JTC samples the newest plan at each update's time plus one period, so a plan that arrives late
or never means "go on along the last plan, which brakes", never "hold".

**Timing.** The commanded state of step ``k`` belongs to a time :math:`T_k` on the plan's clock
(the controller manager's: the node's clock), and each step advances :math:`T` by one period.
JTC's update at time :math:`u` writes the plan at :math:`u + dt`, so a plan published at
:math:`t` can change nothing before :math:`t + dt` (the update after :math:`t` samples at least
that); the *lead* :math:`T - t` says how much time the message has. It is kept between
:math:`dt` and :math:`2\,dt + 2m` (:math:`m` the latency margin) and set to :math:`dt + m`
where it starts or falls out of that window:

- *on time*, :math:`dt \le T - t \le 2\,dt + 2m`: the plan goes on from the commanded state.
  A message that reaches JTC within :math:`T - t - dt` of its publication (at least :math:`m`
  once re-anchored) changes nothing already played; with :math:`m = 0` the command is as early
  as the position interface's (the update after the step writes it). The window is wider than
  one period because the steps follow the joint states, whose callbacks jitter by more than
  that on a loaded machine: re-anchoring at every jitter would brake the arm again and again;
- *late*, :math:`T - t < dt` (the step itself came late: a stall, a slow callback): JTC has
  played the previous plan, whose continuation brakes from :math:`T`, past :math:`T`. The new
  plan takes over at the first period :math:`T' = T + j\,dt \ge t + dt + m` from the state the
  previous plan has *there* (JTC's cubic at :math:`T'`), and the loop continues from that state
  (:meth:`~joint_limits_qp.control_loop.ControlLoop.continue_from`). Nothing already played
  changes, so there is no jump whatever the stall; after one longer than the plan the arm is at
  the plan's rest point and the new plan starts there, in the future (never "ends in the past");
- *ahead*, :math:`T - t > 2\,dt + 2m` (steps faster than real time: a burst of joint states
  after a delay, watchdog steps): the step is skipped, its plan would only be further ahead.

**A message that arrives later than the margin** (after it was published: the network, the
controller manager's executor) finds JTC on the continuation of the last plan it got, and the
messages after it, delivered in order, queue behind it. The joint states tell: each one is
compared with the newest plan around its stamp (:meth:`PlanStream.observe`; the range the plan
covers within :data:`OBSERVE_WINDOW` of the stamp, which the controller manager's wake-up
jitter needs); one that is off it by more than :data:`OBSERVE_TOLERANCE` but on an older plan
says JTC plays that one. Once it has played that plan's continuation for :data:`ADOPT_AFTER`
(its coast: a transport stall, not a message a few periods late, whose followers are already
on their way and would then be the ones that do not fit), the stream takes over from that
continuation as from a late step, so that the plans that arrive once the stall is over join
what was played (the backlog, delivered in order, collapses to its newest in the controller's
one-message buffer). When
JTC has played :math:`\tau` s of that continuation (braking from the state at its start) and
the newest plan arrives before that was seen (which followed the QP from the same state), the
two differ by at most
what two motions from one state with accelerations within the limits can,

.. math::

    |q_{new}(t) - q_{old}(t)| \le (\ddot q_M - \ddot q_m)\,\tau^2 / 2,

and the applied step at the join exceeds the plans' own by at most that. For the UR5e
(:math:`\ddot q_M - \ddot q_m = 10` rad/s^2, 20 for the wrists) that is 2-4e-5 rad one period
past the margin, 0.3-0.6 % of ``dq_max dt``, and ``dq_max dt`` (a protective stop) after 25-35 ms
past it: a margin
covers the delays of the machine, the bound says what one past it costs (tested for 1-20
periods in ``test/test_streaming_stream.py``). A stall of the controller itself is not this
case: the step knows it is late and takes over from the continuation, with no jump at all.
"""

from collections import deque
import math
from typing import NamedTuple, Optional

import numpy as np

from .braking import braking_knots
from .plan import hermite, JointPlan
from ..errors import InvalidParameterError

#: Old knots this close (s) to the start of a new plan are dropped (the start replaces them).
_KNOT_GAP = 1e-6
#: s for which the continuation of a step's plan keeps each joint's velocity (see the module).
COAST = 0.02
#: A joint state is on a plan if within this (rad) of what the plan covers ...
OBSERVE_TOLERANCE = 1e-6
#: ... within this (s) of the state's stamp (the update-time jitter: p99 70-165 us measured).
OBSERVE_WINDOW = 5e-4
#: Plans kept to find the one JTC plays (a second at 500 Hz).
HISTORY = 500
#: s of a plan's continuation played before the stream takes over from it (see the module).
ADOPT_AFTER = COAST
#: How far back (s) the plan the controller manager plays is looked for.
SEARCH_BACK = 0.1
ON_TIME = 'on_time'
LATE = 'late'
AHEAD = 'ahead'
START = 'start'


class Takeover(NamedTuple):
    """Where the next plan starts (see the module).

    Attributes:
        kind: ``start`` (no plan yet), ``on_time``, ``late`` or ``ahead`` (skip the step).
        time: the commanded state's time on the plan's clock, s.
        state: for ``late``, the previous plan's ``(q, dq, ddq)`` at ``time``; the loop
            continues from it.
        periods_late: for ``late``, how many periods the takeover moved.
    """

    kind: str
    time: float
    state: Optional[tuple] = None
    periods_late: int = 0


class PlanStream:
    """The plans of a control loop's steps, for joint_trajectory_controller (see the module).

    Args:
        limits: the enforced :class:`~joint_limits_qp.limits.base.JointLimits` (the
            continuation brakes within them).
        dt: the control period, s.
        margin: the latency margin ``m``, s (>= 0): how late after its publication a plan may
            reach the controller and still change nothing already played; each command is
            that much later than with the position interface.
        jerk: brake within ``limits.dddq_max`` too (the jerk-limited method).
        rest_hold: s from rest to the plan's last knot.
        coast: s for which a step's continuation keeps each joint's velocity first (see the
            module; none with the jerk limit).

    Raises:
        InvalidParameterError: a negative or non-finite margin, coast or rest hold.
    """

    def __init__(self, limits, dt: float, margin: float = 0.004, jerk: bool = False,
                 rest_hold: float = 1.0, coast: float = COAST):
        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0.0):
            raise InvalidParameterError(f'latency margin must be >= 0 s, got {margin!r}')
        if not (isinstance(rest_hold, (int, float)) and math.isfinite(rest_hold)
                and rest_hold > 0.0):
            raise InvalidParameterError(f'rest_hold must be > 0 s, got {rest_hold!r}')
        if not (isinstance(coast, (int, float)) and math.isfinite(coast) and coast >= 0.0):
            raise InvalidParameterError(f'coast must be >= 0 s, got {coast!r}')
        self.coast = float(coast)
        self.limits = limits
        self.dt = float(dt)
        self.margin = float(margin)
        self.jerk = bool(jerk)
        self.rest_hold = float(rest_hold)
        self.plan: Optional[JointPlan] = None
        self.time: Optional[float] = None      # T: the commanded state's time on the plan
        #: Steps that took over late, and the periods they moved the plan by in all.
        self.late_takeovers = 0
        self.periods_late = 0
        #: Steps skipped as ahead of time.
        self.skipped = 0
        #: Joint states that showed the controller manager on an older plan (messages late),
        #: and the times the stream took over from such a plan's continuation.
        self.late_seen = 0
        self.diverged = 0
        self._history = deque(maxlen=HISTORY)   # (plan, end of its committed part)

    @property
    def delay(self) -> float:
        """From a step to the time of its commanded state: one period plus the margin, s."""
        return self.dt + self.margin

    def reset(self):
        """Forget the plan (a new activation): the next step starts a new one."""
        self.plan = None
        self.time = None
        self._history.clear()

    def observe(self, stamp: float, q) -> bool:
        """Check a joint state against the plans: is JTC playing the newest one?

        Args:
            stamp: the state's stamp on the plan's clock, s.
            q: its positions, in the plans' joint order.

        Returns:
            Whether the state showed an older plan's continuation played for
            :data:`ADOPT_AFTER` or more; the stream then goes on from it (the next step takes
            over from it, as a late one does). A state on an older plan is counted in
            :attr:`late_seen` either way.
        """
        if self.plan is None or not self._history:
            return False
        # The common case in one sample: within what the newest plan moves in the window.
        p, v, a = hermite(self.plan, stamp)
        reach = np.abs(v) * OBSERVE_WINDOW + np.abs(a) * (0.5 * OBSERVE_WINDOW ** 2)
        if np.count_nonzero(np.abs(q - p) <= reach + OBSERVE_TOLERANCE) == q.shape[0]:
            return False
        times = stamp + np.array((-OBSERVE_WINDOW, 0.0, OBSERVE_WINDOW))
        if _covers(self.plan, times, q):
            return False
        for plan, committed in reversed(self._history):
            if plan is self.plan or committed > stamp + OBSERVE_WINDOW:
                continue       # it agrees with the newest plan around the stamp
            if committed < stamp - SEARCH_BACK:
                break
            if _covers(plan, times, q):
                self.late_seen += 1
                if stamp - committed < ADOPT_AFTER:
                    return False       # its followers are on their way
                self.plan, self.time = plan, committed
                self.diverged += 1
                return True
        return False

    def takeover(self, t: float) -> Takeover:
        """Where the plan of a step at time ``t`` (the plan's clock) takes over; counts it."""
        if self.plan is None or self.time is None:
            return Takeover(START, t)
        lead = self.time - t
        if lead >= self.dt - 1e-9:
            if lead > 2.0 * (self.dt + self.margin) + 1e-9:
                self.skipped += 1
                return Takeover(AHEAD, self.time)
            return Takeover(ON_TIME, self.time)
        earliest = t + self.delay
        periods = int(math.ceil((earliest - self.time) / self.dt - 1e-9))
        time = self.time + periods * self.dt
        q, dq, ddq = hermite(self.plan, time)
        self.late_takeovers += 1
        self.periods_late += periods
        return Takeover(LATE, time, (q, dq, ddq), periods)

    def commit(self, t: float, takeover: Takeover, state, next_state) -> JointPlan:
        """The plan of a step: the committed past, the new state, the continuation.

        Args:
            t: the step's time (the plan's clock), s: the plan starts there.
            takeover: what :meth:`takeover` returned for this step (not ``ahead``).
            state: ``(q, dq)`` the loop's commanded state at the takeover (the state the
                step started from).
            next_state: ``(q, dq, ddq)`` after the step (the loop's command, velocity and
                acceleration), one period later.

        Returns:
            The new plan (also kept as :attr:`plan`).
        """
        time = takeover.time
        q1, dq1, ddq1 = next_state
        knots = braking_knots(q1, dq1, self.limits, self.dt, ddq=ddq1, jerk=self.jerk,
                              coast=self.coast)
        plan = self._assemble(t, time, (time, *state), time + self.dt, knots)
        self.plan = plan
        self.time = time + self.dt
        self._history.append((plan, self.time))
        return plan

    def _assemble(self, t: float, time: float, anchor, t0: float, knots) -> JointPlan:
        """A plan in one allocation, knot arrays filled in place.

        The previous plan from ``t`` to before ``time``, the ``anchor`` knot ``(time, q, dq)``
        (or ``None``), the continuation's ``knots`` (:func:`~.braking.braking_knots`) from
        ``t0``, and its rest knot.
        """
        rel, cont_q, cont_dq = knots
        old = self.plan
        inside = None
        if old is not None and t < time - _KNOT_GAP:
            inside = np.flatnonzero((old.times > t + _KNOT_GAP) & (old.times < time - _KNOT_GAP))
        p = 0 if inside is None else 1 + inside.shape[0]
        a = p + (anchor is not None)
        k = rel.shape[0]
        n = cont_q.shape[1]
        times = np.empty(a + k + 1)
        positions = np.empty((a + k + 1, n))
        velocities = np.empty((a + k + 1, n))
        if inside is not None:
            times[0] = t
            positions[0], velocities[0], _ = hermite(old, t)
            times[1:p] = old.times[inside]
            positions[1:p] = old.positions[inside]
            velocities[1:p] = old.velocities[inside]
        if anchor is not None:
            times[p], positions[p], velocities[p] = anchor
        # The same arithmetic as braking_plan's (its times + t0, the rest after the last).
        times[a:a + k] = rel + t0
        times[-1] = (rel[-1] + self.rest_hold) + t0
        positions[a:a + k] = cont_q
        positions[-1] = cont_q[-1]
        velocities[a:a + k] = cont_dq
        velocities[-1] = 0.0
        return JointPlan(times, positions, velocities)

    def stop(self, t: float):
        """A last plan for a step at ``t``: the committed past, then braking from there.

        What a controller publishes when it stops streaming (deactivation, shutdown): the arm
        brakes from the commanded state at the first time the plan can take effect, inside
        every limit, and the plan ends at rest; the controller plays it to the end whether or
        not another message ever comes. Forgets the plan (the next step starts anew).

        Returns:
            ``(plan, rest)``: the plan and the time the arm is at rest, s; ``None`` when there
            is no plan to continue.
        """
        if self.plan is None or self.time is None:
            return None
        time = max(self.time, t + self.delay)
        q, dq, ddq = hermite(self.plan, time)
        knots = braking_knots(q, dq, self.limits, self.dt, ddq=ddq, jerk=self.jerk)
        plan = self._assemble(t, time, None, time, knots)
        self.reset()
        return plan, float(plan.times[-2])

    def step(self, loop, t: float, measured=None, goal=None,
             plan_time: Optional[float] = None, twist=None) -> 'PlanStep':
        """One step of a :class:`~joint_limits_qp.control_loop.ControlLoop` and its plan.

        The takeover, the loop's continuation from the plan when late, its step, the plan.
        ``ahead``: no step (``result`` and ``plan`` are ``None``). Before the first valid joint
        state (no command) there is no plan either.

        Args:
            loop: the control loop.
            t: the loop's time (the clock of the joint states), s.
            measured: the joint state, or ``None``.
            goal: a new goal, or ``None``.
            twist: a new twist command, or ``None``.
            plan_time: the same instant on the plan's clock (default ``t``): seconds after an
                origin of the caller's, so that the plan's times keep picoseconds where the
                clock reads 1.7e9 s (a float's resolution there is 0.24 us).
        """
        if plan_time is None:
            plan_time = t
        if measured is not None and self.plan is not None:
            q = loop.measured_positions(measured)
            stamp = getattr(measured, 'stamp', None)
            if q is not None and isinstance(stamp, (int, float)) and math.isfinite(stamp):
                self.observe(stamp + (plan_time - t), q)
        takeover = self.takeover(plan_time)
        if takeover.kind == AHEAD:
            return PlanStep(None, None, takeover)
        if takeover.kind == LATE:
            loop.continue_from(t, *takeover.state)
        state = loop.commanded_state
        result = loop.step(t, measured, goal, twist)
        if result.command is None:
            return PlanStep(result, None, takeover)
        dt = self.dt
        if state is None:      # the loop started at this step: its state before the step
            dq0 = result.velocity - dt * result.acceleration
            state = (result.command - dt * dq0 - (0.5 * dt * dt) * result.acceleration, dq0)
        self.jerk = loop.jerk_limited
        plan = self.commit(plan_time, takeover, state,
                           (result.command, result.velocity, result.acceleration))
        return PlanStep(result, plan, takeover)


def _covers(plan: JointPlan, times, q) -> bool:
    """Whether every joint of ``q`` lies within what ``plan`` covers at ``times``."""
    positions, _, _ = hermite(plan, times)
    low = positions.min(axis=0) - OBSERVE_TOLERANCE
    high = positions.max(axis=0) + OBSERVE_TOLERANCE
    return bool(np.count_nonzero((q >= low) & (q <= high)) == q.shape[0])


class PlanStep(NamedTuple):
    """What :meth:`PlanStream.step` did.

    Attributes:
        result: the loop's :class:`~joint_limits_qp.control_loop.StepResult` (``None`` when
            the step was skipped as ahead).
        plan: the plan to publish, or ``None``.
        takeover: the :class:`Takeover`.
    """

    result: Optional[object]
    plan: Optional[JointPlan]
    takeover: Takeover


__all__ = ['AHEAD', 'COAST', 'LATE', 'ON_TIME', 'PlanStep', 'PlanStream', 'START', 'Takeover']
