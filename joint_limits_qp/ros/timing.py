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

"""The measured timing of a periodic callback: timer period, jitter, deadline misses.

A node calls :meth:`TimingStats.record` once per timer callback with its start and end
(``time.perf_counter()``); the statistics are over the last ``window`` callbacks, the counters
over the whole run. No rclpy here.
"""

from typing import Dict, NamedTuple

import numpy as np

from ..errors import InvalidParameterError


class TimingSummary(NamedTuple):
    """Timing over the window, microseconds; counters over the run.

    Attributes:
        steps: callbacks so far.
        deadline_misses: callbacks that took longer than the period.
        late_ticks: callbacks that started more than 1.5 periods after the previous one (a
            period without a step).
        period_p50_us: median time between callback starts.
        period_p99_us: its 99th percentile.
        period_max_us: its maximum.
        jitter_p99_us: 99th percentile of ``|period - nominal|``.
        duration_p50_us: median callback duration.
        duration_p99_us: its 99th percentile.
        duration_max_us: its maximum.
        cpu_p50_us: median CPU time of the callback's thread during a callback (where given):
            the work itself, without the time the thread waited for a core.
        cpu_p99_us: its 99th percentile.
    """

    steps: int
    deadline_misses: int
    late_ticks: int
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    jitter_p99_us: float
    duration_p50_us: float
    duration_p99_us: float
    duration_max_us: float
    cpu_p50_us: float = float('nan')
    cpu_p99_us: float = float('nan')

    def as_dict(self) -> Dict[str, float]:
        return self._asdict()


class TimingStats:
    """Periods and durations of a timer callback.

    Args:
        period: the nominal period, s.
        window: callbacks kept for the percentiles (5000: 10 s at 500 Hz).

    Raises:
        InvalidParameterError: a non-positive period or window.
    """

    def __init__(self, period: float, window: int = 5000):
        if not period > 0.0:
            raise InvalidParameterError(f'TimingStats: period {period!r} must be > 0')
        if window < 2:
            raise InvalidParameterError(f'TimingStats: window {window!r} must be >= 2')
        self.period = float(period)
        self._periods = np.full(window, np.nan)
        self._durations = np.full(window, np.nan)
        self._cpu = np.full(window, np.nan)
        self._window = int(window)
        self._last_start = None
        self.steps = 0
        self.deadline_misses = 0
        self.late_ticks = 0

    def record(self, start: float, end: float, cpu: float = float('nan')):
        """One callback that ran from ``start`` to ``end`` (s, a monotonic clock).

        Args:
            start: its start, s (``time.perf_counter()``).
            end: its end, s.
            cpu: the thread's CPU time during it, s (``time.thread_time()`` difference).
        """
        i = self.steps % self._window
        duration = end - start
        self._durations[i] = duration
        self._cpu[i] = cpu
        if duration > self.period:
            self.deadline_misses += 1
        if self._last_start is not None:
            period = start - self._last_start
            self._periods[i] = period
            if period > 1.5 * self.period:
                self.late_ticks += 1
        self._last_start = start
        self.steps += 1

    def summary(self) -> TimingSummary:
        """The statistics so far (NaN where no callback was recorded)."""
        periods = self._periods[np.isfinite(self._periods)]
        durations = self._durations[np.isfinite(self._durations)]

        def stats(values):
            if values.size == 0:
                return np.nan, np.nan, np.nan
            p50, p99 = np.percentile(values, (50.0, 99.0))
            return 1e6 * p50, 1e6 * p99, 1e6 * values.max()

        period = stats(periods)
        jitter = (1e6 * float(np.percentile(np.abs(periods - self.period), 99.0))
                  if periods.size else np.nan)
        duration = stats(durations)
        cpu = stats(self._cpu[np.isfinite(self._cpu)])
        return TimingSummary(self.steps, self.deadline_misses, self.late_ticks,
                             float(period[0]), float(period[1]), float(period[2]), jitter,
                             float(duration[0]), float(duration[1]), float(duration[2]),
                             float(cpu[0]), float(cpu[1]))


__all__ = ['TimingStats', 'TimingSummary']
