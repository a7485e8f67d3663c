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

"""Jerk-limited viability: the bounds keep the jerk limit and the limits from viable states."""

import warnings

from hypothesis import assume, given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import JerkViabilityBounds, JointLimits, make
from joint_limits_qp.limits.viability_jerk import g_inverse, g_of, stop_extremes, viable
from joint_limits_qp.motion.integration import extreme_in_step, integrate
from limits_support import DT_STEPS, FRACTIONS, PAPER, replicate, TOL, unit
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

JERKS = (500.0, 2000.0, 10000.0)
PAPER_JERK = JointLimits(**PAPER, dddq_max=2000.0)
ASYMMETRIC_JERK = JointLimits(q_min=-0.31, q_max=2.09, dq_min=-2.0, dq_max=3.14,
                              ddq_min=-20.0, ddq_max=35.0, dddq_max=800.0)
LIMITS = (PAPER_JERK, ASYMMETRIC_JERK)


def with_jerk(limits, jerk):
    return JointLimits(q_min=limits.q_min, q_max=limits.q_max, dq_min=limits.dq_min,
                       dq_max=limits.dq_max, ddq_min=limits.ddq_min, ddq_max=limits.ddq_max,
                       dddq_max=jerk)


def simulate_stop(limits, dt, q, dq, ddq, steps=200000):
    """The braking policy step by step in SI units (independent of the closed forms).

    Each step: the acceleration that stops exactly by ramping back to zero, ``alpha*``, found
    by bisection on a step-by-step sum of the ramp back (not by the closed form ``G^{-1}``),
    clipped into the acceleration limits and the jerk box; then (1)-(2) and the extremes
    within the step, eq. (33).
    """
    jerk = float(limits.dddq_max[0])
    ddq_min, ddq_max = float(limits.ddq_min[0]), float(limits.ddq_max[0])
    step = jerk * dt

    def ramp_back_speed(a):
        # Velocity change of the steps a, a -/+ step, ... down to 0 (a itself included).
        total, current = 0.0, a
        while abs(current) > 0.0:
            total += current * dt
            current = np.sign(current) * max(abs(current) - step, 0.0)
        return total

    def policy(v, previous):
        # clip(alpha*(v), box): v + ramp_back_speed(a) increases with a, so alpha* is below
        # the box when the box's lowest acceleration still leaves speed, and so on.
        low = max(min(previous - step, ddq_max), ddq_min)
        high = min(max(previous + step, ddq_min), ddq_max)
        if v + ramp_back_speed(low) >= 0.0:
            return low
        if v + ramp_back_speed(high) <= 0.0:
            return high
        for _ in range(100):
            middle = 0.5 * (low + high)
            if v + ramp_back_speed(middle) > 0.0:
                high = middle
            else:
                low = middle
        return 0.5 * (low + high)

    highest, lowest = q, q
    fastest, slowest = max(dq, 0.0), min(dq, 0.0)
    for _ in range(steps):
        if abs(dq) < 1e-12 and abs(ddq) < 1e-9:
            break
        a = policy(dq, ddq)
        top, bottom = extreme_in_step(np.array([q]), np.array([dq]), np.array([a]), dt)
        highest, lowest = max(highest, float(top[0])), min(lowest, float(bottom[0]))
        q_next, dq_next = integrate(np.array([q]), np.array([dq]), np.array([a]), dt)
        q, dq, ddq = float(q_next[0]), float(dq_next[0]), a
        fastest, slowest = max(fastest, dq), min(slowest, dq)
    return {'rest': q, 'highest': highest, 'lowest': lowest, 'fastest': fastest,
            'slowest': slowest, 'final_speed': dq, 'final_acceleration': ddq}


def test_g_and_its_inverse():
    s = np.array([0.0, 0.3, 1.0, 1.5, 2.0, 7.25, 123.4])
    # G(s) = (M + 1)(s - M / 2), M = ceil(s) - 1; by hand: G(1.5) = 2 (1.5 - 0.5) = 2.
    np.testing.assert_allclose(g_of(s)[:4], [0.0, 0.3, 1.0, 2.0])
    np.testing.assert_allclose(g_inverse(g_of(s)), s, rtol=1e-12, atol=1e-12)
    # G(s + 1) - G(s) = s + 1: the identity behind the policy's consistency.
    np.testing.assert_allclose(g_of(s + 1.0) - g_of(s), s + 1.0, rtol=1e-12)


@settings(max_examples=150, deadline=None)
@given(limits=st.sampled_from(LIMITS), dt=st.sampled_from(DT_STEPS),
       jerk=st.sampled_from(JERKS), position=unit, speed=st.floats(-1.0, 1.0),
       acceleration=unit)
