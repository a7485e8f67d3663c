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
cheaper (the quick test and the search of two to four evaluations, with the twins and
pull-backs), copied unchanged but for the imports and the constructor; the closed-form
stop, unchanged since, and the constants are the module's own (``stop_summary``, the
constructor and its 8 candidates a row: the comparison is of the searches).
``test_limits_viability_jerk.py`` compares the bounds of the package against it on random
states: the derivation is in ``docs/jerk_viability.md``.
"""

from joint_limits_qp.limits.base import MIRROR, mirrored, prioritized_mirrored
from joint_limits_qp.limits.viability_jerk import (
    _CANDIDATES,
    JerkViabilityBounds,
    stop_summary,
    target_acceleration,
)
import numpy as np

#: How far (fractions of the jerk box) the second pass also pulls each root back, so that
#: rounding cannot make all of them inadmissible: the bounds lose at most ``2e-7 d``.
_PULLBACK = (0.0, 1e-9, 1e-7)
#: Guards the divisions of the search (a slope of the wrong sign, an empty bracket).
_TINY = 1e-250
#: A bracket narrower than this (a fraction of the jerk box) after the second pass is done.
_CONVERGED = 1e-7


#: Stacks a ``(K, m)`` array with its negation, ``(2, K, m)``, by broadcasting.
_BOTH = np.array([1.0, -1.0])[:, None, None]


class OracleJerkViabilityBounds(JerkViabilityBounds):
    """The first implementation's search over the package's constants (see the module).

    The constructor is the package's (the mirrored limits, the row constants, the quick
    test's times and the first pass's candidates: data, shared), but for the oracle's own
    pull-backs and the speed gain of its quick test; the quick test, the margin, the search and
    the bounds (no cap) are the first implementation's.
    """

    name = 'viability_jerk_oracle'

    def __init__(self, limits, dt):
        super().__init__(limits, dt)
        most = np.maximum(-self.limits.ddq_min, self.limits.ddq_max) * np.ones((2, self._n))
        self._speed_gain = 0.5 * most / mirrored(self.limits.dddq_max,
                                                 -self.limits.dddq_max) + self.dt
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
        beta = rows[6:8, None, :]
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


__all__ = ['OracleJerkViabilityBounds']
