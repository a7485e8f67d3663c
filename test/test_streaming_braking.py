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

"""The braking continuation: to rest inside every limit, from every method's states, 1-32 ms."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.limits import JointLimits, make
from joint_limits_qp.limits.viability_jerk import target_acceleration, viable
from joint_limits_qp.motion.integration import integrate
from joint_limits_qp.streaming import braking_plan, hermite
from limits_support import (
    ASYMMETRIC_LIMITS,
    config_id,
    CONFIGS,
    DT_STEPS,
    fits_discrete_time,
    PAPER_LIMITS,
    replicate,
    viable_states,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

TOL = 1e-9
GUARANTEED = (('invariance', {'p': 1.0}), ('viability', {}))
JERK_LIMITS = JointLimits(q_min=-0.31, q_max=2.09, dq_max=3.14, ddq_max=20.0, dddq_max=400.0)


def sampled(plan, dt, per_step=8):
    """Positions, velocities and accelerations of a plan, sampled.

    Positions at ``per_step`` points a period and at every knot; velocities on that grid;
    accelerations from the positions' second differences on the grid. (The cubic's own second
    derivative is rounding in a segment a few nanoseconds long, and where two joints' stops
    merged into one knot 0.1 us apart the segment's cubic bends by a 1e-4 share of A for a
    position error below A (1e-7 s)^2: the tests allow 1e-3 of A, 3e-10 rad on this grid.)
    """
    h = dt / per_step
    grid = np.arange(plan.start, plan.end + dt, h)
    positions, _, _ = hermite(plan, np.sort(np.concatenate((grid, plan.times))))
    on_grid, velocities, _ = hermite(plan, grid)
    accelerations = np.diff(on_grid, 2, axis=0) / (h * h)
    return positions, velocities, accelerations


def pushed_states(limits, name, params, dt, seed, count=400):
    """States a method commands: viable starts pushed towards the upper limit for a while."""
    rng = np.random.default_rng(seed)
    q, dq = viable_states(limits, rng, count)
    steps = int(rng.integers(1, 40))
    stacked = replicate(limits, q.shape[0])
    method = make(name, stacked, dt, **params)
    for _ in range(steps):
        q, dq = integrate(q, dq, method.bounds(q, dq).upper, dt)
    return stacked, q, dq


@pytest.mark.parametrize('coast', (0.0, 0.02, 0.5))
@pytest.mark.parametrize('dt', DT_STEPS)
@pytest.mark.parametrize('limits', (PAPER_LIMITS, ASYMMETRIC_LIMITS), ids=('paper', 'asym'))
@pytest.mark.parametrize('config', GUARANTEED, ids=config_id)
def test_continuation_keeps_every_limit_from_the_states_a_guaranteeing_method_commands(
        config, limits, dt, coast):
    # With a coast too: each joint keeps its velocity only as long as its braking still fits.
    if not fits_discrete_time(limits, dt):
        pytest.skip('these limits do not fit this control period')
    name, params = config
    for seed in range(3):
        stacked, q, dq = pushed_states(limits, name, params, dt, seed)
        plan = braking_plan(0.0, q, dq, stacked, dt, coast=coast)
        positions, velocities, accelerations = sampled(plan, dt)
        assert positions.max(axis=0).max() <= limits.q_max[0] + TOL
        assert positions.min(axis=0).min() >= limits.q_min[0] - TOL
        # (Where two joints' knots merged 0.1 us apart the cubic's velocity is A 1e-7 off.)
        slack = TOL + 35.0 * 1e-7
        assert (velocities <= limits.dq_max[0] + slack).all()
        assert (velocities >= limits.dq_min[0] - slack).all()
        assert (accelerations <= limits.ddq_max[0] * (1 + 1e-3)).all()
        assert (accelerations >= limits.ddq_min[0] * (1 + 1e-3)).all()
        assert np.abs(plan.velocities[-2:]).max() == 0.0    # at rest, and held there
        assert (np.abs(velocities) <= np.abs(dq) + slack).all()  # never faster than it was


@pytest.mark.parametrize('dt', (0.002, 0.008, 0.032))
@pytest.mark.parametrize('config', CONFIGS, ids=config_id)
def test_continuation_stops_as_short_as_the_acceleration_limits_allow_for_every_method(
        config, dt):
    # From a method that may leave the viable set, the continuation goes no further than
    # braking at the acceleration limit: q + dq |dq| / (2 A), the shortest stop there is.
    limits = PAPER_LIMITS
    name, params = config
    stacked, q, dq = pushed_states(limits, name, params, dt, 7)
    plan = braking_plan(0.0, q, dq, stacked, dt)
    positions, velocities, accelerations = sampled(plan, dt)
    braking = np.where(dq > 0.0, -stacked.ddq_min, stacked.ddq_max)
    stop = q + dq * np.abs(dq) / (2.0 * braking)
    assert np.abs(plan.positions[-1] - stop).max() <= 1e-12 * (1.0 + np.abs(q).max())
    farthest = np.where(dq > 0.0, positions.max(axis=0), positions.min(axis=0))
    np.testing.assert_allclose(farthest, stop, rtol=0, atol=1e-9)
    assert (np.abs(velocities) <= np.abs(dq) + TOL).all()     # only ever slowing down
    assert (np.abs(accelerations) <= limits.ddq_max[0] * (1 + 1e-3)).all()


def test_continuation_brakes_each_joint_at_its_limit_to_rest_and_the_cubic_is_exact():
    # Per joint: ddq = -sign(dq) A until rest at |dq| / A; the cubic reproduces it at any time.
    limits = ASYMMETRIC_LIMITS.subset(np.zeros(5, dtype=int))
    q = np.array([0.0, 0.5, 1.0, -0.2, 2.0])
    dq = np.array([3.14, -2.0, 0.0, 0.0175, -0.0001])
    plan = braking_plan(1.5, q, dq, limits, 0.002)
    braking = np.where(dq > 0.0, 20.0, 35.0)
    stop = np.abs(dq) / braking
    times = 1.5 + np.linspace(0.0, 0.3, 3001)
    s = np.minimum(times[:, None] - 1.5, stop)
    expected = q + dq * s - 0.5 * np.sign(dq) * braking * s * s
    positions, velocities, accelerations = hermite(plan, times)
    np.testing.assert_allclose(positions, expected, rtol=0, atol=1e-11)
    np.testing.assert_allclose(velocities, dq - np.sign(dq) * braking * s, rtol=0, atol=1e-9)
    assert plan.times.shape[0] == 1 + 4 + 1          # the start, a knot per moving joint, rest
    assert plan.end == pytest.approx(1.5 + 3.14 / 20.0 + 1.0, abs=2e-6)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(DT_STEPS), st.integers(0, 2**31))
def test_jerk_continuation_keeps_every_limit_and_the_jerk(dt, seed):
    limits = JERK_LIMITS
    rng = np.random.default_rng(seed)
    count = 300
    q = rng.uniform(limits.q_min[0], limits.q_max[0], count)
    dq = rng.uniform(-1.0, 1.0, count) * limits.dq_max[0]
    ddq = rng.uniform(-1.0, 1.0, count) * limits.ddq_max[0]
    stacked = replicate(limits, count)
    keep = viable(stacked, dt, q, dq, ddq)
    q, dq, ddq = q[keep], dq[keep], ddq[keep]
    stacked = replicate(limits, q.shape[0])
    method = make('viability_jerk', stacked, dt)
    for _ in range(int(rng.integers(1, 30))):     # pushed to the upper limit
        upper = method.bounds(q, dq, ddq).upper
        q, dq = integrate(q, dq, upper, dt)
        ddq = upper
    plan = braking_plan(0.0, q, dq, stacked, dt, ddq=ddq, jerk=True)
    # The policy stepped in discrete time is the reference; the knots are on it exactly and
    # the cubic in a ramp of n steps is within n d dt^2 / 24 of it (d = dddq_max dt).
    step = limits.dddq_max[0] * dt
    reference_q, reference_dq = [q], [dq]
    a_prev = ddq
    for _ in range(int(np.ceil((plan.end - 1.0) / dt))):
        target = step * target_acceleration(reference_dq[-1] / (dt * step))
        a = np.clip(np.clip(target, limits.ddq_min[0], limits.ddq_max[0]), a_prev - step,
                    a_prev + step)
        q_next, dq_next = integrate(reference_q[-1], reference_dq[-1], a, dt)
        reference_q.append(q_next)
        reference_dq.append(dq_next)
        a_prev = a
    reference = np.array(reference_q)
    # At the knots (whole steps) the closed form is the stepped policy, to rounding.
    knots = np.rint(plan.times[:-1] / dt).astype(int)
    knots = knots[knots < reference.shape[0]]
    np.testing.assert_allclose(plan.positions[:knots.shape[0]], reference[knots], rtol=0,
                               atol=1e-10)
    positions, _, _ = hermite(plan, dt * np.arange(reference.shape[0]))
    ramp = np.ceil(2.0 * limits.ddq_max[0] / step) + 1.0
    assert np.abs(positions - reference).max() <= ramp * step * dt * dt / 24.0 + 1e-12
    positions, velocities, accelerations = sampled(plan, dt)
    assert positions.max() <= limits.q_max[0] + ramp * step * dt * dt / 24.0 + TOL
    assert positions.min() >= limits.q_min[0] - ramp * step * dt * dt / 24.0 - TOL
    # Between a ramp's ends the cubic's velocity may pass the steps' by d dt / 8.
    assert np.abs(velocities).max() <= limits.dq_max[0] + step * dt / 8.0 + TOL
    assert np.abs(plan.velocities[-2:]).max() == 0.0
    # The jerk as the hardware would see it at each period: within 1.6 dddq_max (the cubic of
    # a ramp joins the next segment with a bend of about d / 2).
    played, _, _ = hermite(plan, np.arange(plan.start, plan.end, dt))
    jerk = np.abs(np.diff(played, 3, axis=0)) / dt ** 3
    assert jerk.max() <= 1.6 * limits.dddq_max[0]


def test_coast_keeps_the_velocity_while_the_braking_still_fits():
    limits = PAPER_LIMITS.subset(np.zeros(3, dtype=int))
    q = np.array([0.0, 2.0, 1.0])          # far, near the upper limit, mid
    dq = np.array([1.0, 1.0, -2.0])
    plan = braking_plan(0.0, q, dq, limits, 0.002, coast=0.05)
    positions, velocities, _ = hermite(plan, np.array([0.0, 0.025, 0.05]))
    np.testing.assert_allclose(velocities[:, 0], 1.0)              # coasts the whole 50 ms
    np.testing.assert_allclose(velocities[:, 2], -2.0)
    # Joint 1: 0.09 rad of room, 0.025 rad to brake: it coasts (0.09 - 0.025) / 1 = 65 ms,
    # capped at 50; a joint 0.02 rad from the limit at 1 rad/s (0.025 to brake) brakes at once.
    np.testing.assert_allclose(velocities[:, 1], 1.0)
    late = braking_plan(0.0, np.array([2.07]), np.array([1.0]), PAPER_LIMITS, 0.002, coast=0.05)
    assert hermite(late, 0.01)[1][0] == pytest.approx(1.0 - 20.0 * 0.01)
    assert late.positions[-1, 0] <= PAPER_LIMITS.q_max[0] + 0.005 + 1e-12   # the stop as before


def test_a_joint_at_rest_stays_there_and_the_plan_ends_in_the_future():
    limits = PAPER_LIMITS.subset(np.zeros(2, dtype=int))
    plan = braking_plan(10.0, np.array([0.1, 0.2]), np.zeros(2), limits, 0.002, rest_hold=0.5)
    assert plan.times[0] == 10.0 and plan.end == pytest.approx(10.502)
    np.testing.assert_array_equal(plan.positions, np.tile([0.1, 0.2], (3, 1)))
    np.testing.assert_array_equal(plan.velocities, 0.0)
