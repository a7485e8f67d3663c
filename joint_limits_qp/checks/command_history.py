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

r"""The commands of the last fraction of a second, to tell lag from drift.

A position-controlled arm reports where it *was*: the joint state stamped :math:`s` shows the
command applied a cycle or more before :math:`s` (the driver's read-update-write cycle, the
servo's own lag), and it reaches the controller later still (the network, a loaded machine).
Compared with the *newest* command, a measurement of a moving arm is behind by
:math:`\dot q` times all of that: 0.05 rad at 1 rad/s and 50 ms, which the control loop would
take for a real disagreement (the robot not following) and re-synchronise to.

:class:`CommandHistory` keeps the commanded positions of the last ``duration`` seconds with
their times, and :meth:`CommandHistory.drift` measures a joint state against the commands of the
window :math:`[s - \ell, s]` around its stamp :math:`s` (:math:`\ell` the allowed lag), plus
the command in force at :math:`s - \ell`: per joint, the distance from the measured position to
the interval those commands span,

.. math::

    d_j = \max\bigl(0,\ q_j - \max_{W} q^{cmd}_j,\ \min_{W} q^{cmd}_j - q_j\bigr).

A measurement anywhere along the path the commands took in that window is no drift at all. A
stamp outside the history (another clock, or none) is taken as "now": the window ends at the
newest command.
"""

import math
from typing import Optional

import numpy as np

from .validation import positive_number
from ..errors import InvalidParameterError


class CommandHistory:
    """A ring buffer of ``(t, q_cmd)`` over the last ``duration`` s (see the module).

    Args:
        n: joints.
        dt: the control period, s.
        duration: how far back the history reaches, s.

    Raises:
        InvalidParameterError: ``n`` not a positive integer, ``dt`` or ``duration`` not
            positive, or ``duration`` shorter than ``dt``.
    """

    def __init__(self, n: int, dt: float, duration: float = 0.5):
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise InvalidParameterError(f'CommandHistory: n must be an integer >= 1, got {n!r}')
        dt = positive_number('dt', dt)
        duration = positive_number('duration', duration)
        if duration < dt:
            raise InvalidParameterError(
                f'CommandHistory: duration {duration:g} s is shorter than one period {dt:g} s')
        self.duration = duration
        size = int(math.ceil(duration / dt)) + 2
        self._times = np.full(size, -math.inf)
        self._positions = np.zeros((size, int(n)))
        self._next = 0
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def clear(self):
        """Forget every command (a new start)."""
        self._times.fill(-math.inf)
        self._next = 0
        self._count = 0

    def append(self, t: float, q: np.ndarray):
        """Record the command ``q`` issued at time ``t`` (times must not decrease)."""
        index = self._next
        self._times[index] = t
        self._positions[index] = q
        self._next = (index + 1) % self._times.shape[0]
        self._count = min(self._count + 1, self._times.shape[0])

    @property
    def newest_time(self) -> float:
        """The time of the newest command (``-inf`` when empty)."""
        if not self._count:
            return -math.inf
        return float(self._times[self._next - 1])

    def drift(self, q: np.ndarray, stamp: float, lag: float) -> Optional[np.ndarray]:
        """Per joint, how far ``q`` lies outside the commands of ``[stamp - lag, stamp]``.

        Returns ``None`` when the history is empty.
        """
        if not self._count:
            return None
        times = self._times       # unused slots hold -inf: never in a window
        newest = self.newest_time
        filled = times[np.isfinite(times)]
        oldest = float(filled.min())
        if not (oldest <= stamp <= newest + lag):
            stamp = newest
        start = stamp - lag
        window = (times >= start) & (times <= stamp)
        # ... and the command in force at the window's start (the newest one before it).
        before = np.flatnonzero(np.isfinite(times) & (times < start))
        if before.size:
            window[before[np.argmax(times[before])]] = True
        if not window.any():
            window[self._next - 1] = True
        positions = self._positions[window]
        return np.maximum(0.0, np.maximum(q - positions.max(axis=0),
                                          positions.min(axis=0) - q))


__all__ = ['CommandHistory']
