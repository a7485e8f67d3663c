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

"""No memory kept per step: 10,000 steps of the loop, and of the plan stream, in steady state.

A 500 Hz controller runs for hours: anything a step keeps (a list that grows, a cache without a
bound) is a leak of 1.8 million entries an hour. tracemalloc runs from the start; the net
growth between a snapshot after a warm-up (every bounded store full: the stream's plan history,
the caches) and one 10,000 steps later, over the pick-and-place goals in turn, must stay below
64 KiB (one 6-vector kept per step would be about 1.3 MB).
"""

import gc
import tracemalloc

from joint_limits_qp.config import load_config, load_fake_hardware_config, load_task_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.harness.fake_hardware import FakeHardware
from joint_limits_qp.interfaces.state import PoseGoal
from joint_limits_qp.streaming import PlanStream
import pytest

WARM_UP = 3000
STEPS = 10000
LIMIT = 64 * 1024


@pytest.mark.parametrize('interface', ['position', 'trajectory'])
def test_ten_thousand_steps_keep_no_memory(interface):
    config = load_config()
    hardware_config = load_fake_hardware_config()
    waypoints = load_task_config().waypoints
    loop = ControlLoop.from_config(config)
    hardware = FakeHardware(hardware_config.joint_names, hardware_config.initial_positions,
                            hardware_config.dt, command_interface=interface)
    stream = (PlanStream(loop.limits, loop.dt, config.latency_margin, jerk=loop.jerk_limited)
              if interface == 'trajectory' else None)

    def run(first, last):
        for k in range(first, last):
            t = k * loop.dt
            waypoint = waypoints[(k // 2500) % len(waypoints)]
            goal = (PoseGoal(t, 'base_link', waypoint.position, waypoint.quaternion_xyzw)
                    if k % 2500 == 0 else None)
            measured = hardware.joint_state(t)
            if stream is None:
                result = loop.step(t, measured, goal)
                if result.command is not None:
                    hardware.command(result.command)
            else:
                planned = stream.step(loop, t, measured, goal)
                if planned.plan is not None:
                    hardware.plan(planned.plan)
            hardware.step()

    tracemalloc.start()
    try:
        run(0, WARM_UP)
        gc.collect()
        before = tracemalloc.take_snapshot()
        run(WARM_UP, WARM_UP + STEPS)
        gc.collect()
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    growth = after.compare_to(before, 'lineno')
    net = sum(stat.size_diff for stat in growth)
    largest = max(growth, key=lambda stat: stat.size_diff)
    assert net < LIMIT, f'{net / 1024:.1f} KiB kept over {STEPS} steps; most at {largest}'
    assert loop.goals_accepted >= 4               # it moved, goal after goal
