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

import array
from typing import Dict, NamedTuple, Optional

import numpy as np

from .driver_view import ratios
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


class WindowHistogram:
    r"""Counts of the last ``window`` values in microsecond bins: quantiles at a fixed cost.

    A value of :math:`v` us (rounded) falls into bin :math:`v` below :math:`L = 2^{12}` us
    (4.1 ms: exact to the microsecond) and into one of 256 bins per octave above (the bin's
    upper edge is at most 0.4 % above the value), so a quantile costs a cumulative sum over
    8,704 bins whatever the window (``numpy.percentile`` over the window costs 0.5 ms at 5,000
    values and 6-13 ms at 100,000, in the thread that runs the 2 ms step). Values come in
    batches (:meth:`update`, vectorised): the oldest leave as new ones come.
    Quantiles are nearest-rank: the smallest bin value with at least ``q`` of the values at or
    below it (the bin's upper edge above :math:`L`, conservative).

    Args:
        window: the values kept (older ones are taken out as new ones come).
    """

    LINEAR_BITS = 12
    SUB_BITS = 8
    OCTAVES = 18        # up to 2^30 us (18 min): anything longer is counted there

    def __init__(self, window: int):
        self.window = int(window)
        linear = 1 << self.LINEAR_BITS
        self._linear = linear
        size = linear + self.OCTAVES * (1 << self.SUB_BITS)
        self._counts = np.zeros(size, dtype=np.int64)
        self._ring = np.full(self.window, -1, dtype=np.int64)    # the bin of each kept value
        self._next = 0
        self.count = 0
        # Each bin's value, us: itself below L, the upper edge of its sub-octave above.
        edges = np.arange(size, dtype=np.float64)
        index = np.arange(size - linear)
        octave, sub = index >> self.SUB_BITS, index & ((1 << self.SUB_BITS) - 1)
        shift = octave + self.LINEAR_BITS - self.SUB_BITS
        edges[linear:] = ((sub + (1 << self.SUB_BITS) + 1) * np.exp2(shift)) - 1.0
        self._values = edges
        self._around = None

    def bins(self, seconds) -> np.ndarray:
        """The bins of values in seconds (negative ones count as 0; NaN: -1, no value)."""
        seconds = np.asarray(seconds, dtype=np.float64)
        missing = np.isnan(seconds)
        us = np.floor(np.clip(np.where(missing, 0.0, seconds) * 1e6, 0.0, 2.0**40) + 0.5)
        _, bit_length = np.frexp(us)                      # us in [2^(b-1), 2^b)
        us = us.astype(np.int64)
        shift = np.maximum(bit_length.astype(np.int64) - self.SUB_BITS - 1, 0)
        octave = shift - self.LINEAR_BITS + self.SUB_BITS
        logarithmic = (self._linear + (octave << self.SUB_BITS) + (us >> shift)
                       - (1 << self.SUB_BITS))
        out = np.where(us < self._linear, us,
                       np.where(octave >= self.OCTAVES, len(self._counts) - 1, logarithmic))
        out[missing] = -1
        return out

    def bin(self, seconds: float) -> int:
        """The bin of one value in seconds (see :meth:`bins`)."""
        return int(self.bins([seconds])[0])

    def update(self, seconds):
        """Count the newest values, in order (NaN: a step without one); the oldest leave."""
        seconds = np.asarray(seconds, dtype=np.float64).ravel()
        window, n = self.window, len(seconds)
        if n == 0:
            return
        if n >= window:         # every kept value leaves
            self._counts[:] = 0
            self._ring[:] = -1
            self.count = 0
            self._next = (self._next + n - window) % window
            seconds, n = seconds[-window:], window
        positions = (self._next + np.arange(n)) % window
        old = self._ring[positions]
        old = old[old >= 0]
        new = self.bins(seconds)
        counted = new[new >= 0]
        np.subtract.at(self._counts, old, 1)
        np.add.at(self._counts, counted, 1)
        self._ring[positions] = new
        self.count += len(counted) - len(old)
        self._next = (self._next + n) % window

    def add(self, seconds: float):
        """Count one value (see :meth:`update`)."""
        self.update([seconds])

    def skip(self):
        """A step without a value: the oldest value still leaves (the window is in steps)."""
        self.update([np.nan])

    def quantiles(self, *q: float, around: Optional[float] = None):
        """The nearest-rank quantiles ``q`` (fractions) of the kept values, us (NaN if none).

        With ``around`` (us): the quantiles of ``|value - around|`` instead (the jitter about
        a nominal period), from the same bins.
        """
        if self.count == 0:
            return tuple(float('nan') for _ in q)
        if around is None:
            counts, values = self._counts, self._values
        else:
            if around != self._around:
                distance = np.abs(self._values - around)
                self._order = np.argsort(distance, kind='stable')
                self._distances = distance[self._order]
                self._around = around
            counts, values = self._counts[self._order], self._distances
        cumulative = np.cumsum(counts)
        ranks = np.maximum(np.ceil(np.asarray(q) * self.count), 1)
        found = np.searchsorted(cumulative, ranks, side='left')
        return tuple(float(v) for v in values[found])

    def max(self) -> float:
        """The largest kept value's bin, us (NaN if none)."""
        if self.count == 0:
            return float('nan')
        return float(self._values[np.flatnonzero(self._counts)[-1]])


