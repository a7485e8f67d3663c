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

"""Throughput: the simulator's real-time factor and the replay's messages per second.

Simulator: ``sim pick-and-place`` as the command runs it (controller, fake hardware, every
topic recorded to MCAP), from :func:`~joint_limits_qp.sim.pick_and_place.run_pick_and_place`.
Its real-time factor is simulated time over wall time; the same over the process's CPU time is
reported too, because on a shared machine the wall time includes other processes' turns.

Replay: the pick-and-place bag fed back to the controller. With
:mod:`joint_limits_qp.replay` present, its API is used; otherwise the replay is done here with
the same parts (:func:`~joint_limits_qp.bag.read_messages`, the message conversion,
:class:`~joint_limits_qp.interfaces.state.JointOrder` inside ``ControlLoop.step``), and the result
says so.
"""

import importlib
from pathlib import Path
import time
from typing import Optional

from ..interfaces.topics import GOAL_TOPIC, JOINT_STATES_TOPIC


def simulator(out, quick: bool, config_path=None) -> dict:
    """Run the pick-and-place and time it (``quick``: the first goal only, see below).

    The full run is :func:`~joint_limits_qp.sim.pick_and_place.run_pick_and_place`, exactly
    the command. The quick run builds the same simulator (same loop, hardware and recorder)
    and sends it the first goal only.
    """
    from ..sim.pick_and_place import BAG_NAME, run_pick_and_place

    out = None if out is None else Path(out)
    cpu = time.process_time()
    wall = time.perf_counter()
    if quick:
        simulated, sim_wall, step_time_us, names, reached, ticks = _first_goal(out, config_path)
        rtf = simulated / sim_wall if sim_wall else 0.0
    else:
        summary, trace, outcomes = run_pick_and_place(config_path, out=out, figure=False)
        simulated, sim_wall = summary['simulated_time_s'], summary['wall_time_s']
        rtf, step_time_us = summary['real_time_factor'], summary['step_time_us']
        names = [o.name for o in outcomes]
        reached, ticks = summary['goals_reached'], int(trace.t.shape[0])
    wall = time.perf_counter() - wall
    cpu = time.process_time() - cpu
    return {
        'goals': names,
        'goals_reached': reached,
        'ticks': ticks,
        'simulated_s': simulated,
        'wall_s': sim_wall,
        'real_time_factor': rtf,
        'run_wall_s': wall,
        'run_cpu_s': cpu,
        'real_time_factor_cpu': simulated / cpu if cpu > 0 else 0.0,
        'step_time_us': step_time_us,
        'bag': str(out / BAG_NAME) if out is not None else None,
    }


def _first_goal(out, config_path):
    import numpy as np

    from .workload import ur5e_setup
    from ..bag import McapRecorder
    from ..config import load_fake_hardware_config, load_task_config
    from ..sim.closed_loop import Simulator
    from ..sim.pick_and_place import BAG_NAME

    config, loop, hardware, goals, task = ur5e_setup(config_path)
    load_fake_hardware_config(config_path)
    recorder = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        recorder = McapRecorder(out / BAG_NAME)
    try:
        simulator = Simulator(loop, hardware, recorder)
        outcomes = simulator.run_goals(goals[:1], task.goal_timeout, task.settle_time,
                                       [w.name for w in load_task_config(config_path)
                                        .waypoints[:1]])
    finally:
        if recorder is not None:
            recorder.close()
    trace = simulator.trace()
    steps = trace.step_time_us[np.isfinite(trace.step_time_us)]
    step_time_us = {'p50': float(np.percentile(steps, 50)),
                    'p99': float(np.percentile(steps, 99)), 'max': float(steps.max())}
    return (simulator.t, simulator.wall_time, step_time_us, [o.name for o in outcomes],
            sum(o.reached for o in outcomes), int(trace.t.shape[0]))


def _replay_module():
    try:
        return importlib.import_module('joint_limits_qp.replay')
    except ModuleNotFoundError as error:
        if error.name != 'joint_limits_qp.replay':
            raise
        return None


def replay(bag, config_path=None) -> dict:
    """Messages per second of the controller replaying ``bag``: read, convert, step."""
    module = _replay_module()
    if module is not None and hasattr(module, 'replay_bag'):
        return _replay_with_module(module, bag, config_path)
    result = _replay_here(bag, config_path)
    result['note'] = ('joint_limits_qp.replay was not available: measured read_messages + '
                      'joint_state_from_msg + JointOrder + ControlLoop.step on the bag here')
    return result


def _replay_with_module(module, bag, config_path) -> dict:
    start_cpu = time.process_time()
    start = time.perf_counter()
    outcome = module.replay_bag(bag, config_path=config_path)
    wall = time.perf_counter() - start
    cpu = time.process_time() - start_cpu
    messages = _count(outcome, ('messages_read', 'messages', 'message_count'))
    steps = _count(outcome, ('steps', 'step_count'))
    return {'api': f'{module.__name__}.replay_bag', 'messages': messages, 'steps': steps,
            'wall_s': wall, 'cpu_s': cpu,
            'messages_per_s': messages / wall if messages and wall > 0 else None,
            'messages_per_cpu_s': messages / cpu if messages and cpu > 0 else None}


def _count(outcome, names) -> Optional[int]:
    for name in names:
        value = getattr(outcome, name, None)
        if value is None and isinstance(outcome, dict):
            value = outcome.get(name)
        if isinstance(value, int):
            return value
    return None


def _replay_here(bag, config_path) -> dict:
    from ..bag import BagReadReport, read_messages
    from ..config import load_config
    from ..control_loop import ControlLoop
    from ..interfaces.messages import joint_state_from_msg, pose_goal_from_msg

    config = load_config(config_path)
    loop = ControlLoop.from_config(config)
    topics = (JOINT_STATES_TOPIC, GOAL_TOPIC)
    # Decoding alone first: what reading the bag costs without the controller.
    start = time.perf_counter()
    decoded = sum(1 for _ in read_messages(bag, topics))
    read_wall = time.perf_counter() - start
    report = BagReadReport()
    steps = 0
    goal = None
    start_cpu = time.process_time()
    start = time.perf_counter()
    for topic, _, log_time_ns, message in read_messages(bag, topics, report):
        if topic == GOAL_TOPIC:
            goal = pose_goal_from_msg(message)
            continue
        loop.step(log_time_ns * 1e-9, joint_state_from_msg(message), goal)
        goal = None
        steps += 1
    wall = time.perf_counter() - start
    cpu = time.process_time() - start_cpu
    return {'api': 'read_messages + joint_state_from_msg + ControlLoop.step (in bench)',
            'messages': report.messages_read, 'steps': steps, 'wall_s': wall, 'cpu_s': cpu,
            'messages_per_s': report.messages_read / wall if wall > 0 else None,
            'messages_per_cpu_s': report.messages_read / cpu if cpu > 0 else None,
            'read_only_messages_per_s': decoded / read_wall if read_wall > 0 else None,
            'bag_complete': report.complete}


__all__ = ['replay', 'simulator']
