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

r"""Discrete-time viability bounds of Del Prete (RA-L 3(1), 2018): the Appendix of Testa et al.

For larger control periods, keeping the limit at the ends of each step is not enough: with the
acceleration held over ``[0, dt]`` the position is a parabola whose extreme is reached inside the
step at ``t_max = -dq / ddq`` (33) when the velocity changes sign there (34). Keeping the
upper limit at every instant of the step then means

.. math::

    \ddot q \le -\frac{\dot q^2}{2 (q_M - q)} \qquad (35)

when the extreme falls inside the step, and the end-of-step bound otherwise

.. math::

    \ddot q \le \frac{2}{dt^2} (q_M - q - dt\,\dot q) \qquad (36)

which is also (26). The two cases split where ``2 (q_M - q) = dt dq``; the union of the
admissible sets of both cases is ``ddq <= (36)`` on one side of the split and
``ddq <= (35)`` on the other (Del Prete 2018, Algorithm 1). The lower limit is the mirror image.
The printed (34) writes ``delta t`` for ``dt``.

Viability (Del Prete 2018, Algorithm 2): the state after the step must be able to stop before
the limit with the maximum deceleration; this is the quadratic of (25) (Algorithm 4 of Testa et
al.), whose larger root bounds the acceleration, with ``-dq / dt`` (stopping within the step)
always admissible. The velocity limits are (3); the acceleration limits bound the rest.

Together these keep a viable state viable, and the position inside its limits at every instant,
for any ``dt`` (tested up to 32 ms), provided the limits fit the control period: one step of
full braking must fit in the velocity range, ``dt |ddq_m| <= |dq_m|`` and ``dt ddq_M <= dq_M``,
and the position range must hold that step and the stop that follows it,
``q_M - q_m >= dt^2 |ddq_m| (1 + |ddq_m| / ddq_M) / 2`` and its mirror (for symmetric limits
``ddq_max dt^2``; the paper's joint at 32 ms: 0.64 <= 3.14 rad/s, 0.02 <= 2.4 rad). Otherwise
the continuous viable set is not invariant in discrete time: on its boundary the full braking
that stopping needs (35) would overrun the velocity limit within the step, or leave a state
that cannot stop before the other limit; no acceleration keeps the limits, and the bounds
conflict even there (found by the property tests, test/test_limits_viability.py). The
constructor checks these conditions per joint
(:func:`~joint_limits_qp.limits.base.check_fits_control_period`, which derives them) and
refuses limits that do not fit: at 1 Hz the UR5e's elbow (5 rad/s^2, pi rad/s, 1.7 rad) would
otherwise pass its limit by 0.19 rad at the end of a step and 0.54 rad within one. Conflicts,
otherwise possible only
outside the viable set, are resolved by priority (acceleration, velocity, position; see
:func:`~joint_limits_qp.limits.base.prioritized_bounds`).
"""

import numpy as np

from .base import (
    AccelerationBounds,
    BoundMethod,
    check_fits_control_period,
    MIRROR,
    mirrored,
    prioritized_mirrored,
)
from .invariance import stopping_bounds


class InStepPositionBounds:
    """Acceleration bounds that keep the position inside its limits over all of ``[0, dt]``.

    Eqs. (33)-(36), element-wise. (35) applies where the joint moves towards the limit and the
    extreme of the parabola falls inside the step, i.e. ``0 < 2 (q_M - q) < dt dq``; elsewhere,
    beyond the limit too, (36). The constants depend only on ``dt`` and are computed once;
    calling the object returns ``(lower, upper)``.
    """

    def __init__(self, dt, shape=()):
        self._dt = np.full(shape, float(dt))
        self._half_dt = np.full(shape, 0.5 * dt)
        self._scale = np.full(shape, 2.0 / (dt * dt))

    def __call__(self, q, dq, q_min, q_max):
        travel = self._dt * dq
        half_travel = self._half_dt * dq
        gap_up = q_max - q
        gap_down = q - q_min
        upper = self._scale * (gap_up - travel)                      # (36)
        lower = self._scale * (q_min - q - travel)                   # its mirror
        peak_up = (gap_up > 0.0) & (gap_up < half_travel)
        peak_down = (gap_down > 0.0) & (gap_down < -half_travel)
        # (35) matters only within dt dq / 2 of a limit: skip it in the common case.
        if peak_up.any():
            # np.maximum keeps the unused branch finite where the gap is not positive.
            peak = (dq * dq) / (-2.0 * np.maximum(gap_up, 1e-300))   # (35)
            upper = np.where(peak_up, peak, upper)
        if peak_down.any():
            peak = (dq * dq) / (2.0 * np.maximum(gap_down, 1e-300))  # its mirror
            lower = np.where(peak_down, peak, lower)
        return lower, upper


