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

"""The whole benchmark run: what ``python -m joint_limits_qp bench`` does, section by section.

1. The UR5e closed loop (pick-and-place, cycled) times the whole step as the ROS node calls it
   and records each step's inputs; 2. each part and each library call is timed alone on those
   inputs; 3. every bound method on the same states; 4. the growth with ``n`` (bounds, the
   joint-space QP and clipping; the Cartesian step for the UR5e and 7/12-DoF chains);
   5. throughput (simulator, replay); 6. the peers (pink, TSID); 7. the targets.
"""

import math
from pathlib import Path
import time
from typing import Callable, Iterable, Optional

import numpy as np

from . import cases, hostile, machine, peers, throughput, workload
from .stats import Distribution, fit_exponent, time_calls

SCHEMA = 'joint_limits_qp.bench/1'
SIZES = (1, 6, 12, 30, 100)
CHAINS = (7, 12)
SECTIONS = ('ur5e', 'rows', 'hostile', 'growth', 'chains', 'sim', 'replay', 'pink', 'tsid')

#: The targets (docs/bench.md says where each comes from): (key, description, limit, unit).
TARGETS = (
    ('hostile_max', 'worst step over every hostile input', 1000.0, 'us'),
    ('goal_stream_p999', 'step p99.9, a new goal every 3rd step', 300.0, 'us'),
    ('loop_p50', 'UR5e control-loop step p50', 60.0, 'us'),
    ('loop_p99', 'UR5e control-loop step p99', 150.0, 'us'),
    ('loop_over_floor', 'UR5e loop step p50 / library floor p50', 2.0, 'x'),
    ('bounds_6_p50', 'bounds, 6 joints, p50 (slowest method)', 15.0, 'us'),
    ('bounds_100_p50', 'bounds, 100 joints, p50 (slowest method)', 30.0, 'us'),
    ('sim_rtf', 'simulator real-time factor (at least)', 10.0, 'x'),
)


def _dist(samples) -> dict:
    return Distribution.of(samples).as_dict()


