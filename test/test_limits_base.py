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

"""JointLimits, the viable set, checkFlippingBounds, prioritized bounds, make()."""

import dataclasses

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import (
    InvalidLimitsError,
    InvalidParameterError,
    InvalidStateError,
    JointLimitsQPError,
)
from joint_limits_qp.limits import (
    AccelerationBounds,
    accepted_parameters,
    check_flipping_bounds,
    JointLimits,
    make,
    METHODS,
    prioritized_bounds,
)
from limits_support import PAPER, PAPER_LIMITS
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

finite = st.floats(-1e3, 1e3)


# --- JointLimits ----------------------------------------------------------------------------

def test_scalars_broadcast_to_the_joints_and_minima_default_to_minus_maxima():
    limits = JointLimits(q_min=[-1.0, -2.0, -3.0], q_max=1.0, dq_max=2.0, ddq_max=[5, 6, 7])
    assert limits.n == 3
    np.testing.assert_array_equal(limits.q_max, [1.0, 1.0, 1.0])
    np.testing.assert_array_equal(limits.dq_min, [-2.0, -2.0, -2.0])
    np.testing.assert_array_equal(limits.ddq_min, [-5.0, -6.0, -7.0])
    for field in ('q_min', 'q_max', 'dq_min', 'dq_max', 'ddq_min', 'ddq_max'):
        value = getattr(limits, field)
        assert value.dtype == np.float64 and value.shape == (3,)
        assert not value.flags.writeable, field


def test_all_scalars_make_one_joint_or_as_many_as_names():
    assert JointLimits(**PAPER).n == 1
    named = JointLimits(**PAPER, names=['a', 'b'])
    assert named.n == 2 and named.names == ('a', 'b')


def test_asymmetric_limits_are_kept():
    limits = JointLimits(q_min=-1, q_max=2, dq_min=-0.5, dq_max=3, ddq_min=-4, ddq_max=9)
    assert (limits.dq_min[0], limits.dq_max[0], limits.ddq_min[0], limits.ddq_max[0]) == (
        -0.5, 3.0, -4.0, 9.0)


def test_limits_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PAPER_LIMITS.q_max = np.array([3.0])
    with pytest.raises(ValueError):
        PAPER_LIMITS.q_max[0] = 3.0


@pytest.mark.parametrize('changes, needles', [
    ({'q_min': 2.09}, ['q_min must be below q_max', 'q_min = 2.09', 'q_max = 2.09']),
    ({'q_min': 3.0}, ['q_min must be below q_max', 'q_min = 3']),
    ({'dq_max': 0.0}, ['dq_max must be positive', 'dq_max = 0']),
    ({'dq_max': -1.0}, ['dq_max must be positive', 'dq_max = -1']),
    ({'dq_min': 0.5}, ['dq_min must be negative', 'dq_min = 0.5']),
    ({'ddq_max': 0.0}, ['ddq_max must be positive', 'ddq_max = 0']),
    ({'ddq_min': 1.0}, ['ddq_min must be negative', 'ddq_min = 1']),
    ({'q_max': float('nan')}, ['q_max[0] is nan', 'not a finite number']),
    ({'ddq_max': float('inf')}, ['ddq_max[0] is inf']),
    ({'dq_max': [1.0, float('nan')], 'q_min': [-1.0, -1.0]}, ['dq_max[1] is nan']),
    ({'q_min': [[-1.0]]}, ['q_min must be a vector', '(1, 1)']),
    ({'q_min': [-1.0, -1.0], 'q_max': [1.0, 1.0, 1.0]}, ['q_max has 3 entries, expected 2']),
    ({'q_min': []}, ['at least one joint']),
    ({'dddq_max': 0.0}, ['dddq_max must be positive', 'dddq_max = 0']),
    ({'dddq_max': -500.0}, ['dddq_max must be positive', 'dddq_max = -500']),
    ({'dddq_max': float('nan')}, ['dddq_max[0] is nan']),
    ({'dddq_max': [1.0, 2.0]}, ['dddq_max has 2 entries, expected 1']),
])
def test_bad_limits_raise_naming_the_value(changes, needles):
    kwargs = dict(PAPER, **changes)
    with pytest.raises(InvalidLimitsError) as error:
        JointLimits(**kwargs)
    assert isinstance(error.value, JointLimitsQPError)
    for needle in needles:
        assert needle in str(error.value)


