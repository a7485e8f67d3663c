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

"""Invariance, Algorithms 4 and 5 with (3), (25)-(27); p > 1 is the PSAP-aided variant."""

from bound_oracle import invariance_position_bounds, stopping_bounds
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import InvarianceBounds, JointLimits, make
from joint_limits_qp.motion.integration import extreme_in_step, integrate
from limits_support import (
    ASYMMETRIC_LIMITS,
    DT_STEPS,
    fits_discrete_time,
    PAPER_LIMITS,
    replicate,
    TOL,
    unit,
    viable_state,
    viable_states,
    worst_step_from,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

# q in [-1, 1], dq in [-5, 5], ddq in [-10, 30], horizon 0.1 s: numbers to compute by hand.
LIMITS = JointLimits(q_min=-1.0, q_max=1.0, dq_max=5.0, ddq_min=-10.0, ddq_max=30.0)


def position_bounds(q, dq, horizon=0.1, limits=LIMITS):
    lower, upper = invariance_position_bounds(
        np.array([q]), np.array([dq]), limits.q_min, limits.q_max, limits.ddq_min,
        limits.ddq_max, horizon)
    return lower[0], upper[0]


def test_algorithm_4_roots_by_hand():
    # Upper limit, (25): a = 0.01, b = 0.1 (2 - (-10) 0.1) = 0.3,
    # c = 1 + 2 (-10) (1 - 0.5 - 0.1) = -7, Delta = 0.09 + 0.28 = 0.37.
    # Lower limit, (27): b = 0.1 (2 - 30 * 0.1) = -0.1, c = 1 - 60 (0.5 + 0.1 + 1) = -95,
    # Delta = 0.01 + 3.8 = 3.81.
    lower, upper = position_bounds(0.5, 1.0)
    assert upper == pytest.approx((-0.3 + np.sqrt(0.37)) / 0.02, rel=1e-12)     # 15.41
    assert lower == pytest.approx((0.1 - np.sqrt(3.81)) / 0.02, rel=1e-12)      # -92.60
    # At the roots (25) and (27) hold with equality: the next state stops exactly at the limit.
    h = 0.1
    assert (1.0 + h * upper) ** 2 == pytest.approx(
        20.0 * (1.0 - 0.5 - h * 1.0 - 0.5 * h * h * upper), rel=1e-12)
    assert (1.0 + h * lower) ** 2 == pytest.approx(
        60.0 * (0.5 + h * 1.0 + 0.5 * h * h * lower + 1.0), rel=1e-12)


def test_negative_discriminant_takes_the_vertex_and_26_can_bind():
    # q = 0.99, dq = 0.6: Delta / a = 1 + 80 (0.01 - 0.03) < 0, vertex
    # -b / (2a) = -dq / h + ddq_m / 2 = -11; (26) 2 (0.01 - 0.06) / 0.01 = -10 is looser.
    assert position_bounds(0.99, 0.6)[1] == pytest.approx(-11.0)
    # Beyond the limit at rest: vertex -5, (26) 2 (-0.05) / 0.01 = -10 binds.
    assert position_bounds(1.05, 0.0)[1] == pytest.approx(-10.0)
    # Mirror image at the lower limit (with ddq_M = 30): vertex 15, (26) 10.
    assert position_bounds(-1.05, 0.0)[0] == pytest.approx(15.0)


def test_algorithm_5_takes_each_velocity_bound_on_its_own_side():
    # The printed Algorithm 5 puts the upper velocity bound of (3) into b_l (line 5); the
    # intended max(pos_l, vel_l, ddq_m) is implemented. Far from the position limits:
    wide = JointLimits(q_min=-100.0, q_max=100.0, dq_max=5.0, ddq_min=-30.0, ddq_max=30.0)
    method = make('invariance', wide, 0.05)
    lower, upper = method.bounds([0.0], [-4.5])
    # (3): [(-5 + 4.5) / 0.05, (5 + 4.5) / 0.05] = [-10, 190], then (5): [-10, 30].
    assert (lower[0], upper[0]) == pytest.approx((-10.0, 30.0))
    lower, upper = method.bounds([0.0], [4.5])
    assert (lower[0], upper[0]) == pytest.approx((-30.0, 10.0))


def test_p_stretches_the_position_horizon_but_not_the_velocity_bound():
    method = make('invariance', LIMITS, 0.05, p=2)
    # Position part over 2 * 0.05 = 0.1 s: the hand case above, 15.41.
    assert method.bounds([0.5], [1.0]).upper[0] == pytest.approx(position_bounds(0.5, 1.0)[1])
    # Velocity part (3) over dt = 0.05: (5 - 4.5) / 0.05 = 10 (not 5).
    wide = JointLimits(q_min=-100.0, q_max=100.0, dq_max=5.0, ddq_min=-30.0, ddq_max=30.0)
    assert make('invariance', wide, 0.05, p=2).bounds([0.0], [4.5]).upper[0] == (
        pytest.approx(10.0))


@pytest.mark.parametrize('p, needle', [
    (0.99, 'p must be >= 1, got 0.99'),
    (-2.0, 'p must be >= 1, got -2'),
    (float('inf'), 'p must be finite, got inf'),
])
def test_bad_p_is_rejected(p, needle):
    with pytest.raises(InvalidParameterError) as error:
        make('invariance', PAPER_LIMITS, 0.001, p=p)
    assert needle in str(error.value)


def test_only_p_1_claims_the_guarantee():
    assert InvarianceBounds(PAPER_LIMITS, 0.001).guarantees_limits
    assert not InvarianceBounds(PAPER_LIMITS, 0.001, p=2).guarantees_limits


# --- the guarantee of p = 1: viable stays viable at the end of each step ---------------------

@settings(max_examples=300, deadline=None)
@given(unit, unit, st.booleans(), st.sampled_from([PAPER_LIMITS, ASYMMETRIC_LIMITS]))
def test_viable_states_stay_viable_at_1ms(position, speed, towards_upper, limits):
    q, dq = viable_state(limits, position, speed, towards_upper)
    q, dq = np.array([q]), np.array([dq])
    assume(limits.is_viable(q, dq)[0])      # not a state rounded off the boundary
    worst = worst_step_from(limits, make('invariance', limits, 0.001), q, dq, 0.001)
    assert worst['conflicts'] == 0
    assert worst['excursion'] <= TOL
    assert worst['non_viable'] == 0


@pytest.mark.parametrize('limits', [PAPER_LIMITS, ASYMMETRIC_LIMITS], ids=['paper', 'asym'])
def test_viable_states_stay_viable_at_1ms_many_at_once(limits):
    q, dq = viable_states(limits, np.random.default_rng(1), 40000)
    stacked = replicate(limits, q.shape[0])
    worst = worst_step_from(stacked, make('invariance', stacked, 0.001), q, dq, 0.001)
    assert worst == {'excursion': worst['excursion'], 'in_step': worst['in_step'],
                     'non_viable': 0, 'conflicts': 0}
    assert worst['excursion'] <= TOL


@settings(max_examples=100, deadline=None)
@given(st.floats(0.01, 5.0), st.floats(0.05, 5.0), st.floats(0.3, 1.5), st.floats(0.5, 60.0),
       st.floats(0.3, 1.5), st.integers(0, 2 ** 32 - 1))
def test_viable_states_stay_viable_for_random_limits(span, dq_max, dq_ratio, ddq_max,
                                                     ddq_ratio, seed):
    limits = JointLimits(q_min=-0.5 * span, q_max=0.5 * span, dq_max=dq_max,
                         dq_min=-dq_ratio * dq_max, ddq_max=ddq_max,
                         ddq_min=-ddq_ratio * ddq_max)
    assume(fits_discrete_time(limits, 0.001))
    q, dq = viable_states(limits, np.random.default_rng(seed), 400)
    stacked = replicate(limits, q.shape[0])
    worst = worst_step_from(stacked, make('invariance', stacked, 0.001), q, dq, 0.001)
    assert worst['conflicts'] == 0 and worst['non_viable'] == 0
    assert worst['excursion'] <= TOL


@pytest.mark.parametrize('dt', DT_STEPS)
def test_end_of_step_guarantee_holds_at_every_dt(dt):
    # What (25)-(27) promise holds at the end of every step at any dt ...
    q, dq = viable_states(PAPER_LIMITS, np.random.default_rng(2), 20000)
    stacked = replicate(PAPER_LIMITS, q.shape[0])
    worst = worst_step_from(stacked, make('invariance', stacked, dt), q, dq, dt)
    assert worst['excursion'] <= TOL and worst['non_viable'] == 0


# --- ... but not inside the step: the Appendix -----------------------------------------------

def test_appendix_constructive_case_crosses_the_limit_mid_step():
    # On the boundary of the viable set with dq = |ddq_m| dt / 4, Algorithm 4 allows
    # ddq = ddq_m / 2 (Delta = (ddq_m dt)^2 / 4): the velocity reverses at dt / 2, where the
    # position peaks |ddq_m| dt^2 / 32 beyond q_M; at the end of the step it is back inside.
    brake = 20.0
    for dt in DT_STEPS:
        q = np.array([2.09 - brake * dt * dt / 32.0])
        dq = np.array([brake * dt / 4.0])
        upper = make('invariance', PAPER_LIMITS, dt).bounds(q, dq).upper
        assert upper[0] == pytest.approx(-brake / 2.0, rel=1e-6)
        highest, _ = extreme_in_step(q, dq, upper, dt)
        assert highest[0] - 2.09 == pytest.approx(brake * dt * dt / 32.0, rel=1e-6)
        q_next, dq_next = integrate(q, dq, upper, dt)
        assert q_next[0] <= 2.09 and PAPER_LIMITS.is_viable(q_next, dq_next)[0]


def test_appendix_invariance_crosses_inside_the_step_more_as_dt_grows():
    # Searched over many viable states and accelerations within the bounds: the largest
    # excursion inside a step is the constructive case's, |ddq_m| dt^2 / 32, growing as dt^2.
    worst = []
    for dt in DT_STEPS:
        q, dq = viable_states(PAPER_LIMITS, np.random.default_rng(3), 40000)
        stacked = replicate(PAPER_LIMITS, q.shape[0])
        outcome = worst_step_from(stacked, make('invariance', stacked, dt), q, dq, dt)
        worst.append(outcome['in_step'])
        print(f'invariance, dt = {dt * 1e3:g} ms: worst in-step excursion {worst[-1]:.3e} rad')
    worst = np.array(worst)
    bound = 20.0 * np.array(DT_STEPS) ** 2 / 32.0
    assert np.all(worst > 0.0)
    assert np.all(np.diff(worst) > 0.0)
    assert np.all(worst <= bound * (1 + 1e-9) + TOL)
    assert np.all(worst >= 0.9 * bound)


# --- p > 1: no guarantee, and the worst case -------------------------------------------------

@pytest.mark.parametrize('p', [2.0, 5.0])
def test_psap_aided_invariance_worst_one_step_case(p, record_property):
    # The horizon p dt makes the quadratic look at the state after p steps; the state after
    # one step can then lie beyond the viable set (the parabola peaks between dt and p dt).
    # Found by search: at dt = 1 ms the next state can be non-viable; before (26) was also
    # applied over the real dt it even exceeded q_M, by up to ~1e-6 rad (p = 2).
    q, dq = viable_states(PAPER_LIMITS, np.random.default_rng(4), 40000)
    stacked = replicate(PAPER_LIMITS, q.shape[0])
    worst = worst_step_from(stacked, make('invariance', stacked, 0.001, p=p), q, dq, 0.001)
    print(f'invariance p = {p:g}, dt = 1 ms, one step from a viable state: '
          f'excursion {worst["excursion"]:.3e} rad, {worst["non_viable"]} non-viable next states')
    record_property('worst_excursion_rad', worst['excursion'])
    assert worst['non_viable'] > 0              # no guarantee ...
    assert worst['excursion'] <= 1e-12          # ... but (26) over dt keeps the next position


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.0, 3.5), st.floats(-6.0, 6.0)), min_size=1, max_size=20),
       st.sampled_from([0.001, 0.008, 0.032]), st.sampled_from([1.0, 2.0]))
def test_position_bounds_equal_the_oracle_bit_for_bit(states, dt, p):
    """Algorithm 4 of the kernel, for an array of states of one joint, is the plain formula."""
    q, dq = (np.array(values) for values in zip(*states, strict=True))
    method = InvarianceBounds(ASYMMETRIC_LIMITS, dt, p=p)
    lim = ASYMMETRIC_LIMITS
    args = (q, dq, lim.q_min[0], lim.q_max[0], lim.ddq_min[0], lim.ddq_max[0], p * dt)
    roots = method.position_bounds(q.reshape(-1, 1), dq.reshape(-1, 1), end_of_step=False)
    for got, expected in zip(roots, stopping_bounds(*args), strict=True):
        assert got.shape == (len(states), 1)
        np.testing.assert_array_equal(got[:, 0], expected)
    if p == 1.0:
        got = method.position_bounds(q, dq)
        for got_side, expected in zip(got, invariance_position_bounds(*args), strict=True):
            np.testing.assert_array_equal(got_side, expected)
