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

r"""The braking continuation: from a commanded state to rest, inside every limit, as knots.

Every plan the controller streams ends with this: what the arm does if no later plan arrives.
It is the stop that the bounds plan for, in the discrete time of the control loop (the
acceleration held over each period ``dt``, eqs. (1)-(2)), each joint on its own:

- **without a jerk limit**, each joint decelerates at its acceleration limit :math:`A` (the
  limit against the motion) until it is at rest, :math:`|\dot q| / A` later, in continuous time:
  the stop :math:`q + \dot q |\dot q| / (2 A)`, the shortest there is within the acceleration
  limits. (Not the loop's braking step in discrete time, ``clip(-dq/dt, ...)``, whose last,
  partial step brakes less and stops up to :math:`A\,dt^2/8` farther: 2.5e-6 rad past the limit
  from the boundary of invariance's viable set at 1 ms, found by the property test.) So from a
  state the viability bounds (Appendix, eqs. (33)-(36); Del Prete 2018) or the invariance bounds
  with ``p = 1`` (Algorithms 4-5) keep viable, the continuation stays inside the position limits
  (tested at 1-32 ms); from a state the other methods leave unviable it passes the limit by as
  little as any braking within the acceleration limits can. Its velocity only shrinks, so it is
  inside the velocity limits from any state inside them. One knot a joint, where it comes to
  rest, in closed form. With ``coast`` each joint first keeps its velocity for up to that long,
  as far as its braking still fits before the limit (the trajectory interface's plans: a late
  message then costs the arm nothing but the acceleration it did not get, instead of a braking
  that the next plan must recover from); one more knot a joint.
- **with a jerk limit** (``viability_jerk``), the braking policy :math:`\pi` of
  :mod:`~joint_limits_qp.limits.viability_jerk`: the acceleration ramps by at most
  :math:`\dddot q_M dt` a step towards the braking acceleration, holds at the limit, and ramps
  back to zero at rest. Its stop is the one the jerk-limited viable set is defined by, so from a
  viable state it keeps every limit, the jerk included, also across the join with the
  committed step. A knot every step while some joint ramps; the holds are jumped over in
  closed form.

The knots lie wherever some joint's acceleration changes, with positions and velocities, so the
cubic Hermite segments of joint_trajectory_controller reproduce it exactly
(:mod:`~joint_limits_qp.streaming.plan`). A last knot, ``rest_hold`` after the arm comes to
rest, repeats the rest position: a plan always ends in the future, at rest.
"""

import math

import numpy as np

from .plan import JointPlan
from ..limits.viability_jerk import g_of, target_acceleration

#: Knots of the stop without a jerk limit closer than this (s) are merged.
KNOT_GAP = 1e-7
#: Steps of the jerk-limited stop after which the continuation gives up refining (a stop from
#: the velocity limit takes ``dq_max / (ddq_max dt)`` steps plus two ramps: hundreds).
MAX_JERK_ITERATIONS = 4000


