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
        # The constants of (33)-(36), Algorithm 2 and (3), precomputed in the mirrored (2, n)
        # layout (numpy multiplies two arrays faster than an array and a float). This runs at
        # 500 Hz.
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

    def _in_step(self, gap, v, half_travel):
        """(35)-(36), mirrored: the position stays inside the limit over the whole step."""
        in_step = self._scale * (gap - self._dt_vec * v)                      # (36)
        peak = (gap > 0.0) & (gap < half_travel)
        # (35) matters only within dt dq / 2 of a limit: skip it in the common case.
        if np.count_nonzero(peak):
            # np.maximum keeps the unused branch finite where the gap is not positive.
            in_step = np.where(peak, (v * v) / (-2.0 * np.maximum(gap, 1e-300)), in_step)
        return in_step

    def _bounds(self, q, dq):
        v = MIRROR * dq
        gap = self._limit - MIRROR * q
        half_travel = self._half_dt * v
        in_step = self._in_step(gap, v, half_travel)
        vel_step = self._inv_dt * v          # also the viability root's dq / dt
        disc = self._brake_8 * (gap - half_travel) + self._brake_h2
        via = np.sqrt(np.maximum(disc, self._zero)) * self._inv_2dt - (
            self._brake_half + vel_step)                                      # Algorithm 2
        pos = np.minimum(in_step, np.maximum(via, -vel_step))   # stopping within the step
        vel = self._vel_term - vel_step                                       # (3)
        return prioritized_mirrored(self._acc, self._acc_box, self._acc_floor, vel, pos)

    def in_step_position_bounds(self, q, dq) -> AccelerationBounds:
        """Eqs. (33)-(36) alone: the position inside its limits over all of ``[0, dt]``.

        (35) applies where the joint moves towards the limit and the extreme of the parabola
        falls inside the step, i.e. ``0 < 2 (q_M - q) < dt dq``; elsewhere, beyond the limit
        too, (36).

        Args:
            q: positions, one per joint, or an array of any shape for a one-joint method
                (each element a state of that joint).
            dq: velocities, of the shape of ``q``.

        Returns:
            ``(lower, upper)`` of the shape of ``q``.
        """
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        shape = q.shape
        if self._n == 1:
            q, dq = q.reshape(-1), dq.reshape(-1)
        v = MIRROR * dq
        pos = self._in_step(self._limit - MIRROR * q, v, self._half_dt * v)
        return AccelerationBounds((-pos[1]).reshape(shape), pos[0].reshape(shape))


__all__ = ['AccelerationBounds', 'ViabilityBounds']
