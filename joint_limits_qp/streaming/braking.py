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
  committed step. Its three phases in closed form, the states summed over the steps
  (~0.2 ms a plan here; stepping the policy took ~3 ms).

The knots lie wherever some joint's acceleration changes, with positions and velocities, so the
cubic Hermite segments of joint_trajectory_controller reproduce it exactly
(:mod:`~joint_limits_qp.streaming.plan`). A last knot, ``rest_hold`` after the arm comes to
rest, repeats the rest position: a plan always ends in the future, at rest.
"""

import numpy as np

from .plan import JointPlan
from ..limits.viability_jerk import g_inverse, g_of, stop_phases, target_acceleration

#: Knots of the stop without a jerk limit closer than this (s) are merged.
KNOT_GAP = 1e-7
#: Steps of the jerk-limited stop at most (a stop from the velocity limit takes
#: ``dq_max / (ddq_max dt)`` steps plus two ramps: hundreds).
MAX_JERK_ITERATIONS = 100000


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
    times, positions, velocities = braking_knots(q, dq, limits, dt, ddq, jerk, coast)
    times = np.append(times, times[-1] + rest_hold) + t0
    positions = np.vstack((positions, positions[-1:]))
    velocities = np.vstack((velocities, np.zeros((1, positions.shape[1]))))
    return JointPlan(times, positions, velocities)


def braking_knots(q, dq, limits, dt: float, ddq=None, jerk: bool = False, coast: float = 0.0):
    """:func:`braking_plan`'s knots before its rest knot: times from the state (s), states.

    ``(times, positions, velocities)``, ``times[0] == 0``; the arguments as
    :func:`braking_plan`'s. The plan is these knots shifted by ``t0`` and the rest knot
    ``rest_hold`` after the last (the stream assembles its plans from them in one allocation).
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    if jerk and limits.dddq_max is not None:
        steps, positions, velocities = _jerk_knots(
            q, dq, np.zeros_like(q) if ddq is None else np.asarray(ddq, dtype=float),
            limits, dt)
        return steps * dt, positions, velocities
    return _knots(q, dq, limits, dt, coast)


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
    """The jerk-limited policy's stop in closed form: knots (in steps) and their states.

    Per joint the policy's accelerations are three phases (the module of ``viability_jerk``):
    the ramp ``a_0 - j`` for ``n_r`` steps, the hold at the limit for ``n_h``, the ramp back
    ``-s, -s + 1, ...`` for ``ceil(s)`` steps to rest (in units of ``d = dddq_max dt``; its
    mirror image where the velocity left for it is negative, and all of it mirrored where the
    stop begins by ramping up), equal to the policy stepped to 1e-12 d (tested); the states
    follow by summing (1)-(2) over the steps. A knot where some joint's
    change of acceleration per step changes: within a ramp the acceleration changes by the same
    amount every step, and the Hermite segment through the ramp's ends (exact discrete states)
    is within ``n d dt^2 / 24`` of the steps' parabolas for a ramp of ``n`` steps (2e-7 rad for
    the UR5e's 12-step ramps, tested); at the knots it is exact.
    """
    step = limits.dddq_max * dt                  # d: the largest change of acceleration a step
    u = dq / (dt * step)
    a = np.asarray(ddq, dtype=float) / step
    down = target_acceleration(u) <= a
    sign = np.where(down, 1.0, -1.0)
    beta = np.where(down, -limits.ddq_min, limits.ddq_max) / step
    n_r, _, n_h, u_m = stop_phases(sign * u, sign * a, beta, g_of(beta))
    s = g_inverse(np.abs(u_m))                   # the ramp back removes u_m, of either sign
    back = np.where(u_m < 0.0, 1.0, -1.0)
    total = n_r + n_h + np.ceil(s)
    steps = int(min(float(total.max()), MAX_JERK_ITERATIONS)) if total.size else 0
    if steps == 0:
        return (np.array([0.0, 1.0]), np.vstack((q, q)), np.vstack((dq, np.zeros_like(dq))))
    k = np.arange(1.0, steps + 1.0)[:, None]
    alpha = sign * np.where(k <= n_r, sign * a - k, np.where(
        k <= n_r + n_h, -beta, np.where(k <= total, back * (s - (k - n_r - n_h - 1.0)), 0.0)))
    acceleration = alpha * step                  # (steps, n), SI
    velocity = dq + dt * np.cumsum(acceleration, axis=0)
    before = np.vstack((dq, velocity[:-1]))
    position = q + dt * np.cumsum(before + (0.5 * dt) * acceleration, axis=0)
    velocity[-1] = 0.0                           # at rest (the ramp back removes u exactly)
    # Knots: the start, the steps after which some joint's change of acceleration changes, the end.
    change = np.diff(np.vstack((a * step, acceleration)), axis=0)
    bends = np.flatnonzero(np.abs(np.diff(change, axis=0)).max(axis=1) > 1e-9 * step.max()) + 1
    knots = np.unique(np.concatenate(([0], bends, [steps])))
    positions = np.vstack((q, position))[knots]
    velocities = np.vstack((dq, velocity))[knots]
    return knots.astype(float), positions, velocities


__all__ = ['braking_knots', 'braking_plan', 'MAX_JERK_ITERATIONS']
