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

r"""A joint plan: knots with positions and velocities, sampled as joint_trajectory_controller does.

A :class:`JointPlan` is what one ``trajectory_msgs/JointTrajectory`` carries: absolute knot times
:math:`t_0 < t_1 < \dots < t_{m-1}` (``header.stamp`` plus each point's ``time_from_start``),
and at each knot the positions :math:`p_j` and velocities :math:`v_j` of every joint.
joint_trajectory_controller (ros2_controllers, ``interpolation_method: splines``) joins two knots
with positions and velocities by the cubic Hermite segment

.. math::

    p(t_j + s) = p_j + v_j s + a_2 s^2 + a_3 s^3, \quad
    a_2 = \frac{3 (p_{j+1} - p_j) - (2 v_j + v_{j+1}) T}{T^2}, \quad
    a_3 = \frac{2 (p_j - p_{j+1}) + (v_j + v_{j+1}) T}{T^3},

:math:`T = t_{j+1} - t_j`, and holds the last knot after the end. A segment of constant
acceleration (a parabola, as eqs. (1)-(2) of the paper integrate one control step) is a
cubic with :math:`a_3 = 0`, so the Hermite segment through its ends reproduces it exactly: a plan
whose knots lie wherever a joint's acceleration changes is played as planned.

The message carries no accelerations: with them the controller would interpolate with
quintics, which do not reproduce a piecewise-constant acceleration. :func:`hermite` gives the
acceleration of the cubic where a caller needs it (the jerk-limited method starts from the
acceleration in force when a later plan takes over).
"""

from typing import NamedTuple, Tuple

import numpy as np

from ..errors import InvalidStateError


class JointPlan(NamedTuple):
    """Knots of a plan, absolute times (see the module).

    Attributes:
        times: ``(m,)`` strictly increasing absolute times, s.
        positions: ``(m, n)`` positions at the knots, rad.
        velocities: ``(m, n)`` velocities at the knots, rad/s.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def start(self) -> float:
        """The first knot's time, s."""
        return float(self.times[0])

    @property
    def end(self) -> float:
        """The last knot's time, s."""
        return float(self.times[-1])

    def check(self) -> 'JointPlan':
        """The plan itself, after checking its shapes, finiteness and increasing times.

        Raises:
            InvalidStateError: naming what is wrong.
        """
        times, p, v = self
        m = times.shape[0]
        if m < 2 or times.ndim != 1:
            raise InvalidStateError(f'a plan needs at least 2 knots, got {m}')
        if p.ndim != 2 or p.shape[0] != m or v.shape != p.shape:
            raise InvalidStateError(
                f'plan shapes disagree: times {times.shape}, positions {p.shape}, velocities '
                f'{v.shape}')
        for name, value in zip(self._fields, self, strict=True):
            if not np.isfinite(value).all():
                raise InvalidStateError(f'plan {name} not finite')
        if not (np.diff(times) > 0.0).all():
            raise InvalidStateError('plan times not strictly increasing')
        return self


def hermite(plan: JointPlan, t) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities, accelerations at ``t`` as joint_trajectory_controller samples them.

    The cubic Hermite segments of the module between the knots' positions and velocities; the
    first knot before the start, the last knot (at rest) after the end.

    Args:
        plan: the plan.
        t: a time or an array of times, s.

    Returns:
        ``(q, dq, ddq)``, each of shape ``(n,)`` for a scalar ``t``, else ``(len(t), n)``;
        ``ddq`` is zero before the start and after the end.
    """
    times = plan.times
    if np.ndim(t) == 0:
        return _hermite_one(plan, float(t))
    t_arr = np.asarray(t, dtype=float)
    j = np.searchsorted(times, t_arr, side='right') - 1
    np.minimum(np.maximum(j, 0), times.shape[0] - 2, out=j)
    t0 = times[j][:, None]
    span = (times[j + 1] - times[j])[:, None]
    s = np.minimum(np.maximum(t_arr[:, None] - t0, 0.0), span)
    p0, p1 = plan.positions[j], plan.positions[j + 1]
    v0, v1 = plan.velocities[j], plan.velocities[j + 1]
    a2 = (3.0 * (p1 - p0) - (2.0 * v0 + v1) * span) / (span * span)
    a3 = (2.0 * (p0 - p1) + (v0 + v1) * span) / (span * span * span)
    q = p0 + s * (v0 + s * (a2 + s * a3))
    dq = v0 + s * (2.0 * a2 + 3.0 * s * a3)
    ddq = 2.0 * a2 + 6.0 * s * a3
    outside = (t_arr >= times[-1]) | (t_arr < times[0])
    if np.count_nonzero(outside):
        after = t_arr >= times[-1]
        q[after] = plan.positions[-1]
        dq[after] = plan.velocities[-1]
        ddq[outside] = 0.0
    return q, dq, ddq


def _hermite_one(plan: JointPlan, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`hermite` at one time: the same cubic, in a third of the time (6-vectors)."""
    times = plan.times
    last = times.shape[0] - 1
    if t >= times[last]:
        return (plan.positions[last].copy(), plan.velocities[last].copy(),
                np.zeros(plan.positions.shape[1]))
    j = int(times.searchsorted(t, side='right')) - 1
    before = j < 0
    if before:
        j = 0
    t0 = float(times[j])
    span = float(times[j + 1]) - t0
    s = 0.0 if before else min(t - t0, span)
    p0, p1 = plan.positions[j], plan.positions[j + 1]
    v0, v1 = plan.velocities[j], plan.velocities[j + 1]
    a2 = (3.0 * (p1 - p0) - (2.0 * v0 + v1) * span) / (span * span)
    a3 = (2.0 * (p0 - p1) + (v0 + v1) * span) / (span * span * span)
    q = p0 + s * (v0 + s * (a2 + s * a3))
    dq = v0 + s * (2.0 * a2 + 3.0 * s * a3)
    ddq = np.zeros(p0.shape[0]) if before else 2.0 * a2 + 6.0 * s * a3
    return q, dq, ddq


__all__ = ['JointPlan', 'hermite']
