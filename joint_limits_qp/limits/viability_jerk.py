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

r"""Jerk-limited discrete-time viability: Del Prete (2018) with a bound on the jerk.

The viability bounds of :mod:`~joint_limits_qp.limits.viability` (Del Prete, RA-L 3(1), 2018,
the Appendix of Testa et al., eqs. (33)-(36)) let the acceleration jump from one limit to the
other between two steps: at a position limit they chatter (bang-bang, unbounded jerk). Here
the state of a joint is ``(q, dq, ddq_prev)`` and the acceleration of step ``k`` must also keep
``|ddq_k - ddq_{k-1}| <= dddq_max dt`` (a jerk limit, the acceleration held over each step).
Writing the jerk limit as a box around ``ddq_{k-1}`` alone is not enough near a limit: braking
now needs time to ramp the acceleration down, so the joint must start braking earlier.

**Units.** With ``h = dt`` and ``d = dddq_max dt`` (the largest change of acceleration in one
step), velocities are measured in ``h d``, accelerations in ``d`` and positions in ``h^2 d``:
``u = dq / (h d)``, ``alpha = ddq / d``, ``x = q / (h^2 d)``. One step, eqs. (1)-(2), is then
``u' = u + alpha``, ``x' = x + u + alpha / 2``; the acceleration limits are ``-beta <= alpha``
(``beta = |ddq_m| / d``) and ``alpha <= ddq_M / d``.

**The stop (time-optimal jerk-limited braking, in discrete time).** From ``u > 0`` the
acceleration that comes to rest by ramping back to zero at the jerk limit is the root
``alpha*(u) = -s`` of

.. math::

    u = G(s) = (M + 1)\left(s - \tfrac{M}{2}\right), \qquad M = \lceil s \rceil - 1,

(the steps ``-s, -s + 1, \dots, -s + M`` then rest: ``u`` is removed exactly, ``M + 1`` steps),
a piecewise-linear increasing function with ``G(s + 1) - G(s) = s + 1``; it inverts in closed
form, ``M = \lceil (\sqrt{1 + 8u} - 1)/2 \rceil - 1``, ``s = (u + M(M+1)/2)/(M+1)``. For
``u < 0`` it is the mirror image, ``alpha*(u) = G^{-1}(-u)``. The *braking policy* is

.. math::

    \pi(u, \alpha_{k-1}) = \operatorname{clip}\left(\operatorname{clip}(\alpha^*(u), -\beta,
        \ddot q_M / d),\ \alpha_{k-1} - 1,\ \alpha_{k-1} + 1\right):

it ramps the acceleration towards the braking acceleration at the jerk limit, holds it at the
acceleration limit, and ramps it back to zero exactly at rest. Along it the velocity never
changes sign once braking has begun (the identity ``G(s + 1) - G(s) = s + 1`` shows that the
ramp never overshoots the ramp back, nor the hold), so the position is monotone up to the stop
and the farthest point is the rest position, with no excursion inside a step. The rest
position, the largest velocity on the way and the lowest point (when the joint first moves
away, ``dq < 0`` with ``ddq > 0``) are closed forms of the numbers of steps of the three
phases: the ramp lasts ``j^* - 1`` steps where ``j^*`` is the first ``j`` with
``u_{j-1} <= u^*(\alpha_0 - j)``, a quadratic ``-j^2 + 2 \alpha_0 j + K_0 <= 0`` once the
ramped acceleration is negative (:func:`stop_summary`); the hold lasts
``\lceil (u_H - G(\beta)) / \beta \rceil`` steps; the ramp back is ``\lceil s \rceil`` steps.

**The viable set** is the set of states ``(q, dq, ddq_prev)`` inside the position and velocity
limits from which the policy's stop stays inside them (at every instant). It is invariant by
construction: the stop from the state after one step of the policy is the rest of the stop
from the state before (a state-feedback policy), so from a viable state the policy's own
acceleration is always admissible and the bounds below are never empty.

**The bounds** for step ``k`` are the accelerations in the jerk box
``[ddq_{k-1} - d, ddq_{k-1} + d] \cap [ddq_m, ddq_M]`` whose next state is viable (its stop
is computed as above, in closed form), intersected with the position bounds within the step
(33)-(36) and the velocity bounds (3). Whether the next state's stop passes the upper limit is
monotone in the acceleration (the more acceleration now, the farther the stop; checked by the
property tests), so the admissible set is an interval whose end is found by a vectorised
bisection with a fixed number of iterations, all joints and both sides at once (the mirrored
layout of :func:`~joint_limits_qp.limits.base.prioritized_mirrored`). The bisection keeps
the admissible end, so the bounds are sound to rounding. Outside the viable set (a fault, a
bad start) the conflicting bounds are resolved by priority: the acceleration limits, then the
jerk box, then the velocity and position bounds
(:func:`~joint_limits_qp.limits.base.prioritized_bounds`): the joint brakes as hard as the
jerk and acceleration limits allow.
"""

