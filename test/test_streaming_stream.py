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

"""The plan stream: committed commands reproduced, late joins bounded, stalls without a jump.

The scenario is the fault injection's drive (``sim faults``): the tool sent to a pose 0.3 rad
beyond shoulder_lift's upper limit with fast splines, so the joint arrives at speed and brakes
at its limit, where a wrong join would show first.
"""

import math

from joint_limits_qp.config import load_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.harness.driver_view import driver_view
from joint_limits_qp.harness.fake_hardware import FakeHardware, symmetric_limits
from joint_limits_qp.motion.model import RobotModel
from joint_limits_qp.sim.closed_loop import Simulator
from joint_limits_qp.sim.faults import drive_goal as scenario_drive_goal
from joint_limits_qp.sim.latency import Latency
from joint_limits_qp.streaming import hermite, PlanStream
from joint_limits_qp.streaming.stream import AHEAD, LATE, ON_TIME
import numpy as np
import pytest

OVERRIDES = ['trajectory.linear_speed=1.0', 'trajectory.angular_speed=2.0',
             'trajectory.min_duration=0.3']
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
LIFT = 1


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def drive_goal(model, config):
    """The fault cases' drive: a pose 0.3 rad beyond shoulder_lift's upper limit."""
    return scenario_drive_goal(model, config, HOME)


