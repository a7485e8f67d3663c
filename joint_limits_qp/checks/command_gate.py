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

r"""The last check before a command leaves the core: finite, inside the limits, continuous.

Every command the control loop returns has passed :meth:`CommandGate.check` against the previous
command. The checks are what the hardware would answer with a fault, not what a bound method
promises:

- every value finite (a NaN reaches a UR as a fault at best);
- the step's acceleration within the acceleration limits, :math:`\ddot q_{min} \le \ddot q_k
  \le \ddot q_{max}`: with (1)-(2), the command's second difference is
  :math:`(\ddot q_k + \ddot q_{k-1})\,dt^2/2`, so it stays within :math:`\ddot q_{max} dt^2`;
- the velocity within the velocity limits; the position step is then at most
  :math:`\dot q_{max}\,dt` (the UR's protective stop: "velocity required to reach the received
  target within 0.002 s");
- the position within the robot's own position limits (the URDF's), or, for an arm started
  outside them, no farther outside than the previous command.

The task's tighter position limits are the bound methods' work (invariance and viability keep
them by construction; naive, PSAP and CBF approximate them, which is the paper's comparison).
A command that fails is replaced by the loop's braking command; see
:class:`~joint_limits_qp.control_loop.ControlLoop`.
"""

from typing import Optional

import numpy as np


class CommandGate:
    """The checks of a command against the previous one (see the module).

    Args:
        q_min: the robot's lower position limits, rad.
        q_max: its upper position limits, rad.
        dq_min: the enforced lower velocity limits, rad/s.
        dq_max: the enforced upper velocity limits, rad/s.
        ddq_min: the enforced lower acceleration limits, rad/s^2.
        ddq_max: the enforced upper acceleration limits, rad/s^2.
        names: joint names for the messages.
        tolerance: relative rounding tolerance on every limit (plus ``1e-12`` absolute).
    """

    def __init__(self, q_min, q_max, dq_min, dq_max, ddq_min, ddq_max, names,
                 tolerance: float = 1e-9):
        def widened(low, high):
            low = np.array(low, dtype=float)
            high = np.array(high, dtype=float)
            return (low - tolerance * np.abs(low) - 1e-12,
                    high + tolerance * np.abs(high) + 1e-12)
        self._q = widened(q_min, q_max)
        self._dq = widened(dq_min, dq_max)
        self._ddq = widened(ddq_min, ddq_max)
        # The three boxes end to end, in check()'s order (acceleration, velocity, position):
        # one comparison pair over the stacked command decides the common case.
        self._low = np.concatenate((self._ddq[0], self._dq[0], self._q[0]))
        self._high = np.concatenate((self._ddq[1], self._dq[1], self._q[1]))
        self.names = tuple(names)

    @classmethod
    def for_loop(cls, model, limits) -> 'CommandGate':
        """The gate for a robot model (position limits) and the enforced joint limits."""
        return cls(model.q_min, model.q_max, limits.dq_min, limits.dq_max, limits.ddq_min,
                   limits.ddq_max, model.joint_names)

    def check(self, q_previous, q, dq, ddq) -> Optional[str]:
        """``None`` when the command ``(q, dq)`` reached with ``ddq`` passes, else why not."""
        # The common case in ~4 us: every value inside its box. A comparison with NaN is
        # False, so a NaN (or an infinity) fails it too, and no arithmetic can overflow here.
        stacked = np.concatenate((ddq, dq, q))
        inside = np.greater_equal(stacked, self._low) & np.less_equal(stacked, self._high)
        if np.count_nonzero(inside) == inside.size:
            return None
        return self._refusal(q_previous, q, dq, ddq)

    def _refusal(self, q_previous, q, dq, ddq) -> Optional[str]:
        """:meth:`check` for a command outside a box: which check fails, and where."""
        with np.errstate(over='ignore', invalid='ignore'):
            total = float(q.dot(q) + dq.dot(dq) + ddq.dot(ddq))
        if not np.isfinite(total):
            finite = np.isfinite(q) & np.isfinite(dq) & np.isfinite(ddq)
            if not finite.all():      # else only the squares overflowed: the checks below say
                return self._name('non-finite command', ~finite, q)
        low, high = self._ddq
        bad = (ddq < low) | (ddq > high)
        if bad.any():
            return self._name('acceleration outside the limits', bad, ddq)
        low, high = self._dq
        bad = (dq < low) | (dq > high)
        if bad.any():
            return self._name('velocity outside the limits', bad, dq)
        low, high = self._q
        bad = (q < low) | (q > high)
        if bad.any():
            # Outside (started outside): allowed only if not farther out than before.
            outside_before = np.maximum(low - q_previous, q_previous - high)
            outside_now = np.maximum(low - q, q - high)
            bad &= outside_now > np.maximum(outside_before, 0.0)
            if bad.any():
                return self._name('position outside the robot limits', bad, q)
        return None

    def _name(self, what, mask, values) -> str:
        joints = {self.names[i]: float(f'{values[i]:.6g}') for i in np.flatnonzero(mask)}
        return f'{what}: {joints}'


__all__ = ['CommandGate']