def test_bad_limit_names_the_joint():
    with pytest.raises(InvalidLimitsError, match=r"joint 1 \('elbow'\) has dq_max = -3"):
        JointLimits(q_min=-1, q_max=1, dq_max=[3, -3], ddq_max=5, names=['shoulder', 'elbow'])
    with pytest.raises(InvalidLimitsError, match='3 joint names for 2 joints'):
        JointLimits(q_min=[-1, -1], q_max=1, dq_max=3, ddq_max=5, names=['a', 'b', 'c'])


def test_subset_picks_and_repeats_joints():
    limits = JointLimits(q_min=[-1, -2, -3], q_max=[1, 2, 3], dq_max=[1, 2, 3],
                         ddq_max=[4, 5, 6], ddq_min=[-7, -8, -9], names=['a', 'b', 'c'])
    part = limits.subset([2, 0, 2])
    assert part.names == ('c', 'a', 'c')
    np.testing.assert_array_equal(part.q_max, [3, 1, 3])
    np.testing.assert_array_equal(part.ddq_min, [-9, -7, -9])
    assert part.dddq_max is None
    jerky = JointLimits(q_min=[-1, -2], q_max=[1, 2], dq_max=1, ddq_max=4, dddq_max=[50, 60])
    np.testing.assert_array_equal(jerky.subset([1, 1, 0]).dddq_max, [60, 60, 50])


def test_jerk_limit_is_optional_and_broadcast():
    assert PAPER_LIMITS.dddq_max is None
    limits = JointLimits(q_min=[-1, -2], q_max=[1, 2], dq_max=1, ddq_max=4, dddq_max=500)
    np.testing.assert_array_equal(limits.dddq_max, [500, 500])
    assert not limits.dddq_max.flags.writeable


@pytest.mark.parametrize('name', ['naive', 'psap', 'cbf', 'invariance', 'viability'])
def test_methods_without_jerk_ignore_the_previous_acceleration(name):
    method = make(name, PAPER_LIMITS, 0.001)
    for q, dq in (([2.0], [1.0]), ([-0.3], [-2.0]), ([0.5], [0.0]), ([2.2], [0.5])):
        plain = method.bounds(q, dq)
        for previous in ([0.0], [20.0], [-13.0]):
            np.testing.assert_array_equal(method.bounds(q, dq, previous), plain)
            np.testing.assert_array_equal(method.bounds(q, dq, ddq_prev=previous), plain)


# --- the viable set -------------------------------------------------------------------------

def test_is_viable_hand_cases():
    # q_M = 2.09, braking at 20 rad/s^2: from dq = 2 the joint needs 0.1 rad to stop.
    limits = PAPER_LIMITS.subset([0] * 9)
    q = np.array([0.0, 2.09, 2.09, 1.99, 1.99 - 1e-6, 1.99 + 1e-6, 2.09, -0.31, 3.0])
    dq = np.array([0.0, 0.0, 1e-6, 2.0, 2.0, 2.0, -3.14, 0.0, 0.0])
    expected = [True, True, False, True, True, False, True, True, False]
    np.testing.assert_array_equal(limits.is_viable(q, dq), expected)
    # Outside the velocity limit, even at the centre and moving away from nothing.
    assert not PAPER_LIMITS.is_viable(np.array([0.9]), np.array([3.15]))[0]
    # The tolerance admits a state just outside.
    assert PAPER_LIMITS.is_viable(np.array([2.09 + 1e-10]), np.array([0.0]), tol=1e-9)[0]