class Recorded(FakeHardware):
    """The fake trajectory controller, keeping every plan it was sent (with its send order)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, command_interface='trajectory', **kwargs)
        self.sent = []
        self.switches = []      # (update time, old plan, new plan) where the running plan changed

    def plan(self, plan):
        self.sent.append(plan)
        return super().plan(plan)

    def step(self, at=None):
        old = self.running_plan
        took = super().step(at)
        if took and old is not None:
            self.switches.append((self.sample_time, old, self.running_plan))
        return took


def drive(model, method='viability', latency=None, seconds=1.2, margin=0.004, extra=()):
    config = load_config(overrides=OVERRIDES + [f'method={method}', *extra])
    loop = ControlLoop.from_config(config, model=model)
    dq_max, ddq_max = symmetric_limits(config.limits)
    hardware = Recorded(config.joint_names, HOME, config.dt, dq_max=dq_max, ddq_max=ddq_max)
    simulator = Simulator(loop, hardware, latency=latency, margin=margin)
    results = []
    for k in range(int(seconds / config.dt)):
        results.append(simulator.tick(drive_goal(model, config) if k == 0 else None))
    return config, simulator, hardware, results


def test_a_plan_sampled_as_jtc_samples_it_reproduces_the_committed_commands(model):
    config, simulator, hardware, results = drive(model)
    stream = simulator.stream
    assert stream.late_takeovers == 1      # the first step's plan starts at once, then the margin
    commands = np.array([r.command for r in results])
    dt = config.dt
    # Plan k starts at its step's time t_k and holds the step's command at t_k + delay + dt
    # (one period after the takeover), and the commands of the steps before it at their times:
    # the committed past, unchanged.
    delay_steps = round(stream.delay / dt)
    for k in range(10, len(hardware.sent)):
        plan = hardware.sent[k]
        times = plan.times[0] + dt * np.arange(1, delay_steps + 2)
        played, _, _ = hermite(plan, times)
        np.testing.assert_allclose(played, commands[k - delay_steps:k + 1], rtol=0,
                                   atol=1e-12)
    # The fake controller plays the commands with that delay, exactly.
    view = hardware.driver_view
    assert view.steps_over == 0 and view.second_differences_over == 0
    assert max(results[-1].command[LIFT], commands[:, LIFT].max()) <= (
        config.limits.q_max[LIFT] + 1e-12)


@pytest.mark.parametrize('late_periods', (1, 2, 5, 20))
def test_a_plan_arriving_late_joins_within_the_derived_bound(model, late_periods):
    # Every 7th plan reaches the controller late_periods periods after its margin (the ones
    # after it queue behind it, in order): the controller plays the last plan's continuation
    # meanwhile, and the plan it then takes differs from it by at most
    # (ddq_M - ddq_m) tau^2 / 2 after tau s of continuation.
    config = load_config(overrides=OVERRIDES)
    dt = config.dt
    latency = Latency(late_every=7, late_delay=0.004 + late_periods * dt - 1e-6, seed=3)
    config = load_config(overrides=OVERRIDES + ['method=viability'])
    loop = ControlLoop.from_config(config, model=model)
    dq_max, ddq_max = symmetric_limits(config.limits)
    hardware = Recorded(config.joint_names, HOME, dt, dq_max=dq_max, ddq_max=ddq_max)
    simulator = Simulator(loop, hardware, latency=latency, margin=0.004)
    lineage = {}      # id(plan) -> (id of the plan it was made from, time up to which they agree)
    stream = simulator.stream

    def commit(t, takeover, state, next_state, commit=stream.commit):
        parent = stream.plan
        plan = commit(t, takeover, state, next_state)
        lineage[id(plan)] = (id(parent) if parent is not None else None, takeover.time)
        return plan
    stream.commit = commit
    for k in range(int(1.2 / dt)):
        simulator.tick(drive_goal(model, config) if k == 0 else None)
    spread = config.limits.ddq_max - config.limits.ddq_min
    joins = 0
    for at, old, new in hardware.switches:
        sample = at + dt
        # Where the two plans part (each plan agrees with the one it was made from up to its
        # takeover, so two plans agree up to the earliest takeover on the way to their common
        # ancestor): from there both are motions within the acceleration limits.
        tau = max(sample - agree_until(lineage, old, new), 0.0)
        jump = np.abs(hermite(new, sample)[0] - hermite(old, sample)[0])
        assert (jump <= spread * tau * tau / 2.0 + 1e-12).all(), (at, tau, jump)
        joins += jump.max() > 1e-9
    assert joins > 0            # some joins did take over from a continuation
    view = hardware.driver_view
    if late_periods <= 5:
        assert view.steps_over == 0


def agree_until(lineage, a, b) -> float:
    """The time up to which plans ``a`` and ``b`` agree, from their lineage."""
    def ancestors(plan_id):
        chain, until = {}, math.inf
        while plan_id is not None:
            chain[plan_id] = until
            parent, takeover = lineage.get(plan_id, (None, -math.inf))
            until = min(until, takeover)
            plan_id = parent
        return chain
    first, second = ancestors(id(a)), ancestors(id(b))
    common = [min(first[k], second[k]) for k in first if k in second]
    return max(common) if common else -math.inf


@pytest.mark.parametrize('stall', (0.1, 0.5, 2.0))
def test_a_stall_never_yields_a_rejected_or_jumping_plan(model, stall):
    latency = Latency(stalls=((0.25, stall),))
    config, simulator, hardware, results = drive(model, latency=latency,
                                                 seconds=0.25 + stall + 1.0)
    assert hardware.stats.commands_rejected == 0
    assert simulator.steps_missed >= round(stall / config.dt) - 1
    view = hardware.driver_view
    # Braking along the last plan, then on from where it stood: continuous, inside every limit.
    assert view.steps_over == 0 and view.second_differences_over == 0
    assert (hardware.position[LIFT] <= config.limits.q_max[LIFT] + 1e-12)
    assert simulator.stream.late_takeovers >= 2
    assert results[-1].status in ('tracking', 'reached')


def test_a_transport_stall_is_seen_in_the_joint_states_and_joined_without_a_jump(model):
    # 100 ms in which no plan reaches the controller while the loop runs on: the joint states
    # show the last plan's continuation played, the stream goes on from it, and the plans that
    # arrive after the stall join it.
    latency = Latency(holds=((0.25, 0.1),))
    config, simulator, hardware, results = drive(model, latency=latency, seconds=0.9)
    assert simulator.stream.diverged >= 1
    view = hardware.driver_view
    assert view.steps_over == 0
    assert view.worst_second_difference_ratio <= 1.0 + 1e-6
    assert hardware.position[LIFT] <= config.limits.q_max[LIFT] + 1e-12
    # Without the joint states' word (observe off), the same stall jumps on arrival.
    config, simulator, hardware, _ = drive_blind(model, latency)
    assert hardware.driver_view.worst_second_difference_ratio > 10.0


def drive_blind(model, latency):
    config = load_config(overrides=OVERRIDES + ['method=viability'])
    loop = ControlLoop.from_config(config, model=model)
    dq_max, ddq_max = symmetric_limits(config.limits)
    hardware = Recorded(config.joint_names, HOME, config.dt, dq_max=dq_max, ddq_max=ddq_max)
    simulator = Simulator(loop, hardware, latency=latency)
    simulator.stream.observe = lambda stamp, q: False
    for k in range(int(0.9 / config.dt)):
        simulator.tick(drive_goal(model, config) if k == 0 else None)
    return config, simulator, hardware, None


def test_the_position_interface_holds_where_the_trajectory_interface_plays_on(model):
    # The same stall with forward_position_controller: the hardware holds, then jumps.
    config = load_config(overrides=OVERRIDES + ['method=viability'])
    loop = ControlLoop.from_config(config, model=model)
    dq_max, ddq_max = symmetric_limits(config.limits)
    hardware = FakeHardware(config.joint_names, HOME, config.dt, dq_max=dq_max, ddq_max=ddq_max)
    simulator = Simulator(loop, hardware, latency=Latency(stalls=((0.25, 0.1),)))
    for k in range(int(0.6 / config.dt)):
        simulator.tick(drive_goal(model, config) if k == 0 else None)
    assert hardware.driver_view.second_differences_over > 0
    assert hardware.stats.steps_without_command >= 49


def test_takeover_kinds_and_counts():
    config = load_config()
    stream = PlanStream(config.limits, config.dt, margin=0.004)
    q = np.zeros(6)
    assert stream.takeover(0.0).kind == 'start'
    stream.commit(0.0, stream.takeover(0.0), (q, q), (q, q, q))
    assert stream.time == pytest.approx(0.002)
    late = stream.takeover(0.002)
    assert late.kind == LATE and late.periods_late == 3 and late.time == pytest.approx(0.008)
    stream.commit(0.002, late, late.state[:2], (q, q, q))
    # The lead T - t = 0.010 - t stays on time from one period to 2 (dt + margin).
    assert stream.takeover(0.008).kind == ON_TIME
    assert stream.takeover(-0.0019).kind == ON_TIME
    assert stream.takeover(-0.0021).kind == AHEAD
    assert stream.skipped == 1 and stream.late_takeovers == 1 and stream.periods_late == 3
    late = stream.takeover(0.0081)
    assert late.kind == LATE and late.time == pytest.approx(0.016)     # >= t + dt + margin
    with pytest.raises(InvalidParameterError, match='latency margin'):
        PlanStream(config.limits, config.dt, margin=-1.0)
    with pytest.raises(InvalidParameterError, match='latency margin'):
        PlanStream(config.limits, config.dt, margin=math.nan)


def test_driver_view_of_the_played_positions_is_the_same_as_the_monitor(model):
    config, simulator, hardware, _ = drive(model, seconds=0.6)
    dq_max, ddq_max = symmetric_limits(config.limits)
    view = driver_view(np.array([hermite(p, p.times[0])[0] for p in hardware.sent]),
                       dq_max, ddq_max, config.dt)
    assert view.steps_over == 0