def _check_replay_inputs(run: workload.LoopRun, bounds) -> float:
    """Largest difference between the loop's bounds and ``bounds`` at the recorded states.

    The parts are timed on the recorded states: they must be the states the loop used.
    """
    worst = 0.0
    for k in range(0, len(run), max(1, len(run) // 2000)):
        if not math.isfinite(run.q[k, 0]) or not math.isfinite(run.lower[k, 0]):
            continue
        lower, upper = bounds.bounds(run.q[k], run.dq[k])
        worst = max(worst, float(np.max(np.abs(lower - run.lower[k]))),
                    float(np.max(np.abs(upper - run.upper[k]))))
    return worst


def _loop_summary(run: workload.LoopRun) -> dict:
    return {'step': _dist(run.step_ns), 'step_cpu': _dist(run.step_cpu_ns),
            'steps': len(run), 'goals_sent': run.goals_sent,
            'goals_reached': run.goals_reached, 'statuses': dict(run.statuses),
            'steps_with_warnings': run.warnings}


def _cartesian_setup(loop):
    """A factory of CartesianControllers configured as ``loop``'s, and its bound method."""
    from ..limits import make
    from ..motion.cartesian import CartesianController

    gains = loop.gains
    regularisation = loop._controller.regularisation

    def factory():
        return CartesianController(loop.model, gains, regularisation)

    bounds = make(loop.method, loop.limits, loop.dt, **loop.method_params)
    return factory, bounds, gains, regularisation


def bench_ur5e(steps: int, config_path, log) -> tuple:
    config, loop, hardware, goals, task = workload.ur5e_setup(config_path)
    log(f'UR5e closed loop: {steps} steps of the pick-and-place ({config.method}, '
        f'{config.params_for()})')
    run = workload.run_loop(loop, hardware, goals, steps, task.goal_timeout, task.settle_time)
    factory, bounds, gains, regularisation = _cartesian_setup(loop)
    mismatch = _check_replay_inputs(run, bounds)
    log('  recording the QPs of each step')
    problems = workload.record_qp_problems(loop.model, gains, regularisation, run, loop.dt,
                                           loop.method, loop.method_params, loop.limits,
                                           steps)
    log('  timing each part and each library call alone')
    parts, library = cases.cartesian_parts(run, loop.model, factory, bounds, loop.dt,
                                           problems, steps)
    log('  timing every bound method')
    states = [(q, dq) for q, dq, _ in workload.cartesian_inputs(run)]
    per_method = cases.bounds_per_method(config.limits, config.dt, states, steps,
                                         config.params_for, workload.previous_accelerations(run))
    result = {
        'method': config.method,
        'method_parameters': config.params_for(),
        'loop': _loop_summary(run),
        'parts': parts,
        'library': library,
        'bounds': per_method,
        'replay_inputs_max_bound_difference': mismatch,
    }
    return result, config, task


def bench_chain(n: int, steps: int, log) -> dict:
    loop, hardware, goals = workload.chain_setup(n)
    log(f'{n}-DoF serial chain: {steps} steps back and forth between two poses')
    run = workload.run_loop(loop, hardware, goals, steps, goal_timeout=3.0, settle_time=0.2)
    factory, bounds, gains, regularisation = _cartesian_setup(loop)
    problems = workload.record_qp_problems(loop.model, gains, regularisation, run, loop.dt,
                                           loop.method, loop.method_params, loop.limits,
                                           steps)
    parts, library = cases.cartesian_parts(run, loop.model, factory, bounds, loop.dt,
                                           problems, steps)
    return {'n': n, 'loop': _loop_summary(run), 'cartesian_step': parts['cartesian_step'],
            'parts': parts, 'library': library}


def bench_peers_limits(config, task, steps_cap: int, quick: bool, log) -> dict:
    """Our loop and pink, once through the pick-and-place, with the same limits report."""
    _, loop, hardware, goals, _ = workload.ur5e_setup()
    if quick:
        goals = goals[:1]
    log('pick-and-place once through, ours: the limits report')
    run = workload.run_loop(loop, hardware, goals, steps_cap, task.goal_timeout,
                            task.settle_time, once=True)
    ours = {
        'step': _dist(run.step_ns), 'steps': len(run), 'goals_reached': run.goals_reached,
        'goals_sent': run.goals_sent,
        'limits_report': peers.limits_report(run.command, run.velocity, run.acceleration,
                                             config.limits, config.dt),
    }
    return ours


def evaluate_targets(result: dict) -> list:
    values = {}
    ur5e = result.get('ur5e')
    if ur5e:
        step = ur5e['loop']['step']
        values['loop_p50'] = step['p50_us']
        values['loop_p99'] = step['p99_us']
        floor = ur5e['library']['floor_p50_us']
        values['loop_over_floor'] = step['p50_us'] / floor if floor else math.nan
        values['bounds_6_p50'] = max(d['p50_us'] for d in ur5e['bounds'].values())
    bounds = result.get('growth', {}).get('bounds')
    sizes = next(iter(bounds.values()))['n'] if bounds else []
    if 100 in sizes:
        index = sizes.index(100)
        values['bounds_100_p50'] = max(e['p50_us'][index] for e in bounds.values())
    hostile_section = result.get('hostile')
    if hostile_section:
        values['hostile_max'] = hostile_section['worst_step_us']
        values['goal_stream_p999'] = hostile_section['goal_every_3rd_step']['p999_us']
    sim = result.get('throughput', {}).get('simulator')
    if sim and 'real_time_factor' in sim:
        values['sim_rtf'] = sim['real_time_factor']
    targets = []
    for key, description, limit, unit in TARGETS:
        value = values.get(key)
        met = None if value is None else (value >= limit if key == 'sim_rtf'
                                          else value <= limit)
        targets.append({'key': key, 'description': description, 'limit': limit, 'unit': unit,
                        'value': value, 'met': met})
    return targets


def run_benchmarks(out: Path, quick: bool = False, steps: Optional[int] = None,
                   growth_steps: Optional[int] = None, sizes: Iterable[int] = SIZES,
                   chains: Iterable[int] = CHAINS, skip: Iterable[str] = (),
                   config_path=None, tsid_python: Optional[str] = None,
                   command: str = '', log: Callable[[str], None] = print) -> dict:
    """Run every section not in ``skip``; write ``out/bench.json`` and the plot; return it."""
    from . import report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    skip = set(skip)
    steps = steps or (3000 if quick else 100_000)
    growth_steps = growth_steps or (1000 if quick else steps)
    record_steps = min(growth_steps, 20_000)
    sizes = tuple(sizes)
    started = time.perf_counter()
    result = {'schema': SCHEMA, 'command': command, 'quick': quick, 'steps': steps,
              'growth_steps': growth_steps, 'machine': machine.describe_machine(),
              'clock': 'time.perf_counter_ns around each call; gc enabled, as in the node'}
    config = task = None
    if 'ur5e' not in skip:
        result['ur5e'], config, task = bench_ur5e(steps, config_path, log)
    if 'rows' not in skip:
        from .rows import bench_rows
        result['rows'] = bench_rows(min(steps, 30_000), config_path, log)
    if 'hostile' not in skip:
        from ..config import load_config, load_task_config
        from ..interfaces.state import PoseGoal
        from ..motion.model import RobotModel
        config_h = load_config(config_path)
        task_h = load_task_config(config_path)
        goals_h = [PoseGoal(0.0, task_h.frame_id, w.position, w.quaternion_xyzw)
                   for w in task_h.waypoints]
        model_h = RobotModel.from_urdf(config_h.urdf or None, joint_names=config_h.joint_names,
                                       base_frame=config_h.base_frame,
                                       tool_frame=config_h.tool_frame)
        result['hostile'] = hostile.bench_hostile(config_h, model_h, goals_h,
                                                  min(steps, 15_000), log)
    if 'growth' not in skip:
        log(f'growth with n = {", ".join(map(str, sizes))}: bounds, joint-space QP, clipping')
        result['growth'] = cases.joint_space_growth(sizes, growth_steps, record_steps)
    cartesian = []
    if 'ur5e' in result:
        cartesian.append({'robot': 'ur5e', 'n': 6,
                          'cartesian_step': result['ur5e']['parts']['cartesian_step'],
                          'loop_step': result['ur5e']['loop']['step']})
    if 'chains' not in skip:
        result['chains'] = {}
        for n in chains:
            chain = bench_chain(n, growth_steps, log)
            result['chains'][f'chain{n}'] = chain
            cartesian.append({'robot': f'chain{n}', 'n': n,
                              'cartesian_step': chain['cartesian_step'],
                              'loop_step': chain['loop']['step']})
    if cartesian:
        sizes_c = [c['n'] for c in cartesian]
        exponent = fit_exponent(sizes_c, [c['cartesian_step']['p50_us'] for c in cartesian])
        result.setdefault('growth', {})['cartesian'] = {
            'robots': cartesian, 'exponent': exponent.overall,
            'exponent_largest': exponent.largest}
    result['throughput'] = {}
    bag = None
    if 'sim' not in skip:
        log('simulator: sim pick-and-place' + (' (first goal only)' if quick else ''))
        sim = throughput.simulator(out / 'sim', quick, config_path)
        result['throughput']['simulator'] = sim
        bag = sim['bag']
    if 'replay' not in skip and bag is not None:
        log('replay of the pick-and-place bag')
        result['throughput']['replay'] = throughput.replay(bag, config_path)
    result['peers'] = _peers(result, config, task, skip, quick, steps, tsid_python, log)
    result['targets'] = evaluate_targets(result)
    result['machine']['load_average_end'] = machine.load_average()
    result['wall_time_s'] = time.perf_counter() - started
    report.write(result, out)
    return result


def _peers(result, config, task, skip, quick, steps, tsid_python, log) -> dict:
    from ..config import load_config, load_task_config

    config = config or load_config()
    task = task or load_task_config()
    section = {}
    cap = 200_000 if not quick else max(steps, 20_000)
    if 'pink' not in skip:
        section['ours'] = bench_peers_limits(config, task, cap, quick, log)
        log('pink on the same pick-and-place (with and without its AccelerationLimit)')
        if quick:
            task = _first_goal_only(task)
        section['pink'] = peers.run_pink(config, task, cap, acceleration_limit=True)
        if 'skipped' not in section['pink']:
            section['pink_velocity_limits_only'] = peers.run_pink(config, task, cap,
                                                                  acceleration_limit=False)
    growth = result.get('growth')
    if growth and 'joint_space_qp' in growth:
        section['clipping'] = {
            'n': growth['joint_space_qp']['n'],
            'joint_space_qp_p50_us': growth['joint_space_qp']['p50_us'],
            'clip_p50_us': growth['clip']['p50_us'],
            'qp_vs_clip_max_abs_difference': growth['qp_vs_clip_max_abs_difference'],
        }
    if 'tsid' not in skip:
        log('TSID TaskJointPosVelAccBounds (own environment) against viability')
        section['tsid'] = _tsid(config, tsid_python, quick)
    return section


def _first_goal_only(task):
    from ..config import TaskConfig
    return TaskConfig(task.frame_id, task.waypoints[:1], task.goal_timeout, task.settle_time)


def _tsid(config, tsid_python, quick) -> dict:
    from ..limits import make
    from ..motion.model import default_urdf_path

    _, loop, hardware, goals, task = workload.ur5e_setup()
    count = 2000 if quick else 20_000
    run = workload.run_loop(loop, hardware, goals, count, task.goal_timeout, task.settle_time)
    keep = np.isfinite(run.q[:, 0])
    states_q, states_dq = run.q[keep], run.dq[keep]
    ours = make('viability', config.limits, config.dt)
    states = [(q, dq) for q, dq in zip(states_q, states_dq, strict=True)]
    ours_time = _dist(time_calls(ours.bounds, states, len(states)))
    python = tsid_python if tsid_python is not None else peers.default_tsid_python()
    outcome = peers.run_tsid(python or None, states_q, states_dq, config.limits, config.dt,
                             config.urdf or default_urdf_path(), ours)
    outcome['ours_viability_step'] = ours_time
    return outcome


__all__ = ['SCHEMA', 'SECTIONS', 'TARGETS', 'evaluate_targets', 'run_benchmarks']
