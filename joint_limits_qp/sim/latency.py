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

r"""A latency model between the controller and the hardware, for the simulator.

What decides whether a command is late on a robot PC without a real-time kernel: the delay of
each message from the controller's step to the controller manager (DDS, the manager's executor,
a loaded core), a message now and then much later, stalls of the controller (a page fault, a
collection, another process on its core), lost messages, and the jitter of the manager's own
update times (JTC samples the plan at the update's clock time). :class:`Latency` describes them
and :class:`Wire` carries the messages accordingly: a message published at ``t`` reaches the
hardware at ``t + delay``, but never before the message published before it (a reliable DDS
writer delivers its samples in order: a late message holds back the ones after it); the update
at ``tau`` takes the newest that arrived by then.

The default, ``Latency()``, is the simulator's lockstep: every message in time for the next
update, nothing lost, updates exactly every period.
"""

from dataclasses import dataclass
import heapq
import math
from typing import Any, List, Sequence, Tuple

import numpy as np

from ..errors import InvalidParameterError


@dataclass(frozen=True)
class Latency:
    """Delays and faults of the controller's output (see the module).

    Attributes:
        delay: every message's delay after the step, s.
        jitter: mean of an exponential extra delay of every message, s (0: none).
        late_every: every ``late_every``-th message (0: none) is ``late_delay`` later still.
        late_delay: s.
        drop_rate: share of messages lost, in [0, 1).
        stalls: ``(start, duration)`` pairs, s: the controller runs no step in
            ``[start, start + duration)`` (its next step takes the newest joint state).
        holds: ``(start, duration)`` pairs, s: the transport stalls; the messages published
            in ``[start, start + duration)`` arrive at its end (the controller runs on).
        update_jitter: standard deviation of the hardware updates' times around ``k dt``, s
            (a controller manager's wake-up jitter; at most half a period is drawn).
        seed: of the random draws (the same seed, the same run).
    """

    delay: float = 0.0
    jitter: float = 0.0
    late_every: int = 0
    late_delay: float = 0.0
    drop_rate: float = 0.0
    stalls: Tuple[Tuple[float, float], ...] = ()
    holds: Tuple[Tuple[float, float], ...] = ()
    update_jitter: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ('delay', 'jitter', 'late_delay', 'update_jitter'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise InvalidParameterError(f'latency {name} must be >= 0 s, got {value!r}')
        if isinstance(self.late_every, bool) or not isinstance(self.late_every, int) or (
                self.late_every < 0):
            raise InvalidParameterError(
                f'latency late_every must be an integer >= 0, got {self.late_every!r}')
        if not (isinstance(self.drop_rate, (int, float)) and 0.0 <= self.drop_rate < 1.0):
            raise InvalidParameterError(
                f'latency drop_rate must be in [0, 1), got {self.drop_rate!r}')
        for name in ('stalls', 'holds'):
            pairs = tuple((float(a), float(b)) for a, b in getattr(self, name))
            for start, duration in pairs:
                if not (math.isfinite(start) and math.isfinite(duration) and duration > 0.0):
                    raise InvalidParameterError(
                        f'latency {name[:-1]} ({start!r}, {duration!r}): needs a finite start '
                        'and a duration > 0 s')
            object.__setattr__(self, name, pairs)

    @property
    def lockstep(self) -> bool:
        """Whether this is the simulator's plain lockstep (no delay, loss or jitter)."""
        return self == Latency(seed=self.seed)

    def stalled(self, t: float) -> bool:
        """Whether the controller is stalled at ``t``."""
        return any(start <= t < start + duration for start, duration in self.stalls)

    @classmethod
    def parse(cls, text: str) -> 'Latency':
        """A :class:`Latency` from ``key=value,...`` (``stall=START:DURATION`` repeatable).

        Raises:
            InvalidParameterError: an unknown key or a bad value, named.
        """
        values = {}
        stalls: List[Tuple[float, float]] = []
        holds: List[Tuple[float, float]] = []
        for item in filter(None, (part.strip() for part in text.split(','))):
            key, _, value = item.partition('=')
            try:
                if key in ('stall', 'hold'):
                    start, _, duration = value.partition(':')
                    (stalls if key == 'stall' else holds).append((float(start),
                                                                  float(duration)))
                elif key in ('late_every', 'seed'):
                    values[key] = int(value)
                elif key in ('delay', 'jitter', 'late_delay', 'drop_rate', 'update_jitter'):
                    values[key] = float(value)
                else:
                    raise InvalidParameterError(
                        f'latency: unknown key {key!r} (delay, jitter, late_every, late_delay, '
                        'drop_rate, stall=START:DURATION, hold=START:DURATION, update_jitter, '
                        'seed)')
            except ValueError:
                raise InvalidParameterError(f'latency: {item!r} is not KEY=NUMBER') from None
        return cls(stalls=tuple(stalls), holds=tuple(holds), **values)


class Wire:
    """Messages from the controller to the hardware, delayed and lost as a :class:`Latency` says.

    Args:
        latency: the model.
    """

    def __init__(self, latency: Latency):
        self.latency = latency
        self._rng = np.random.default_rng(latency.seed)
        self._queue: List[Tuple[float, int, Any]] = []
        self._sent = 0
        self._last_arrival = -math.inf
        #: Messages lost, and delivered.
        self.dropped = 0
        self.delivered = 0

    def send(self, t: float, message: Any):
        """Publish ``message`` at ``t`` (s)."""
        latency = self.latency
        self._sent += 1
        if latency.drop_rate and self._rng.random() < latency.drop_rate:
            self.dropped += 1
            return
        delay = latency.delay
        if latency.jitter:
            delay += float(self._rng.exponential(latency.jitter))
        if latency.late_every and self._sent % latency.late_every == 0:
            delay += latency.late_delay
        arrival = max(t + delay, self._last_arrival)      # in order
        for start, duration in latency.holds:
            if start <= t < start + duration:
                arrival = max(arrival, start + duration)
        self._last_arrival = arrival
        heapq.heappush(self._queue, (arrival, self._sent, message))

    def deliver(self, until: float) -> Sequence[Any]:
        """The messages that arrived by ``until``, oldest arrival first."""
        out = []
        queue = self._queue
        while queue and queue[0][0] <= until:
            out.append(heapq.heappop(queue)[2])
        self.delivered += len(out)
        return out

    def update_time(self, k: int, dt: float) -> float:
        """The time of the hardware's ``k``-th update: ``k dt`` plus the update jitter."""
        sigma = self.latency.update_jitter
        if not sigma:
            return k * dt
        return k * dt + float(np.clip(self._rng.normal(0.0, sigma), -0.5 * dt, 0.5 * dt))


__all__ = ['Latency', 'Wire']