def test_closed_form_stop_agrees_with_a_step_by_step_simulation(limits, dt, jerk, position,
                                                                 speed, acceleration):
    limits = with_jerk(limits, jerk)
    q = float(limits.q_min[0] + position * (limits.q_max[0] - limits.q_min[0]))
    dq = float(speed * (limits.dq_max[0] if speed > 0 else -limits.dq_min[0]))
    ddq = float(limits.ddq_min[0] + acceleration * (limits.ddq_max[0] - limits.ddq_min[0]))
    closed = stop_extremes(limits, dt, np.array([q]), np.array([dq]), np.array([ddq]))
    simulated = simulate_stop(limits, dt, q, dq, ddq)
    assert abs(simulated['final_speed']) < 1e-9 and abs(simulated['final_acceleration']) < 1e-6
    for key in ('rest', 'highest', 'lowest'):
        assert closed[key][0] == pytest.approx(simulated[key], abs=1e-9), key
    for key in ('fastest', 'slowest'):
        assert closed[key][0] == pytest.approx(simulated[key], abs=1e-9), key


def fastest_viable_speed(limits, dt, q, ddq, sign):
    """Bisection on the speed towards ``sign``: the boundary of the viable set at ``(q, ddq)``."""
    low = np.zeros_like(q)
    high = np.full_like(q, float(limits.dq_max[0] if sign > 0 else -limits.dq_min[0]))
    stacked = replicate(limits, q.shape[0])
    top_ok = viable(stacked, dt, q, sign * high, ddq)
    for _ in range(60):
        middle = 0.5 * (low + high)
        ok = viable(stacked, dt, q, sign * middle, ddq)
        low = np.where(ok, middle, low)
        high = np.where(ok, high, middle)
    return np.where(top_ok, high, low)


def viable_jerk_states(limits, dt, rng, count):
    """``count`` draws of ``(q, dq, ddq_prev)``, many on the boundary of the viable set."""
    q_m, q_M = float(limits.q_min[0]), float(limits.q_max[0])
    near = rng.random(count) < 0.6
    span = q_M - q_m
    q = np.where(near, np.where(rng.random(count) < 0.5, q_M - 0.1 * span * rng.random(count)
                                ** 3, q_m + 0.1 * span * rng.random(count) ** 3),
                 rng.uniform(q_m, q_M, count))
    ddq = rng.uniform(float(limits.ddq_min[0]), float(limits.ddq_max[0]), count)
    ddq[rng.random(count) < 0.2] = 0.0
    sign = np.where(rng.random(count) < 0.5, 1.0, -1.0)
    fastest = np.where(sign > 0, fastest_viable_speed(limits, dt, q, ddq, 1.0),
                       fastest_viable_speed(limits, dt, q, ddq, -1.0))
    fraction = rng.random(count)
    fraction[rng.random(count) < 0.4] = 1.0
    dq = sign * fraction * fastest
    ok = viable(replicate(limits, count), dt, q, dq, ddq)
    return q[ok], dq[ok], ddq[ok]


def check_step(limits, dt, q, dq, ddq_prev, ddq):
    """Worst violation of one step with ``ddq``: limits, in the step, jerk, viability."""
    q1, dq1 = integrate(q, dq, ddq, dt)
    highest, lowest = extreme_in_step(q, dq, ddq, dt)
    step = limits.dddq_max * dt
    excess = np.maximum.reduce([
        highest - limits.q_max, limits.q_min - lowest, dq1 - limits.dq_max,
        limits.dq_min - dq1, ddq - limits.ddq_max, limits.ddq_min - ddq,
        np.abs(ddq - ddq_prev) - step, np.zeros_like(q)])
    extremes = stop_extremes(limits, dt, q1, dq1, ddq)
    beyond = np.maximum.reduce([
        extremes['highest'] - limits.q_max, limits.q_min - extremes['lowest'],
        extremes['fastest'] - limits.dq_max, limits.dq_min - extremes['slowest'],
        np.zeros_like(q)])
    return excess, beyond


@pytest.mark.parametrize('dt', DT_STEPS)
@pytest.mark.parametrize('jerk', JERKS)
@pytest.mark.parametrize('limits', LIMITS, ids=['paper', 'asymmetric'])
def test_every_acceleration_in_the_bounds_keeps_viability(limits, jerk, dt):
    limits = with_jerk(limits, jerk)
    rng = np.random.default_rng(int(jerk) + int(dt * 1e6))
    q, dq, ddq_prev = viable_jerk_states(limits, dt, rng, 400)
    assert q.shape[0] > 300
    stacked = replicate(limits, q.shape[0])
    lower, upper = make('viability_jerk', stacked, dt).bounds(q, dq, ddq_prev)
    assert np.all(lower <= upper)
    for fraction in FRACTIONS + tuple(rng.random(3)):
        ddq = lower + fraction * (upper - lower)
        excess, beyond = check_step(stacked, dt, q, dq, ddq_prev, ddq)
        assert excess.max() <= TOL and beyond.max() <= TOL, fraction


