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

"""The controller node's CPU share and timer period at 500 Hz, against an empty-callback node.

``source /work/ros2_jazzy/env.sh && python -m joint_limits_qp.ros.bench_node --out DIR``

Two runs with a real rclpy, each in this process with a SingleThreadedExecutor (as
``ros2 run`` spins the nodes, after ``gc.freeze()``), on a DDS domain of their own:

1. ``empty``: a node whose 500 Hz timer callback does nothing but note its start and end;
2. ``controller``: :class:`~joint_limits_qp.ros.controller_node.ControllerNode` with
   ``config/ur5e.yaml``, driven by the ``fake_hardware`` node (500 Hz joint states) and the
   ``pick_and_place`` goal sender, each in a process of its own, until the goal sender has
   sent and seen reached every goal (or ``--duration`` s).

For each: the timer period (p50, p99, max; the 2 ms nominal), its jitter, the callback's
duration, deadline misses (a callback longer than the period) and late ticks (more than 1.5
periods between two callbacks), from :class:`~joint_limits_qp.ros.timing.TimingStats`; and the
process's CPU share (CPU time over wall time while spinning: 100 % is one core). Writes
``DIR/bench_ros.json`` and prints a table.
"""

import argparse
import gc
import json
import os
from pathlib import Path
import platform
import random
import subprocess
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from .timing import TimingStats

ROOT = Path(__file__).resolve().parents[2]
PERIOD = 0.002


class EmptyNode(Node):
    """A 500 Hz timer whose callback only records its timing: the floor of rclpy's timer."""

    def __init__(self, window: int, **kwargs):
        super().__init__('bench_empty', **kwargs)
        self.timing = TimingStats(PERIOD, window)
        self.callback_cpu_ns = []
        self._timer = self.create_timer(PERIOD, self._tick)

    def _tick(self):
        cpu = time.thread_time_ns()
        start = time.perf_counter()
        self.timing.record(start, time.perf_counter())
        self.callback_cpu_ns.append(time.thread_time_ns() - cpu)


def _callback_cpu(samples) -> dict:
    """p50/p99/max of the callbacks' CPU time (the duration less the preemption), us."""
    import numpy as np

    if not samples:
        return {}
    values = np.asarray(samples, dtype=float) * 1e-3
    p50, p99 = np.percentile(values, (50.0, 99.0))
    return {'callback_cpu_p50_us': float(p50), 'callback_cpu_p99_us': float(p99),
            'callback_cpu_max_us': float(values.max())}


def _spin(node, context, seconds, done=lambda: False) -> dict:
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    gc.collect()
    gc.freeze()
    cpu = time.process_time()
    wall = time.perf_counter()
    end = wall + seconds
    try:
        while time.perf_counter() < end and not done():
            executor.spin_once(timeout_sec=0.05)
    finally:
        wall = time.perf_counter() - wall
        cpu = time.process_time() - cpu
        executor.remove_node(node)
        executor.shutdown()
        gc.unfreeze()
    summary = node.timing.summary().as_dict()
    summary.update({'wall_s': wall, 'cpu_s': cpu, 'cpu_share_percent': 100.0 * cpu / wall})
    summary.update(_callback_cpu(node.callback_cpu_ns))
    return summary


