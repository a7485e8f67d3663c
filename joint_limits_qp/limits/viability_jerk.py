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
property tests), so the admissible set is an interval. Its end is the root of the *margin*
(the room the stop leaves to the limit), which is piecewise *linear* in the acceleration:
with the integer numbers of steps of the phases fixed, every formula above is linear in
``(u_0, a_0)`` (all but the highest point of a joint that first moves away, where the secants
are merely close). It is continuous but where the next velocity points away from the limit
and the stop turns, as the acceleration grows, from ramping up (the margin is then the room
to the next position) to ramping down (the room to the rest position, which is behind it):
the margin jumps *up* there, from a room that is ``>= 0`` up to the in-step bound (36), so
the end is not there. Viability is searched only up to the *cap*, the end of the box
cut by the velocity bound (3) and the in-step bound (33)-(36): above it the result would be cut
by them anyway. The rows that fail a quick sufficient test at the cap (:meth:`_far`) are
searched one by one in Python floats when they are few (up to :data:`_SCALAR_ROWS`, the common
case: :meth:`_scalar_bound`, a bracketed secant search on a copy of the margin that is the
same to the last bit, started from the margin's least slope ``dt^2 / 2``; ~2 us an evaluation
and 2.0 evaluations a row on the bench's 100-joint states, 5.7 rows a call; the end is
evaluated admissible and within two hairs of the root). More rows (or a row whose
magnitudes overflow) are searched together in two vectorised passes of fixed size
(:meth:`viable_bound`): a grid
across the box with the margin's slopes on either side of each point, then, only for the rows
whose end is inside the box, the roots of the lines through the bracket's ends and of its
secant, each pulled back and pushed forward by a few rounding units; finding the pushed root
inadmissible certifies the end. A second such search, only for the rows whose bracket still
holds two breaks of the slope (0.02 % of the UR5e calls, 0.3 % at 100 joints), makes the end
exact to a few rounding units (within ``2e-9 d`` of the first implementation's on the
property tests' states; ``2e-7 d`` at worst, by :data:`_PULLBACK`). Only candidates evaluated
admissible are returned, so the bounds are sound whatever the margin's shape: at most four
evaluations of the closed-form stop per call (two for every row near its limit, one when its
end is that of the box), all joints and both sides at once (the mirrored layout of
:func:`~joint_limits_qp.limits.base.prioritized_mirrored`), keeping
the admissible end, so the bounds are sound to rounding. Outside the viable set (a fault, a
bad start) the conflicting bounds are resolved by priority: the acceleration limits, then the
jerk box, then the velocity and position bounds
(:func:`~joint_limits_qp.limits.base.prioritized_bounds`): the joint brakes as hard as the
jerk and acceleration limits allow.
"""

import math

import numpy as np

from .base import (
    BoundMethod,
    MIRROR,
    mirrored,
    prioritized_mirrored,
)
from ..errors import PreconditionError

#: Accelerations per row in the first pass of the search (from end to end of the jerk box), each
#: with two twins :data:`_TWIN` of their spacing below and above (the slopes of the margin).
#: With 8, 0.02 % of the UR5e calls need the second search (two breaks of the slope in a
#: bracket); 16 change that little (the breaks that remain are close to the end) but double
#: the arrays, which costs more once many joints are near their limits (n = 100).
_CANDIDATES = 8
_TWIN = 1e-2
#: How far (fractions of the jerk box) the second pass also pulls each root back, so that
#: rounding cannot make all of them inadmissible: the bounds lose at most ``2e-7 d``; and
#: pushes it forward (the negative one), which found inadmissible shows the end found.
_PULLBACK = (0.0, 1e-9, 1e-7, -1e-8)
#: Guards the divisions of the search (a slope of the wrong sign, an empty bracket).
_TINY = 1e-250
#: A bracket narrower than this (a fraction of the jerk box) after the second pass is done;
#: also one narrower than :data:`_RESOLVED` of the jerk step (a box that is a single point,
#: where the velocity bound or the in-step bound leaves no room, varies by rounding alone).
_CONVERGED = 1e-7
_RESOLVED = 1e-9
#: Up to this many rows near their limits are searched one by one in Python float arithmetic
#: (:meth:`JerkViabilityBounds._scalar_bound`: about 2 evaluations of the stop of ~2 us each,
#: ~6 us a row, against ~250 us for the vectorised passes, which cost about the same for 1 row
#: as for 30). Measured when it was chosen, on the bench's n = 100 states (then 2.6
#: evaluations a row): p50 284 us with the vectorised search alone, 82-83 us with 12 to 50
#: here; the means 295, 107 (12), 88 (20, 30, 50) us.
_SCALAR_ROWS = 30
#: The scalar search stops when its bracket is narrower than this fraction of the jerk box: the
#: end found is admissible and this much above it is not.
_HAIR = 1e-9
#: A root found inadmissible (by rounding) is next pulled back by this fraction of the jerk box
#: first, a hundred times more each time it is found inadmissible again (up to the hair).
_PULL = 1e-13
#: An iteration cap for the scalar search: it needs 1-5 evaluations but in rare states, and
#: with a bisection every other step after the sixth, ~70 at worst (a hair is 1e-9 of the box).
_SCALAR_ITERATIONS = 100


class _Fallback(Exception):
    """A scalar evaluation met an absurd magnitude: the vectorised search takes the row."""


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
    return _stop(u0, a0, beta, g_of(beta), True)


def stop_phases(u0, a0, beta, g_beta):
    r"""The phases of the policy's stop from ``(u0, a0)`` when it ramps down (units).

    Returns ``(n_r, u_h, n_h, u_m)``: the steps of the ramp ``alpha_j = a_0 - j``, the velocity
    after it, the steps of the hold at ``-beta``, and the velocity the ramp back starts from
    (see :func:`stop_summary`; ``g_beta`` is ``G(beta)``).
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
    n_h = np.maximum(np.ceil((u_h - g_beta) / beta), 0.0)
    return n_r, u_h, n_h, u_h - n_h * beta


def _stop(u0, a0, beta, g_beta, with_lowest):
    """:func:`stop_summary` with ``G(beta)`` given, and without the lowest point unless asked.

    Returns ``(rest, peak, lowest)``, ``lowest`` None unless ``with_lowest`` (it is only needed
    for the mirror image of a stop that ramps up, and costs a third of the calls).
    """
    n_r, u_h, n_h, u_m = stop_phases(u0, a0, beta, g_beta)
    x_h = _ramp_position(n_r, u0, a0)
    x_m = x_h + n_h * u_h - 0.5 * beta * n_h * n_h
    rest = x_m + np.sign(u_m) * _back_position(np.abs(u_m))
    n_p = np.minimum(n_r, np.maximum(np.ceil(a0) - 1.0, 0.0))
    u_p = u0 + n_p * a0 - 0.5 * n_p * (n_p + 1.0)
    peak = np.maximum(np.maximum(u0, u_p), 0.0)
    if not with_lowest:
        return rest, peak, None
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


def _margin_one(x, v, c, row, dt, ceil=math.ceil, sqrt=math.sqrt, isfinite=math.isfinite):
    """:meth:`JerkViabilityBounds._margin` for one row and one ``c`` in Python floats.

    :func:`_stop` and its helpers inlined (a Python call or a builtin ``max`` costs as
    much as several float operations): the same operations in the same order as the numpy
    version, so the same margin to the last bit. ``row`` holds the row's constants (see
    ``JerkViabilityBounds._rows``).

    ``ceil``, ``sqrt`` and ``isfinite`` are bound as defaults, local names (6 % of an
    evaluation against looking them up in ``math`` each call).

    Raises:
        _Fallback, OverflowError, ValueError: an absurd magnitude.
    """
    limit, vel_limit, inv_hd, inv_d, hd, h2d, beta, beta_other, g_beta, g_other = row
    x1 = x + dt * v + (0.5 * dt * dt) * c
    u = (v + dt * c) * inv_hd
    a = c * inv_d
    room = limit - x1
    # Down where alpha*(u) = -sign(u) G^{-1}(|u|) <= a: its sign decides unless u and a have
    # opposite signs (G^{-1} >= 0), which alone need G^{-1}.
    if u >= 0.0:
        if a >= 0.0:
            down = True
        else:
            m = ceil(0.5 * (sqrt(1.0 + 8.0 * u) - 1.0)) - 1.0
            if m < 0.0:
                m = 0.0
            down = -((u + 0.5 * m * (m + 1.0)) / (m + 1.0)) <= a
    elif a < 0.0:
        down = False
    else:
        w = -u
        m = ceil(0.5 * (sqrt(1.0 + 8.0 * w) - 1.0)) - 1.0
        if m < 0.0:
            m = 0.0
        down = (w + 0.5 * m * (m + 1.0)) / (m + 1.0) <= a
    if down:
        u0, a0, beta_, g_beta_ = u, a, beta, g_beta
    else:
        # The mirror image of a stop that ramps up: its lowest point.
        u0, a0, beta_, g_beta_ = -u, -a, beta_other, g_other
    # _stop, inlined.
    ca = ceil(a0)
    j_n = ca if ca > 1.0 else 1.0
    s_n = j_n - a0
    f = s_n - (ceil(s_n) - 1.0)
    cc = a0 + f
    k0 = u0 - a0 - 0.5 * (cc * cc - cc * (1.0 + 2.0 * f) + 2.0 * f)
    disc = a0 * a0 + k0
    root = ceil(a0 + sqrt(disc if disc > 0.0 else 0.0))
    ramp = 1.0 - a0
    if ramp != 0.0:
        r_abs = ramp if ramp > 0.0 else -ramp
        mm = ceil(r_abs) - 1.0
        g_ramp = (mm + 1.0) * (r_abs - 0.5 * mm)
        d1 = u0 - g_ramp if ramp > 0.0 else u0 + g_ramp
    else:
        d1 = u0
    if d1 <= 0.0:
        j_star = 1.0
    else:
        j_star = j_n if j_n >= root else root
    j_h = ceil(a0 + beta_)
    if j_h < 1.0:
        j_h = 1.0
    n_r = (j_star if j_star <= j_h else j_h) - 1.0
    u_h = u0 + n_r * a0 - 0.5 * n_r * (n_r + 1.0)
    x_h = n_r * (u0 + n_r * (0.5 * a0) - (n_r + 1.0) * (2.0 * n_r + 1.0) * (1.0 / 12.0))
    n_h = ceil((u_h - g_beta_) / beta_)
    if n_h < 0.0:
        n_h = 0.0
    u_m = u_h - n_h * beta_
    x_m = x_h + n_h * u_h - 0.5 * beta_ * n_h * n_h
    if u_m != 0.0:
        w = u_m if u_m > 0.0 else -u_m
        m = ceil(0.5 * (sqrt(1.0 + 8.0 * w) - 1.0)) - 1.0
        if m < 0.0:
            m = 0.0
        s = (w + 0.5 * m * (m + 1.0)) / (m + 1.0)
        n = ceil(s)
        back = n * (w - (0.5 * n) * (s + 1.0) + (n + 1.0) * (2.0 * n + 1.0) * (1.0 / 12.0))
        rest = x_m + back if u_m > 0.0 else x_m - back
    else:
        rest = x_m
    if down:
        n_p = ca - 1.0
        if n_p < 0.0:
            n_p = 0.0
        if n_r < n_p:
            n_p = n_r
        u_p = u0 + n_p * a0 - 0.5 * n_p * (n_p + 1.0)
        peak = u0 if u0 >= u_p else u_p
        if peak < 0.0:
            peak = 0.0
        first = room - h2d * rest
        second = dt * (vel_limit - hd * peak)
        margin = first if first <= second else second
    else:
        if u0 >= 0.0:
            lowest = 0.0
        elif u_m < 0.0:
            lowest = rest if rest < 0.0 else 0.0
        else:
            b = 2.0 * a0 - 1.0
            disc = b * b + 8.0 * u0
            first = ceil(0.5 * (b - sqrt(disc if disc > 0.0 else 0.0)))
            if first < 1.0:
                first = 1.0
            before = first - 1.0
            u_before = u0 + before * a0 - 0.5 * before * (before + 1.0)
            slope = a0 - first
            if slope < 1e-12:
                slope = 1e-12
            low = u_before if u_before < 0.0 else 0.0
            crossing = (before * (u0 + before * (0.5 * a0)
                                  - (before + 1.0) * (2.0 * before + 1.0) * (1.0 / 12.0))
                        - low * low / (2.0 * slope))
            lowest = crossing if crossing < 0.0 else 0.0
        margin = room + h2d * lowest
    if not isfinite(margin):
        raise _Fallback
    return margin


#: Stacks a ``(K, m)`` array with its negation, ``(2, K, m)``, by broadcasting.
_BOTH = np.array([1.0, -1.0])[:, None, None]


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
        step = mirrored(lim.dddq_max * dt, -lim.dddq_max * dt)   # d in both rows
        self._step = step
        self._half_step = 0.5 * step
        self._acc_box = mirrored(lim.ddq_max, lim.ddq_min)
        self._acc_floor = -self._acc_box[::-1]
        self._limit = mirrored(lim.q_max, lim.q_min)
        self._vel_limit = mirrored(lim.dq_max, lim.dq_min)
        self._dt_vec = np.full(shape, dt)
        self._zeros = np.zeros(shape)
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
            dt * dt * step, beta, beta[::-1], g_of(beta), g_of(beta[::-1]))])
        # The same per row as Python floats, for the scalar search.
        self._row_list = self._rows.T.tolist()
        # The quick test's constants (see _far), A the larger acceleration limit, A' the
        # smaller.
        jerk = mirrored(lim.dddq_max, -lim.dddq_max)
        most = np.maximum(-lim.ddq_min, lim.ddq_max) * np.ones(shape)
        least = np.minimum(-lim.ddq_min, lim.ddq_max) * np.ones(shape)
        self._inv_2jerk = 0.5 / jerk
        self._inv_2least = 0.5 / least
        self._time_0 = 3.0 * most / jerk + 4.0 * dt
        # The first pass's candidates as fractions of the jerk box, then their twins.
        ends = np.linspace(0.0, 1.0, _CANDIDATES)
        self._twin = _TWIN / (_CANDIDATES - 1)
        self._offsets = np.concatenate((ends, ends - self._twin, ends + self._twin))[:, None]
        self._pullback = np.array(_PULLBACK)[:, None, None]

    def _far(self, x, v, c):
        r"""A quick sufficient test that :meth:`_margin` is ``>= 0`` for one ``c`` per row.

        Sufficient but for rounding at the velocity limit (see below; the velocity bound (3)
        is applied to the bounds as it is, so that rounding is that of every method). Along
        the stop from the next state the velocity towards the row's limit stays below
        ``w = max(min(dq_1, dq_M), 0) + (c - d / 2)_+^2 / (2 J)``. The second term is the
        speed gained after the step while a positive acceleration ramps down: in the units of
        the module ``n a_0 - n (n + 1) / 2`` for ``n = ceil(a_0) - 1`` steps, which is
        ``(a_0^2 - a_0 + f - f^2) / 2 <= (a_0 - 1/2)^2 / 2`` with ``f = a_0 - n`` in ``(0, 1]``
        (none for ``a_0 <= 1``; a joint moving away with ``c <= 0`` only comes to rest). The
        first is the next velocity, held at the limit ``dq_M``: ``c`` is at most the velocity
        bound (3), so ``dq_1 <= dq_M`` but for rounding, or the box is the single point
        ``bottom`` (a joint beyond its velocity limit), which is then the result whatever the
        test says. Without that, a joint cruising at its velocity limit, its next velocity the
        limit to a rounding unit, was searched every step (a third of the rows searched on the
        bench's 100-joint states).

        While it moves towards the limit, the ramp to ``-A`` lasts at most ``2 A / J + dt``,
        the hold covers at most ``w^2 / (2 A') + w dt`` and the ramp back lasts at most
        ``A / J + dt`` (each rounded up to a step), so the stop ends within
        ``w (3 A / J + 4 dt) + w^2 / (2 A')`` of the next position (one ``dt`` of it slack;
        ``A`` the larger acceleration limit, ``A'`` the smaller). True where that is inside the
        limit and ``w`` within the velocity limit: far from the limits, the common case, which
        then needs no search.
        """
        v1 = v + self._dt_vec * c
        x1 = x + self._half_dt * (v + v1)
        gain = np.maximum(c - self._half_step, self._zeros)
        gain = (self._inv_2jerk * gain) * gain
        speed = np.maximum(np.minimum(v1, self._vel_limit), self._zeros) + gain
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
        limit, vel_limit, inv_hd, inv_d, hd, h2d, beta = rows[:7]
        dt = self.dt
        x1 = x + dt * v + (0.5 * dt * dt) * c
        u = (v + dt * c) * inv_hd
        a = c * inv_d
        room = limit - x1
        down = target_acceleration(u) <= a
        if down.all():
            # Every stop ramps down (the common case): the row's own stop alone.
            rest, peak, _ = _stop(u, a, beta, rows[8], False)
            return np.minimum(room - h2d * rest, dt * (vel_limit - hd * peak))
        # The row's own stop and that of its mirror image, in one call.
        rest, peak, lowest = _stop(_BOTH * u, _BOTH * a, rows[6:8, None, :], rows[8:, None, :],
                                   True)
        own = np.minimum(room - h2d * rest[0], dt * (vel_limit - hd * peak[0]))
        return np.where(down, own, room + h2d * lowest[1])

    def _scalar_bound(self, x, v, low, high, row):
        r"""The largest ``c`` in ``[low, high]`` whose next state can stop, for one row.

        The same answer as :meth:`_search` (to :data:`_HAIR` of the box) by a bracketed secant
        search on the margin, which is piecewise linear and decreasing in ``c`` (but for the
        jump up of the module's docstring, below which it is the room to the next position,
        ``>= 0`` up to the cap), and, where it is below ``dt`` times the velocity limit (above,
        its velocity term can be flat), falls at least as fast as ``dt^2 / 2``: the next
        position alone does, and the rest position and the peak velocity only add to it
        (``test_the_scalar_search_ends_within_two_hairs`` checks what the search concludes
        from it). On the bench's 100-joint states (5,000
        calls, 5.7 rows searched a call):

        1. ``high`` if it is admissible (21 % of the rows searched: the quick test's misses).
        2. Else the root is at least ``-m(high) / (dt^2 / 2)`` below ``high``: that point, if
           it is inside the box (and at least a few rounding units below ``high``), is
           evaluated. Admissible and within two hairs of ``high``, it is the end (a joint on
           the boundary of the viable set whose cap misses it by rounding); admissible with a
           margin below ``hair dt^2 / 2``, it is the end too: the root is less than a hair
           above it.
        3. Else ``low``: inadmissible, it is the end that brakes (outside the viable set, or on
           the boundary braking at the jerk limit, missed by rounding); admissible with a
           margin below ``hair dt^2 / 2``, it is the end (on the boundary braking at the jerk
           limit, or ramping the acceleration down at the jerk limit short of the velocity
           limit). Half the rows end at ``low``.
        4. Else secants between the largest admissible point ``g`` and the smallest
           inadmissible ``b`` found so far (through the last two points when that falls inside
           the bracket, else the bracket's, with the Illinois halving of the margin of the end
           that stays twice), each point kept at least :data:`_HAIR` of the box above ``g`` and
           :data:`_PULL` of it below ``b`` (a hundred times more each time ``b`` alone moves
           again; after four moves of one end alone, bisection), until ``b - g`` is less than
           twice the hair (a hair is also at least :data:`_RESOLVED` of the jerk step) or an
           admissible point's margin is below ``hair dt^2 / 2``. On one linear piece the root
           is exact in one step. After six points, every other one is the bisection's (a
           margin with many breaks in the bracket: rare).

        2.0 evaluations a row, at most 33 (2.6 before steps 2 and 3 used the least slope).
        The result is always a point evaluated admissible (``low`` if none
        is: outside the viable set), so the bounds are sound whatever the margin's shape; it
        is within two hairs of the root (an inadmissible point evaluated less than two hairs
        above it, or the least slope; unless the search stops at :data:`_SCALAR_ITERATIONS`:
        not on the bench).
        """
        dt = self.dt
        m_b = _margin_one(x, v, high, row, dt)
        if m_b >= 0.0:
            return high
        width = high - low
        # A few rounding units of the box's ends. (Comparisons, not the builtins max and abs:
        # eight calls of those cost 0.3 us a row.)
        rounding = -low if low < 0.0 else low
        if high > rounding:
            rounding = high
        elif -high > rounding:
            rounding = -high
        rounding *= 4e-16
        # A bracket narrower than two hairs (or than _RESOLVED of the jerk step: a box that is
        # nearly a point, pinned by the velocity or the in-step bound) is done.
        hair = _HAIR * width
        if _RESOLVED / row[3] > hair:
            hair = _RESOLVED / row[3]
        if rounding > hair:
            hair = rounding
        if width < 2.0 * hair:
            return low
        # The margin falls at least this fast with c (see above): a point whose margin is
        # below slope * hair has its root less than a hair above it.
        slope = 0.5 * dt * dt
        certain = slope * hair
        b = high
        # How far below b a point is kept at least: from a few rounding units, so that a root a
        # hair below b is not pulled back by a whole hair, growing while b alone moves.
        small = _PULL * width
        if rounding > small:
            small = rounding
        # The root is at least -m_b / slope below b: a step there is admissible (to rounding).
        # It is within a hair of b on the boundary of the viable set (the cap missed by a few
        # rounding units): then one evaluation ends it.
        r = high + m_b / slope
        if r > low + hair:
            if r > high - small:
                r = high - small
            m_r = _margin_one(x, v, r, row, dt)
            if m_r >= 0.0:
                if high - r < 2.0 * hair or m_r <= certain:
                    return r
                low, m_low = r, m_r
            else:
                m_low = _margin_one(x, v, low, row, dt)
        else:
            m_low = _margin_one(x, v, low, row, dt)
        if m_low < 0.0:
            return low                  # outside the viable set: the end that brakes
        if m_low <= certain:
            return low                  # braking at the jerk limit along the boundary
        g, m_g = low, m_low
        side = streak = 0
        c_prev, m_prev, c_last, m_last = high, m_b, low, m_low
        pull = small
        for it in range(_SCALAR_ITERATIONS):
            if b - g < 2.0 * hair:
                return g
            if streak >= 3 or (it >= 6 and it % 2):
                # One end has moved alone four times (a margin flat at zero), or the bracket
                # holds many breaks of the slope: bisect.
                r = 0.5 * (g + b)
            else:
                # The secant through the last two points when it falls inside the bracket
                # (the tangent of a margin convex or concave over the bracket), else the
                # bracket's own secant.
                r = g + (b - g) * (m_g / (m_g - m_b))
                if m_last != m_prev:
                    r_last = c_last - m_last * ((c_last - c_prev) / (m_last - m_prev))
                    if g < r_last < b:
                        r = r_last
                r = min(max(r, g + hair), b - pull)
            m_r = _margin_one(x, v, r, row, dt)
            c_prev, m_prev, c_last, m_last = c_last, m_last, r, m_r
            if m_r >= 0.0:
                if m_r <= certain:
                    return r
                g, m_g = r, m_r
                if side == 1:
                    m_b *= 0.5
                    streak += 1
                else:
                    streak = 0
                side = 1
                pull = small
            else:
                b, m_b = r, m_r
                if side == -1:
                    m_g *= 0.5
                    pull = min(pull * 100.0, hair)
                    streak += 1
                else:
                    streak = 0
                side = -1
        return g

    def viable_bound(self, x, v, bottom, top):
        r"""The largest ``c`` in ``[bottom, top]`` (per row) whose next state can stop.

        Rows that pass the quick test :meth:`_far` at ``top`` take ``top``. Of the others
        (the joints near a limit), up to :data:`_SCALAR_ROWS` are searched one by one in
        Python floats (:meth:`_scalar_bound`); more (or a row with an absurd magnitude) are
        gathered and searched in two vectorised passes, each one evaluation of the
        closed-form stop for all their candidates at once:

        1. :data:`_CANDIDATES` accelerations from ``bottom`` to ``top``, each with a twin
           a little below and above it: the margin of :meth:`_margin` and its slope on
           either side. ``top`` admissible: ``top`` (as evaluated); ``bottom`` not (outside
           the viable set): ``bottom``; else the bracket between the last admissible
           candidate ``g`` and the first inadmissible one ``b``.
        2. Only for the rows of the last case: the roots of the margin on the lines through
           ``g`` and through ``b`` with their slopes on either side, and on the secant from
           ``g`` to ``b``, each also pulled back by a few rounding units and pushed forward by
           one. The margin is piecewise linear in ``c``: with at most one change of the
           phases' numbers of steps in the bracket (or one between a point and its twin), one
           of them is its root, and the pushed one is inadmissible.

        The result is the largest candidate evaluated admissible (at least ``g``), so the
        bounds are sound to rounding whatever the margin's shape; they are tight wherever the
        bracket holds at most one break of the margin's slope. Where the bracket left by
        pass 2 is still wider than :data:`_CONVERGED` of the box and :data:`_RESOLVED` of
        the jerk step (two breaks), passes 1 and 2 run once more within it, for those rows
        only.
        """
        far = self._far(x, v, top)
        # count_nonzero and ndarray.nonzero, not .all() and np.flatnonzero: their Python-level
        # wrappers cost ~1 us each here, where a call without a search is ~50 numpy calls.
        if np.count_nonzero(far) == far.size:
            return top
        near = (~far).ravel().nonzero()[0]
        if near.size <= _SCALAR_ROWS:
            out = self._scalar_rows(near, x, v, bottom, top)
            if out is not None:
                return out
        rows = self._rows[:, near]
        x = x.ravel()[near]
        v = v.ravel()[near]
        low = bottom.ravel()[near]
        high = top.ravel()[near]
        # Absurd states (|q| ~ 1e100, far outside) overflow the closed forms harmlessly: the
        # result is then the end of the box that brakes.
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            result, inner, worst = self._search(x, v, rows, low, high)
            if inner is not None:
                # Once more within the bracket where it still holds more than one break of
                # the margin's slope (rare).
                best = result[inner]
                gap = worst - best
                wide = ((gap > _CONVERGED * (high[inner] - low[inner]))
                        & (gap * rows[3, inner] > _RESOLVED)).nonzero()[0]
                if wide.size:
                    rows_wide = inner[wide]
                    result[rows_wide] = self._search(x[rows_wide], v[rows_wide],
                                                     rows[:, rows_wide], best[wide],
                                                     worst[wide])[0]
        out = top.copy()
        out.ravel()[near] = result
        return out

    def _scalar_rows(self, near, x, v, bottom, top):
        """:meth:`viable_bound` for the rows ``near`` by :meth:`_scalar_bound`, one by one.

        Returns None where a row meets an absurd magnitude (then the vectorised search does
        them all).
        """
        row_list = self._row_list
        result = []
        try:
            for i, xi, vi, lo, hi in zip(near.tolist(), x.ravel()[near].tolist(),
                                         v.ravel()[near].tolist(),
                                         bottom.ravel()[near].tolist(),
                                         top.ravel()[near].tolist(), strict=True):
                result.append(self._scalar_bound(xi, vi, lo, hi, row_list[i]))
        except (_Fallback, OverflowError, ValueError, ZeroDivisionError):
            return None
        out = top.copy()
        out.ravel()[near] = result
        return out

    def _search(self, x, v, rows, low, high):
        """Passes 1 and 2 of :meth:`viable_bound` on ``[low, high]`` (per entry, ``(m,)``).

        Returns:
            ``(result, inner, worst)``: per entry the largest candidate evaluated admissible
            (``low`` where none is: outside the viable set); the entries whose end is inside
            the box (``None``: none is) and for those the smallest candidate evaluated
            inadmissible above it.
        """
        width = high - low
        # Pass 1: K candidates, their twins below and their twins above, shape (3, K, m).
        k = _CANDIDATES
        candidates = low + width * self._offsets
        margin = self._margin(x, v, candidates, rows).reshape(3, k, -1)
        ok = margin[0] >= 0.0
        bad = ok.argmin(axis=0)                     # the first inadmissible candidate
        top_ok = ok[-1]
        # The end of the box where it is admissible (as evaluated), else the end that brakes.
        result = np.where(top_ok, candidates[k - 1], low)
        inside = ~top_ok & (bad > 0)
        if not inside.any():
            return result, None, None
        inner = inside.nonzero()[0]
        candidates = candidates[:k]
        if inner.size < low.size:
            margin, candidates, bad = margin[:, :, inner], candidates[:, inner], bad[inner]
            x, v, rows, width = x[inner], v[inner], rows[:, inner], width[inner]
        pair = np.stack((bad - 1, bad))             # the last admissible, the first not
        columns = np.arange(inner.size)
        c_good, c_bad = candidates[pair, columns]
        m_good, m_bad = margin[:, pair, columns].transpose(1, 0, 2)     # at, below, above
        twin = np.maximum(self._twin * width, _TINY)
        # The slopes on either side of g and of b: towards the bracket first, and away from
        # it for a break of the slope between the point and its twin (at rest on a limit,
        # where the stop turns from ramping up to ramping down a hair above zero).
        slope_good = np.minimum((m_good[2] - m_good[0]) / twin, -_TINY)
        slope_bad = np.minimum((m_bad[0] - m_bad[1]) / twin, -_TINY)
        slope_good_out = np.minimum((m_good[0] - m_good[1]) / twin, -_TINY)
        slope_bad_out = np.minimum((m_bad[2] - m_bad[0]) / twin, -_TINY)
        m_good, m_bad = m_good[0], m_bad[0]
        roots = np.stack((c_good - m_good / slope_good, c_bad - m_bad / slope_bad,
                          c_good + (c_bad - c_good) * (m_good / np.maximum(m_good - m_bad,
                                                                           _TINY)),
                          c_good - m_good / slope_good_out, c_bad - m_bad / slope_bad_out))
        roots = np.minimum(np.maximum(roots, c_good), c_bad)
        # Pass 2: the roots, the roots pulled back towards g by a few rounding units and
        # pushed forward by one (which, found inadmissible, shows the end to be found).
        second = (roots[None] - self._pullback * width).reshape(-1, inner.size)
        second = np.minimum(np.maximum(second, c_good), c_bad)
        admissible = self._margin(x, v, second, rows) >= 0.0
        result[inner] = np.maximum(np.where(admissible, second, c_good).max(axis=0), c_good)
        worst = np.minimum(np.where(admissible, c_bad, second).min(axis=0), c_bad)
        return result, inner, worst

    def _bounds(self, q, dq, ddq_prev):
        # The jerk box within the acceleration limits, mirrored: [high; -low].
        top = np.maximum(np.minimum(MIRROR * ddq_prev + self._step, self._acc_box),
                         self._acc_floor)
        bottom = -top[::-1]                         # [low; -high]
        x = MIRROR * q
        v = MIRROR * dq
        gap = self._limit - x
        in_step = self._scale * (gap - self._dt_vec * v)                      # (36)
        close = gap < self._half_dt * v
        if np.count_nonzero(close):
            peak = close & (gap > 0.0)
            if peak.any():
                # (35); it is -inf for a fast joint a hair from its limit: the box then brakes.
                with np.errstate(over='ignore', divide='ignore'):
                    in_step = np.where(peak, (v * v) / (-2.0 * np.where(peak, gap, 1.0)),
                                       in_step)
        vel = self._vel_term - self._inv_dt * v                               # (3)
        # Viability is searched only up to what the velocity and in-step bounds leave of the
        # box: above it the result would be cut by them anyway (and at the velocity limit the
        # search then ends at once).
        cap = np.maximum(np.minimum(np.minimum(top, vel), in_step), bottom)
        via = self.viable_bound(x, v, bottom, cap)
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


__all__ = ['JerkViabilityBounds', 'g_inverse', 'g_of', 'stop_extremes', 'stop_phases',
           'stop_summary',
           'target_acceleration', 'viable']
