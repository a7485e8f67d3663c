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

"""The bound formulas of the paper written out plainly: the oracle of the fast kernels.

The package has one implementation per method, vectorised over both sides of each joint at
once (:mod:`joint_limits_qp.limits`); here are the formulas they implement, one limit at a
time, element-wise over arrays of any shape (numpy only). The tests check the kernels against
them bit for bit (``test_limits_invariance.py``, ``test_limits_viability.py``,
``test_bench.py``).
"""

import numpy as np


def stopping_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, horizon):
    """Algorithm 4's roots of (25) (upper limit) and (27) (lower limit): ``(lower, upper)``.

    Written in the next velocity ``v = dq + h ddq`` (``h`` the horizon), (25) reads
    ``v^2 + D h v - 2 D (q_M - q - h dq / 2) <= 0`` with the braking ``D = -ddq_m``, whose
    larger root is ``v = (-D h + sqrt(D^2 h^2 + 8 D (q_M - q - h dq / 2))) / 2``. A negative
    discriminant gives the vertex ``-b / (2a)`` (Algorithm 4, line 9), as
    ``sqrt(max(Delta, 0))`` does. The lower bound from (27) is the mirror image.
    """
    brake = -np.asarray(ddq_min, dtype=float)
    accel = np.asarray(ddq_max, dtype=float)
    h = float(horizon)
    ones = np.ones(np.broadcast(brake, accel).shape)
    half_travel = 0.5 * h * ones * dq
    per_horizon = ones / h * dq
    disc_up = 8.0 * brake * ones * (q_max - q - half_travel) + (brake * h) ** 2 * ones
    upper = np.sqrt(np.maximum(disc_up, 0.0)) * (0.5 * ones / h) - (
        0.5 * brake * ones + per_horizon)
    disc_down = 8.0 * accel * ones * (q - q_min + half_travel) + (accel * h) ** 2 * ones
    root_down = np.sqrt(np.maximum(disc_down, 0.0))
    lower = (0.5 * accel * ones - per_horizon) - root_down * (0.5 * ones / h)
    return lower, upper


def invariance_position_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, horizon):
    """Algorithm 4 with (26): :func:`stopping_bounds` tightened by the end-of-step position."""
    lower, upper = stopping_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, horizon)
    travel = horizon * dq
    scale = 2.0 / (horizon * horizon)
    upper = np.minimum(upper, scale * (q_max - q - travel))     # (26)
    lower = np.maximum(lower, scale * (q_min - q - travel))     # its mirror
    return lower, upper


def position_bounds_within_step(q, dq, q_min, q_max, dt):
    """Eqs. (33)-(36): the position stays inside its limits over all of ``[0, dt]``.

    (35) applies where the joint moves towards the limit and the extreme of the parabola falls
    inside the step, ``0 < 2 (q_M - q) < dt dq``; elsewhere, beyond the limit too, (36).
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    travel = dt * dq
    half_travel = 0.5 * dt * dq
    gap_up = q_max - q
    gap_down = q - q_min
    scale = 2.0 / (dt * dt)
    upper = scale * (gap_up - travel)                      # (36)
    lower = scale * (q_min - q - travel)                   # its mirror
    peak_up = (gap_up > 0.0) & (gap_up < half_travel)
    peak_down = (gap_down > 0.0) & (gap_down < -half_travel)
    with np.errstate(divide='ignore', invalid='ignore'):
        upper = np.where(peak_up, (dq * dq) / (-2.0 * np.maximum(gap_up, 1e-300)), upper)  # (35)
        lower = np.where(peak_down, (dq * dq) / (2.0 * np.maximum(gap_down, 1e-300)), lower)
    return lower, upper


def viability_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, dt):
    """Del Prete (2018), Algorithm 2: the next state can still stop before the limits.

    The roots of (25)/(27) over one step, with stopping within the step, ``ddq = -dq / dt``,
    always admissible. Returns ``(lower, upper)``.
    """
    lower, upper = stopping_bounds(q, dq, q_min, q_max, ddq_min, ddq_max, dt)
    stop = dq / -dt
    return np.minimum(lower, stop), np.maximum(upper, stop)