def run_empty(seconds: float, domain_id: int) -> dict:
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = EmptyNode(window=int(seconds / PERIOD) + 1000, context=context)
        try:
            return _spin(node, context, seconds)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def _child(module: str, env: dict, config: Path) -> subprocess.Popen:
    code = f'from joint_limits_qp.ros.{module} import main; main()'
    return subprocess.Popen([sys.executable, '-c', code, '--ros-args', '--params-file',
                             str(config), '--log-level', 'warn'],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def run_controller(seconds: float, domain_id: int, config: Path) -> dict:
    from .controller_node import ControllerNode

    class MeasuredController(ControllerNode):
        """The controller, its timer callback's CPU time noted too."""

        def __init__(self, **kwargs):
            self.callback_cpu_ns = []
            super().__init__(**kwargs)

        def _step(self):
            cpu = time.thread_time_ns()
            super()._step()
            self.callback_cpu_ns.append(time.thread_time_ns() - cpu)

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               args=['--ros-args', '--params-file', str(config), '--log-level', 'warn'])
    hardware = sender = None
    try:
        node = MeasuredController(context=context)
        node.timing = TimingStats(node.period, window=int(seconds / node.period) + 1000)
        hardware = _child('fake_hardware_node', env, config)
        sender = _child('pick_and_place_node', env, config)
        try:
            summary = _spin(node, context, seconds, done=lambda: sender.poll() is not None)
        finally:
            result = node.last_result
            node.destroy_node()
        summary.update({
            'goal_sender_exit_code': sender.poll(),
            'goals_accepted': node.goals_accepted,
            'goals_refused': node.goals_refused,
            'final_status': node.status,
            'method': node.loop.method,
            'method_parameters': node.loop.method_params,
            'last_step_time_us': None if result is None else result.step_time_us,
        })
        return summary
    finally:
        for child in (sender, hardware):
            if child is not None and child.poll() is None:
                child.terminate()
                try:
                    child.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    child.kill()
        rclpy.try_shutdown(context=context)


ROWS = (('period_p50_us', 'period p50'), ('period_p99_us', 'period p99'),
        ('period_max_us', 'period max'), ('jitter_p99_us', 'jitter p99'),
        ('duration_p50_us', 'callback p50'), ('duration_p99_us', 'callback p99'),
        ('duration_max_us', 'callback max'), ('callback_cpu_p50_us', 'callback CPU p50'),
        ('callback_cpu_p99_us', 'callback CPU p99'), ('deadline_misses', 'deadline misses'),
        ('late_ticks', 'late ticks'), ('steps', 'callbacks'),
        ('cpu_share_percent', 'CPU share, % of a core'))


def table(result: dict) -> list:
    lines = [f'rclpy timer at {1.0 / PERIOD:g} Hz ({result["machine"]["rmw"]}, '
             f'Python {result["machine"]["python"]}, {result["machine"]["cpu"]}), '
             f'load average {result["machine"]["load_average_start"]} -> '
             f'{result["machine"]["load_average_end"]}',
             f'{"":<26}{"empty callback":>16}{"controller":>14}']
    empty, controller = result['empty'], result['controller']
    for key, label in ROWS:
        lines.append(f'{label:<26}{empty[key]:>16.1f}{controller[key]:>14.1f}')
    lines.append(f'controller: {controller["goals_accepted"]} goals accepted, goal sender '
                 f'exit code {controller["goal_sender_exit_code"]}, final status '
                 f'{controller["final_status"]}')
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path('out/bench'))
    parser.add_argument('--duration', type=float, default=60.0,
                        help='longest run of each node, s (default 60; the controller run '
                             'ends when the goal sender is done)')
    parser.add_argument('--empty-duration', type=float, default=30.0,
                        help='run of the empty-callback node, s (default 30)')
    parser.add_argument('--config', type=Path, default=ROOT / 'config' / 'ur5e.yaml')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='DDS domain (default: a random one in 100-200)')
    args = parser.parse_args(argv)
    from ..bench.machine import cpu_model, load_average

    domain_id = args.domain_id if args.domain_id is not None else random.randint(100, 200)
    machine = {'cpu': cpu_model(), 'cores': os.cpu_count(),
               'python': platform.python_version(),
               'rmw': os.environ.get('RMW_IMPLEMENTATION', 'default'),
               'ros_distro': os.environ.get('ROS_DISTRO'),
               'load_average_start': load_average()}
    result = {'command': 'python -m joint_limits_qp.ros.bench_node ' + ' '.join(
        sys.argv[1:] if argv is None else argv), 'domain_id': domain_id, 'machine': machine}
    print(f'empty-callback node, {args.empty_duration:g} s', file=sys.stderr, flush=True)
    result['empty'] = run_empty(args.empty_duration, domain_id)
    print('controller node with fake_hardware and pick_and_place', file=sys.stderr,
          flush=True)
    result['controller'] = run_controller(args.duration, domain_id, args.config)
    machine['load_average_end'] = load_average()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'bench_ros.json').write_text(json.dumps(result, indent=2) + '\n')
    print('\n'.join(table(result)))
    print(f'\nwrote {args.out / "bench_ros.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
