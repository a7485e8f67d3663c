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
for any ``dt`` (tested up to 32 ms). Conflicts, possible only outside the viable set, are
resolved by priority (acceleration, velocity, position; see
:func:`~joint_limits_qp.limits.base.prioritized_bounds`).
"""

import numpy as np

from .base import AccelerationBounds, BoundMethod, prioritized_bounds


def position_bounds_within_step(q, dq, q_min, q_max, dt):
    """Acceleration bounds that keep the position inside its limits over all of ``[0, dt]``.

    Eqs. (33)-(36); returns ``(lower, upper)``.
    """
    end_up = (2.0 / (dt * dt)) * (q_max - q - dt * dq)       # (36)
    end_down = (2.0 / (dt * dt)) * (q_min - q - dt * dq)     # mirror of (36)
    gap_up = q_max - q
    gap_down = q - q_min
    # (35) applies where the joint moves towards the limit and the extreme of the parabola
    # falls inside the step, i.e. 0 < 2 (q_M - q) < dt dq; beyond the limit (36) applies.
    inside_up = (dq > 0.0) & (gap_up > 0.0) & (2.0 * gap_up < dt * dq)
    inside_down = (dq < 0.0) & (gap_down > 0.0) & (-2.0 * gap_down > dt * dq)
    dq2 = dq * dq
    peak_up = -dq2 / (2.0 * np.where(inside_up, gap_up, 1.0))          # (35)
    peak_down = dq2 / (2.0 * np.where(inside_down, gap_down, 1.0))      # mirror of (35)
    upper = np.where(inside_up, peak_up, end_up)
    lower = np.where(inside_down, peak_down, end_down)
    return lower, upper


def viability_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, dt):
    """Del Prete (2018), Algorithm 2: the next state can still stop before the limits.

    Returns ``(lower, upper)``.
    """
    a = dt * dt
    two_dq_h = 2.0 * dt * dq
    dq2 = dq * dq
    stop_in_step = -dq / dt
    b1 = two_dq_h - ddq_min * a
    disc1 = b1 * b1 - 4.0 * a * (dq2 + 2.0 * ddq_min * (q_max - q - dt * dq))
    root1 = (np.sqrt(np.maximum(disc1, 0.0)) - b1) / (2.0 * a)
    upper = np.where(disc1 >= 0.0, np.maximum(stop_in_step, root1), stop_in_step)
    b2 = two_dq_h - ddq_max * a
    disc2 = b2 * b2 - 4.0 * a * (dq2 - 2.0 * ddq_max * (q + dt * dq - q_min))
    root2 = (-np.sqrt(np.maximum(disc2, 0.0)) - b2) / (2.0 * a)
    lower = np.where(disc2 >= 0.0, np.minimum(stop_in_step, root2), stop_in_step)
    return lower, upper


class ViabilityBounds(BoundMethod):
    """Del Prete (2018): position within the step (33)-(36), viability, (3), acceleration limits.

    Args:
        limits: the joint limits.
        dt: control period in seconds; any ``dt > 0``.
    """

    name = 'viability'
    parameters = ()
    guarantees_limits = True

    def __init__(self, limits, dt):
        super().__init__(limits, dt)
        lim = self.limits
        self._acc = (lim.ddq_min, lim.ddq_max)
        self._dq_min_term = lim.dq_min / self.dt
        self._dq_max_term = lim.dq_max / self.dt

    def _bounds(self, q, dq):
        lim = self.limits
        pos_low, pos_high = position_bounds_within_step(q, dq, lim.q_min, lim.q_max, self.dt)
        via_low, via_high = viability_bounds(
            q, dq, lim.q_min, lim.q_max, lim.ddq_min, lim.ddq_max, self.dt)
        vel_step = dq / self.dt
        vel = (self._dq_min_term - vel_step, self._dq_max_term - vel_step)   # (3)
        pos = (np.maximum(pos_low, via_low), np.minimum(pos_high, via_high))
        return prioritized_bounds(self._acc, vel, pos)


__all__ = ['AccelerationBounds', 'ViabilityBounds', 'position_bounds_within_step',
           'viability_bounds']