@settings(max_examples=200, deadline=None)
@given(limits=st.sampled_from(LIMITS), dt=st.one_of(st.sampled_from(DT_STEPS),
                                                     st.floats(0.001, 0.032)),
       jerk=st.sampled_from(JERKS), position=unit, speed=unit, acceleration=unit,
       up=st.booleans(), fraction=unit)
def test_viable_states_stay_viable(limits, dt, jerk, position, speed, acceleration, up,
                                   fraction):
    limits = with_jerk(limits, jerk)
    q_m, q_M = float(limits.q_min[0]), float(limits.q_max[0])
    q = np.array([q_m + position * (q_M - q_m)])
    ddq_prev = np.array([float(limits.ddq_min[0]) + acceleration * float(
        limits.ddq_max[0] - limits.ddq_min[0])])
    sign = 1.0 if up else -1.0
    dq = sign * speed * fastest_viable_speed(limits, dt, q, ddq_prev, sign)
    assume(bool(viable(limits, dt, q, dq, ddq_prev)[0]))
    lower, upper = make('viability_jerk', limits, dt).bounds(q, dq, ddq_prev)
    assert lower[0] <= upper[0]
    ddq = lower + fraction * (upper - lower)
    excess, beyond = check_step(limits, dt, q, dq, ddq_prev, ddq)
    assert excess[0] <= TOL and beyond[0] <= TOL


def hostile(small, large):
    """Floats mostly in ``[-small, small]``, sometimes absurd (up to ``large``)."""
    return st.one_of(st.floats(-small, small), st.floats(-large, large))


@settings(max_examples=300, deadline=None)
@given(limits=st.sampled_from(LIMITS), dt=st.one_of(st.sampled_from(DT_STEPS),
                                                     st.floats(0.001, 0.032)),
       jerk=st.sampled_from(JERKS), q=hostile(5.0, 1e100), dq=hostile(10.0, 1e100),
       ddq_prev=hostile(100.0, 1e100))
def test_bounds_are_feasible_everywhere(limits, dt, jerk, q, dq, ddq_prev):
    limits = with_jerk(limits, jerk)
    with warnings.catch_warnings():
        warnings.simplefilter('error')          # no overflow warning either
        lower, upper = make('viability_jerk', limits, dt).bounds([q], [dq], [ddq_prev])
    assert lower[0] <= upper[0]
    # The acceleration limits first, then the jerk box as far as they allow.
    assert limits.ddq_min[0] <= lower[0] and upper[0] <= limits.ddq_max[0]
    step = jerk * dt
    nearest = min(max(ddq_prev, limits.ddq_min[0]), limits.ddq_max[0])
    assert lower[0] >= min(nearest, ddq_prev - step) - 1e-12
    assert upper[0] <= max(nearest, ddq_prev + step) + 1e-12


@pytest.mark.parametrize('dt', (0.001, 0.008, 0.032))
@pytest.mark.parametrize('jerk', JERKS)
def test_far_from_the_limits_the_bounds_are_the_jerk_box(jerk, dt):
    limits = with_jerk(PAPER_JERK, jerk)
    step = jerk * dt
    method = make('viability_jerk', limits, dt)
    for ddq_prev in (0.0, 3.0, -7.5, 19.9, -20.0):
        lower, upper = method.bounds([0.9], [0.0], [ddq_prev])
        assert lower[0] == pytest.approx(max(ddq_prev - step, -20.0), abs=1e-12)
        assert upper[0] == pytest.approx(min(ddq_prev + step, 20.0), abs=1e-12)


