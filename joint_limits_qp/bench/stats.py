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

r"""Timing primitives of the benchmarks: per-call wall-clock samples, their distribution, fits.

Every measured quantity is a sequence of per-call times taken with ``time.perf_counter_ns``
around one call (the clock's own cost, about 0.1 us here, is included, as it is for anyone who
times a call). The distribution reports the percentiles a real-time user asks for: p50, p99,
p99.9 and the maximum, in microseconds.

Growth with the problem size ``n`` is summarised by the exponent ``k`` of ``t ~ n^k``: the slope
of the least-squares line through ``(log n, log p50)``. A fixed per-call overhead flattens it, so
the local slope between the two largest sizes is reported too (the asymptotic trend).
"""

import math
import time
from typing import Callable, Dict, NamedTuple, Sequence

import numpy as np


class Distribution(NamedTuple):
    """Percentiles of per-call times, microseconds."""

    count: int
    p50: float
    p99: float
    p999: float
    max: float  # noqa: A003 (a field, named as in the JSON report)
    mean: float

    @classmethod
    def of(cls, samples_ns) -> 'Distribution':
        """The distribution of ``samples_ns`` (nanoseconds; NaN entries are dropped)."""
        us = np.asarray(samples_ns, dtype=float) * 1e-3
        us = us[np.isfinite(us)]
        if us.size == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan, math.nan)
        p50, p99, p999 = np.percentile(us, (50.0, 99.0, 99.9))
        return cls(int(us.size), float(p50), float(p99), float(p999), float(us.max()),
                   float(us.mean()))

    def as_dict(self) -> Dict[str, float]:
        return {'count': self.count, 'p50_us': self.p50, 'p99_us': self.p99,
                'p999_us': self.p999, 'max_us': self.max, 'mean_us': self.mean}


def time_calls(call: Callable, inputs: Sequence, steps: int, warmup: int = 200) -> np.ndarray:
    """Per-call times (ns) of ``call(*inputs[i % len(inputs)])`` over ``steps`` calls.

    The inputs are cycled in order, so a warm-started solver sees the sequence it would see
    in the loop. ``warmup`` calls are made first and not kept (caches, lazy initialisation).
    """
    count = len(inputs)
    if count == 0:
        raise ValueError('time_calls needs at least one input')
    for i in range(min(warmup, steps)):
        call(*inputs[i % count])
    samples = np.empty(steps, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(steps):
        args = inputs[i % count]
        start = clock()
        call(*args)
        samples[i] = clock() - start
    return samples


class Exponent(NamedTuple):
    """``t ~ n^k`` fitted to p50 times: over all sizes, and between the two largest."""

    overall: float
    largest: float


def fit_exponent(sizes: Sequence[float], times: Sequence[float]) -> Exponent:
    """Least-squares slope of ``log t`` against ``log n``, and the last two points' slope."""
    n = np.log(np.asarray(sizes, dtype=float))
    t = np.log(np.asarray(times, dtype=float))
    if n.size < 2:
        return Exponent(math.nan, math.nan)
    slope = float(np.polyfit(n, t, 1)[0])
    last = float((t[-1] - t[-2]) / (n[-1] - n[-2]))
    return Exponent(slope, last)


__all__ = ['Distribution', 'Exponent', 'fit_exponent', 'time_calls']
