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

"""What every bound method must do, run over all of METHODS."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidLimitsError, InvalidParameterError
from joint_limits_qp.limits import AccelerationBounds, JointLimits, make, METHODS
from joint_limits_qp.motion.integration import integrate
from limits_support import (
    ASYMMETRIC_LIMITS,
    config_id,
    CONFIGS,
    DT_STEPS,
    greedy_push,
    GUARANTEED,
    PAPER_LIMITS,
    push_starts,
    replicate,
    TOL,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

each_config = pytest.mark.parametrize('config', CONFIGS, ids=[config_id(c) for c in CONFIGS])
each_method = pytest.mark.parametrize('name', sorted(METHODS))
SIX = JointLimits(q_min=[-6.28, -6.28, -3.14, -6.28, -6.28, -6.28], q_max=[6.28, 6.28, 3.14,
                  6.28, 6.28, 6.28], dq_max=[2.09, 2.09, 3.14, 3.14, 3.14, 3.14],
                  ddq_max=[10.0, 10.0, 20.0, 30.0, 30.0, 30.0])


def test_every_method_is_covered():
    # viability_jerk needs a jerk limit, which the shared limits here do not have: it has its
    # own tests (test_limits_viability_jerk.py).
    assert {name for name, _ in CONFIGS} | {'viability_jerk'} == set(METHODS)
    for name, cls in METHODS.items():
        assert cls.name == name


# --- interface: shapes, dtypes, copies, validation ------------------------------------------

@each_config
def test_shapes_and_dtypes(config):
    name, params = config
    method = make(name, SIX, 0.002, **params)
    for q, dq in (([0.1, -0.2, 3.0, 0.0, 6.0, -6.0], [0, 1, -2, 0.5, 3, -3]),
                  (np.arange(6), np.zeros(6, dtype=int)),
                  (np.linspace(-1, 1, 6, dtype=np.float32), np.ones(6, dtype=np.float32))):
        result = method.bounds(q, dq)
        assert isinstance(result, AccelerationBounds)
        for array in result:
            assert isinstance(array, np.ndarray)
            assert array.shape == (6,) and array.dtype == np.float64


@each_config
def test_results_are_not_overwritten_by_the_next_call(config):
    name, params = config
    method = make(name, PAPER_LIMITS, 0.001, **params)
    first = method.bounds([2.0], [1.0])
    kept = (first.lower.copy(), first.upper.copy())
    method.bounds([-0.5], [-3.0])
    np.testing.assert_array_equal(first.lower, kept[0])
    np.testing.assert_array_equal(first.upper, kept[1])


@each_method
@pytest.mark.parametrize('dt, needle', [
    (0.0, 'dt must be > 0, got 0'), (-0.002, 'dt must be > 0, got -0.002'),
    (float('nan'), 'dt must be finite, got nan'), ('1ms', "dt must be a number, got '1ms'"),
])
def test_bad_dt_is_rejected(name, dt, needle):
    with pytest.raises(InvalidParameterError) as error:
        make(name, PAPER_LIMITS, dt)
    assert needle in str(error.value)


@each_method
def test_limits_must_be_joint_limits(name):
    with pytest.raises(InvalidLimitsError, match='limits must be a JointLimits'):
        make(name, (-0.31, 2.09, 3.14, 20.0), 0.001)


# --- feasibility ------------------------------------------------------------------------------

state = st.tuples(st.floats(-10.0, 10.0), st.floats(-30.0, 30.0))
far_state = st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4))


@each_config
@settings(max_examples=150, deadline=None)
@given(st.one_of(state, far_state), st.sampled_from(DT_STEPS),
       st.sampled_from([PAPER_LIMITS, ASYMMETRIC_LIMITS]))
def test_feasible_within_the_acceleration_limits_for_any_state(config, qdq, dt, limits):
    # Inside the limits or far outside, at rest or beyond the velocity limit: the QP is never
    # infeasible and never asked for more than the acceleration limits.
    name, params = config
    lower, upper = make(name, limits, dt, **params).bounds([qdq[0]], [qdq[1]])
    assert limits.ddq_min[0] <= lower[0] <= upper[0] <= limits.ddq_max[0]


@each_config
def test_feasible_on_a_dense_grid(config):
    q, dq = np.meshgrid(np.linspace(-1.5, 3.5, 201), np.linspace(-8.0, 8.0, 161))
    q, dq = q.ravel(), dq.ravel()
    for limits in (PAPER_LIMITS, ASYMMETRIC_LIMITS):
        stacked = replicate(limits, q.shape[0])
        for dt in DT_STEPS:
            lower, upper = make(config[0], stacked, dt, **config[1]).bounds(q, dq)
            assert np.all(stacked.ddq_min <= lower) and np.all(upper <= stacked.ddq_max)
            assert np.all(lower <= upper)


# --- structure: position independence and mirror symmetry -----------------------------------

WIDE = JointLimits(q_min=-50.0, q_max=50.0, dq_max=3.14, ddq_max=20.0)
SYMMETRIC = JointLimits(q_min=-1.2, q_max=1.2, dq_max=3.14, ddq_max=20.0)


@each_config
@settings(max_examples=100, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.14, 3.14))
def test_far_from_the_limits_the_position_does_not_matter(config, q1, q2, dq):
    name, params = config
    method = make(name, WIDE, 0.001, **params)
    np.testing.assert_array_equal(method.bounds([q1], [dq]), method.bounds([q2], [dq]))


@each_config
@settings(max_examples=150, deadline=None)
@given(st.floats(-5.0, 5.0), st.floats(-10.0, 10.0), st.sampled_from(DT_STEPS))
def test_mirrored_states_give_mirrored_bounds(config, q, dq, dt):
    name, params = config
    method = make(name, SYMMETRIC, dt, **params)
    lower, upper = method.bounds([q], [dq])
    mirror_lower, mirror_upper = method.bounds([-q], [-dq])
    np.testing.assert_allclose([mirror_lower[0], mirror_upper[0]], [-upper[0], -lower[0]],
                               rtol=1e-12, atol=1e-9)


# --- from outside the limits: prioritized bounds vs checkFlippingBounds ----------------------

def recover(name, params, q, dq, steps=2000, dt=0.001):
    """Closed loop of eqs. (28)-(29) (with its closed form, the clip) from ``(q, dq)``.

    The reference pulls back into the limits or pushes further out; returns what happened per
    state.
    """
    count = q.shape[0]
    stacked = replicate(PAPER_LIMITS, count)
    method = make(name, stacked, dt, **params)
    # A third each: reference far beyond the nearer limit, at the centre, the paper's sine.
    kind = np.arange(count) % 3
    beyond = np.where(q > 1.0, 4.09, -2.31)
    stiffness, damping = 5000.0, 2.0 * np.sqrt(5000.0)
    speed = np.zeros(count)
    acceleration = np.zeros(count)
    back = np.full(count, -1)
    left_again = np.zeros(count, dtype=bool)
    for k in range(steps):
        q_d = np.where(kind == 0, beyond, np.where(kind == 1, 0.9, 3.0 * np.sin(k * dt)))
        lower, upper = method.bounds(q, dq)
        ddq = np.clip(stiffness * (q_d - q) - damping * dq, lower, upper)
        q, dq = integrate(q, dq, ddq, dt)
        np.maximum(speed, np.abs(dq), out=speed)
        np.maximum(acceleration, np.abs(ddq), out=acceleration)
        inside = (q >= -0.31 - TOL) & (q <= 2.09 + TOL)
        back[inside & (back < 0)] = k
        left_again |= ~inside & (back >= 0)
    return {'speed': speed, 'acceleration': acceleration, 'back': back,
            'left_again': left_again}


def outside_states(count=600, seed=0):
    rng = np.random.default_rng(seed)
    above = rng.random(count) < 0.5
    q = np.where(above, 2.09 + rng.uniform(0.0, 1.0, count), -0.31 - rng.uniform(0.0, 1.0, count))
    return q, rng.uniform(-3.14, 3.14, count)


@pytest.mark.parametrize('config', GUARANTEED, ids=[config_id(c) for c in GUARANTEED])
def test_prioritized_methods_return_within_velocity_and_acceleration_limits(config):
    q, dq = outside_states()
    result = recover(*config, q, dq)
    assert result['speed'].max() <= 3.14 + TOL
    assert result['acceleration'].max() <= 20.0
    assert np.all(result['back'] >= 0)          # every state came back ...
    assert not result['left_again'].any()       # ... and stayed inside
    # Returning takes at most the time to get back at full speed (1 rad at 3.14 rad/s plus
    # the braking), not the seconds PSAP's spring-like bound needs.
    assert result['back'].max() * 0.001 < 1.0 / 3.14 + 2 * 3.14 / 20.0


@pytest.mark.parametrize('config', GUARANTEED, ids=[config_id(c) for c in GUARANTEED])
def test_prioritized_methods_bring_the_velocity_back_first(config):
    # Beyond the velocity limit too (after a fault): the velocity drops at the full
    # deceleration to the limit and stays there.
    q = np.array([-1.0, 0.5, 3.0])
    dq = np.array([5.0, 5.0, -6.0])
    method = make(config[0], replicate(PAPER_LIMITS, 3), 0.001, **config[1])
    for _ in range(200):
        lower, upper = method.bounds(q, dq)
        ddq = np.clip(5000.0 * (2.0 - q), lower, upper)
        excess = np.abs(dq) - 3.14
        q, dq = integrate(q, dq, ddq, 0.001)
        still_fast = excess > 0.02 * (1 + 1e-9)
        np.testing.assert_allclose(np.abs(dq[still_fast]), excess[still_fast] + 3.14 - 0.02)
        assert np.all((np.abs(dq) <= 3.14 + TOL) | still_fast)
    assert np.all(np.abs(dq) <= 3.14 + TOL)


@pytest.mark.parametrize('config', [('psap', {'p': 100.0}), ('psap', {'p': 1.0}),
                                    ('cbf', {'alpha': 15.0})], ids=config_id)
def test_check_flipping_bounds_can_exceed_the_velocity_limit(config, record_property):
    # Where the position bound and the velocity bound cross, Algorithm 2 swaps them: the
    # joint may then accelerate to whatever the position bound wants, past the velocity limit.
    q, dq = outside_states()
    result = recover(*config, q, dq)
    fastest = float(result['speed'].max())
    record_property('max_speed_rad_s', fastest)
    print(f'{config_id(config)} from outside the limits: max |dq| {fastest:.3f} rad/s '
          f'(limit 3.14) in {int(np.sum(result["speed"] > 3.14 + TOL))} of {q.shape[0]} runs')
    assert fastest > 3.14 + 0.1
    assert result['acceleration'].max() <= 20.0     # the acceleration limit still holds


# --- the worst case of each method, searched for and reported -------------------------------

PUSHED = (('naive', {}), ('psap', {'p': 10.0}), ('psap', {'p': 50.0}), ('psap', {'p': 100.0}),
          ('psap', {'p': 200.0}), ('cbf', {'alpha': 5.0}), ('cbf', {'alpha': 15.0}),
          ('cbf', {'alpha': 50.0}), ('invariance', {'p': 2.0}), ('invariance', {'p': 5.0}))


@pytest.mark.parametrize('config', PUSHED, ids=[config_id(c) for c in PUSHED])
def test_worst_case_when_pushed_into_the_limit(config, record_property):
    # A QP reference that always pushes into q_max (the controller always takes the upper
    # bound), from rest anywhere or from the fastest viable approach: the largest excursion
    # beyond q_max these methods allow. A search, not a proof of the supremum.
    q, dq = push_starts(PAPER_LIMITS, 120)
    push = greedy_push(PAPER_LIMITS, *config, 0.001, q, dq, 1500)
    worst = float(push['in_step'].max())
    record_property('worst_excursion_rad', worst)
    print(f'{config_id(config)}: pushed into q_max at dt = 1 ms, worst excursion {worst:.3e} rad')
    assert worst > 0.0                                  # no guarantee, as documented
    assert push['speed'].max() <= 3.14 + TOL            # velocity and acceleration limits
    assert push['acceleration'].max() <= 20.0           # still hold when pushed


@pytest.mark.parametrize('config', GUARANTEED, ids=[config_id(c) for c in GUARANTEED])
def test_same_push_cannot_break_the_guaranteed_methods(config):
    q, dq = push_starts(PAPER_LIMITS, 120)
    push = greedy_push(PAPER_LIMITS, *config, 0.001, q, dq, 1500)
    assert push['end'].max() <= TOL
    if config[0] == 'viability':
        assert push['in_step'].max() <= TOL
    else:   # invariance alone, inside the step: the Appendix's |ddq_m| dt^2 / 32
        assert push['in_step'].max() <= 20.0 * 1e-6 / 32.0 + TOL