class TimingStats:
    """Periods and durations of a timer callback.

    :meth:`record` only stores the values (a few list writes in the 2 ms step); the
    percentiles come from :class:`WindowHistogram` (1 us bins up to 4.1 ms, 0.4 % above),
    brought up to date by :meth:`summary` with the values recorded since its previous call,
    so a summary costs the same whatever the window. The maxima over the window are exact.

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
        self._window = int(window)
        self._periods = array.array('d', [float('nan')]) * self._window
        self._durations = array.array('d', [float('nan')]) * self._window
        self._cpu = array.array('d', [float('nan')]) * self._window
        self._histograms = [(WindowHistogram(window), values)
                            for values in (self._periods, self._durations, self._cpu)]
        self._counted = 0            # steps already in the histograms
        self._last_start = None
        self._late_after = 1.5 * self.period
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
        last = self._last_start
        if last is not None:
            period = start - last
            self._periods[i] = period
            if period > self._late_after:
                self.late_ticks += 1
        else:
            self._periods[i] = float('nan')
        self._last_start = start
        self.steps += 1

    def _count_new(self):
        new = min(self.steps - self._counted, self._window)
        if new:
            positions = (self.steps - new + np.arange(new)) % self._window
            for histogram, values in self._histograms:
                histogram.update(np.frombuffer(values, dtype=np.float64)[positions])
        self._counted = self.steps

    def summary(self) -> TimingSummary:
        """The statistics so far (NaN where no callback was recorded)."""
        self._count_new()
        (periods, _), (durations, _), (cpu, _) = self._histograms
        p50, p99, p999 = periods.quantiles(0.5, 0.99, 0.999)
        (jitter,) = periods.quantiles(0.99, around=1e6 * self.period)
        d50, d99 = durations.quantiles(0.5, 0.99)
        c50, c99 = cpu.quantiles(0.5, 0.99)
        return TimingSummary(self.steps, self.deadline_misses, self.late_ticks,
                             p50, p99, _max_us(self._periods), jitter,
                             d50, d99, _max_us(self._durations), c50, c99, p999)


def _max_us(values: array.array) -> float:
    largest = np.fmax.reduce(np.frombuffer(values, dtype=np.float64))   # NaN: all NaN
    return float(1e6 * largest)


def applied_motion(positions, dq_max, ddq_max, dt: float, stamps=None,
                   tolerance: float = 1e-6) -> Dict[str, float]:
    r"""The driver's view of applied positions, one per hardware update, with lost ones.

    For each update ``k`` the step ratio ``max_j |q_k - q_(k-1)| / (dq_max dt)`` and the
    second-difference ratio ``max_j |q_k - 2 q_(k-1) + q_(k-2)| / (ddq_max dt^2)``
    (:func:`joint_limits_qp.harness.driver_view.ratios`; the nominal ``dt``: the hardware applies a
    position per update whatever the jitter). A step ratio above 1 is a velocity the UR's
    controller refuses (a protective stop); a second-difference ratio above 1 an acceleration
    beyond the limit. Where :func:`~joint_limits_qp.harness.driver_view.driver_view` judges a
    complete run, this leaves out the differences across lost updates (``stamps``) and counts
    holds.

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
    step = np.diff(q, axis=0)
    step_ok = np.ones(len(step), dtype=bool)
    gaps = 0
    if stamps is not None and len(stamps) == len(q):
        spacing = np.diff(np.asarray(stamps, dtype=float))
        step_ok = spacing <= 1.5 * dt
        gaps = int((~step_ok).sum())
    step_ratio, second_ratio = ratios(q, np.asarray(dq_max, dtype=float),
                                      np.asarray(ddq_max, dtype=float), dt)
    step_ratio = step_ratio.max(axis=1) if len(step) else np.zeros(0)
    second_ratio = second_ratio.max(axis=1) if len(second_ratio) else np.zeros(0)
    second_ok = step_ok[1:] & step_ok[:-1]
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


__all__ = ['TimingStats', 'TimingSummary', 'WindowHistogram', 'applied_motion']
