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

"""What JTC played against the published plans.

A late controller-manager update is told apart from a jump of the plans (the fake hardware plays
plans as JTC on the mock does).
"""

from joint_limits_qp.harness.fake_hardware import FakeHardware
from joint_limits_qp.streaming import hermite, JointPlan
from joint_limits_qp.streaming.played import (
    fit_sample_time,
    fit_states,
    jitter_explained,
    play_plans,
    played_view,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

NAMES = ('a', 'b')
DT = 0.002
DQ_MAX = np.array([3.0, 3.0])
HOME = np.zeros(2)


def cruise(start: float, q0, speed: float, duration: float = 2.0) -> JointPlan:
    """A plan at a constant ``speed`` on joint 0 (joint 1 at rest) from ``start``, then rest."""
    times = np.array([start, start + duration, start + duration + 1.0])
    positions = np.array([q0, q0 + [speed * duration, 0.0], q0 + [speed * duration, 0.0]])
    velocities = np.array([[speed, 0.0], [speed, 0.0], [0.0, 0.0]])
    return JointPlan(times, positions, velocities)


def play(plans_at, update_times):
    """Joint states (stamps, positions) of the fake hardware updating at ``update_times``.

    ``plans_at``: ``{update index: plan}`` sent before that update. The first two states (the
    initial position, then the plan's first sample: a start at speed) are left out.
    """
    hw = FakeHardware(NAMES, HOME, DT, command_interface='trajectory')
    stamps, positions = [], []
    for k, at in enumerate(update_times):
        if k in plans_at:
            assert hw.plan(plans_at[k])
        hw.step(at=at)
        state = hw.joint_state()
        stamps.append(state.stamp)
        positions.append(state.position)
    return np.array(stamps[2:]), np.array(positions[2:])


def test_fit_finds_the_sample_time_and_the_plan():
    plans = [cruise(0.0, HOME, 2.0), cruise(0.5, HOME + [1.0, 0.0], -1.0)]
    starts = np.array([p.times[0] for p in plans])
    q = hermite(plans[0], 0.3141)[0]
    fit = fit_sample_time(plans, starts, q, 0.3131, 0.3151)
    assert fit.plan == 0 and abs(fit.time - 0.3141) < 1e-9 and fit.residual < 1e-9
    # Nothing starts before the window: no fit.
    assert fit_sample_time(plans, starts, q, -1.0, -0.5).plan == -1


def test_a_late_update_is_the_controller_managers_not_the_plans():
    # Cruising at 2.4 rad/s (0.8 dq_max); the updates stall 8 ms once: JTC samples by clock
    # time, so the hardware gets 10 ms of motion in one update although the plan is smooth.
    plan = cruise(0.0, HOME, 2.4)
    update_times = list(DT * np.arange(1, 200))
    update_times = update_times[:100] + [t + 0.008 for t in update_times[100:]]
    stamps, positions = play({0: plan}, update_times)
    view = played_view([plan], stamps, positions, DQ_MAX, DT)
    assert view['steps_over'] == 1
    assert view['steps_over_late_update'] == 1 and view['steps_over_in_plans'] == 0
    assert view['worst_late_update'] == pytest.approx(0.010, abs=1e-6)
    assert view['worst_fit_residual'] < 1e-9


def test_a_plan_that_jumps_is_the_plans():
    # The same cruise, and at update 100 a plan that starts 10 ms further along: the same
    # step at the hardware, on a regular clock: the plans' fault.
    plan = cruise(0.0, HOME, 2.4)
    start = 101 * DT
    ahead = cruise(start, hermite(plan, start + 0.010)[0], 2.4)
    stamps, positions = play({0: plan, 100: ahead}, list(DT * np.arange(1, 200)))
    view = played_view([plan, ahead], stamps, positions, DQ_MAX, DT)
    assert view['steps_over'] == 1
    assert view['steps_over_in_plans'] == 1 and view['steps_over_late_update'] == 0
    # Described: where, how much, and that both states lie on the plans (no misfit).
    (over,) = view['over']
    assert abs(over['stamp'] - start) <= 2 * DT and not over['late_update']
    assert over['ratio'] > 1.0 and max(over['fit_residuals']) < 1e-9


def test_steps_across_a_lost_joint_state_are_not_judged():
    plan = cruise(0.0, HOME, 2.4)
    stamps, positions = play({0: plan}, list(DT * np.arange(1, 200)))
    keep = np.ones(len(stamps), dtype=bool)
    keep[90:94] = False                        # four joint states lost by the listener
    view = played_view([plan], stamps[keep], positions[keep], DQ_MAX, DT)
    assert view == {'steps_over': 0, 'steps_over_late_update': 0, 'steps_over_in_plans': 0,
                    'worst_late_update': 0.0, 'worst_fit_residual': 0.0, 'over': []}


def test_states_after_a_stall_fit_the_write_from_before_it():
    plan = cruise(0.0, HOME, 2.4)
    update_times = list(DT * np.arange(1, 200))
    update_times = update_times[:100] + [t + 0.008 for t in update_times[100:]]
    stamps, positions = play({0: plan}, update_times)
    residuals = fit_states([plan], stamps, positions, DT)
    assert residuals.shape == (len(stamps),) and residuals.max() < 1e-9
    # The state read right after the stall lies 8 ms before its stamp: outside a plain
    # window around the stamp it does not fit.
    starts = np.array([plan.times[0]])
    k = 98                                   # update 100 (the first two states left out)
    assert stamps[k] - stamps[k - 1] > 0.009
    assert fit_sample_time([plan], starts, positions[k], stamps[k] - 1e-3,
                           stamps[k] + 1e-3).residual > 1e-3


def test_play_plans_writes_what_the_fake_jtc_writes():
    # Two plans, the second arriving between updates 50 and 51: play_plans's write at each
    # update is what the fake hardware reports one update later.
    first = cruise(0.0, HOME, 2.4)
    second = cruise(0.1, hermite(first, 0.1)[0], -1.0)
    period_ns = 2_000_000
    arrivals = np.array([0, 101_000_000], dtype=np.int64)     # 0 s and 0.101 s
    written = play_plans(arrivals, [first, second], period_ns)
    hw = FakeHardware(NAMES, HOME, DT, command_interface='trajectory')
    reported = []
    for k in range(written.shape[0] + 1):
        at = k * DT
        if k == 0:
            hw.plan(first)
        if k == 51:                                            # first update after 0.101 s
            hw.plan(second)
        hw.step(at=at)
        reported.append(hw.joint_state().position)
    np.testing.assert_allclose(written, np.array(reported[1:]), atol=1e-12)
    assert written.shape[0] == int(round(second.times[-1] / DT)) + 1


def accelerating(acceleration: float, duration: float = 1.0) -> JointPlan:
    """Joint 0 at a constant ``acceleration`` from rest (a parabola: JTC's cubic is exact)."""
    times = np.array([0.0, 0.5 * duration, duration])
    positions = np.array([[0.5 * acceleration * t * t, 0.0] for t in times])
    velocities = np.array([[acceleration * t, 0.0] for t in times])
    return JointPlan(times, positions, velocities)


def test_the_sampler_jitter_explains_what_is_over_the_limit_by_index():
    # A plan inside the limit (9 of 10 rad/s^2) sampled at jittered update times: by index
    # the second differences exceed the limit (velocity x jitter), at the fitted sample times
    # every one of them is the plan's 9 rad/s^2.
    rng = np.random.default_rng(4)
    plan = accelerating(9.0)
    update_times = DT * np.arange(1, 400) + rng.normal(0.0, 5e-5, 399)
    stamps, positions = play({0: plan}, list(update_times))
    ddq_max = np.array([10.0, 10.0])
    counts = jitter_explained([plan], stamps, positions, ddq_max, DT)
    assert counts['second_differences_over'] > 50
    assert counts['explained_by_jitter'] == counts['second_differences_over']
    assert counts['unexplained'] == 0


def test_a_plan_over_the_limit_is_not_explained_by_the_jitter():
    plan = accelerating(30.0, duration=0.5)
    stamps, positions = play({0: plan}, list(DT * np.arange(1, 200)))
    counts = jitter_explained([plan], stamps, positions, np.array([10.0, 10.0]), DT)
    assert counts['second_differences_over'] > 100
    assert counts['unexplained'] == counts['second_differences_over']
