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

"""TimingStats and its WindowHistogram: the window's quantiles as an exact sort gives them."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.harness.timing import TimingStats, WindowHistogram
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only


def nearest_rank(values_us, q):
    ordered = np.sort(np.asarray(values_us, dtype=float))
    return ordered[max(int(math.ceil(q * len(ordered))), 1) - 1]


def test_every_bin_holds_its_values_and_is_no_more_than_0_4_percent_above():
    histogram = WindowHistogram(4)
    rng = np.random.default_rng(1)
    for us in [*range(0, 4200), *rng.integers(4096, 2**30, 5000).tolist()]:
        value = histogram._values[histogram.bin(us * 1e-6)]
        assert us <= value <= us + max(0.0, 0.004 * us)
        if us < 4096:
            assert value == us                       # exact to the microsecond below 4.1 ms


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 0.2), min_size=1, max_size=300), st.integers(2, 120))
def test_quantiles_are_the_nearest_rank_of_the_last_window_values(seconds, window):
    histogram = WindowHistogram(window)
    for value in seconds:
        histogram.add(value)
    kept_us = [int(v * 1e6 + 0.5) for v in seconds[-window:]]
    assert histogram.count == len(kept_us)
    for q, found in zip((0.5, 0.99, 0.999), histogram.quantiles(0.5, 0.99, 0.999),
                        strict=True):
        exact = nearest_rank(kept_us, q)
        assert exact <= found <= exact * 1.004        # the bin's upper edge, never below
    assert histogram.max() >= max(kept_us)
    (jitter,) = histogram.quantiles(0.99, around=2000.0)
    exact = nearest_rank(np.abs(np.asarray(kept_us) - 2000.0), 0.99)
    assert exact <= jitter <= exact + 0.004 * (exact + 2000.0) + 1.0


def test_a_value_leaves_when_the_window_moves_on():
    histogram = WindowHistogram(3)
    for value in (0.010, 0.001, 0.001, 0.001):     # the 10 ms one is out of the window
        histogram.add(value)
    assert histogram.quantiles(1.0) == (1000.0,)
    histogram.skip()
    histogram.skip()
    histogram.skip()
    assert histogram.count == 0 and math.isnan(histogram.quantiles(0.5)[0])


def test_summary_percentiles_maxima_and_counters_over_the_window():
    stats = TimingStats(0.002, window=1000)
    start = 0.0
    rng = np.random.default_rng(2)
    periods = rng.uniform(0.0015, 0.009, 3000)
    durations = rng.uniform(0.0001, 0.003, 3000)
    for period, duration in zip(periods, durations, strict=True):
        start += period
        stats.record(start, start + duration, duration / 2)
    summary = stats.summary()
    assert summary.steps == 3000
    assert summary.deadline_misses == int((durations > 0.002).sum())
    assert summary.late_ticks == int((periods[1:] > 0.003).sum())
    kept_periods_us = 1e6 * periods[-1000:]
    kept_durations_us = 1e6 * durations[-1000:]
    for found, values, q in ((summary.period_p50_us, kept_periods_us, 0.5),
                             (summary.period_p99_us, kept_periods_us, 0.99),
                             (summary.period_p999_us, kept_periods_us, 0.999),
                             (summary.duration_p50_us, kept_durations_us, 0.5),
                             (summary.duration_p99_us, kept_durations_us, 0.99),
                             (summary.cpu_p99_us, kept_durations_us / 2, 0.99)):
        exact = nearest_rank(np.round(values), q)
        assert exact <= found <= exact * 1.004 + 1e-9
    assert summary.period_max_us == pytest.approx(kept_periods_us.max(), rel=1e-9)
    assert summary.duration_max_us == pytest.approx(kept_durations_us.max(), rel=1e-9)
    jitter = nearest_rank(np.abs(np.round(kept_periods_us) - 2000.0), 0.99)
    assert jitter <= summary.jitter_p99_us <= jitter * 1.004 + 2000.0 * 0.004 + 1.0


def test_without_cpu_times_the_cpu_percentiles_are_nan():
    stats = TimingStats(0.002, window=10)
    for k in range(5):
        stats.record(0.002 * k, 0.002 * k + 0.0005)
    summary = stats.summary()
    assert math.isnan(summary.cpu_p50_us) and summary.duration_p50_us == 500.0
