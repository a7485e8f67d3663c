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

r"""The naive bounds, eqs. (3)-(5) of Testa et al. (HFR 2023).

One step of (1)-(2) is asked to land inside the velocity limits (3) and the position limits (4),
with the acceleration limits (5):

.. math::

    \frac{\dot q_m - \dot q_{k-1}}{dt} \le \ddot q_k \le
    \frac{\dot q_M - \dot q_{k-1}}{dt} \qquad (3)

    2\frac{q_m - q_{k-1} - dt\,\dot q_{k-1}}{dt^2} \le \ddot q_k \le
    2\frac{q_M - q_{k-1} - dt\,\dot q_{k-1}}{dt^2} \qquad (4)

This is PSAP with ``p = 1``. The paper notes that (3)-(5) can be infeasible together; so that the
QP never is, the conflict is resolved with checkFlippingBounds (Algorithm 2), as for PSAP. It
does not keep the position limits: a joint arriving at speed cannot stop in one step.
"""

from .psap import PSAPBounds


class NaiveBounds(PSAPBounds):
    """Eqs. (3), (4), (5), made feasible by Algorithm 2. No parameters."""

    name = 'naive'
    parameters = ()

    def __init__(self, limits, dt):
        super().__init__(limits, dt, p=1.0)
