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

"""The step under hostile input, timed: every way the step used to blow its budget, replayed.

Each scenario drives :meth:`ControlLoop.step` on a perfect position-controlled arm (the
measurement is the previous command, unless the scenario replaces it) and times every step with
``time.perf_counter_ns``, as the node calls it. What it prints is the worst step of each
scenario (the 2 ms loop is judged by its slowest step), the braking fallbacks and refusals the
loop counted, and the continuity of the commands (the largest step over ``dq_max dt`` and the
largest second difference over ``ddq_max dt^2``, which must stay at or below 1).

The scenarios: a goal at 2e153 m; a goal every step and every third step while the arm moves
(the pick-and-place waypoints, each displaced a little so that each re-plans the spline from
the moving reference), and the same goal re-sent every step (a planner repeating itself); one
joint measured at 1e155 rad, at 1e20 rad, with a velocity of 1e300 rad/s; 8 positions for 6
names; NaN joint states; joint states 200 ms late; the Cartesian QP alone at ``|q|, |dq| ~
1e6`` (which the loop never sees now: such states are refused).
"""

import math
import time
from typing import Callable, Dict, Optional

import numpy as np
import pinocchio as pin

from .stats import Distribution
from ..control_loop import ControlLoop
from ..interfaces.state import JointStateSample, PoseGoal
from ..motion.cartesian import CartesianController
from ..motion.trajectory import TrajectoryPoint

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])


def _continuity(commands, limits, dt) -> Dict[str, float]:
    commands = np.asarray(commands, dtype=float)
    if len(commands) < 3:
        return {'step_ratio': 0.0, 'second_difference_ratio': 0.0}
    step = np.abs(np.diff(commands, axis=0)) / (limits.dq_max * dt)
    second = np.abs(np.diff(commands, n=2, axis=0)) / (limits.ddq_max * dt * dt)
    return {'step_ratio': float(step.max()), 'second_difference_ratio': float(second.max())}


def _goal(model, position) -> PoseGoal:
    rotation = model.pose(HOME).rotation
    return PoseGoal(0.0, model.base_frame, np.array(position, dtype=float),
                    np.array(pin.Quaternion(rotation).coeffs()))


def run_scenario(loop: ControlLoop, steps: int,
                 event: Callable[[int, float, np.ndarray, np.ndarray, list], tuple]) -> dict:
    """Drive ``loop`` for ``steps``; ``event(k, t, q, dq, history)`` gives (measured, goal)."""
    names = loop.joint_names
    q, dq = HOME.copy(), np.zeros(loop.n)
    history = []
    samples = np.empty(steps, dtype=np.int64)
    commands = []
    non_finite = 0
    clock = time.perf_counter_ns
    for k in range(steps):
        t = k * loop.dt
        true_state = JointStateSample(t, names, q.copy(), dq.copy())
        history.append(true_state)
        measured, goal = event(k, t, q, dq, history)
        if measured == 'true':
            measured = true_state
        start = clock()
        result = loop.step(t, measured, goal)
        samples[k] = clock() - start
        if result.command is not None:
            if not np.isfinite(result.command).all():
                non_finite += 1
                continue
            q, dq = result.command.copy(), result.velocity.copy()
            commands.append(q)
    entry = Distribution.of(samples).as_dict()
    entry.update(_continuity(commands, loop.limits, loop.dt))
    entry.update(fallbacks=loop.fallback_count, states_refused=loop.states_refused,
                 resyncs=loop.resync_count, non_finite_commands=non_finite,
                 final_status=result.status)
    return entry