def position_bounds_within_step(q, dq, q_min, q_max, dt):
    """:class:`InStepPositionBounds` in one call: ``(lower, upper)``, eqs. (33)-(36)."""
    return InStepPositionBounds(dt)(q, dq, q_min, q_max)


def viability_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, dt):
    """Del Prete (2018), Algorithm 2: the next state can still stop before the limits.

    The roots of the quadratic (25)/(27) (:func:`~.invariance.stopping_bounds` over one step),
    with stopping within the step, ``ddq = -dq / dt``, always admissible: a next state at rest
    is viable wherever its position is inside the limits, which the position bounds ensure.
    Where the discriminant is negative the root is below ``-dq / dt``, so this also gives
    Algorithm 2's ``-dq / dt`` there. Returns ``(lower, upper)``.
    """
    lower, upper = stopping_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, dt)
    stop = dq / -dt
    return np.minimum(lower, stop), np.maximum(upper, stop)


class ViabilityBounds(BoundMethod):
    """Del Prete (2018): position within the step (33)-(36), viability, (3), acceleration limits.

    Args:
        limits: the joint limits; they must fit the control period (see the module).
        dt: control period in seconds.

    Raises:
        PreconditionError: (an :class:`~joint_limits_qp.errors.InvalidParameterError`) a
            joint whose limits do not fit ``dt``, named with the condition and the numbers.
    """

    name = 'viability'
    parameters = ()
    guarantees_limits = True

    def __init__(self, limits, dt):
        super().__init__(limits, dt)
        check_fits_control_period(self.limits, self.dt, self.name)
        lim = self.limits
        dt = self.dt
        # position_bounds_within_step() and viability_bounds() with the constants precomputed,
        # both sides of each joint in one (2, n) array, the lower side mirrored (see
        # prioritized_mirrored): the upper limit's formulas applied to [q; -q] give
        # [upper; -lower], bit for bit. This runs at 500 Hz.
        shape = (2, self._n)
        ones = np.ones(shape)
        brake = mirrored(-lim.ddq_min, -lim.ddq_max)      # [-ddq_min; ddq_max]
        self._limit = mirrored(lim.q_max, lim.q_min)
        self._dt_vec = np.full(shape, dt)
        self._half_dt = np.full(shape, 0.5 * dt)
        self._scale = np.full(shape, 2.0 / (dt * dt))
        self._inv_2dt = 0.5 * ones / dt
        self._brake_h2 = (brake * dt) ** 2 * ones
        self._brake_8 = 8.0 * brake * ones
        self._brake_half = 0.5 * brake * ones
        self._zero = np.zeros(shape)
        self._inv_dt = np.full(shape, 1.0 / dt)
        self._acc = (lim.ddq_min, lim.ddq_max)
        self._acc_box = mirrored(lim.ddq_max, lim.ddq_min)
        self._acc_floor = mirrored(lim.ddq_min, lim.ddq_max)
        self._vel_term = mirrored(lim.dq_max / dt, lim.dq_min / dt)

    def _bounds(self, q, dq):
        x = MIRROR * q
        v = MIRROR * dq
        gap = self._limit - x
        half_travel = self._half_dt * v
        in_step = self._scale * (gap - self._dt_vec * v)                      # (36)
        peak = (gap > 0.0) & (gap < half_travel)
        # (35) matters only within dt dq / 2 of a limit: skip it in the common case.
        if np.count_nonzero(peak):
            # np.maximum keeps the unused branch finite where the gap is not positive.
            in_step = np.where(peak, (v * v) / (-2.0 * np.maximum(gap, 1e-300)), in_step)
        vel_step = self._inv_dt * v          # also the viability root's dq / dt
        disc = self._brake_8 * (gap - half_travel) + self._brake_h2
        via = np.sqrt(np.maximum(disc, self._zero)) * self._inv_2dt - (
            self._brake_half + vel_step)                                      # Algorithm 2
        pos = np.minimum(in_step, np.maximum(via, -vel_step))   # stopping within the step
        vel = self._vel_term - vel_step                                       # (3)
        return prioritized_mirrored(self._acc, self._acc_box, self._acc_floor, vel, pos)


__all__ = ['AccelerationBounds', 'InStepPositionBounds', 'ViabilityBounds',
           'position_bounds_within_step',
           'viability_bounds']