def test_is_viable_brakes_with_the_limit_it_needs():
    # Asymmetric: towards q_max the joint brakes with ddq_min (-4), towards q_min with ddq_max.
    limits = JointLimits(q_min=-1.0, q_max=1.0, dq_max=3.0, ddq_min=-4.0, ddq_max=40.0)
    # dq = 2 needs 0.5 rad braking at 4 and 0.05 rad at 40.
    assert limits.is_viable(np.array([0.5]), np.array([2.0]))[0]
    assert not limits.is_viable(np.array([0.51]), np.array([2.0]))[0]
    assert limits.is_viable(np.array([-0.95]), np.array([-2.0]))[0]
    assert not limits.is_viable(np.array([-0.96]), np.array([-2.0]))[0]


# --- checkFlippingBounds, Algorithm 2 -------------------------------------------------------

def test_check_flipping_bounds_hand_cases():
    lower = np.array([-1.0, 5.0, -30.0, 18.0, -20.0])
    upper = np.array([2.0, -3.0, 30.0, 25.0, -25.0])
    low, high = check_flipping_bounds(lower, upper, -20.0, 20.0)
    # Compatible: unchanged. Flipped: swapped. Then clipped into [-20, 20].
    np.testing.assert_array_equal(low, [-1.0, -3.0, -20.0, 18.0, -20.0])
    np.testing.assert_array_equal(high, [2.0, 5.0, 20.0, 20.0, -20.0])
    # The inputs are not modified.
    np.testing.assert_array_equal(lower, [-1.0, 5.0, -30.0, 18.0, -20.0])


@settings(max_examples=200, deadline=None)
@given(finite, finite, st.floats(-100.0, -0.1), st.floats(0.1, 100.0))
def test_check_flipping_bounds_is_feasible_on_algorithm_1_inputs(a, b, ddq_min, ddq_max):
    # Algorithms 1, 3 and 5 hand it lower = max(..., ddq_m) and upper = min(..., ddq_M).
    lower, upper = np.array([max(a, ddq_min)]), np.array([min(b, ddq_max)])
    low, high = check_flipping_bounds(lower, upper, ddq_min, ddq_max)
    assert ddq_min <= low[0] <= high[0] <= ddq_max


# --- prioritized bounds ---------------------------------------------------------------------

def test_prioritized_bounds_intersect_when_they_can():
    acc = (np.array([-20.0]), np.array([20.0]))
    vel = (np.array([-10.0]), np.array([15.0]))
    pos = (np.array([-30.0]), np.array([5.0]))
    result = prioritized_bounds(acc, vel, pos)
    assert isinstance(result, AccelerationBounds)
    assert (result.lower[0], result.upper[0]) == (-10.0, 5.0)


@pytest.mark.parametrize('vel, pos, expected', [
    # Position box above the velocity box: the velocity wins, at its edge nearest the position.
    ((-5.0, 5.0), (10.0, 30.0), (5.0, 5.0)),
    # Position box below: pinned at the lower velocity edge.
    ((-5.0, 5.0), (-40.0, -8.0), (-5.0, -5.0)),
    # Empty position box (lower > upper): its middle, clipped into the velocity box.
    ((-5.0, 5.0), (3.0, 1.0), (2.0, 2.0)),
    ((-5.0, 5.0), (30.0, 10.0), (5.0, 5.0)),
    # Velocity box outside the acceleration limits (a state beyond the velocity limit).
    ((30.0, 40.0), (-1.0, 1.0), (20.0, 20.0)),
    ((-60.0, -25.0), (-1.0, 1.0), (-20.0, -20.0)),
])
def test_prioritized_bounds_resolve_conflicts_by_priority(vel, pos, expected):
    acc = (np.array([-20.0]), np.array([20.0]))
    result = prioritized_bounds(acc, tuple(np.array([v]) for v in vel),
                                tuple(np.array([v]) for v in pos))
    assert (result.lower[0], result.upper[0]) == expected