import numpy as np

from .base import (
    BoundMethod,
    MIRROR,
    mirrored,
    prioritized_mirrored,
)
from ..errors import PreconditionError

#: Fixed number of passes of the search; each pass evaluates ``_CANDIDATES`` accelerations per
#: side and joint (the first one from end to end of the jerk box), so the interval's ends are
#: found to ``2 d / ((_CANDIDATES - 1) (_CANDIDATES + 1)**(_PASSES - 1))``: 1.3e-6 d.
_PASSES = 7
_CANDIDATES = 7


def g_of(s):
    r"""``G(s) = (M + 1)(s - M / 2)``, ``M = ceil(s) - 1``: the speed removed by ramping back.

    In the units of the module: from the acceleration ``-s`` (``s >= 0``), the steps
    ``-s, -s + 1, ..., -s + M`` then zero remove exactly the velocity ``G(s)``.
    """
    m = np.ceil(s) - 1.0
    return (m + 1.0) * (s - 0.5 * m)


def g_inverse(w):
    r"""The ``s >= 0`` with ``G(s) = w`` for ``w >= 0`` (closed form, see the module)."""
    m = np.maximum(np.ceil(0.5 * (np.sqrt(1.0 + 8.0 * w) - 1.0)) - 1.0, 0.0)
    return (w + 0.5 * m * (m + 1.0)) / (m + 1.0)


def target_acceleration(u):
    r"""``alpha*(u)``: the acceleration from which ramping back to zero stops exactly."""
    return -np.sign(u) * g_inverse(np.abs(u))


def _ramp_position(n, u0, a0):
    r"""Position after ``n`` steps of the ramp ``alpha_l = a0 - l`` from velocity ``u0``.

    :math:`n u_0 + \sum_{l=1}^n (a_0 - l)(n - l + 1/2)`.
    """
    return (n * u0 + n * a0 * (n + 0.5) - (a0 + n + 0.5) * n * (n + 1.0) * 0.5
            + n * (n + 1.0) * (2.0 * n + 1.0) / 6.0)


def _back_position(w):
    r"""Position travelled by ramping back to rest from the velocity ``w >= 0`` on the stop.

    From ``alpha = -s``, ``s = G^{-1}(w)``: ``N = ceil(s)`` steps ``alpha_l = c + l``,
    ``c = -s - 1``: :math:`N w + \sum_{l=1}^N (c + l)(N - l + 1/2)`.
    """
    s = g_inverse(w)
    n = np.ceil(s)
    c = -s - 1.0
    return (n * w + c * n * (n + 0.5) + (n + 0.5 - c) * n * (n + 1.0) * 0.5
            - n * (n + 1.0) * (2.0 * n + 1.0) / 6.0)