@pytest.mark.parametrize('dt', (0.001, 0.004, 0.016))
@pytest.mark.parametrize('jerk', JERKS)
def test_the_bounds_end_where_viability_ends(jerk, dt):
    # Where the upper bound is inside the jerk box, a little more (1e-6 of the jerk step) is
    # not viable: the interval is not needlessly small, and admissibility is monotone.
    limits = with_jerk(PAPER_JERK, jerk)
    rng = np.random.default_rng(7)
    q, dq, ddq_prev = viable_jerk_states(limits, dt, rng, 1000)
    stacked = replicate(limits, q.shape[0])
    method = make('viability_jerk', stacked, dt)
    lower, upper = method.bounds(q, dq, ddq_prev)
    step = jerk * dt
    inside = upper < np.minimum(ddq_prev + step, 20.0) - 1e-9
    inside &= upper > np.maximum(ddq_prev - step, -20.0) + 1e-9
    assert inside.sum() >= 3
    more = upper + 1e-6 * step
    _, beyond = check_step(stacked, dt, q, dq, ddq_prev, more)
    q1, dq1 = integrate(q, dq, more, dt)
    in_limits = (np.abs(dq1) <= 3.14) & (q1 <= 2.09)
    assert np.all((beyond > 0.0)[inside & in_limits])
    # Monotone: along the jerk box, admissible accelerations form an interval.
    grid = np.linspace(0.0, 1.0, 101)
    low_box = np.maximum(ddq_prev - step, -20.0)
    high_box = np.minimum(ddq_prev + step, 20.0)
    admissible = np.array([
        check_step(stacked, dt, q, dq, ddq_prev, low_box + g * (high_box - low_box))[1] <= 0.0
        for g in grid])
    changes = np.count_nonzero(np.diff(admissible.astype(int), axis=0), axis=0)
    assert np.all(changes <= 2)


def test_greedy_push_keeps_the_limits_and_the_jerk():
    # Always take the upper bound (a reference far beyond q_max), then the lower one.
    for dt in (0.001, 0.004):
        for jerk in JERKS:
            limits = with_jerk(PAPER_JERK, jerk)
            method = make('viability_jerk', limits, dt)
            q, dq, ddq = np.array([0.0]), np.array([0.0]), np.array([0.0])
            steps = int(round(3.0 / dt))
            for k in range(2 * steps):
                bounds = method.bounds(q, dq, ddq)
                new = bounds.upper if k < steps else bounds.lower
                highest, lowest = extreme_in_step(q, dq, new, dt)
                assert abs(new[0] - ddq[0]) <= jerk * dt * (1 + 1e-12)
                assert highest[0] <= 2.09 + TOL and lowest[0] >= -0.31 - TOL
                q, dq = integrate(q, dq, new, dt)
                ddq = new
                assert abs(dq[0]) <= 3.14 + TOL
            assert q[0] < 0.0          # it did come back from the upper limit


def test_needs_a_jerk_limit():
    with pytest.raises(InvalidParameterError, match='viability_jerk needs a jerk limit'):
        make('viability_jerk', JointLimits(**PAPER), 0.001)
    method = make('viability_jerk', PAPER_JERK, 0.001)
    assert isinstance(method, JerkViabilityBounds) and method.guarantees_limits
    # Without the previous acceleration: at rest (zero).
    np.testing.assert_array_equal(method.bounds([0.5], [0.0]), method.bounds([0.5], [0.0],
                                                                            [0.0]))


def ruckig_stop(q, dq, ddq, limits):
    """The time-optimal jerk-limited stop (continuous time) of the ``ruckig`` library.

    Returns ``(rest, highest, lowest)``: where it comes to rest, and its extreme positions.
    """
    ruckig = pytest.importorskip('ruckig', reason='ruckig (test-only) is not installed')
    generator = ruckig.Ruckig(1)
    request = ruckig.InputParameter(1)
    request.control_interface = ruckig.ControlInterface.Velocity
    request.current_position = [q]
    request.current_velocity = [dq]
    request.current_acceleration = [ddq]
    request.target_velocity = [0.0]
    request.target_acceleration = [0.0]
    request.max_velocity = [10.0 * float(limits.dq_max[0])]
    request.max_acceleration = [float(limits.ddq_max[0])]
    request.min_acceleration = [float(limits.ddq_min[0])]
    request.max_jerk = [float(limits.dddq_max[0])]
    trajectory = ruckig.Trajectory(1)
    result = generator.calculate(request, trajectory)
    assert result in (ruckig.Result.Working, ruckig.Result.Finished), result
    position, velocity, acceleration = trajectory.at_time(trajectory.duration)
    assert abs(velocity[0]) < 1e-9 and abs(acceleration[0]) < 1e-6
    extrema = trajectory.position_extrema[0]
    return position[0], extrema.max, extrema.min


@settings(max_examples=150, deadline=None)
@given(limits=st.sampled_from(LIMITS), dt=st.sampled_from(DT_STEPS + (1e-4, 1e-5)),
       jerk=st.sampled_from(JERKS), speed=st.floats(-1.0, 1.0), acceleration=unit)
