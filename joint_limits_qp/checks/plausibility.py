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

r"""Measured joint states judged by physics, not only by finiteness.

A finite number is not a plausible measurement: a joint at 1e20 rad, or at 1e155 rad (whose
square overflows), is finite. Adopted by the control loop, such a value would become the
commanded position (the loop re-synchronises to a measurement it believes) or break the bounds'
arithmetic. :class:`StatePlausibility` refuses a joint state when

- a position lies outside the robot's own position limits (the URDF's, not the tighter task
  limits: a robot can be started outside those) by more than ``position_margin``;
- a measured velocity exceeds ``velocity_factor`` times the robot's velocity limit (a UR5e
  joint cannot turn at 2 pi rad/s; a spike of that size is a glitch);
- its stamp is older than the previous joint state's (reordered messages);
- the position moved from the previous joint state by more than the robot could move in the
  time between them, :math:`|q_k - q_{k-1}| > f\,\dot q_{max}\,\Delta t + m_{jump}` with
  :math:`\Delta t` from the stamps (or from the loop's times when the stamps do not advance).

The previous joint state is the previous one *received* (refused or not, as long as it was
finite and inside the position check): an encoder glitch is then refused twice (the jump to it
and the jump back), and a real, persistent shift only once. A refused state is not used at all:
the loop carries on from its commanded state and counts it; refused states for longer than the
loop's joint-state timeout stop the arm like missing ones.
"""

import math
from typing import Optional

import numpy as np

from .validation import positive_number
from ..errors import InvalidParameterError


class StatePlausibility:
    """The physics checks of a measured joint state (see the module).

    Args:
        q_min: the robot's lower position limits, rad (controller order).
        q_max: its upper position limits.
        dq_max: its velocity limits, rad/s (positive).
        position_margin: how far outside its position limits a measurement may be, rad.
        velocity_factor: how many times its velocity limit a measured velocity may reach.
        jump_margin: position change allowed on top of ``velocity_factor dq_max dt``, rad (noise).
        names: joint names for the messages (default ``joint 0``, ...).

    Raises:
        InvalidParameterError: limits of the wrong shape, not finite, or inverted; a margin or
            factor that is not a positive number.
    """

    def __init__(self, q_min, q_max, dq_max, position_margin: float = 0.1,
                 velocity_factor: float = 2.0, jump_margin: float = 0.01, names=None):
        q_min = np.array(q_min, dtype=float)
        q_max = np.array(q_max, dtype=float)
        dq_max = np.array(dq_max, dtype=float)
        if not (q_min.ndim == 1 and q_min.shape == q_max.shape == dq_max.shape):
            raise InvalidParameterError(
                f'plausibility limits of shapes {q_min.shape}, {q_max.shape}, {dq_max.shape}')
        if not (np.isfinite(q_min).all() and np.isfinite(q_max).all()
                and np.isfinite(dq_max).all() and np.all(q_min <= q_max)
                and np.all(dq_max > 0.0)):
            raise InvalidParameterError(
                f'plausibility limits must be finite, q_min <= q_max and dq_max > 0: '
                f'{q_min.tolist()}, {q_max.tolist()}, {dq_max.tolist()}')
        self.position_margin = positive_number('position_margin', position_margin)
        self.velocity_factor = positive_number('velocity_factor', velocity_factor)
        self.jump_margin = positive_number('jump_margin', jump_margin)
        self.lowest = q_min - self.position_margin
        self.highest = q_max + self.position_margin
        self.fastest = self.velocity_factor * dq_max
        # Position and velocity windows end to end: one comparison pair over [q, dq] passes
        # the common case.
        self._low = np.concatenate((self.lowest, -self.fastest))
        self._high = np.concatenate((self.highest, self.fastest))
        self.names = (tuple(names) if names is not None
                      else tuple(f'joint {i}' for i in range(q_min.size)))
        if len(self.names) != q_min.size:
            raise InvalidParameterError(f'{len(self.names)} names for {q_min.size} joints')
        self._previous: Optional[np.ndarray] = None
        self._previous_stamp = -math.inf
        self._previous_time = -math.inf

    @classmethod
    def for_model(cls, model, **options) -> 'StatePlausibility':
        """The checks for a :class:`~joint_limits_qp.motion.model.RobotModel`'s URDF limits."""
        return cls(model.q_min, model.q_max, model.dq_max, names=model.joint_names, **options)

    def reset(self):
        """Forget the previous joint state (the next one is judged without a jump check)."""
        self._previous = None
        self._previous_stamp = -math.inf
        self._previous_time = -math.inf

    def check(self, q: np.ndarray, dq: Optional[np.ndarray], stamp: float,
              t: float) -> Optional[str]:
        """``None`` for a plausible state, else why it is not (joints and numbers named).

        Args:
            q: measured positions, controller order, finite.
            dq: measured velocities, or ``None``.
            stamp: the state's stamp, s; the time between two states is the difference of their
                stamps, or of the loop's times ``t`` when the stamps do not advance (a publisher
                that leaves them at zero).
            t: the loop's time, s.
        """
        # The common case in two comparisons and a count over [q, dq] (a comparison with NaN
        # is False: it fails too); the reasons are built only on refusal.
        if dq is None:
            inside = np.greater_equal(q, self.lowest) & np.less_equal(q, self.highest)
        else:
            stacked = np.concatenate((q, dq))
            inside = np.greater_equal(stacked, self._low) & np.less_equal(stacked, self._high)
        reason = None
        if np.count_nonzero(inside) != inside.size:
            outside = ~(np.greater_equal(q, self.lowest) & np.less_equal(q, self.highest))
            if np.count_nonzero(outside) or dq is None:
                self._previous = None   # an impossible position is no reference for the next
                joints = {int(i): float(q[i]) for i in np.flatnonzero(outside)}
                return (f'position outside the robot limits by more than '
                        f'{self.position_margin:g} rad: {self._named(joints)}')
            fast = ~(np.abs(dq) <= self.fastest)
            joints = {int(i): float(dq[i]) for i in np.flatnonzero(fast)}
            reason = (f'velocity beyond {self.velocity_factor:g}x the robot velocity '
                      f'limit: {self._named(joints)} rad/s')
        previous = self._previous
        if reason is None and previous is not None and stamp < self._previous_stamp:
            # Older than the one before it: reordered, or the start of a lagging stream (whose
            # next states are then consistent with this one again).
            reason = (f'stamp {stamp:.6f} s is older than the previous joint state '
                      f'({self._previous_stamp:.6f} s): out of order')
        elif reason is None and previous is not None:
            elapsed = stamp - self._previous_stamp
            if not elapsed > 0.0:
                elapsed = t - self._previous_time
            if elapsed > 0.0:
                jump = np.abs(q - previous)
                allowed = self.fastest * elapsed + self.jump_margin
                too_far = jump > allowed
                if np.count_nonzero(too_far):
                    joints = {int(i): float(jump[i]) for i in np.flatnonzero(too_far)}
                    reason = (f'moved farther than the robot can in {elapsed:.3g} s '
                              f'(> {self.velocity_factor:g}x its velocity limit): '
                              f'{self._named(joints)} rad')
        self._previous = q
        self._previous_stamp = stamp
        self._previous_time = t
        return reason

    def _named(self, values: dict) -> str:
        return str({self.names[i]: float(f'{v:.6g}') for i, v in values.items()})


__all__ = ['StatePlausibility']