def stop_summary(u0, a0, beta):
    r"""The policy's stop from ``(u0, a0)`` when it starts by ramping down: ``alpha*(u0) <= a0``.

    In the units of the module, relative to the current position. The phases: the ramp
    ``alpha_j = a_0 - j`` for ``j < min(j^*, j_h)``, where ``j_h`` is the first step at which
    the ramp reaches ``-beta`` and ``j^*`` the first at which the stop can begin,
    ``u_{j-1} <= u^*(a_0 - j)`` (with ``D(j) = u_{j-1} - u^*(a_0 - j)`` constant while
    ``a_0 - j >= 1`` and ``D(j) = -j^2 + 2 a_0 j + K_0`` once ``a_0 - j <= 0``,
    ``K_0 = u_0 - a_0 - (c^2 - c (1 + 2 f) + 2 f) / 2``, ``c = a_0 + f``, ``f`` the fractional
    part of ``j - a_0`` in ``(0, 1]``); then the hold at ``-beta`` while
    ``u > G(beta)``; then the ramp back from ``alpha*(u)``.

    Returns:
        ``(rest, peak, lowest)``: the rest position, the largest velocity on the way (at least
        ``max(u0, 0)``) and the lowest position, within the steps too (0 unless ``u0 < 0``).
    """
    # The first step (j >= 1) at which the ramped acceleration a0 - j is <= 0.
    j_n = np.maximum(np.ceil(a0), 1.0)
    s_n = j_n - a0
    f = s_n - (np.ceil(s_n) - 1.0)                      # in (0, 1]
    c = a0 + f
    k0 = u0 - a0 - 0.5 * (c * c - c * (1.0 + 2.0 * f) + 2.0 * f)
    root = np.ceil(a0 + np.sqrt(np.maximum(a0 * a0 + k0, 0.0)))
    d1 = u0 - np.where(a0 <= 1.0, g_of(np.maximum(1.0 - a0, 0.0)),
                       -g_of(np.maximum(a0 - 1.0, 0.0)))
    # D(1) = u0 - u*(a0 - 1); D is constant while a0 - j >= 1, so j* = 1 or the root.
    j_star = np.where(d1 <= 0.0, 1.0, np.maximum(j_n, root))
    j_h = np.maximum(np.ceil(a0 + beta), 1.0)
    n_r = np.minimum(j_star, j_h) - 1.0
    u_h = u0 + n_r * a0 - 0.5 * n_r * (n_r + 1.0)
    x_h = _ramp_position(n_r, u0, a0)
    n_h = np.maximum(np.ceil((u_h - g_of(beta)) / beta), 0.0)
    u_m = u_h - n_h * beta
    x_m = x_h + n_h * u_h - 0.5 * beta * n_h * n_h
    rest = x_m + np.sign(u_m) * _back_position(np.abs(u_m))
    n_p = np.minimum(n_r, np.maximum(np.ceil(a0) - 1.0, 0.0))
    u_p = u0 + n_p * a0 - 0.5 * n_p * (n_p + 1.0)
    peak = np.maximum(np.maximum(u0, u_p), 0.0)
    # The lowest point: where the velocity first turns positive, inside a ramp step.
    b = 2.0 * a0 - 1.0
    first = np.maximum(np.ceil(0.5 * (b - np.sqrt(np.maximum(b * b + 8.0 * u0, 0.0)))), 1.0)
    before = first - 1.0
    u_before = u0 + before * a0 - 0.5 * before * (before + 1.0)
    slope = np.maximum(a0 - first, 1e-12)       # used only where a0 - first > -u_before > 0
    crossing = _ramp_position(before, u0, a0) - np.minimum(u_before, 0.0) ** 2 / (2.0 * slope)
    lowest = np.where(u0 >= 0.0, 0.0, np.where(u_m < 0.0, np.minimum(rest, 0.0),
                                               np.minimum(crossing, 0.0)))
    return rest, peak, lowest