def test_braking_distance_agrees_with_ruckig(limits, dt, jerk, speed, acceleration):
    # The policy's stop is time-optimal jerk-limited braking in discrete time (accelerations
    # held over each step): it must agree with ruckig's continuous-time optimum to first order
    # in dt. The difference is at most about 2 dt w (w the largest speed on the way: the held
    # acceleration leads the continuous ramp by half a step in each phase); 3 dt w is
    # asserted, which at 10 us is a check to 3e-5 of the speed.
    limits = with_jerk(limits, jerk)
    dq = float(speed * (limits.dq_max[0] if speed > 0 else -limits.dq_min[0]))
    ddq = float(limits.ddq_min[0] + acceleration * (limits.ddq_max[0] - limits.ddq_min[0]))
    rest, highest, lowest = ruckig_stop(0.0, dq, ddq, limits)
    closed = stop_extremes(limits, dt, np.array([0.0]), np.array([dq]), np.array([ddq]))
    largest = max(float(-limits.ddq_min[0]), float(limits.ddq_max[0]))
    speed_on_the_way = abs(dq) + ddq * ddq / (2.0 * jerk) + dt * largest
    tolerance = 3.0 * dt * speed_on_the_way + 1e-9
    assert closed['rest'][0] == pytest.approx(rest, abs=tolerance)
    assert closed['highest'][0] == pytest.approx(highest, abs=tolerance)
    assert closed['lowest'][0] == pytest.approx(lowest, abs=tolerance)


@settings(max_examples=60, deadline=None)
@given(limits=st.sampled_from(LIMITS), dt=st.floats(0.001, 0.032), jerk=st.sampled_from(JERKS),
       seed=st.integers(0, 2**32 - 1))
def test_random_walks_in_the_bounds_keep_every_limit_at_any_dt(limits, dt, jerk, seed):
    # Any control period from 1 to 32 ms (not only the Appendix's), 300 steps from a viable
    # state, each with a random acceleration of the bounds (often an end): the limits, within
    # the steps too, the jerk limit and viability hold at every step.
    limits = with_jerk(limits, jerk)
    rng = np.random.default_rng(seed)
    q, dq, ddq = viable_jerk_states(limits, dt, rng, 40)
    assume(q.size > 0)
    q, dq, ddq = q[:1], dq[:1], ddq[:1]
    method = make('viability_jerk', limits, dt)
    for _ in range(300):
        lower, upper = method.bounds(q, dq, ddq)
        assert lower[0] <= upper[0]
        fraction = rng.choice((0.0, 1.0, rng.random()))
        new = lower + fraction * (upper - lower)
        excess, beyond = check_step(limits, dt, q, dq, ddq, new)
        assert excess[0] <= TOL and beyond[0] <= TOL
        q, dq = integrate(q, dq, new, dt)
        ddq = new


#: States outside the viable set: beyond q_max moving and accelerating out; inside but too
#: fast to stop before q_max; beyond the velocity limit; beyond q_min moving out.
OUTSIDE = np.array([(2.3, 1.0, 20.0), (1.9, 3.14, 20.0), (2.0, 5.0, 0.0), (-0.5, -2.0, -20.0)])


@pytest.mark.parametrize('dt', (0.001, 0.008))
@pytest.mark.parametrize('jerk', JERKS)
def test_outside_the_viable_set_the_joint_comes_back(jerk, dt):
    # A fault or a bad start: the bounds stay feasible and, while the state is not viable and
    # the joint moves out, brake as hard as the jerk and the acceleration limits allow (the
    # end of the jerk box) unless their end already leads back into the viable set; the joint
    # is back (within 2 s here), and then stays. The acceleration taken is the bound's end
    # that pushes out (the worst a QP could do). One "joint" per start.
    limits = replicate(with_jerk(PAPER_JERK, jerk), OUTSIDE.shape[0])
    method = make('viability_jerk', limits, dt)
    q, dq, ddq = OUTSIDE.T.copy()
    outward = np.where(q > 0.9, 1.0, -1.0)
    step = jerk * dt
    back = np.zeros(q.shape, dtype=bool)
    for _ in range(int(round(2.0 / dt))):
        lower, upper = method.bounds(q, dq, ddq)
        assert np.all(lower <= upper) and np.all(-20.0 <= lower) and np.all(upper <= 20.0)
        assert np.all(np.abs(upper - ddq) <= step + 1e-12)
        assert np.all(np.abs(lower - ddq) <= step + 1e-12)
        back |= viable(limits, dt, q, dq, ddq)
        new = np.where(outward > 0, upper, lower)
        excess, beyond = check_step(limits, dt, q, dq, ddq, new)
        kept = (excess <= TOL) & (beyond <= TOL)
        assert np.all(kept[back])
        # Not viable and moving out: the hardest braking, or a way back into the viable set.
        # (Moving in, the velocity bounds come first, then the position.)
        hardest = np.where(outward > 0, np.maximum(ddq - step, -20.0),
                           np.minimum(ddq + step, 20.0))
        out = ~back & (dq * outward > 0.0)
        assert np.all(((np.abs(new - hardest) <= 1e-9) | kept)[out])
        q, dq = integrate(q, dq, new, dt)
        ddq = new
    assert np.all(back)
    assert np.all((-0.31 - TOL <= q) & (q <= 2.09 + TOL))


