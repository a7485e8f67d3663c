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

r"""Exponential Control Barrier Functions (E-CBF), Section 2.2 of Testa et al. (HFR 2023).

With ``h_m = q - q_m``, ``h_M = q_M - q`` (12) and the exponential barrier
``h_E = \dot h + \alpha_1 h`` (14), imposing ``\dot h_E >= -\alpha_2 h_E`` (11) gives

.. math::

    -(\alpha_1 + \alpha_2)\dot q_{k-1} - \alpha_1\alpha_2 (q_{k-1} - q_m) \le \ddot q_k \le
    -(\alpha_1 + \alpha_2)\dot q_{k-1} + \alpha_1\alpha_2 (q_M - q_{k-1}) \qquad (17)

and the velocity barrier ``h = \dot q - \dot q_m`` with (10) gives

.. math::

    \alpha_3 (\dot q_m - \dot q_{k-1}) \le \ddot q_k \le
    \alpha_3 (\dot q_M - \dot q_{k-1}) \qquad (19)

combined with the acceleration limits and Algorithm 2 as in Algorithm 3. The printed (19)
writes ``\dot q_k``; the velocity known when the bounds are computed is ``\dot q_{k-1}`` (as
in (17), and as the equivalence of (19) with (8) at ``\alpha_3 = 1/(p\,dt)`` requires).

The barrier holds in continuous time; in discrete time, with acceleration limits, it does not
guarantee the limits (Section 3 tunes ``\alpha = 15`` to keep them within 1e-4 rad).
"""

import numpy as np

from .base import AccelerationBounds, BoundMethod, check_flipping_bounds
from ..checks.validation import positive_number


class CBFBounds(BoundMethod):
    """Algorithm 3 (Joint-Limits-CBF): eqs. (17), (19), the acceleration limits and Algorithm 2.

    Args:
        limits: the joint limits.
        dt: control period in seconds (the barrier itself is continuous-time).
        alpha: sets ``alpha1 = alpha2 = alpha3`` (the paper's simplification), 1/s.
        alpha1, alpha2, alpha3: override each one; all must be positive.
    """

    name = 'cbf'
    parameters = ('alpha1', 'alpha2', 'alpha3')

    def __init__(self, limits, dt, alpha=15.0, alpha1=None, alpha2=None, alpha3=None):
        super().__init__(limits, dt)
        alpha = positive_number('alpha', alpha)
        self.alpha1 = positive_number('alpha1', alpha if alpha1 is None else alpha1)
        self.alpha2 = positive_number('alpha2', alpha if alpha2 is None else alpha2)
        self.alpha3 = positive_number('alpha3', alpha if alpha3 is None else alpha3)
        lim = self.limits
        self._damping = self.alpha1 + self.alpha2
        self._stiffness = self.alpha1 * self.alpha2
        self._dq_min_term = self.alpha3 * lim.dq_min
        self._dq_max_term = self.alpha3 * lim.dq_max

    def _bounds(self, q, dq):
        lim = self.limits
        damping = self._damping * dq
        pos_low = self._stiffness * (lim.q_min - q) - damping      # (17), lower
        pos_high = self._stiffness * (lim.q_max - q) - damping     # (17), upper
        vel = self.alpha3 * dq
        lower = np.maximum(np.maximum(pos_low, self._dq_min_term - vel), lim.ddq_min)  # (19)
        upper = np.minimum(np.minimum(pos_high, self._dq_max_term - vel), lim.ddq_max)
        return AccelerationBounds(*check_flipping_bounds(lower, upper, lim.ddq_min, lim.ddq_max))
