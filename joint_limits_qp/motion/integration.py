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

r"""Double integration of the commanded acceleration, eqs. (1)-(2) of Testa et al. (HFR 2023).

One place for the integration that the controller (to turn the QP's accelerations into position
commands), the simulator and the fake hardware all use:

.. math::

    \dot q_k = \dot q_{k-1} + dt\,\ddot q_k \qquad (1)

    q_k = q_{k-1} + dt\,\dot q_{k-1} + \tfrac{1}{2} dt^2 \ddot q_k \qquad (2)

The acceleration is constant over the step, so (1)-(2) are the exact solution of the double
integrator over ``[0, dt]``, not an approximation.
"""

import numpy as np


def integrate(q, dq, ddq, dt):
    """Return ``(q_k, dq_k)`` after one step of constant acceleration ``ddq``, eqs. (1)-(2).

    Args:
        q: positions ``q_{k-1}``.
        dq: velocities ``dq_{k-1}``.
        ddq: acceleration ``ddq_k``, held over the step.
        dt: step length in seconds.

    Returns:
        A tuple of new arrays ``(q_k, dq_k)``.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    ddq = np.asarray(ddq, dtype=float)
    q_next = q + dt * dq + (0.5 * dt * dt) * ddq
    dq_next = dq + dt * ddq
    return q_next, dq_next


def position_in_step(q, dq, ddq, t):
    """Position at time ``t`` in ``[0, dt]`` inside a step of constant acceleration, as in (33)."""
    return q + t * dq + 0.5 * t * t * ddq


def extreme_in_step(q, dq, ddq, dt):
    """Largest and smallest position reached within ``[0, dt]`` (Appendix, eqs. (33)-(34)).

    The position is a parabola in time; besides the ends of the step it has an extreme at
    ``t = -dq/ddq`` (33) when the velocity changes sign inside the step.

    Returns:
        ``(q_highest, q_lowest)`` arrays over the step.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    ddq = np.asarray(ddq, dtype=float)
    q_end = position_in_step(q, dq, ddq, dt)
    highest = np.maximum(q, q_end)
    lowest = np.minimum(q, q_end)
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        t_extreme = np.where(ddq != 0.0, -dq / np.where(ddq != 0.0, ddq, 1.0), -1.0)
    inside = (t_extreme > 0.0) & (t_extreme < dt)
    q_extreme = position_in_step(q, dq, ddq, np.where(inside, t_extreme, 0.0))
    highest = np.where(inside, np.maximum(highest, q_extreme), highest)
    lowest = np.where(inside, np.minimum(lowest, q_extreme), lowest)
    return highest, lowest