@pytest.mark.parametrize('jerk', JERKS)
@pytest.mark.parametrize('limits', LIMITS, ids=['paper', 'asymmetric'])
def test_the_bounds_agree_with_the_first_implementation(limits, jerk):
    # The first implementation's search (jerk_bound_oracle: the same closed-form stop, two to
    # four evaluations over the whole jerk box, no cap) against the package's. From viable
    # states both ends of the package's bounds are admissible (never looser than safe) and
    # at most 2e-7 of the jerk step tighter than the oracle's (its pull-back): measured, at
    # most 1e-7, and equal to 1e-12 on all but about 1 % of the states. On arbitrary states,
    # inside or outside the viable set, they agree to 1e-6 of the jerk step but for a few.
    from jerk_bound_oracle import OracleJerkViabilityBounds

    limits = with_jerk(limits, jerk)
    for dt in (0.001, 0.004, 0.016, 0.032):
        rng = np.random.default_rng(int(jerk) + int(dt * 1e6) + 17)
        step = jerk * dt
        q, dq, ddq_prev = viable_jerk_states(limits, dt, rng, 300)
        stacked = replicate(limits, q.shape[0])
        new = make('viability_jerk', stacked, dt).bounds(q, dq, ddq_prev)
        old = OracleJerkViabilityBounds(stacked, dt).bounds(q, dq, ddq_prev)
        for end in (new.lower, new.upper):
            excess, beyond = check_step(stacked, dt, q, dq, ddq_prev, end)
            assert excess.max() <= TOL and beyond.max() <= TOL, dt
        tighter = np.maximum(old.upper - new.upper, new.lower - old.lower) / step
        assert tighter.max() <= 2e-7, dt
        assert np.mean(np.abs(tighter) > 1e-12) <= 0.05, dt
        count = 2000
        q = rng.uniform(limits.q_min[0] - 0.2, limits.q_max[0] + 0.2, count)
        dq = rng.uniform(1.2 * limits.dq_min[0], 1.2 * limits.dq_max[0], count)
        ddq_prev = rng.uniform(1.1 * limits.ddq_min[0], 1.1 * limits.ddq_max[0], count)
        stacked = replicate(limits, count)
        new = make('viability_jerk', stacked, dt).bounds(q, dq, ddq_prev)
        old = OracleJerkViabilityBounds(stacked, dt).bounds(q, dq, ddq_prev)
        assert np.all(new.lower <= new.upper)
        difference = np.maximum(np.abs(new.upper - old.upper), np.abs(new.lower - old.lower))
        assert np.mean(difference > 1e-6 * step) <= 2e-3 and difference.max() <= 1e-4 * step