def scenarios(model, task_goals, steps: int) -> Dict[str, tuple]:
    """``name -> (steps, event)`` of the hostile inputs (see the module)."""
    center = model.pose(HOME).translation
    goals = list(task_goals)

    def far_goal(k, t, q, dq, history):
        return 'true', _goal(model, [2e153, 0.0, 0.0]) if k == 5 else None

    def stream(every, moving=True):
        def event(k, t, q, dq, history):
            # The waypoints in turn, 2 s each, sent every ``every`` steps; moving: each time
            # displaced by a few cm along a slow circle (a teleoperated or re-planned goal),
            # so that each one re-plans the spline from the moving reference.
            if k % every:
                return 'true', None
            goal = goals[int(t / 2.0) % len(goals)]
            if moving:
                offset = 0.03 * np.array([math.cos(2.0 * t), math.sin(2.0 * t), 0.0])
                goal = PoseGoal(goal.stamp, goal.frame_id, goal.position + offset,
                                goal.quaternion_xyzw)
            return 'true', goal
        return event

    def joint(value, what='position'):
        def event(k, t, q, dq, history):
            if k < 50:
                return 'true', _goal(model, center + [0.1, 0.1, -0.1]) if k == 0 else None
            q, dq = q.copy(), dq.copy()
            (q if what == 'position' else dq)[0] = value
            return JointStateSample(t, model.joint_names, q, dq), None
        return event

    def wrong_length(k, t, q, dq, history):
        if k < 50:
            return 'true', None
        return JointStateSample(t, model.joint_names, np.r_[q, 0.0, 0.0], None), None

    def late(k, t, q, dq, history):
        lag = 100
        goal = _goal(model, center + [0.2, 0.2, -0.25]) if k == 0 else None
        return (history[-1 - lag] if len(history) > lag else history[0]), goal

    return {
        'far_goal_2e153_m': (min(steps, 600), far_goal),
        'goal_every_step': (steps, stream(1)),
        'goal_every_3rd_step': (steps, stream(3)),
        'same_goal_every_step': (steps, stream(1, moving=False)),
        'joint_at_1e155_rad': (min(steps, 600), joint(1e155)),
        'joint_at_1e20_rad': (min(steps, 600), joint(1e20)),
        'velocity_1e300': (min(steps, 600), joint(1e300, 'velocity')),
        'nan_joint_state': (min(steps, 600), joint(math.nan)),
        'eight_positions_for_six_names': (min(steps, 600), wrong_length),
        'states_200_ms_late': (min(steps, 3000), late),
    }


def absurd_cartesian(model, limits, count: int = 200, seed: int = 0) -> dict:
    """The Cartesian QP alone at ``|q|, |dq| ~ 1e6`` (seconds per solve before the caps)."""
    controller = CartesianController(model)
    reference = TrajectoryPoint(model.pose(HOME), np.zeros(6), np.zeros(6))
    rng = np.random.default_rng(seed)
    samples = np.empty(count, dtype=np.int64)
    iterations = 0
    for k in range(count):
        q, dq = rng.normal(size=model.n) * 1e6, rng.normal(size=model.n) * 1e6
        start = time.perf_counter_ns()
        solution = controller.solve(q, dq, reference, limits.ddq_min, limits.ddq_max)
        samples[k] = time.perf_counter_ns() - start
        iterations = max(iterations, solution.qp.iterations)
    entry = Distribution.of(samples).as_dict()
    entry.update(max_iterations=iterations, iteration_cap=controller.max_iterations)
    return entry


def bench_hostile(config, model, task_goals, steps: int, log=print,
                  loop_factory: Optional[Callable[[], ControlLoop]] = None) -> dict:
    """Every scenario, each on a fresh loop; the worst step over all of them."""
    make_loop = loop_factory or (lambda: ControlLoop.from_config(config, model=model))
    section = {}
    for name, (count, event) in scenarios(model, task_goals, steps).items():
        log(f'hostile input: {name} ({count} steps)')
        section[name] = run_scenario(make_loop(), count, event)
    log('hostile input: the Cartesian QP alone at |q|, |dq| ~ 1e6')
    section['cartesian_qp_at_1e6'] = absurd_cartesian(model, config.limits)
    loop_entries = [v for k, v in section.items() if k != 'cartesian_qp_at_1e6']
    section['worst_step_us'] = max(v['max_us'] for v in loop_entries)
    section['worst_step_ratio'] = max(v['step_ratio'] for v in loop_entries)
    section['worst_second_difference_ratio'] = max(
        v['second_difference_ratio'] for v in loop_entries)
    return section


__all__ = ['absurd_cartesian', 'bench_hostile', 'run_scenario', 'scenarios']
