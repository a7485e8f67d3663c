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

"""The measured timing of a periodic callback, and what the hardware applied.

A node calls :meth:`TimingStats.record` once per step with its start and end
(``time.perf_counter()``); the statistics are over the last ``window`` steps, the counters over
the whole run. :func:`applied_motion` judges the positions a driver applied, one per update:
the steps and second differences against ``dq_max dt`` and ``ddq_max dt^2``. No rclpy here.
"""

from typing import Dict, NamedTuple, Optional

import numpy as np

from .errors import InvalidParameterError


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
        period_p999_us: the 99.9th percentile of the time between callback starts.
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
    period_p999_us: float = float('nan')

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
        period_p999 = (1e6 * float(np.percentile(periods, 99.9)) if periods.size else np.nan)
        jitter = (1e6 * float(np.percentile(np.abs(periods - self.period), 99.0))
                  if periods.size else np.nan)
        duration = stats(durations)
        cpu = stats(self._cpu[np.isfinite(self._cpu)])
        return TimingSummary(self.steps, self.deadline_misses, self.late_ticks,
                             float(period[0]), float(period[1]), float(period[2]), jitter,
                             float(duration[0]), float(duration[1]), float(duration[2]),
                             float(cpu[0]), float(cpu[1]), period_p999)


def applied_motion(positions, dq_max, ddq_max, dt: float, stamps=None,
                   tolerance: float = 1e-6) -> Dict[str, float]:
    r"""The driver's view of applied positions, one per hardware update.

    For each update ``k`` the step ratio ``max_j |q_k - q_(k-1)| / (dq_max dt)`` and the
    second-difference ratio ``max_j |q_k - 2 q_(k-1) + q_(k-2)| / (ddq_max dt^2)`` (the nominal
    ``dt``: the hardware applies a position per update whatever the jitter). A step ratio above
    1 is a velocity the UR's controller refuses (a protective stop); a second-difference ratio
    above 1 an acceleration beyond the limit.

    Args:
        positions: ``(k, n)`` applied positions, rad, in the limits' joint order.
        dq_max: ``(n,)`` velocity limits, rad/s.
        ddq_max: ``(n,)`` acceleration limits, rad/s^2.
        dt: the update period, s.
        stamps: optional ``(k,)`` update times, s: differences across a gap of more than 1.5
            periods (a lost message) are left out and the gaps counted.
        tolerance: a ratio counts as over above ``1 + tolerance``.

    Returns:
        ``samples``, ``gaps``, ``steps``/``second_differences`` (how many were judged),
        ``steps_over``, ``second_differences_over``, ``share_second_differences_over`` (%),
        ``worst_step_ratio``, ``worst_second_difference_ratio`` and ``held_while_moving``
        (updates that repeated the previous position between two that moved: no new command
        reached that update).
    """
    q = np.asarray(positions, dtype=float).reshape(len(positions), -1)
    dq_max = np.asarray(dq_max, dtype=float)
    ddq_max = np.asarray(ddq_max, dtype=float)
    step = np.diff(q, axis=0)
    step_ok = np.ones(len(step), dtype=bool)
    gaps = 0
    if stamps is not None and len(stamps) == len(q):
        spacing = np.diff(np.asarray(stamps, dtype=float))
        step_ok = spacing <= 1.5 * dt
        gaps = int((~step_ok).sum())
    step_ratio = (np.abs(step) / (dq_max * dt)).max(axis=1) if len(step) else np.zeros(0)
    second = np.diff(q, 2, axis=0)
    second_ok = step_ok[1:] & step_ok[:-1]
    second_ratio = ((np.abs(second) / (ddq_max * dt * dt)).max(axis=1) if len(second)
                    else np.zeros(0))
    step_ratio, second_ratio = step_ratio[step_ok], second_ratio[second_ok]
    moved = np.abs(step).max(axis=1) > 0.0 if len(step) else np.zeros(0, dtype=bool)
    held = int((~moved[1:-1] & moved[:-2] & moved[2:]).sum()) if len(moved) > 2 else 0
    second_over = int((second_ratio > 1.0 + tolerance).sum())
    return {
        'samples': int(len(q)), 'gaps': gaps, 'steps': int(len(step_ratio)),
        'second_differences': int(len(second_ratio)),
        'steps_over': int((step_ratio > 1.0 + tolerance).sum()),
        'second_differences_over': second_over,
        'share_second_differences_over': (100.0 * second_over / len(second_ratio)
                                          if len(second_ratio) else 0.0),
        'worst_step_ratio': float(step_ratio.max()) if len(step_ratio) else 0.0,
        'worst_second_difference_ratio': (float(second_ratio.max()) if len(second_ratio)
                                          else 0.0),
        'held_while_moving': held,
    }


def names_to_order(names, order) -> Optional[np.ndarray]:
    """Indices that put a message's joints (``names``) in ``order``; ``None`` if one is missing.

    Joint states are matched by name: joint_state_broadcaster's order is not fixed.
    """
    index = {name: i for i, name in enumerate(names)}
    try:
        return np.array([index[name] for name in order])
    except KeyError:
        return None


__all__ = ['TimingStats', 'TimingSummary', 'applied_motion', 'names_to_order']