@pytest.mark.parametrize('jerk', JERKS)
@pytest.mark.parametrize('limits', LIMITS, ids=['paper', 'asymmetric'])
def test_the_scalar_search_agrees_with_the_vectorised_one_and_the_oracle(limits, jerk,
                                                                          monkeypatch):
    # Few rows near their limits are searched one by one in Python floats (_scalar_bound);
    # many, or with _SCALAR_ROWS = -1 all, by the vectorised passes (_search). Six joints at a
    # time, so that the scalar search runs: both ends sound from viable states, and the same
    # bounds as the vectorised search and as the first implementation (jerk_bound_oracle) to
    # the tolerances of the test above; on arbitrary states to 1e-6 of the jerk step but for
    # a few.
    from jerk_bound_oracle import OracleJerkViabilityBounds
    import joint_limits_qp.limits.viability_jerk as module

    limits = with_jerk(limits, jerk)
    n = 6
    stacked = replicate(limits, n)
    for dt in (0.001, 0.004, 0.016, 0.032):
        rng = np.random.default_rng(int(jerk) + int(dt * 1e6) + 29)
        step = jerk * dt
        method = make('viability_jerk', stacked, dt)
        oracle = OracleJerkViabilityBounds(stacked, dt)
        q, dq, ddq_prev = viable_jerk_states(limits, dt, rng, 600)
        count = q.size - q.size % n
        arbitrary = (rng.uniform(limits.q_min[0] - 0.2, limits.q_max[0] + 0.2, 600),
                     rng.uniform(1.2 * limits.dq_min[0], 1.2 * limits.dq_max[0], 600),
                     rng.uniform(1.1 * limits.ddq_min[0], 1.1 * limits.ddq_max[0], 600))
        for states, viable_states in (((q[:count], dq[:count], ddq_prev[:count]), True),
                                      (arbitrary, False)):
            scalar, vectorised, old = [], [], []
            for k in range(0, states[0].size, n):
                state = [part[k:k + n] for part in states]
                monkeypatch.setattr(module, '_SCALAR_ROWS', 12)
                scalar.append(method.bounds(*state))
                monkeypatch.setattr(module, '_SCALAR_ROWS', -1)
                vectorised.append(method.bounds(*state))
                old.append(oracle.bounds(*state))
            lower, upper = (np.concatenate([b[i] for b in scalar]) for i in (0, 1))
            assert np.all(lower <= upper)
            for reference in (vectorised, old):
                ref_lower, ref_upper = (np.concatenate([b[i] for b in reference])
                                        for i in (0, 1))
                if viable_states:
                    tighter = np.maximum(ref_upper - upper, lower - ref_lower) / step
                    assert np.abs(tighter).max() <= 2e-7, dt
                    assert np.mean(np.abs(tighter) > 1e-12) <= 0.05, dt
                else:
                    difference = np.maximum(np.abs(upper - ref_upper),
                                            np.abs(lower - ref_lower))
                    assert np.mean(difference > 1e-6 * step) <= 2e-3, dt
                    assert difference.max() <= 1e-4 * step, dt
            if viable_states:
                replicated = replicate(limits, count)
                for end in (lower, upper):
                    excess, beyond = check_step(replicated, dt, *states, end)
                    assert excess.max() <= TOL and beyond.max() <= TOL, dt


@pytest.mark.parametrize('limits', LIMITS, ids=['paper', 'asymmetric'])
def test_the_scalar_margin_is_the_vectorised_one_to_the_last_bit(limits):
    # _margin_one (Python floats, for the scalar search) repeats _margin's operations in the
    # same order: the same number, on states across the box, at integer accelerations (the
    # breaks of the phases) and at rest.
    from joint_limits_qp.limits.viability_jerk import _margin_one

    rng = np.random.default_rng(11)
    for jerk in JERKS:
        for dt in (0.001, 0.004, 0.016, 0.032):
            method = make('viability_jerk', with_jerk(limits, jerk), dt)
            count = 400
            x = rng.uniform(-3.0, 3.0, count)
            v = rng.uniform(-4.0, 4.0, count)
            c = rng.uniform(-40.0, 40.0, count)
            c[::5] = np.round(c[::5])
            v[::7] = 0.0
            side = rng.integers(0, 2, count)
            vectorised = method._margin(x, v, c[None], method._rows[:, side])[0]
            scalar = [_margin_one(*values, method._row_list[i], dt)
                      for *values, i in zip(x.tolist(), v.tolist(), c.tolist(), side.tolist(),
                                            strict=True)]
            assert np.array_equal(vectorised, scalar)



@pytest.mark.parametrize('limits', LIMITS, ids=['paper', 'asymmetric'])
def test_the_scalar_search_ends_within_two_hairs_of_the_root(limits):
    # _scalar_bound ends on a point evaluated admissible whose margin is below hair dt^2 / 2
    # (taken to fall at least dt^2 / 2 per unit of c: the next position alone), or with an
    # inadmissible point less than two hairs above; and steps -m / (dt^2 / 2) below an
    # inadmissible point. Whichever way it ends, the end is admissible and two hairs above it
    # (inside the box) is not, on every row it searches from viable states and on arbitrary
    # states.
    import joint_limits_qp.limits.viability_jerk as module

    n = 6
    stacked = replicate(limits, n)
    inside = searched = 0
    for jerk in JERKS:
        for dt in (0.001, 0.004, 0.016, 0.032):
            rng = np.random.default_rng(int(jerk) + int(dt * 1e6) + 41)
            method = make('viability_jerk', with_jerk(stacked, jerk), dt)
            calls = []
            search = method.viable_bound

            def recording(x, v, bottom, top, search=search, calls=calls):
                calls.append((x, v, bottom, top))
                return search(x, v, bottom, top)

            method.viable_bound = recording
            q, dq, ddq_prev = viable_jerk_states(limits, dt, rng, 600)
            arbitrary = (rng.uniform(limits.q_min[0] - 0.2, limits.q_max[0] + 0.2, 600),
                         rng.uniform(1.2 * limits.dq_min[0], 1.2 * limits.dq_max[0], 600),
                         rng.uniform(1.1 * limits.ddq_min[0], 1.1 * limits.ddq_max[0], 600))
            for states in ((q, dq, ddq_prev), arbitrary):
                count = states[0].size - states[0].size % n
                for k in range(0, count, n):
                    method.bounds(*(part[k:k + n] for part in states))
            for x, v, bottom, top in calls:
                for i in np.flatnonzero(~method._far(x, v, top)):
                    row = method._row_list[i]
                    xi, vi = x.ravel()[i], v.ravel()[i]
                    low, high = bottom.ravel()[i], top.ravel()[i]
                    end = method._scalar_bound(xi, vi, low, high, row)
                    searched += 1
                    assert low <= end <= high
                    if end == low and module._margin_one(xi, vi, low, row, dt) < 0.0:
                        continue                # no admissible point: the end that brakes
                    assert module._margin_one(xi, vi, end, row, dt) >= 0.0
                    width = high - low
                    hair = max(module._HAIR * width, module._RESOLVED / row[3],
                               4e-16 * max(abs(low), abs(high)))
                    if end + 2.0 * hair < high:
                        inside += 1
                        assert module._margin_one(xi, vi, end + 2.0 * hair, row, dt) < 0.0, (
                            jerk, dt, xi, vi, low, high, end)
    assert searched > 2000 and inside > 100, (searched, inside)


