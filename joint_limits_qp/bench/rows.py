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

"""The step with constraint rows in the QP against the step without, in one interleaved run.

Each variant is the UR5e pick-and-place loop of the configuration with other overrides (no
rows, the ``sim walls`` wall, torque limits with a payload, both), against its own fake
hardware. The variants step in lockstep, one tick each in turn (the order rotating every
tick), so that the machine's load falls on all of them alike; each step is timed as the ROS
node calls it (message conversion + :meth:`ControlLoop.step`), wall clock and thread CPU time.
"""

import time
from typing import Dict, Sequence, Tuple

from .stats import Distribution
from .workload import joint_state_message
from ..interfaces.messages import joint_state_from_msg
from ..interfaces.state import PoseGoal

#: The torque-limit variant: a 3 kg payload 5 cm along tool0 and the URDF's effort limits.
TORQUE_OVERRIDES = (('controller', 'payload.mass', 3.0),
                    ('controller', 'payload.center_of_mass', [0.0, 0.0, 0.05]),
                    ('controller', 'torque_limits.enabled', True))


def _variants() -> Dict[str, Tuple]:
    from ..sim.collision import COLLISION_OVERRIDES
    from ..sim.walls import WALL_OVERRIDES
    return {'no rows': (), 'walls (sim walls: 1 wall, 2 points)': tuple(WALL_OVERRIDES),
            'torque limits (3 kg payload)': TORQUE_OVERRIDES,
            'walls + torque limits': tuple(WALL_OVERRIDES) + TORQUE_OVERRIDES,
            'collision (sim collision)': COLLISION_OVERRIDES,
            'walls + collision': tuple(WALL_OVERRIDES) + COLLISION_OVERRIDES}


class _Lane:
    """One variant's loop, hardware and goal cycle (as :func:`workload.run_loop` sends them)."""

    def __init__(self, overrides, config_path, steps):
        import numpy as np

        from ..config import load_config, load_fake_hardware_config, load_task_config
        from ..control_loop import ControlLoop
        from ..harness.fake_hardware import FakeHardware

        config = load_config(config_path, list(overrides))
        task = load_task_config(config_path)
        self.loop = ControlLoop.from_config(config)
        self.hardware = FakeHardware.from_config(load_fake_hardware_config(config_path),
                                                 dt=config.dt)
        self.goals = [PoseGoal(0.0, task.frame_id, w.position, w.quaternion_xyzw)
                      for w in task.waypoints]
        self.task = task
        self.wall_ns = np.empty(steps, dtype=np.int64)
        self.cpu_ns = np.empty(steps, dtype=np.int64)
        self.pending = self.goals[0]
        self.index = 0
        self.sent_at = 0.0
        self.reached_at = None
        self.goals_reached = 0
        self.fallbacks = 0
        from ..constraints import CollisionDistance
        #: The collision constraint, if any, and the pairs within its detection per step.
        self.collision = next((c for c in self.loop.constraints
                               if isinstance(c, CollisionDistance)), None)
        self.active = np.zeros(steps, dtype=np.int64)
        #: The rows that reached proxsuite per step (the others were inactive or implied by
        #: the joint bounds; 0: the box QP was solved).
        self.rows_sent = np.zeros(steps, dtype=np.int64)

    def tick(self, k, t):
        msg = joint_state_message(self.hardware.joint_state(t))
        goal = None
        if self.pending is not None:
            goal = PoseGoal(t, self.pending.frame_id, self.pending.position,
                            self.pending.quaternion_xyzw)
            self.pending = None
            self.sent_at, self.reached_at = t, None
        cpu0 = time.thread_time_ns()
        wall0 = time.perf_counter_ns()
        result = self.loop.step(t, joint_state_from_msg(msg), goal)
        self.wall_ns[k] = time.perf_counter_ns() - wall0
        self.cpu_ns[k] = time.thread_time_ns() - cpu0
        if self.collision is not None:
            self.active[k] = self.collision.active
            self.collision.active = 0
        self.fallbacks += bool(result.fallback)
        if result.solution is not None:
            self.rows_sent[k] = result.solution.rows_sent
        if result.command is not None:
            self.hardware.command(result.command)
        self.hardware.step()
        if result.goal_reached:
            if self.reached_at is None:
                self.reached_at = t
                self.goals_reached += 1
            done = t - self.reached_at >= self.task.settle_time
        else:
            done = t - self.sent_at >= self.task.goal_timeout
        if done:
            self.index = (self.index + 1) % len(self.goals)
            self.pending = self.goals[self.index]


def bench_rows(steps: int, config_path=None, log=print,
               variants: Sequence[Tuple[str, Tuple]] = None) -> dict:
    """Per variant: the step's wall and CPU time distributions, rows, goals, slack, fallbacks."""
    variants = dict(variants) if variants is not None else _variants()
    lanes = {name: _Lane(overrides, config_path, steps) for name, overrides in variants.items()}
    log(f'constraint rows: {steps} interleaved steps of each of {", ".join(lanes)}')
    names = list(lanes)
    dt = lanes[names[0]].loop.dt
    for k in range(steps):
        t = k * dt
        shift = k % len(names)
        for name in names[shift:] + names[:shift]:
            lanes[name].tick(k, t)
    out = {}
    for name, lane in lanes.items():
        loop = lane.loop
        out[name] = {
            'rows': loop._controller.n_rows,
            'step': Distribution.of(lane.wall_ns).as_dict(),
            'step_cpu': Distribution.of(lane.cpu_ns).as_dict(),
            'goals_reached': lane.goals_reached,
            'slack_steps': loop.slack_steps,
            'fallbacks': lane.fallbacks,
        }
        if loop._controller.n_rows:
            sent = lane.rows_sent
            out[name]['rows_sent'] = {'max': int(sent.max()), 'mean': float(sent.mean()),
                                      'steps_with_rows_sent': int((sent > 0).sum())}
            log(f'  {name}: rows sent to proxsuite at most {sent.max()}, in '
                f'{(sent > 0).sum()} of {steps} steps (the others: the box QP)')
        if lane.collision is not None:
            out[name]['collision'] = {
                'pairs_evaluated_per_step': lane.collision.n_rows,
                'active_pairs_max': int(lane.active.max()),
                'active_pairs_mean': float(lane.active.mean()),
                'steps_with_active_pairs': int((lane.active > 0).sum())}
    return out