class JerkViabilityBounds(BoundMethod):
    """Jerk-limited viability: the next state ``(q, dq, ddq)`` can still stop (see the module).

    The bounds of step ``k`` from ``(q_{k-1}, dq_{k-1}, ddq_{k-1})``: the jerk box
    ``|ddq_k - ddq_{k-1}| <= dddq_max dt`` within the acceleration limits, the position within
    the step (33)-(36), the velocity (3) and the jerk-limited viability of the next state,
    resolved by priority when they conflict (outside the viable set only).

    Args:
        limits: the joint limits, with the jerk limit ``dddq_max``.
        dt: control period in seconds.

    Raises:
        PreconditionError: (an :class:`~joint_limits_qp.errors.InvalidParameterError`) the
            limits have no jerk limit (``dddq_max`` is None). The constructor needs nothing else:
            unlike ``viability`` there is no condition on ``dt``, since from a viable state the
            braking policy's own acceleration is always admissible.
    """

    name = 'viability_jerk'
    parameters = ()
    guarantees_limits = True
    uses_previous_acceleration = True

    def __init__(self, limits, dt):
        super().__init__(limits, dt)
        lim = self.limits
        if lim.dddq_max is None:
            raise PreconditionError(
                'viability_jerk needs a jerk limit: JointLimits(..., dddq_max=...) is None')
        dt = self.dt
        shape = (2, self._n)
        self._step = lim.dddq_max * dt                      # d: acceleration change per step
        self._ddq_min = lim.ddq_min
        self._ddq_max = lim.ddq_max
        step = mirrored(self._step, -self._step)            # d in both rows
        self._limit = mirrored(lim.q_max, lim.q_min)
        self._vel_limit = mirrored(lim.dq_max, lim.dq_min)
        self._dt_vec = np.full(shape, dt)
        self._half_dt = np.full(shape, 0.5 * dt)
        self._half_dt2 = np.full(shape, 0.5 * dt * dt)
        self._scale = np.full(shape, 2.0 / (dt * dt))
        self._inv_dt = np.full(shape, 1.0 / dt)
        self._vel_term = mirrored(lim.dq_max / dt, lim.dq_min / dt)
        # Units of the module, per row: velocity h d, acceleration d, position h^2 d.
        self._inv_d = 1.0 / step
        self._inv_hd = 1.0 / (dt * step)
        self._hd = dt * step
        self._h2d = dt * dt * step
        beta = np.vstack((-lim.ddq_min, lim.ddq_max)) / step   # the hold level, per row
        # Formulas of the row itself and of the other row (the mirror of the same state).
        self._beta = np.stack((beta, beta[::-1]))[:, :, None, :]
        # The quick test's constants (see _far), A the larger acceleration limit, A' the
        # smaller.
        jerk = mirrored(lim.dddq_max, -lim.dddq_max)
        most = np.maximum(-lim.ddq_min, lim.ddq_max) * np.ones(shape)
        least = np.minimum(-lim.ddq_min, lim.ddq_max) * np.ones(shape)
        self._inv_jerk = 1.0 / jerk
        self._inv_2jerk = 0.5 / jerk
        self._inv_2least = 0.5 / least
        self._time_0 = most / jerk * 2.0 + 4.0 * dt
        fractions = np.arange(1, _CANDIDATES + 1) / (_CANDIDATES + 1.0)
        self._fractions = fractions[None, :, None]
        self._ends = np.linspace(0.0, 1.0, _CANDIDATES)[None, :, None]

    def _admissible(self, x, v, c):
        """Whether the next state from row coordinates ``(x, v)`` with ``c`` can stop.

        ``c`` has shape ``(2, K, n)``: ``K`` candidate accelerations per row (the row's own
        coordinates: the upper side, and the lower side mirrored). True where the stop of the
        next state keeps the row's limit (position and velocity, within the steps too).
        """
        x1 = x + self._dt_vec[:, None, :] * v + self._half_dt2[:, None, :] * c
        v1 = v + self._dt_vec[:, None, :] * c
        u = v1 * self._inv_hd[:, None, :]
        a = c * self._inv_d[:, None, :]
        rest, peak, lowest = stop_summary(np.stack((u, -u)), np.stack((a, -a)), self._beta)
        own = target_acceleration(u) <= a          # the stop starts by ramping down
        h2d = self._h2d[:, None, :]
        limit = self._limit[:, None, :]
        return np.where(
            own,
            (x1 + h2d * rest[0] <= limit)
            & (self._hd[:, None, :] * peak[0] <= self._vel_limit[:, None, :]),
            x1 - h2d * lowest[1] <= limit)

    def _far(self, x, v, c):
        r"""A quick sufficient test of :meth:`_admissible` for one candidate ``c`` per row.

        Along the stop from the next state the velocity stays below
        ``w = |dq_1| + c^2 / (2 J) + |c| dt`` (the speed gained while the acceleration ramps
        down from ``c``). The ramp to ``-A`` lasts at most ``(|c| + A) / J + dt``, the hold
        covers at most ``w^2 / (2 A') + w dt`` and the ramp back lasts at most
        ``A / J + dt`` (each rounded up to a step), so the stop ends within
        ``w ((|c| + 2 A) / J + 4 dt) + w^2 / (2 A')`` of the next position (``A`` the larger
        acceleration limit, ``A'`` the smaller). True where that is inside the limit and ``w``
        within the velocity limit: far from the limits, the common case, which then needs no
        search.
        """
        x1 = x + self._dt_vec * v + self._half_dt2 * c
        size = np.abs(c)
        speed = np.abs(v + self._dt_vec * c) + size * (size * self._inv_2jerk + self._dt_vec)
        time = self._time_0 + size * self._inv_jerk + speed * self._inv_2least
        return (x1 + speed * time <= self._limit) & (speed <= self._vel_limit)

    def viable_bound(self, x, v, bottom, top):
        """The largest ``c`` in ``[bottom, top]`` (per row) whose next state can stop.

        A fixed number of passes; each evaluates :data:`_CANDIDATES` accelerations between
        the largest admissible one found and the smallest inadmissible one. Where even
        ``bottom`` is not admissible (outside the viable set) the result is ``bottom``.
        """
        if self._far(x, v, top).all():
            return top
        x = x[:, None, :]
        v = v[:, None, :]
        if self._admissible(x, v, top[:, None, :]).all():
            return top                      # near a limit, but not yet braking
        low = bottom[:, None, :]
        width = (top - bottom)[:, None, :]
        candidates = low + width * self._ends
        ok = self._admissible(x, v, candidates)
        # Index of the first inadmissible candidate (K when all are admissible).
        first_bad = np.where(ok.all(axis=1), _CANDIDATES, np.argmin(ok, axis=1))
        count = _CANDIDATES
        index = np.maximum(first_bad - 1, 0)[:, None, :]
        good = np.take_along_axis(candidates, index, axis=1)
        bad = np.take_along_axis(candidates, np.minimum(first_bad, count - 1)[:, None, :], 1)
        done = (first_bad == count) | (first_bad == 0)
        result = np.where(first_bad == 0, bottom, top)
        if done.all():
            return result
        for _ in range(_PASSES - 1):
            candidates = good + (bad - good) * self._fractions
            ok = self._admissible(x, v, candidates)
            first_bad = np.where(ok.all(axis=1), _CANDIDATES, np.argmin(ok, axis=1))
            index = first_bad[:, None, :]
            padded_low = np.concatenate((good, candidates), axis=1)
            padded_high = np.concatenate((candidates, bad), axis=1)
            good = np.take_along_axis(padded_low, index, axis=1)
            bad = np.take_along_axis(padded_high, index, axis=1)
        return np.where(done, result, good[:, 0, :])

    def _bounds(self, q, dq, ddq_prev):
        step = self._step
        low = np.minimum(np.maximum(ddq_prev - step, self._ddq_min), self._ddq_max)
        high = np.maximum(np.minimum(ddq_prev + step, self._ddq_max), self._ddq_min)
        top = mirrored(high, low)                   # [high; -low]
        bottom = -top[::-1]                         # [low; -high]
        x = MIRROR * q
        v = MIRROR * dq
        via = self.viable_bound(x, v, bottom, top)
        gap = self._limit - x
        half_travel = self._half_dt * v
        in_step = self._scale * (gap - self._dt_vec * v)                      # (36)
        peak = (gap > 0.0) & (gap < half_travel)
        if np.count_nonzero(peak):
            in_step = np.where(peak, (v * v) / (-2.0 * np.maximum(gap, 1e-300)), in_step)  # (35)
        vel = self._vel_term - self._inv_dt * v                               # (3)
        return prioritized_mirrored((low, high), top, bottom, vel, np.minimum(in_step, via))