@pytest.mark.parametrize('limits', LIMITS, ids=['paper', 'asymmetric'])
def test_the_quick_test_is_sufficient(limits):
    # A row that passes _far at c takes c without an evaluation of the stop: its margin must
    # then be >= 0 but for rounding, for every c in the acceleration box up to the velocity
    # bound (3) (the cap never exceeds it), at it, and from states at the velocity limit.
    rng = np.random.default_rng(31)
    passed = 0
    for jerk in JERKS:
        for dt in (0.001, 0.004, 0.016, 0.032):
            count = 4000
            method = make('viability_jerk', replicate(with_jerk(limits, jerk), count), dt)
            span = limits.q_max[0] - limits.q_min[0]
            q = rng.uniform(limits.q_min[0] - 0.05 * span, limits.q_max[0] + 0.05 * span, count)
            dq = rng.uniform(1.1 * limits.dq_min[0], 1.1 * limits.dq_max[0], count)
            dq[::3] *= rng.random(q[::3].size) ** 4
            dq[1::4] = np.where(rng.random(dq[1::4].size) < 0.5, limits.dq_max[0],
                                limits.dq_min[0])
            x, v = np.vstack((q, -q)), np.vstack((dq, -dq))
            floor, box = method._acc_floor, method._acc_box
            vel = method._vel_term - method._inv_dt * v
            c = np.minimum(rng.uniform(floor, box), vel)
            c[:, ::3] = vel[:, ::3]
            c[:, ::5] = np.minimum(0.0, vel[:, ::5])
            far = np.flatnonzero(method._far(x, v, c) & (c >= floor))
            margin = method._margin(x.ravel()[far], v.ravel()[far], c.ravel()[far][None],
                                    method._rows[:, far])[0]
            assert margin.min() >= -1e-15, (jerk, dt)
            passed += far.size
    assert passed > 10000


@pytest.mark.parametrize('dt', (0.001, 0.008, 0.032))
def test_a_joint_cruising_at_its_velocity_limit_is_not_searched(dt, monkeypatch):
    # Far from its position limits at or just below dq_max (ddq_prev = 0) the cap is the
    # velocity bound (3) and the next velocity dq_max to a rounding unit: the quick test passes
    # it (the acceleration to reach dq_max is below half the jerk step: no speed gained after
    # the step), no search.
    import joint_limits_qp.limits.viability_jerk as module

    method = make('viability_jerk', with_jerk(PAPER_JERK, 2000.0), dt)
    searched = []
    monkeypatch.setattr(module, '_margin_one', lambda *a: searched.append(a) or 1.0)
    q_middle = 0.5 * (PAPER_JERK.q_min[0] + PAPER_JERK.q_max[0])
    step = min(2000.0 * dt, 20.0)
    for below in (0.0, 1e-9, 1e-7, 1e-5, 1e-3):
        speed = PAPER_JERK.dq_max[0] * (1.0 - below)
        lower, upper = method.bounds([q_middle], [speed], [0.0])
        velocity_bound = min((PAPER_JERK.dq_max[0] - speed) / dt, step)
        assert upper[0] == pytest.approx(velocity_bound, abs=1e-9)
        assert lower[0] == pytest.approx(-step, abs=1e-9)
        lower, upper = method.bounds([q_middle], [-speed], [0.0])
        assert lower[0] == pytest.approx(-velocity_bound, abs=1e-9)
        assert upper[0] == pytest.approx(step, abs=1e-9)
    assert searched == []