def braking_plan(t0: float, q, dq, limits, dt: float, ddq=None, jerk: bool = False,
                 rest_hold: float = 1.0, coast: float = 0.0) -> JointPlan:
    """The braking continuation from ``(q, dq)`` at time ``t0`` (see the module).

    Args:
        t0: the time of the state, s.
        q: positions, rad.
        dq: velocities, rad/s (inside the velocity limits).
        limits: the enforced :class:`~joint_limits_qp.limits.base.JointLimits`.
        dt: the control period, s.
        ddq: the acceleration of the step that ended at ``t0`` (the jerk limit starts from it).
        jerk: brake within ``limits.dddq_max`` too.
        rest_hold: s from the moment every joint is at rest to the plan's last knot.
        coast: without a jerk limit, s for which each joint first keeps its velocity, as far
            as it can and still brake before its position limit (none where it cannot).

    Returns:
        A :class:`~joint_limits_qp.streaming.plan.JointPlan` from ``t0``.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    if jerk and limits.dddq_max is not None:
        steps, positions, velocities = _jerk_knots(
            q, dq, np.zeros_like(q) if ddq is None else np.asarray(ddq, dtype=float),
            limits, dt)
        times = steps * dt
    else:
        times, positions, velocities = _knots(q, dq, limits, dt, coast)
    times = np.append(times, times[-1] + rest_hold) + t0
    positions = np.vstack((positions, positions[-1:]))
    velocities = np.vstack((velocities, np.zeros((1, q.shape[0]))))
    return JointPlan(times, positions, velocities)


def _knots(q, dq, limits, dt, coast=0.0):
    """The stop at the acceleration limits, in continuous time: knots (s) and their states."""
    magnitude = np.abs(dq)
    up = dq > 0.0
    braking = np.where(up, -limits.ddq_min, limits.ddq_max)     # A, against the motion
    duration = magnitude / braking               # of each joint's braking
    half_stop = 0.5 * magnitude * duration       # its braking distance
    # The coast: up to `coast` s at the velocity, while the room to the limit ahead still
    # holds the braking distance after it (none where it does not: braking at once).
    if coast > 0.0:
        room = np.where(up, limits.q_max - q, q - limits.q_min) - half_stop
        moving = magnitude > 0.0
        held = np.where(moving, np.minimum(np.maximum(room, 0.0), coast * magnitude)
                        / np.where(moving, magnitude, 1.0), 0.0)
    else:
        held = np.zeros_like(q)
    stop = held + duration                      # each joint's stop time
    # Knots closer than KNOT_GAP merge into the later (a message's nanoseconds could not tell
    # them apart, and the cubic of so short a segment is rounding): a joint then comes to rest
    # less than KNOT_GAP before its knot, a position error below A KNOT_GAP^2 (2e-13 rad).
    times = _merged(np.sort(np.concatenate(([0.0], held, stop))))
    if times.shape[0] == 1:
        times = np.array([0.0, dt])            # at rest: one period of rest
    tt = times[:, None]
    a = np.where(up, -braking, braking)
    s = np.minimum(np.maximum(tt - held, 0.0), duration)     # time into the braking
    positions = q + dq * (np.minimum(tt, held) + s) + 0.5 * a * s * s
    velocities = dq + a * s
    at_rest = tt >= stop
    positions = np.where(at_rest, q + dq * held + np.copysign(half_stop, dq), positions)
    velocities[at_rest] = 0.0
    return times, positions, velocities


def _merged(times):
    """Sorted knot times without those within KNOT_GAP before the next kept one (0 kept)."""
    if times.shape[0] < 2:
        return times
    if np.count_nonzero(np.diff(times) <= KNOT_GAP) == 0:
        return times
    kept = [float(times[-1])]
    for value in times[-2:0:-1].tolist():
        if kept[-1] - value > KNOT_GAP:
            kept.append(value)
    if kept[-1] <= KNOT_GAP:
        kept.pop()                            # a stop at the start merges into it
    kept.append(0.0)
    return np.array(kept[::-1])


def _jerk_knots(q, dq, ddq, limits, dt):
    """The jerk-limited policy's stop, stepped, holds jumped over: knots (in steps), states.

    A knot where some joint's change of acceleration per step changes: within a ramp the
    acceleration changes by the same amount every step, and the Hermite segment through the
    ramp's ends (exact discrete states) is within ``n d dt^2 / 24`` of the steps' parabolas for
    a ramp of ``n`` steps (``d = dddq_max dt``; 2e-7 rad for the UR5e's 12-step ramps, tested);
    at the knots it is exact.
    """
    step = limits.dddq_max * dt                  # d: the largest change of acceleration a step
    low, high = limits.ddq_min, limits.ddq_max
    unit_v = dt * step
    beta_down = -low / step                      # the hold levels, in units of d
    beta_up = high / step
    g_down, g_up = g_of(beta_down), g_of(beta_up)
    # Rounding leaves the ramp back a hair from rest: below these a joint is at rest (a
    # position error below dq_tiny dt, 1e-11 rad at 2 ms).
    dq_tiny = 1e-9 * np.maximum(limits.dq_max, -limits.dq_min)
    a_tiny = 1e-9 * step
    steps = [0]
    positions = [q.copy()]
    velocities = [dq.copy()]
    k = 0
    a_prev = np.where(np.abs(ddq) <= a_tiny, 0.0, ddq)
    change_prev = None
    for _ in range(MAX_JERK_ITERATIONS):
        resting = (np.abs(dq) <= dq_tiny) & (a_prev == 0.0)
        if np.count_nonzero(resting) == resting.shape[0]:
            break
        target = step * target_acceleration(dq / unit_v)
        a = np.minimum(np.maximum(np.minimum(np.maximum(target, low), high), a_prev - step),
                       a_prev + step)
        a = np.where((np.abs(a) <= a_tiny) | ((np.abs(dq) <= dq_tiny) & (np.abs(a) <= step)),
                     0.0, a)
        # How many steps every joint keeps this acceleration: a joint holding at its limit
        # until its velocity comes down to G(beta), a joint at rest for ever, others one.
        u = np.abs(dq) / unit_v
        holding_down = (a == low) & (a_prev == low) & (dq > 0.0)
        holding_up = (a == high) & (a_prev == high) & (dq < 0.0)
        hold = np.where(holding_down, np.floor((u - g_down) / beta_down),
                        np.where(holding_up, np.floor((u - g_up) / beta_up), 1.0))
        hold = np.where(resting, math.inf, np.maximum(hold, 1.0))
        m = int(min(float(hold.min()), MAX_JERK_ITERATIONS))
        span = m * dt
        q = q + dq * span + 0.5 * a * span * span
        dq = dq + a * span
        dq = np.where(np.abs(dq) <= dq_tiny, 0.0, dq)
        k += m
        change = (a - a_prev) if m == 1 else np.zeros_like(a)
        if (change_prev is not None and m == 1 and len(steps) > 1
                and np.count_nonzero(np.abs(change - change_prev) > a_tiny) == 0):
            steps[-1], positions[-1], velocities[-1] = k, q, dq     # the same ramp goes on
        else:
            steps.append(k)
            positions.append(q)
            velocities.append(dq)
        change_prev = change if m == 1 else None
        a_prev = a
    if len(steps) == 1:
        steps.append(1)
        positions.append(q.copy())
        velocities.append(np.zeros_like(q))
    velocities = np.array(velocities)
    velocities[-1] = 0.0          # at rest (or MAX_JERK_ITERATIONS steps on, which no stop takes)
    return np.array(steps, dtype=float), np.array(positions), velocities


__all__ = ['MAX_JERK_ITERATIONS', 'braking_plan']
