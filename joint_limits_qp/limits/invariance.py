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

r"""Invariance (viability) bounds, Section 2.3 of Testa et al. (HFR 2023), Algorithms 4 and 5.

The feasible set (20) is made positively invariant (21) by asking that after the step the joint
can still stop before the limit it moves towards, braking with the acceleration limit. For the
upper limit, with the state ``(q, dq)`` at ``k-1`` and ``ddq`` the acceleration of step ``k``:

.. math::

    (\dot q + dt\,\ddot q)^2 \le -2\ddot q_m
        \left(q_M - q - dt\,\dot q - \tfrac{dt^2}{2}\ddot q\right) \qquad (25)

i.e. ``a ddq^2 + b ddq + c <= 0`` with ``a = dt^2``, ``b = dt (2 dq - ddq_m dt)``,
``c = dq^2 + 2 ddq_m (q_M - q - dt dq)`` (Algorithm 4, lines 2-4), whose larger root is the
upper bound; for the lower limit (27) gives ``b = dt (2 dq - ddq_M dt)``,
``c = dq^2 - 2 ddq_M (q + dt dq - q_m)`` (lines 10-11), whose smaller root is the lower bound.
Where the discriminant is negative (a state that can no longer stop in time) Algorithm 4 takes
the parabola's vertex ``-b / (2a)``: the acceleration that comes closest. The position at the
end of the step (26) bounds the case where the velocity keeps its sign; it never binds inside
the viable set at small ``dt`` (as the paper notes) but does outside it.

The velocity limits are (3), and Algorithm 5 combines them with the acceleration limits.

``p > 1`` is the *PSAP-aided invariance* of Section 3 (the paper's choice, ``p = 2``): the
prediction horizon ``dt`` of (25)-(27) is replaced by ``p dt``, as OpenSoT does, which brakes a
little earlier and removes the chattering at the limit. The velocity bound (3) keeps ``dt``, and
(26) is applied over the real step ``dt`` as well as over ``p dt``: over ``p dt`` alone a joint
resting at its limit could end the step past it by up to ``ddq_max dt^2 / 8`` (2.5e-6 rad seen
in the UR5e pick-and-place), since the prediction assumes the acceleration held for ``p`` steps.

Where the printed paper differs from what is implemented:

- Algorithm 4, lines 3 and 10, print the velocity limits ``dq_m, dq_M`` inside ``b``; expanding
  (25) and (27) gives the acceleration limits ``ddq_m, ddq_M`` there.
- Algorithm 4 also keeps the other two roots (``b1_l``, the smaller root of the upper-limit
  quadratic, and ``b2_u``). They come from applying (25) when the next velocity points *away*
  from the limit, where it is not needed, and they only restrict motion away from the limit; we
  drop them, as Del Prete (2018) and OpenSoT's viability constraint do.
- The case conditions printed with (23) and (25)-(27) are inverted (``Psi_{m,2}`` as a minimum
  of a downward parabola is unbounded): (25) is the condition while the velocity still points
  at the limit, (26) the one while it keeps its sign.
- Algorithm 5, line 5, takes the *upper* velocity bound of (3) into the lower bound, and line 6
  the lower one into the upper bound; the intent, implemented here, is
  ``b_l = max(pos_l, vel_l, ddq_m)`` and ``b_u = min(pos_u, vel_u, ddq_M)``.
- Lines 7-8 of Algorithm 5 resolve conflicts with checkFlippingBounds. Inside the viable set
  the bounds never conflict (tested); outside it flipping lets the velocity run past its limit,
  so this method resolves conflicts by priority instead (acceleration, velocity, position; see
  :func:`~joint_limits_qp.limits.base.prioritized_bounds`).

With ``p = 1`` every acceleration within the bounds keeps a viable state viable at the end of
the step, for limits that fit the control period (the conditions of
:func:`~joint_limits_qp.limits.base.check_fits_control_period`, which the constructor checks
for ``p = 1``: sufficient here too, though not all necessary, since the end of the step
alone asks for less braking than (35); tested); the limits may still be crossed *inside* the step,
by up to ``|ddq_m| dt^2 / 32`` (the Appendix; 6.3e-7 rad at 1 ms, 6.4e-4 rad at 32 ms), which
:mod:`~joint_limits_qp.limits.viability` prevents. With ``p > 1`` the state after one step
may leave the viable set (its position stays inside, by (26) over ``dt``), so later steps can
cross the limit: pushed into it at 1 ms, ``p = 2`` crossed it only inside steps (9e-7 rad),
``p = 5`` by 9e-6 rad at the end of a step (test/test_limits_all_methods.py).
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
from ..checks.validation import positive_number


class InvarianceBounds(BoundMethod):
    """Algorithm 5 (Joint-Limits-Invariance), with Algorithm 4 over a horizon of ``p dt``.

    Args:
        limits: the joint limits.
        dt: control period in seconds.
        p: horizon factor, ``p >= 1``: 1 is the plain method, 2 the paper's PSAP-aided
            invariance.

    Raises:
        PreconditionError: with ``p = 1`` (the guarantee), limits that do not fit ``dt``.

    Both sides of each joint are computed at once, the lower side mirrored (see
    :func:`~joint_limits_qp.limits.base.prioritized_mirrored`): the upper limit's formulas
    applied to ``[q; -q]`` give ``[upper; -lower]``. For the upper limit, with the braking
    ``D = -ddq_m`` and the horizon ``h = p dt``, (25) written in the next velocity
    ``v = dq + h ddq`` reads ``v^2 + D h v - 2 D (q_M - q - h dq / 2) <= 0``, whose larger root
    is ``v = (-D h + sqrt(D^2 h^2 + 8 D (q_M - q - h dq / 2))) / 2``: Algorithm 4's
    ``(-b + sqrt(Delta)) / (2a)`` (``Delta = h^2 (D^2 h^2 + 8 D (...))``) with fewer operations.
    A negative discriminant gives the vertex ``-b / (2a)`` (line 9), as ``sqrt(max(Delta, 0))``
    does. ``test/bound_oracle.py`` writes the formulas out one limit at a time; the tests
    compare the two bit for bit.
    """

    name = 'invariance'
    parameters = ('p',)

    def __init__(self, limits, dt, p=1.0):
        super().__init__(limits, dt)
        self.p = positive_number('p', p, minimum=1.0, inclusive=True)
        self.guarantees_limits = self.p == 1.0
        if self.guarantees_limits:
            check_fits_control_period(self.limits, self.dt, f'{self.name} (p = 1)')
        self._horizon = h = self.p * self.dt
        lim = self.limits
        # The constants of (25)-(27) and (3), precomputed in the mirrored (2, n) layout (numpy
        # multiplies two arrays faster than an array and a float). This runs at 500 Hz.
        shape = (2, self._n)
        ones = np.ones(shape)
        brake = mirrored(-lim.ddq_min, -lim.ddq_max)      # [-ddq_min; ddq_max]
        self._limit = mirrored(lim.q_max, lim.q_min)
        self._half_h = 0.5 * h * ones
        self._inv_h = ones / h
        self._inv_2h = 0.5 * ones / h
        self._brake_h2 = (brake * h) ** 2 * ones
        self._brake_8 = 8.0 * brake * ones
        self._brake_half = 0.5 * brake * ones
        self._zero = np.zeros(shape)
        self._end_scale = np.full(shape, 2.0 / (h * h))
        self._horizon_vec = np.full(shape, h)
        # (26) over the real step too when the horizon is longer (see the module docstring).
        self._step_scale = np.full(shape, 2.0 / (self.dt * self.dt)) if self.p != 1.0 else None
        self._dt_vec = np.full(shape, self.dt)
        self._inv_dt = np.full(shape, 1.0 / self.dt)
        self._acc = (lim.ddq_min, lim.ddq_max)
        self._acc_box = mirrored(lim.ddq_max, lim.ddq_min)
        self._acc_floor = mirrored(lim.ddq_min, lim.ddq_max)
        self._vel_term = mirrored(lim.dq_max / self.dt, lim.dq_min / self.dt)

    def _stopping(self, gap, v):
        """The roots of (25) and (27), mirrored: the joint can still brake before the limit."""
        disc = self._brake_8 * (gap - self._half_h * v) + self._brake_h2
        return np.sqrt(np.maximum(disc, self._zero)) * self._inv_2h - (
            self._brake_half + self._inv_h * v)

    def _position(self, gap, v):
        """Algorithm 4: (25)-(27) over the horizon and, for ``p > 1``, (26) over ``dt``."""
        pos = np.minimum(self._stopping(gap, v),
                         self._end_scale * (gap - self._horizon_vec * v))   # (26)
        if self._step_scale is not None:
            pos = np.minimum(pos, self._step_scale * (gap - self._dt_vec * v))
        return pos

    def _bounds(self, q, dq):
        v = MIRROR * dq
        gap = self._limit - MIRROR * q
        vel = self._vel_term - self._inv_dt * v                               # (3)
        return prioritized_mirrored(self._acc, self._acc_box, self._acc_floor, vel,
                                    self._position(gap, v))

    def position_bounds(self, q, dq, end_of_step=True) -> AccelerationBounds:
        """Algorithm 4 alone, without the velocity and acceleration limits (Algorithm 5).

        Args:
            q: positions, one per joint, or an array of any shape for a one-joint method
                (each element a state of that joint).
            dq: velocities, of the shape of ``q``.
            end_of_step: tighten the roots of (25)/(27) by the end-of-step position (26), as
                the method does; ``False`` gives Algorithm 4 as printed (the Appendix's
                comparison).

        Returns:
            ``(lower, upper)`` of the shape of ``q``.
        """
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        shape = q.shape
        if self._n == 1:
            q, dq = q.reshape(-1), dq.reshape(-1)
        v = MIRROR * dq
        gap = self._limit - MIRROR * q
        pos = self._position(gap, v) if end_of_step else self._stopping(gap, v)
        return AccelerationBounds((-pos[1]).reshape(shape), pos[0].reshape(shape))
