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

"""StampAge: a joint state's age from its stamp, with a tolerance for clock offset."""

import math

from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.supervision.stamp_age import CLOCK_NOT_STARTED, StampAge
import pytest

pytestmark = pytest.mark.numpy_only


def test_fresh_states_pass_within_the_timeout_and_the_tolerance():
    check = StampAge(0.1, 0.05)
    now = 1000.0
    for age in (0.0, 0.001, 0.1, 0.149, -0.049):
        assert check.check(now - age, now) is None, age


@pytest.mark.parametrize('age, needle', [
    (0.151, 'stale'), (10.0, 'stamped 10 s ago'), (-0.051, 'ahead of the clock'),
    (-1.8e9, 'use_sim_time on one side only'),
])
def test_old_or_future_stamps_are_refused_saying_why(age, needle):
    reason = StampAge(0.1, 0.05).check(1000.0 - age, 1000.0)
    assert reason is not None and needle in reason


@pytest.mark.parametrize('stamp', [0.0, -1.0, math.nan, math.inf])
def test_unstamped_states_are_refused(stamp):
    assert 'unstamped' in StampAge(0.1, 0.0).check(stamp, 1000.0)


def test_a_clock_that_has_not_started_is_named_not_blamed_on_the_state():
    # Sim time before the first /clock reads zero: the state cannot be judged, and the reason
    # says so (the node counts it apart from refused states).
    check = StampAge(0.1, 0.25)
    assert check.check(1000.0, 0.0) is CLOCK_NOT_STARTED
    assert check.check(1000.0, 1000.0) is None
    assert 'unstamped' in check.check(0.0, 0.0)


@pytest.mark.parametrize('timeout, tolerance', [
    (0.0, 0.05), (-1.0, 0.05), (math.nan, 0.05), (0.1, -0.01), (0.1, math.inf), (0.1, True),
    (0.1, 'a'),
])
def test_bad_parameters_are_refused(timeout, tolerance):
    with pytest.raises(InvalidParameterError):
        StampAge(timeout, tolerance)
