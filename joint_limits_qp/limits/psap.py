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

r"""P-Step-Ahead Predictor (PSAP), Section 2.1 of Testa et al. (HFR 2023), after Park et al. 1998.

The position and velocity at ``p`` steps ahead are predicted with the acceleration held,
eqs. (6)-(7), which turns (3)-(4) into

.. math::

    \frac{\dot q_m - \dot q_{k-1}}{p\,dt} \le \ddot q_k \le
    \frac{\dot q_M - \dot q_{k-1}}{p\,dt} \qquad (8)

    2\frac{q_m - q_{k-1} - p\,dt\,\dot q_{k-1}}{(p\,dt)^2} \le \ddot q_k \le
    2\frac{q_M - q_{k-1} - p\,dt\,\dot q_{k-1}}{(p\,dt)^2} \qquad (9)

combined with the acceleration limits (5) and made feasible by checkFlippingBounds
(Algorithm 1, using Algorithm 2). Algorithm 1's line 2 says ``p > 1``; the text says
``p >= 1``, and ``p = 1`` is the naive bounds (3)-(5): we accept ``p >= 1``.

PSAP does not guarantee the limits: with ``p = 100`` the Section 3 study exceeds the upper
position limit by about 0.02 rad.
"""

import numpy as np

from .base import AccelerationBounds, BoundMethod, check_flipping_bounds
from ..checks.validation import positive_number


class PSAPBounds(BoundMethod):
    """Algorithm 1 (Joint-Limits-PSAP): eqs. (8), (9), (5) and Algorithm 2.

    Args:
        limits: the joint limits.
        dt: control period in seconds.
        p: prediction horizon in steps, ``p >= 1``.
    """

    name = 'psap'
    parameters = ('p',)

    def __init__(self, limits, dt, p=100.0):
        super().__init__(limits, dt)
        self.p = positive_number('p', p, minimum=1.0, inclusive=True)
        horizon = self.p * self.dt
        lim = self.limits
        # Constant parts of (8) and (9), so that a step costs few array operations.
        self._c_pos = 2.0 / (horizon * horizon)
        self._c_vel = 2.0 / horizon
        self._vel_gain = 1.0 / horizon
        self._dq_min_term = lim.dq_min / horizon
        self._dq_max_term = lim.dq_max / horizon

    def _bounds(self, q, dq):
        lim = self.limits
        travel = self._c_vel * dq
        pos_low = self._c_pos * (lim.q_min - q) - travel          # (9), lower
        pos_high = self._c_pos * (lim.q_max - q) - travel         # (9), upper
        vel = self._vel_gain * dq
        lower = np.maximum(np.maximum(pos_low, self._dq_min_term - vel), lim.ddq_min)  # line 5
        upper = np.minimum(np.minimum(pos_high, self._dq_max_term - vel), lim.ddq_max)  # line 6
        return AccelerationBounds(*check_flipping_bounds(lower, upper, lim.ddq_min, lim.ddq_max))
