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

"""The shared run metrics: percentiles, limit ratios, the jerk, with hand-computed values."""

from joint_limits_qp.harness import metrics
from joint_limits_qp.harness.metrics import (
    max_abs_jerk,
    peak_abs_ratio,
    peak_ratio,
    percentiles,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only


def test_percentiles_drop_non_finite_values():
    values = [1.0, 2.0, 3.0, np.nan, np.inf, 4.0]
    assert percentiles(values) == {'p50': 2.5, 'p99': pytest.approx(3.97), 'max': 4.0}
    assert percentiles([np.nan]) == {'p50': 0.0, 'p99': 0.0, 'max': 0.0}


def test_ratios_against_each_side_or_a_symmetric_limit():
    values = np.array([[1.0, -3.0], [-2.0, 0.5]])
    # Joint 1: 1 / 2 upper, -2 / -4 lower; joint 2: -3 / -6 lower, 0.5 / 1 upper.
    assert peak_ratio(values, np.array([-4.0, -6.0]), np.array([2.0, 1.0])) == 0.5
    assert peak_ratio(np.zeros((0, 2)), -np.ones(2), np.ones(2)) == 0.0
    assert peak_abs_ratio(values, np.array([4.0, 4.0])) == 0.75


def test_jerk_skips_differences_across_missing_commands():
    ddq = np.array([[0.0, 1.0], [0.5, 1.0], [np.nan, 0.0], [100.0, 1.0], [100.0, 0.0]])
    # Pairs (0, 1) and (3, 4) only: |0.5| / 0.1 = 5 and |0 - 1| / 0.1 = 10.
    assert max_abs_jerk(ddq, 0.1) == pytest.approx([5.0, 10.0])
    assert max_abs_jerk(ddq[:1], 0.1).tolist() == [0.0, 0.0]
    assert max_abs_jerk(np.full((3, 2), np.nan), 0.1).tolist() == [0.0, 0.0]


def test_jerk_summary_by_hand():
    # From rest: 0 -> 1 -> -1 -> NaN (no command) -> 2 at dt = 0.5 s, limits 4 and 8.
    ddq = [[1.0, 0.0], [-1.0, 0.0], [float('nan'), float('nan')], [2.0, 4.0]]
    joints = metrics.jerk_summary(['a', 'b'], ddq, 0.5, [4.0, 8.0])
    assert joints['a'] == {'max_abs_jerk': 4.0, 'max_jerk_over_limit': 1.0}
    assert joints['b'] == {'max_abs_jerk': 0.0, 'max_jerk_over_limit': 0.0}
    assert metrics.jerk_summary(['a', 'b'], ddq, 0.5)['a']['max_jerk_over_limit'] is None