def viable(limits, dt, q, dq, ddq):
    """Whether each state ``(q, dq, ddq)`` is in the jerk-limited viable set (see the module).

    Inside the position and velocity limits, and the braking policy's stop from it keeps them
    (at every instant). ``limits`` must have ``dddq_max``; the arrays are per joint.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    ddq = np.asarray(ddq, dtype=float)
    summary = stop_extremes(limits, dt, q, dq, ddq)
    return ((q >= limits.q_min) & (q <= limits.q_max) & (dq >= limits.dq_min)
            & (dq <= limits.dq_max) & (summary['highest'] <= limits.q_max)
            & (summary['lowest'] >= limits.q_min) & (summary['fastest'] <= limits.dq_max)
            & (summary['slowest'] >= limits.dq_min))


def stop_extremes(limits, dt, q, dq, ddq):
    """The extremes of the braking policy's stop from ``(q, dq, ddq)``, in SI units.

    Returns:
        dict of arrays: ``rest`` (the rest position), ``highest`` / ``lowest`` (position,
        within the steps too) and ``fastest`` / ``slowest`` (velocity) on the way.
    """
    step = limits.dddq_max * dt
    u = dq / (dt * step)
    a = ddq / step
    down = target_acceleration(u) <= a
    rest_d, peak_d, low_d = stop_summary(u, a, -limits.ddq_min / step)
    rest_u, peak_u, low_u = stop_summary(-u, -a, limits.ddq_max / step)
    h2d = dt * dt * step
    hd = dt * step
    rest = q + h2d * np.where(down, rest_d, -rest_u)
    highest = q + h2d * np.where(down, np.maximum(rest_d, 0.0), -low_u)
    lowest = q + h2d * np.where(down, low_d, np.minimum(-rest_u, 0.0))
    fastest = np.where(down, hd * peak_d, np.maximum(dq, 0.0))
    slowest = np.where(down, np.minimum(dq, 0.0), -hd * peak_u)
    return {'rest': rest, 'highest': highest, 'lowest': lowest, 'fastest': fastest,
            'slowest': slowest}


__all__ = ['JerkViabilityBounds', 'g_inverse', 'g_of', 'stop_extremes', 'stop_summary',
           'target_acceleration', 'viable']
