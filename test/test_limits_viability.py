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

"""Discrete-time viability (Del Prete 2018, the Appendix): the limits hold inside each step."""

from bound_oracle import position_bounds_within_step, viability_bounds
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import JointLimits, make, ViabilityBounds
from joint_limits_qp.limits.base import fit_margins
from joint_limits_qp.motion.integration import extreme_in_step
from limits_support import (
    ASYMMETRIC_LIMITS,
    DT_STEPS,
    fits_discrete_time,
    PAPER_LIMITS,
    replicate,
    step_outcome,
    TOL,
    unit,
    viable_state,
    viable_states,
    worst_step_from,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

LIMITS = JointLimits(q_min=-1.0, q_max=1.0, dq_max=5.0, ddq_min=-10.0, ddq_max=30.0)


def within_step(q, dq, dt=0.1):
    lower, upper = position_bounds_within_step(
        np.asarray(q, dtype=float), np.asarray(dq, dtype=float), LIMITS.q_min[0],
        LIMITS.q_max[0], dt)
    return lower, upper


def test_35_applies_when_the_peak_falls_inside_the_step():
    # q = 0.9, dq = 3, dt = 0.1: 2 (q_M - q) = 0.2 < dt dq = 0.3, so the joint can only stop
    # within the step: (35) -9 / 0.2 = -45 (the end-of-step (36) would allow -40, whose peak
    # 0.9 + 9 / 80 = 1.0125 is beyond q_M).
    lower, upper = within_step([0.9, 0.5, 1.1, -0.9], [3.0, 1.0, 0.5, -3.0])
    # q = 0.5, dq = 1: the peak is after the step: (36) 2 (0.5 - 0.1) / 0.01 = 80.
    # q = 1.1 beyond the limit: (36) 2 (-0.1 - 0.05) / 0.01 = -30.
    # q = -0.9, dq = -3: the mirror of the first, lower bound +45.
    np.testing.assert_allclose(upper, [-45.0, 80.0, -30.0, 2.0 * (1.9 + 0.3) / 0.01])
    np.testing.assert_allclose(lower[3], 45.0)
    # With (35) the peak is exactly at q_M.
    highest, _ = extreme_in_step(np.array([0.9]), np.array([3.0]), upper[:1], 0.1)
    assert highest[0] == pytest.approx(1.0)


def test_the_two_cases_meet_continuously():
    # At 2 (q_M - q) = dt dq both (35) and (36) give -dq / dt.
    dq = 2.0
    q = 1.0 - 0.5 * 0.1 * dq
    for eps in (-1e-9, 1e-9):
        assert within_step([q + eps], [dq])[1][0] == pytest.approx(-dq / 0.1, rel=1e-6)


def test_viability_bounds_by_hand():
    lower, upper = viability_bounds(np.array([0.5, 0.99]), np.array([1.0, 0.5]), LIMITS.q_min[0],
                                    LIMITS.q_max[0], LIMITS.ddq_min[0], LIMITS.ddq_max[0], 0.1)
    # q = 0.5, dq = 1: the root of (25), as in Algorithm 4: (-0.3 + sqrt(0.37)) / 0.02.
    assert upper[0] == pytest.approx((-0.3 + np.sqrt(0.37)) / 0.02, rel=1e-12)
    # q = 0.99, dq = 0.5 cannot stop before q_M (no real root): stopping within the step,
    # -dq / dt = -5, is still admissible (and the position bounds do the rest).
    assert upper[1] == pytest.approx(-5.0)
    assert lower[0] == pytest.approx((0.1 - np.sqrt(3.81)) / 0.02, rel=1e-12)


def test_no_parameters_and_the_claim():
    assert ViabilityBounds.guarantees_limits
    assert make('viability', PAPER_LIMITS, 0.032).params == {}
    with pytest.raises(InvalidParameterError, match='dt must be > 0, got 0'):
        make('viability', PAPER_LIMITS, 0.0)


# --- the guarantee: viable stays viable, inside the limits at every instant, any dt ----------

@settings(max_examples=300, deadline=None)
@given(unit, unit, st.booleans(), st.sampled_from([PAPER_LIMITS, ASYMMETRIC_LIMITS]),
       st.one_of(st.sampled_from(DT_STEPS), st.floats(1e-4, 0.032)))
def test_viable_states_stay_viable_within_every_step(position, speed, towards_upper, limits,
                                                     dt):
    q, dq = viable_state(limits, position, speed, towards_upper)
    q, dq = np.array([q]), np.array([dq])
    assume(limits.is_viable(q, dq)[0])      # not a state rounded off the boundary
    worst = worst_step_from(limits, make('viability', limits, dt), q, dq, dt)
    assert worst['conflicts'] == 0
    assert worst['excursion'] <= TOL and worst['in_step'] <= TOL
    assert worst['non_viable'] == 0


@pytest.mark.parametrize('dt', DT_STEPS)
@pytest.mark.parametrize('limits', [PAPER_LIMITS, ASYMMETRIC_LIMITS], ids=['paper', 'asym'])
def test_viable_states_stay_viable_many_at_once(limits, dt):
    q, dq = viable_states(limits, np.random.default_rng(5), 40000)
    stacked = replicate(limits, q.shape[0])
    worst = worst_step_from(stacked, make('viability', stacked, dt), q, dq, dt)
    assert worst['conflicts'] == 0 and worst['non_viable'] == 0
    assert worst['excursion'] <= TOL and worst['in_step'] <= TOL


@settings(max_examples=100, deadline=None)
@given(st.floats(0.01, 5.0), st.floats(0.05, 5.0), st.floats(0.3, 1.5), st.floats(0.5, 60.0),
       st.floats(0.3, 1.5), st.sampled_from(DT_STEPS), st.integers(0, 2 ** 32 - 1))
def test_viable_states_stay_viable_for_random_limits(span, dq_max, dq_ratio, ddq_max,
                                                     ddq_ratio, dt, seed):
    limits = JointLimits(q_min=-0.5 * span, q_max=0.5 * span, dq_max=dq_max,
                         dq_min=-dq_ratio * dq_max, ddq_max=ddq_max,
                         ddq_min=-ddq_ratio * ddq_max)
    assume(fits_discrete_time(limits, dt))
    q, dq = viable_states(limits, np.random.default_rng(seed), 400)
    stacked = replicate(limits, q.shape[0])
    worst = worst_step_from(stacked, make('viability', stacked, dt), q, dq, dt)
    assert worst['conflicts'] == 0 and worst['non_viable'] == 0
    assert worst['excursion'] <= TOL and worst['in_step'] <= TOL


def test_the_appendix_case_that_breaks_invariance_is_kept():
    # The state where Algorithm 4 lets the position peak |ddq_m| dt^2 / 32 beyond q_M
    # (test_limits_invariance): (35) asks for full braking and the peak is exactly q_M.
    for dt in DT_STEPS:
        q = np.array([2.09 - 20.0 * dt * dt / 32.0])
        dq = np.array([20.0 * dt / 4.0])
        upper = make('viability', PAPER_LIMITS, dt).bounds(q, dq).upper
        assert upper[0] == pytest.approx(-20.0, rel=1e-9)
        highest, _ = extreme_in_step(q, dq, upper, dt)
        assert highest[0] <= 2.09 + TOL


def test_where_one_step_of_braking_overruns_the_velocity_range_nothing_can_help():
    # The precondition of the guarantee (fits_discrete_time): with |dq| <= 0.3 and
    # dt |ddq| = 0.64, stopping from dq = 0.3 on the viability boundary needs the full -20
    # (35), which would end the step at -0.34 < -0.3. The velocity limit has priority, so the
    # position peaks beyond q_M. This is the discrete-time limit of the continuous viable set,
    # not a defect of the bounds (no acceleration keeps both limits there).
    # Such limits are now refused when the method is built (check_fits_control_period).
    limits = JointLimits(q_min=-1.0, q_max=1.0, dq_max=0.3, ddq_max=20.0)
    dt = 0.032
    assert not fits_discrete_time(limits, dt)
    with pytest.raises(InvalidParameterError, match=r'dt \|ddq_min\|.*0\.64 > 0\.3'):
        make('viability', limits, dt)
    q, dq = np.array([1.0 - 0.09 / 40.0]), np.array([0.3])
    assert limits.is_viable(q, dq)[0]
    grid = np.linspace(-20.0, 20.0, 4001)    # every acceleration fails one limit or the other
    highest, _ = extreme_in_step(np.full_like(grid, q[0]), np.full_like(grid, dq[0]), grid, dt)
    dq_next = dq[0] + dt * grid
    assert np.all((highest > 1.0 + TOL) | (dq_next < -0.3 - TOL))


# --- the precondition: exact per joint and sign, checked at construction --------------------

#: One case per condition of fit_margins, at dt = 0.1 s: ``(ddq_min, ddq_max, dq_min, dq_max,
#: span)`` as functions of ``f``, the ratio of what the condition needs to what the limits give
#: (``f <= 1`` fits). Asymmetric accelerations so that only that condition is at stake.
PRECONDITION_DT = 0.1
PRECONDITIONS = {
    'velocity after braking at q_max': (
        lambda f: (-20.0, 10.0, -2.0 / f, 5.0, 5.0), True),      # dt |ddq_min| <= |dq_min|
    'velocity after braking at q_min': (
        lambda f: (-10.0, 20.0, -5.0, 2.0 / f, 5.0), False),     # dt ddq_max <= dq_max
    'range after braking at q_max': (
        lambda f: (-20.0, 10.0, -5.0, 5.0, 0.3 / f), True),      # 0.01 * 10 * 3 = 0.3 rad
    'range after braking at q_min': (
        lambda f: (-10.0, 20.0, -5.0, 5.0, 0.3 / f), False),
}


def precondition_limits(name, f):
    ddq_min, ddq_max, dq_min, dq_max, span = PRECONDITIONS[name][0](f)
    return JointLimits(q_min=-0.5 * span, q_max=0.5 * span, dq_min=dq_min, dq_max=dq_max,
                       ddq_min=ddq_min, ddq_max=ddq_max)


@pytest.mark.parametrize('name', list(PRECONDITIONS))
def test_just_inside_the_precondition_the_guarantee_holds(name):
    limits = precondition_limits(name, 0.99)
    margins, max_dt = fit_margins(limits, PRECONDITION_DT)
    assert PRECONDITION_DT <= max_dt <= PRECONDITION_DT / 0.99 * (1.0 + 1e-9)
    q, dq = viable_states(limits, np.random.default_rng(11), 40000)
    stacked = replicate(limits, q.shape[0])
    worst = worst_step_from(stacked, make('viability', stacked, PRECONDITION_DT), q, dq,
                            PRECONDITION_DT)
    assert worst['conflicts'] == 0 and worst['non_viable'] == 0
    assert worst['excursion'] <= TOL and worst['in_step'] <= TOL


@pytest.mark.parametrize('name', list(PRECONDITIONS))
def test_just_outside_the_precondition_it_is_refused_and_nothing_could_help(name):
    with pytest.raises(InvalidParameterError, match=r'viability at dt = 0\.1 s: the limits '
                       r'of joint 0 do not fit the control period: .* \(Appendix, Del Prete '
                       r'2018\): [\d.]+ > [\d.]+; every joint fits at dt <= '):
        make('viability', precondition_limits(name, 1.01), PRECONDITION_DT)
    with pytest.raises(InvalidParameterError, match='do not fit the control period'):
        make('invariance', precondition_limits(name, 1.01), PRECONDITION_DT, p=1.0)
    make('invariance', precondition_limits(name, 1.01), PRECONDITION_DT, p=2.0)  # no claim
    # 5 % outside: a viable state close to the limit, moving slowly towards it, from which
    # every acceleration within the limits leaves them within the step, at its end, or for a
    # state that can no longer stop.
    limits = precondition_limits(name, 1.05)
    towards_upper = PRECONDITIONS[name][1]
    v = 0.03
    if towards_upper:
        q, dq = limits.q_max[0] - v * v / (-2.0 * limits.ddq_min[0]), v
    else:
        q, dq = limits.q_min[0] + v * v / (2.0 * limits.ddq_max[0]), -v
    assert limits.is_viable(np.array([q]), np.array([dq]))[0]
    grid = np.concatenate([np.linspace(limits.ddq_min[0], limits.ddq_max[0], 20001),
                           [limits.ddq_min[0], limits.ddq_max[0]]])
    stacked = replicate(limits, grid.shape[0])
    outcome = step_outcome(stacked, np.full_like(grid, q), np.full_like(grid, dq), grid,
                           PRECONDITION_DT)
    fails = (outcome['excursion'] > TOL) | (outcome['in_step'] > TOL) | ~outcome['viable']
    assert fails.all()


@settings(max_examples=150, deadline=None)
@given(st.floats(1e-3, 0.5), st.floats(0.5, 60.0), st.floats(0.3, 3.0), st.floats(0.7, 3.0),
       st.floats(0.3, 1.5), st.floats(0.7, 3.0), st.integers(0, 2 ** 32 - 1))
def test_whenever_the_limits_fit_the_period_the_guarantee_holds(dt, ddq_max, ddq_ratio,
                                                                dq_fit, dq_ratio, span_fit,
                                                                seed):
    # Limits drawn around the precondition (velocity and range within a factor 0.7-3 of what
    # it needs), so that many draws are close to its boundary on either side.
    ddq_min = -ddq_ratio * ddq_max
    dq_max = dq_fit * dt * ddq_max
    dq_min = -dq_ratio * dq_max
    need = 0.5 * dt * dt * max(-ddq_min * (1.0 - ddq_min / ddq_max),
                               ddq_max * (1.0 - ddq_max / ddq_min))
    limits = JointLimits(q_min=-0.4 * span_fit * need, q_max=0.6 * span_fit * need,
                         dq_min=dq_min, dq_max=dq_max, ddq_min=ddq_min, ddq_max=ddq_max)
    fits = dt <= fit_margins(limits, dt)[1] * (1.0 + 1e-12)
    if not fits:
        with pytest.raises(InvalidParameterError, match='do not fit the control period'):
            make('viability', limits, dt)
    assume(fits)
    q, dq = viable_states(limits, np.random.default_rng(seed), 2000)
    stacked = replicate(limits, q.shape[0])
    worst = worst_step_from(stacked, make('viability', stacked, dt), q, dq, dt)
    # A state at q_M moving at dq > 0 counts as viable while dq^2 / (2 |ddq_m|) rounds away
    # against q_M (dq up to sqrt(2 |ddq_m| eps |q_M|)); (36) then lets it peak dt dq / 4
    # beyond q_M within the step: 1.4e-7 rad at dt = 0.5 s, |q_M| = 65 rad. The rounding, not
    # the precondition: allowed for here.
    q_abs = float(max(-limits.q_min[0], limits.q_max[0], 1.0))
    rounding = dt * np.sqrt(2.0 * max(-ddq_min, ddq_max) * 4.0 * np.finfo(float).eps * q_abs)
    assert worst['conflicts'] == 0 and worst['non_viable'] == 0
    assert worst['excursion'] <= TOL * q_abs and worst['in_step'] <= TOL * q_abs + rounding


def test_the_ur5e_at_1_hz_is_refused_per_joint_with_the_numbers():
    # The reported case: at 1 Hz viability passed the elbow limit by 0.195 rad.
    config = pytest.importorskip('joint_limits_qp.config',
                                 reason='the configuration needs pinocchio')
    limits = config.load_config().limits
    with pytest.raises(InvalidParameterError) as raised:
        make('viability', limits, 1.0)
    text = str(raised.value)
    assert "joint 0 ('shoulder_pan_joint')" in text and "joint 2 ('elbow_joint')" in text
    assert '5 > 3.14159' in text and 'dt <= 0.314159 s (rate >= 3.1831 Hz)' in text
    make('viability', limits, 0.314159)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-6.0, 6.0)), min_size=1, max_size=20),
       st.sampled_from([0.001, 0.01, 0.1]))
def test_in_step_position_bounds_equal_the_oracle_bit_for_bit(states, dt):
    """(33)-(36) of the kernel, for an array of states of one joint, are the plain formulas."""
    q, dq = (np.array(values) for values in zip(*states, strict=True))
    got = ViabilityBounds(LIMITS, dt).in_step_position_bounds(q.reshape(-1, 1), dq.reshape(-1, 1))
    expected = position_bounds_within_step(q, dq, LIMITS.q_min[0], LIMITS.q_max[0], dt)
    for got_side, expected_side in zip(got, expected, strict=True):
        assert got_side.shape == (len(states), 1)
        np.testing.assert_array_equal(got_side[:, 0], expected_side)
