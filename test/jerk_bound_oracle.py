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

"""The first implementation of ``viability_jerk``'s bounds, kept as a test oracle.

This is :mod:`joint_limits_qp.limits.viability_jerk` as it was before its search was made
cheaper (the closed-form stop, the quick test and the search of two to four evaluations, with
the twins and pull-backs), copied unchanged but for the imports. ``test_limits_viability_jerk.py``
compares the bounds of the package against it on random states: the derivation is in
``docs/jerk_viability.md``.
"""

from joint_limits_qp.errors import PreconditionError
from joint_limits_qp.limits.base import (
    BoundMethod,
    MIRROR,
    mirrored,
    prioritized_mirrored,
)
import numpy as np

#: Accelerations per row in the first pass of the search (from end to end of the jerk box), each
#: with two twins :data:`_TWIN` of their spacing below and above (the slopes of the margin).
#: With 8, about one joint in ten near a limit needs the second search (two breaks of the
#: slope in its bracket); 16 halve that but double the arrays, which costs more once many
#: joints are near their limits (n = 100).
_CANDIDATES = 8
_TWIN = 1e-2
#: How far (fractions of the jerk box) the second pass also pulls each root back, so that
#: rounding cannot make all of them inadmissible: the bounds lose at most ``2e-7 d``.
_PULLBACK = (0.0, 1e-9, 1e-7)
#: Guards the divisions of the search (a slope of the wrong sign, an empty bracket).
_TINY = 1e-250
#: A bracket narrower than this (a fraction of the jerk box) after the second pass is done.
_CONVERGED = 1e-7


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

    :math:`n u_0 + \sum_{l=1}^n (a_0 - l)(n - l + 1/2)
    = n \left(u_0 + \tfrac{n a_0}{2} - \tfrac{(n + 1)(2 n + 1)}{12}\right)`.
    """
    return n * (u0 + n * (0.5 * a0) - (n + 1.0) * (2.0 * n + 1.0) * (1.0 / 12.0))


def _back_position(w):
    r"""Position travelled by ramping back to rest from the velocity ``w >= 0`` on the stop.

    From ``alpha = -s``, ``s = G^{-1}(w)``: ``N = ceil(s)`` steps ``alpha_l = c + l``,
    ``c = -s - 1``: :math:`N w + \sum_{l=1}^N (c + l)(N - l + 1/2)
    = N \left(w + \tfrac{c N}{2} + \tfrac{(N + 1)(2 N + 1)}{12}\right)`.
    """
    s = g_inverse(w)
    n = np.ceil(s)
    return n * (w - (0.5 * n) * (s + 1.0) + (n + 1.0) * (2.0 * n + 1.0) * (1.0 / 12.0))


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
    # u*(a0 - 1) = sign(1 - a0) G(|1 - a0|), G's odd extension.
    ramp = 1.0 - a0
    d1 = u0 - np.sign(ramp) * g_of(np.abs(ramp))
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


#: Stacks a ``(K, m)`` array with its negation, ``(2, K, m)``, by broadcasting.
_BOTH = np.array([1.0, -1.0])[:, None, None]


class OracleJerkViabilityBounds(BoundMethod):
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

    name = 'viability_jerk_oracle'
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
        step = mirrored(lim.dddq_max * dt, -lim.dddq_max * dt)   # d in both rows
        self._step = step
        self._acc_box = mirrored(lim.ddq_max, lim.ddq_min)
        self._acc_floor = -self._acc_box[::-1]
        self._limit = mirrored(lim.q_max, lim.q_min)
        self._vel_limit = mirrored(lim.dq_max, lim.dq_min)
        self._dt_vec = np.full(shape, dt)
        self._half_dt = np.full(shape, 0.5 * dt)
        self._half_dt2 = np.full(shape, 0.5 * dt * dt)
        self._scale = np.full(shape, 2.0 / (dt * dt))
        self._inv_dt = np.full(shape, 1.0 / dt)
        self._vel_term = mirrored(lim.dq_max / dt, lim.dq_min / dt)
        # Units of the module, per row: velocity h d, acceleration d, position h^2 d; beta
        # the hold level of the row itself and of the other row (the mirror of the same
        # state). Flat, (2 n,), to be gathered for the rows near a limit.
        beta = np.vstack((-lim.ddq_min, lim.ddq_max)) / step
        self._rows = np.stack([row.ravel() for row in (
            self._limit, self._vel_limit, 1.0 / (dt * step), 1.0 / step, dt * step,
            dt * dt * step, beta, beta[::-1])])
        # The quick test's constants (see _far), A the larger acceleration limit, A' the
        # smaller.
        jerk = mirrored(lim.dddq_max, -lim.dddq_max)
        most = np.maximum(-lim.ddq_min, lim.ddq_max) * np.ones(shape)
        least = np.minimum(-lim.ddq_min, lim.ddq_max) * np.ones(shape)
        self._speed_gain = 0.5 * most / jerk + dt
        self._inv_2least = 0.5 / least
        self._time_0 = 3.0 * most / jerk + 4.0 * dt
        # The first pass's candidates as fractions of the jerk box, then their twins.
        ends = np.linspace(0.0, 1.0, _CANDIDATES)
        self._twin = _TWIN / (_CANDIDATES - 1)
        self._offsets = np.concatenate((ends, ends - self._twin, ends + self._twin))[:, None]
        self._pullback = np.array(_PULLBACK)[:, None, None]

    def _far(self, x, v, c):
        r"""A quick sufficient test that :meth:`_margin` is ``>= 0`` for one ``c`` per row.

        Along the stop from the next state the velocity stays below
        ``w = |dq_1| + c^2 / (2 J) + |c| dt <= |dq_1| + |c| (A / (2 J) + dt)`` (the speed gained
        while the acceleration ramps down from ``c``). The ramp to ``-A`` lasts at most
        ``(|c| + A) / J + dt <= 2 A / J + dt``, the hold covers at most ``w^2 / (2 A') + w dt``
        and the ramp back lasts at most ``A / J + dt`` (each rounded up to a step), so the stop
        ends within ``w (3 A / J + 4 dt) + w^2 / (2 A')`` of the next position (``A`` the
        larger acceleration limit, ``A'`` the smaller). True where that is inside the limit and
        ``w`` within the velocity limit: far from the limits, the common case, which then needs
        no search.
        """
        v1 = v + self._dt_vec * c
        x1 = x + self._half_dt * (v + v1)
        speed = np.abs(v1) + self._speed_gain * np.abs(c)
        reach = x1 + speed * (self._time_0 + self._inv_2least * speed)
        return (reach <= self._limit) & (speed <= self._vel_limit)

    def _margin(self, x, v, c, rows):
        """How far the next state's stop stays inside the limit: ``>= 0`` where it can stop.

        ``x``, ``v`` are ``(m,)`` row coordinates (the upper side, and the lower side
        mirrored), ``c`` has shape ``(K, m)`` (``K`` candidate accelerations per row) and
        ``rows`` holds the row constants gathered for those ``m`` entries. The margin is the
        position left to the row's limit by the stop of the next state (its rest position
        when the stop ramps down, its highest point when it first ramps up), and the velocity
        left to the velocity limit times ``dt``, whichever is smaller. Along an accelerations
        with fixed numbers of steps in the phases of the stop it is linear in ``c`` (see the
        module), so the root of the margin is found by secants.
        """
        limit, vel_limit, inv_hd, inv_d, hd, h2d = rows[:6]
        beta = rows[6:, None, :]
        dt = self.dt
        x1 = x + dt * v + (0.5 * dt * dt) * c
        u = (v + dt * c) * inv_hd
        a = c * inv_d
        # The row's own stop and that of its mirror image, in one call.
        rest, peak, lowest = stop_summary(_BOTH * u, _BOTH * a, beta)
        room = limit - x1
        own = np.minimum(room - h2d * rest[0], dt * (vel_limit - hd * peak[0]))
        return np.where(target_acceleration(u) <= a, own, room + h2d * lowest[1])


    def viable_bound(self, x, v, bottom, top):
        r"""The largest ``c`` in ``[bottom, top]`` (per row) whose next state can stop.

        Rows that pass the quick test :meth:`_far` at ``top`` take ``top``. The others (the
        joints near a limit) are gathered and searched in two vectorised passes, each one
        evaluation of the closed-form stop for all their candidates at once:

        1. :data:`_CANDIDATES` accelerations from ``bottom`` to ``top``, each with a twin
           a little below and above it: the margin of :meth:`_margin` and its slope on
           either side. ``top`` admissible: ``top``; ``bottom`` not (outside the viable set):
           ``bottom``; else the bracket between the last admissible candidate ``g`` and the
           first inadmissible one ``b``.
        2. The roots of the margin on the line through ``g`` with its slope, on the line
           through ``b`` with its slope, and on the secant from ``g`` to ``b``, each also
           pulled back by a few rounding units. The margin is piecewise linear in ``c``:
           with at most one change of the phases' numbers of steps in the bracket, one of
           them is its root.

        The result is the largest candidate evaluated admissible (at least ``g``), so the
        bounds are sound to rounding whatever the margin's shape; they are tight wherever the
        bracket holds at most one break of the margin's slope. Where the bracket left by
        pass 2 is still wider than :data:`_CONVERGED` (two breaks), passes 1 and 2 run once
        more within it, for those rows only.
        """
        far = self._far(x, v, top)
        if far.all():
            return top
        near = np.flatnonzero(~far)
        rows = self._rows[:, near]
        x = x.ravel()[near]
        v = v.ravel()[near]
        low = bottom.ravel()[near]
        high = top.ravel()[near]
        # Absurd states (|q| ~ 1e100, far outside) overflow the closed forms harmlessly: the
        # result is then the end of the box that brakes.
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            best, worst, top_ok, bottom_bad = self._search(x, v, rows, low, high)
            # Once more within the bracket where it still holds more than one break of the
            # margin's slope (rare).
            wide = np.flatnonzero((worst - best > _CONVERGED * (high - low)) & ~top_ok
                                  & ~bottom_bad)
            if wide.size:
                best[wide] = self._search(x[wide], v[wide], rows[:, wide], best[wide],
                                          worst[wide])[0]
        result = np.where(top_ok, high, np.where(bottom_bad, low, best))
        out = top.copy()
        out.ravel()[near] = result
        return out

    def _search(self, x, v, rows, low, high):
        """Passes 1 and 2 of :meth:`viable_bound` on ``[low, high]`` (per entry, ``(m,)``).

        Returns:
            ``(best, worst, top_ok, bottom_bad)``: the largest admissible candidate (``low``
            where none is), the smallest inadmissible one above it (``high`` where none is),
            whether ``high`` is admissible and whether ``low`` is not.
        """
        width = high - low
        # Pass 1: K candidates, their twins below and their twins above, shape (3, K, m).
        k = _CANDIDATES
        candidates = low + width * self._offsets
        margin = self._margin(x, v, candidates, rows).reshape(3, k, -1)
        ok = margin[0] >= 0.0
        bad = np.argmin(ok, axis=0)                 # the first inadmissible candidate
        good = np.maximum(bad - 1, 0)
        columns = np.arange(low.size)
        c_good = candidates[good, columns]
        c_bad = candidates[bad, columns]
        m_good = margin[:, good, columns]           # at, below, above
        m_bad = margin[:, bad, columns]
        twin = np.maximum(self._twin * width, _TINY)
        slope_good = np.minimum((m_good[2] - m_good[0]) / twin, -_TINY)
        slope_bad = np.minimum((m_bad[0] - m_bad[1]) / twin, -_TINY)
        m_good, m_bad = m_good[0], m_bad[0]
        roots = np.stack((c_good - m_good / slope_good, c_bad - m_bad / slope_bad,
                          c_good + (c_bad - c_good) * (m_good / np.maximum(m_good - m_bad,
                                                                           _TINY))))
        roots = np.minimum(np.maximum(roots, c_good), c_bad)
        # Pass 2: the roots, and the roots pulled back towards g by a few rounding units.
        second = np.maximum((roots - self._pullback * width).reshape(-1, low.size), c_good)
        admissible = self._margin(x, v, second, rows) >= 0.0
        best = np.maximum(np.where(admissible, second, c_good).max(axis=0), c_good)
        worst = np.minimum(np.where(admissible, c_bad, second).min(axis=0), c_bad)
        return best, worst, ok[-1], bad == 0

    def _bounds(self, q, dq, ddq_prev):
        # The jerk box within the acceleration limits, mirrored: [high; -low].
        top = np.maximum(np.minimum(MIRROR * ddq_prev + self._step, self._acc_box),
                         self._acc_floor)
        bottom = -top[::-1]                         # [low; -high]
        x = MIRROR * q
        v = MIRROR * dq
        via = self.viable_bound(x, v, bottom, top)
        gap = self._limit - x
        in_step = self._scale * (gap - self._dt_vec * v)                      # (36)
        peak = (gap > 0.0) & (gap < self._half_dt * v)
        if peak.any():
            # (35); it is -inf for a fast joint a hair from its limit: the box then brakes.
            with np.errstate(over='ignore', divide='ignore'):
                in_step = np.where(peak, (v * v) / (-2.0 * np.where(peak, gap, 1.0)), in_step)
        vel = self._vel_term - self._inv_dt * v                               # (3)
        return prioritized_mirrored((bottom[0], top[0]), top, bottom, vel,
                                    np.minimum(in_step, via))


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


__all__ = ['OracleJerkViabilityBounds', 'g_inverse', 'g_of', 'stop_extremes', 'stop_summary',
           'target_acceleration', 'viable']