@settings(max_examples=200, deadline=None)
@given(finite, finite, finite, finite, st.floats(-100.0, -0.1), st.floats(0.1, 100.0))
def test_prioritized_bounds_stay_feasible(v1, v2, p1, p2, ddq_min, ddq_max):
    # The velocity box of (3) is never empty (dq_min < dq_max); the position box may be.
    v1, v2 = min(v1, v2), max(v1, v2)
    acc = (np.array([ddq_min]), np.array([ddq_max]))
    low, high = prioritized_bounds(acc, (np.array([v1]), np.array([v2])),
                                   (np.array([p1]), np.array([p2])))
    assert ddq_min <= low[0] <= high[0] <= ddq_max
    # Where all three boxes overlap the result is exactly their intersection.
    lo, hi = max(ddq_min, v1, p1), min(ddq_max, v2, p2)
    if lo <= hi:
        assert (low[0], high[0]) == (lo, hi)


# --- the interface: make(), bounds() --------------------------------------------------------

def test_make_rejects_unknown_methods_and_parameters():
    with pytest.raises(InvalidParameterError, match="unknown method 'qp'; choose one of naive"):
        make('qp', PAPER_LIMITS, 0.001)
    with pytest.raises(InvalidParameterError, match='unknown method None'):
        make(None, PAPER_LIMITS, 0.001)
    with pytest.raises(InvalidParameterError, match="unknown parameter 'alpha' for method 'psap'"):
        make('psap', PAPER_LIMITS, 0.001, alpha=3)
    with pytest.raises(InvalidParameterError, match="unknown parameter 'p' .*accepted: none"):
        make('viability', PAPER_LIMITS, 0.001, p=2)


def test_accepted_parameters():
    assert accepted_parameters('naive') == ()
    assert accepted_parameters('psap') == ('p',)
    assert accepted_parameters('cbf') == ('alpha', 'alpha1', 'alpha2', 'alpha3')
    assert accepted_parameters('invariance') == ('p',)
    assert accepted_parameters('viability') == ()
    assert accepted_parameters('viability_jerk') == ()
    assert set(METHODS) == {'naive', 'psap', 'cbf', 'invariance', 'viability', 'viability_jerk'}


def test_methods_need_joint_limits():
    with pytest.raises(InvalidLimitsError, match='limits must be a JointLimits, got dict'):
        make('naive', dict(PAPER), 0.001)


@pytest.mark.parametrize('q, dq, needle', [
    ([0.0, 0.0], [0.0], 'state of shape q (2,), dq (1,); expected (1,) each'),
    ([[0.0]], [[0.0]], 'expected (1,) each'),
    ([float('nan')], [0.0], 'non-finite joint state'),
    ([0.0], [float('inf')], 'non-finite joint state'),
    ([1e200], [0.0], 'non-finite joint state'),
])
@pytest.mark.filterwarnings('ignore:overflow encountered')
def test_bad_states_raise(q, dq, needle):
    method = make('invariance', PAPER_LIMITS, 0.001)
    with pytest.raises(InvalidStateError) as error:
        method.bounds(q, dq)
    assert needle in str(error.value)


def test_repr_and_params():
    method = make('cbf', PAPER_LIMITS, 0.002, alpha=5, alpha3=7)
    assert method.params == {'alpha1': 5.0, 'alpha2': 5.0, 'alpha3': 7.0}
    assert repr(method) == 'CBFBounds(n=1, dt=0.002, alpha1=5, alpha2=5, alpha3=7)'
    assert repr(make('naive', PAPER_LIMITS, 0.001)) == 'NaiveBounds(n=1, dt=0.001)'
    # The parameters round-trip through make().
    again = make('cbf', PAPER_LIMITS, 0.002, **method.params)
    np.testing.assert_array_equal(again.bounds([1.0], [1.0]), method.bounds([1.0], [1.0]))
