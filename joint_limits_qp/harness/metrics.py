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

r"""The figures runs are judged by: the simulator's, replay's, the fault cases' and the bench's.

- :func:`percentiles`: p50, p99 and max of a timing series (non-finite values dropped);
- :func:`joint_summary`: per joint, the largest excursion past the position limits, the closest
  approach to each and the peak ``|dq|``, ``|ddq|``;
- :func:`limits_report`: excursions past the position, velocity and acceleration limits and the
  chattering index :math:`\sum_k |\ddot q_k - \ddot q_{k-1}|`;
- :func:`peak_ratio`, :func:`peak_abs_ratio`: the largest share of a limit used;
- :func:`max_abs_jerk`: :math:`\max_k |\ddot q_k - \ddot q_{k-1}| / dt` per joint.

Only numpy: the ``numpy_only`` tests import this module.
"""

from typing import Dict, Sequence

import numpy as np


def percentiles(values) -> Dict[str, float]:
    """``{'p50', 'p99', 'max'}`` of the finite ``values`` (zeros when there are none)."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {'p50': 0.0, 'p99': 0.0, 'max': 0.0}
    return {'p50': float(np.percentile(values, 50)), 'p99': float(np.percentile(values, 99)),
            'max': float(values.max())}


def joint_summary(names: Sequence[str], q, dq, ddq, q_min, q_max) -> Dict[str, Dict[str, float]]:
    """Per joint: the limits, the largest excursion past them, the closest approach, peaks.

    ``max_violation_rad`` is 0 when the joint stayed inside; ``closest_to_*_rad`` is 0 when it
    reached (or passed) that limit.
    """
    joints = {}
    for i, name in enumerate(names):
        above = float(np.max(q[:, i] - q_max[i]))
        below = float(np.max(q_min[i] - q[:, i]))
        joints[name] = {
            'q_min': float(q_min[i]),
            'q_max': float(q_max[i]),
            'max_violation_rad': max(0.0, above, below),
            'closest_to_upper_rad': max(0.0, -above),
            'closest_to_lower_rad': max(0.0, -below),
            'max_abs_velocity': float(np.max(np.abs(dq[:, i]))),
            'max_abs_acceleration': float(np.nanmax(np.abs(ddq[:, i]))),
        }
    return joints


def limits_report(q, dq, ddq, limits, dt) -> dict:
    r"""How far a run went past each limit, and how much its accelerations chattered.

    Excursions are the largest amount by which the position, the velocity or the acceleration
    went beyond its limit (0 when it stayed inside), per joint and overall. The chattering
    index is :math:`\sum_k |\ddot q_k - \ddot q_{k-1}|` (rad/s^2), per joint and summed over
    the joints; ``chattering_per_s`` divides it by the run's duration, so that runs of
    different lengths compare.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    ddq = np.asarray(ddq, dtype=float)
    keep = np.isfinite(q).all(axis=1) & np.isfinite(ddq).all(axis=1)
    q, dq, ddq = q[keep], dq[keep], ddq[keep]

    def excursion(values, low, high):
        above = np.max(values - high, axis=0)
        below = np.max(low - values, axis=0)
        return np.maximum(np.maximum(above, below), 0.0)

    position = excursion(q, limits.q_min, limits.q_max)
    velocity = excursion(dq, limits.dq_min, limits.dq_max)
    acceleration = excursion(ddq, limits.ddq_min, limits.ddq_max)
    chatter = np.sum(np.abs(np.diff(ddq, axis=0)), axis=0)
    duration = q.shape[0] * dt
    names = list(limits.names) if limits.names else [f'joint_{i}' for i in range(limits.n)]
    return {
        'steps': int(q.shape[0]),
        'duration_s': duration,
        'position_excursion_rad': float(position.max()),
        'velocity_excursion_rad_s': float(velocity.max()),
        'acceleration_excursion_rad_s2': float(acceleration.max()),
        'chattering_index': float(chatter.sum()),
        'chattering_per_s': float(chatter.sum() / duration) if duration else 0.0,
        'peak_abs_acceleration_rad_s2': float(np.max(np.abs(ddq))) if ddq.size else 0.0,
        'joints': {name: {'position_excursion_rad': float(position[i]),
                          'velocity_excursion_rad_s': float(velocity[i]),
                          'acceleration_excursion_rad_s2': float(acceleration[i]),
                          'chattering_index': float(chatter[i])}
                   for i, name in enumerate(names)},
    }


def peak_ratio(values, low, high) -> float:
    """Largest ``value / limit`` over the joints, each side against its own limit."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return 0.0
    return float(np.max(np.maximum(values / high, values / low)))


def peak_abs_ratio(values, limit) -> float:
    """Largest ``|value| / limit`` (a symmetric limit per joint)."""
    return float(np.max(np.abs(np.asarray(values, dtype=float)) / limit))


def max_abs_jerk(ddq, dt: float) -> np.ndarray:
    r"""Per joint, :math:`\max_k |\ddot q_k - \ddot q_{k-1}| / dt` over consecutive finite rows.

    A row with a non-finite value (a step without a command) breaks the sequence: the
    differences across it are not counted. Zeros when fewer than two consecutive rows are
    finite.
    """
    ddq = np.asarray(ddq, dtype=float)
    finite = np.isfinite(ddq).all(axis=1)
    pairs = finite[1:] & finite[:-1]
    if ddq.ndim != 2 or not pairs.any():
        return np.zeros(ddq.shape[1] if ddq.ndim == 2 else 0)
    steps = np.abs(np.diff(ddq, axis=0))[pairs]
    return steps.max(axis=0) / dt


def jerk_summary(names, ddq, dt, dddq_max=None):
    """Per joint: the largest commanded jerk ``max |ddq_k - ddq_{k-1}| / dt`` and its ratio.

    ``ddq`` is ``(ticks, n)``, one commanded acceleration per tick from rest (``ddq_{-1} = 0``,
    as the control loop starts); a difference with a tick without a command (NaN) is skipped.
    ``max_jerk_over_limit`` is ``max_abs_jerk / dddq_max`` (above 1: the jerk limit was
    exceeded), ``None`` without a jerk limit.
    """
    ddq = np.asarray(ddq, dtype=float)
    previous = np.vstack((np.zeros((1, ddq.shape[1])), ddq[:-1]))
    jerk = np.abs(ddq - previous) / dt
    joints = {}
    for i, name in enumerate(names):
        valid = jerk[np.isfinite(jerk[:, i]), i]
        largest = float(valid.max()) if valid.size else 0.0
        joints[name] = {
            'max_abs_jerk': largest,
            'max_jerk_over_limit': (None if dddq_max is None
                                    else largest / float(dddq_max[i])),
        }
    return joints
