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

"""StatePlausibility, CommandGate and CommandHistory: the checks around the control step."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.checks.command_gate import CommandGate
from joint_limits_qp.checks.command_history import CommandHistory
from joint_limits_qp.checks.plausibility import StatePlausibility
from joint_limits_qp.errors import InvalidParameterError
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

NAMES = ('a', 'b')
DT = 0.002


def plausibility(**options):
    return StatePlausibility([-1.0, -2.0], [1.0, 2.0], [1.0, 3.0], names=NAMES, **options)


# -- StatePlausibility ----------------------------------------------------------------------

def test_a_state_inside_the_limits_at_a_believable_speed_passes():
    check = plausibility()
    assert check.check(np.zeros(2), np.array([1.5, -5.0]), 0.0, 0.0) is None
    assert check.check(np.array([0.001, -0.005]), None, DT, DT) is None


@pytest.mark.parametrize('q, joint', [([1.2, 0.0], 'a'), ([0.0, -2.2], 'b'), ([1e155, 0.0], 'a'),
                                      ([0.0, -1e300], 'b')])
def test_positions_beyond_the_limits_and_the_margin_are_refused(q, joint):
    reason = plausibility().check(np.array(q), None, 0.0, 0.0)
    assert reason is not None and 'outside' in reason and repr(joint) in reason


def test_the_margin_is_the_margin():
    check = plausibility(position_margin=0.1)
    assert check.check(np.array([1.0999, 0.0]), None, 0.0, 0.0) is None
    check.reset()
    assert check.check(np.array([1.1001, 0.0]), None, 0.0, 0.0) is not None


def test_an_impossible_velocity_is_refused():
    reason = plausibility().check(np.zeros(2), np.array([0.0, 6.01]), 0.0, 0.0)
    assert reason is not None and 'velocity' in reason and "'b'" in reason


def test_a_glitch_is_refused_going_and_coming_back_a_shift_only_once():
    check = plausibility()
    q = np.zeros(2)
    assert check.check(q, None, 0.0, 0.0) is None
    assert 'moved farther' in check.check(q + [0.1, 0.0], None, DT, DT)
    assert 'moved farther' in check.check(q, None, 2 * DT, 2 * DT)        # back: refused too
    assert check.check(q, None, 3 * DT, 3 * DT) is None
    assert check.check(q + [0.1, 0.0], None, 4 * DT, 4 * DT) is not None   # a real shift...
    assert check.check(q + [0.1, 0.0], None, 5 * DT, 5 * DT) is None        # ... only once


def test_the_time_between_states_comes_from_the_stamps_else_from_the_loop():
    check = plausibility()
    assert check.check(np.zeros(2), None, 0.0, 0.0) is None
    # 0.15 rad in 0.1 s of stamps (1.5 rad/s < 2 x 1 rad/s) though only 2 ms of loop time.
    assert check.check(np.array([0.15, 0.0]), None, 0.1, DT) is None
    # Stamps that do not advance (a publisher leaving them at 0): the loop's times.
    check.reset()
    assert check.check(np.zeros(2), None, 0.0, 0.0) is None
    assert check.check(np.array([0.15, 0.0]), None, 0.0, 0.1) is None
    assert check.check(np.array([0.30, 0.0]), None, 0.0, 0.1 + DT) is not None


def test_an_older_stamp_is_out_of_order():
    check = plausibility()
    assert check.check(np.zeros(2), None, 1.0, 1.0) is None
    assert 'out of order' in check.check(np.zeros(2), None, 0.9, 1.0 + DT)
    assert check.check(np.zeros(2), None, 0.9 + DT, 1.0 + 2 * DT) is None   # lagging, consistent


def test_bad_construction_is_refused():
    with pytest.raises(InvalidParameterError):
        StatePlausibility([1.0], [-1.0], [1.0])
    with pytest.raises(InvalidParameterError):
        StatePlausibility([0.0], [1.0], [0.0])
    with pytest.raises(InvalidParameterError):
        StatePlausibility([0.0], [1.0], [1.0], velocity_factor=-1.0)
    with pytest.raises(InvalidParameterError):
        StatePlausibility([0.0], [1.0], [1.0], names=('a', 'b'))


# -- CommandGate ----------------------------------------------------------------------------

def gate():
    return CommandGate([-1.0, -1.0], [1.0, 1.0], [-1.0, -2.0], [1.0, 2.0], [-5.0, -10.0],
                       [5.0, 10.0], NAMES)


def test_a_command_within_every_limit_passes():
    q = np.zeros(2)
    assert gate().check(q, q + 0.001, np.array([0.5, 0.5]), np.array([4.0, -9.0])) is None


@pytest.mark.parametrize('q, dq, ddq, what', [
    ([math.nan, 0.0], [0.0, 0.0], [0.0, 0.0], 'non-finite'),
    ([0.0, 0.0], [0.0, math.inf], [0.0, 0.0], 'non-finite'),
    ([0.0, 0.0], [0.0, 0.0], [5.1, 0.0], 'acceleration'),
    ([0.0, 0.0], [0.0, -2.1], [0.0, 0.0], 'velocity'),
    ([1.01, 0.0], [0.0, 0.0], [0.0, 0.0], 'position'),
    ([1e300, 1e300], [0.0, 0.0], [0.0, 0.0], 'position'),
])
def test_a_command_outside_a_limit_is_refused_naming_the_joint(q, dq, ddq, what):
    reason = gate().check(np.zeros(2), np.array(q), np.array(dq), np.array(ddq))
    assert reason is not None and what in reason


def test_outside_the_position_limits_only_coming_back_passes():
    previous = np.array([1.2, 0.0])
    assert gate().check(previous, np.array([1.19, 0.0]), np.zeros(2), np.zeros(2)) is None
    assert gate().check(previous, np.array([1.21, 0.0]), np.zeros(2), np.zeros(2)) is not None


# -- CommandHistory -------------------------------------------------------------------------

def ramp(history, count, speed=1.0):
    for k in range(count):
        history.append(k * DT, np.array([speed * k * DT, 0.0]))


def test_a_measurement_on_the_commands_path_at_its_stamp_has_no_drift():
    history = CommandHistory(2, DT)
    ramp(history, 200)        # 1 rad/s for 0.4 s: at 0.398 s the command is at 0.398 rad
    # Measured 0.2 rad behind the newest command, stamped 0.2 s ago: on the path there.
    drift = history.drift(np.array([0.198, 0.0]), 0.198, 0.05)
    assert np.allclose(drift, 0.0)
    # The same measurement stamped now: 0.148 rad from the window of the last 50 ms (whose
    # oldest command, the one in force at its start, was at 0.346 rad).
    drift = history.drift(np.array([0.198, 0.0]), 0.398, 0.05)
    assert drift[0] == pytest.approx(0.346 - 0.198) and drift[1] == 0.0


def test_a_stamp_outside_the_history_is_taken_as_now():
    history = CommandHistory(2, DT, duration=0.1)
    ramp(history, 200)
    for stamp in (-5.0, 1e9, math.inf):
        drift = history.drift(np.array([0.0, 0.0]), stamp, 0.01) if math.isfinite(stamp) else (
            history.drift(np.array([0.0, 0.0]), 1e12, 0.01))
        assert drift[0] == pytest.approx(0.398 - 0.01 - DT, abs=DT)


def test_an_empty_history_knows_nothing():
    assert CommandHistory(2, DT).drift(np.zeros(2), 0.0, 0.05) is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=300), st.floats(0.0, 0.6),
       st.floats(0.0, 0.1), st.floats(-2.0, 2.0))
def test_drift_is_the_distance_to_the_windows_interval(values, stamp, lag, q):
    """Against a brute-force oracle over the same window (plus the command in force)."""
    history = CommandHistory(1, DT, duration=0.2)
    times = np.arange(len(values)) * DT
    for t, v in zip(times, values, strict=True):
        history.append(t, np.array([v]))
    kept = times >= times[-1] - (len(history) - 1) * DT - 1e-12
    times, values = times[kept], np.array(values)[kept]
    if not (times[0] <= stamp <= times[-1] + lag):
        stamp = times[-1]
    window = (times >= stamp - lag) & (times <= stamp)
    before = np.flatnonzero(times < stamp - lag)
    if before.size:
        window[before[-1]] = True
    expected = max(0.0, q - values[window].max(), values[window].min() - q)
    assert history.drift(np.array([q]), stamp, lag)[0] == pytest.approx(expected, abs=1e-12)
