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

"""Parameter sets against the controller's step period: one executor thread or two.

    python scripts/bench_parameter_services.py [--seconds 20] [--rate 500] [--sets 20]

(in a shell with ROS 2 Jazzy sourced and the package importable). For each layout it starts
the fake hardware as a process of its own, runs the controller in this process (``step_trigger
timer``, at ``--rate``, holding at home) and, from a third process, sets ``gains.stiffness``
``--sets`` times a second through ``/controller/set_parameters`` (what ``ros2 param set``
calls; its validation takes about 0.3 ms). Layouts:

- ``single``: the SingleThreadedExecutor, every callback in the node's default group (what
  ``main()`` runs);
- ``multi-shared``: a MultiThreadedExecutor (2 threads), every callback in the default group
  (mutually exclusive: the executor alone changes);
- ``multi``: a MultiThreadedExecutor (2 threads) with the parameter and the lifecycle services
  in a MutuallyExclusiveCallbackGroup of their own, the timer and subscriptions in the
  default group.

``--sets 0`` runs without parameter sets (the executors' own figures).

It prints, per layout, the step period (p50, p99, max, late steps), the step duration, how
many parameter callbacks ran while a step was running (in parallel with it: the loop's
parameters changed under the step), the set_parameters round trip seen by the caller, and the
joint states the controller refused (not 0: another node publishes on the DDS domain; pick
another ``ROS_DOMAIN_ID``).
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import textwrap
import threading
import time
import weakref

from joint_limits_qp.config import default_config_path
from joint_limits_qp.ros.controller_node import ControllerNode
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

ROOT = Path(__file__).resolve().parents[1]

SETTER = textwrap.dedent("""
    import sys, time
    import numpy as np
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    rate, seconds = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('parameter_setter')
    client = node.create_client(SetParameters, '/controller/set_parameters')
    client.wait_for_service(timeout_sec=30.0)
    trips = []
    end = time.monotonic() + seconds
    k = 0
    while time.monotonic() < end:
        k += 1
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               double_array_value=[10.0 + (k % 2)] * 6)
        request = SetParameters.Request(parameters=[Parameter(name='gains.stiffness',
                                                              value=value)])
        start = time.perf_counter()
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=5.0)
        trips.append(time.perf_counter() - start)
        time.sleep(max(0.0, 1.0 / rate - trips[-1]))
    t = np.array(trips) * 1e3
    print(f'{len(t)} {np.percentile(t, 50):.2f} {np.percentile(t, 99):.2f} {t.max():.2f}')
""")


class ProbedController(ControllerNode):
    """The controller, noting the parameter callbacks that ran while a step was running."""

    def __init__(self, **kwargs):
        self.stepping = False
        self.parameter_calls = 0
        self.during_a_step = 0
        super().__init__(**kwargs)

    def _on_timer(self):
        self.stepping = True
        try:
            super()._on_timer()
        finally:
            self.stepping = False

    def _validate_parameters(self, parameters):
        self.parameter_calls += 1
        self.during_a_step += self.stepping
        return super()._validate_parameters(parameters)


def run(layout: str, seconds: float, rate: float, sets: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    common = ['--ros-args', '--params-file', str(default_config_path()), '-p', f'rate:={rate}']
    hardware = subprocess.Popen(
        [sys.executable, '-m', 'joint_limits_qp.ros.fake_hardware_node', *common],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        return _measure(layout, seconds, rate, sets, common, env)
    finally:
        hardware.terminate()      # whatever happened: no fake hardware left behind
        try:
            hardware.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            hardware.kill()
            hardware.wait()


def _measure(layout, seconds, rate, sets, common, env) -> dict:
    context = rclpy.Context()
    rclpy.init(context=context)
    group = MutuallyExclusiveCallbackGroup() if layout == 'multi' else None
    node = ProbedController(
        context=context,
        cli_args=[*common, '-p', 'autostart:=true', '-p', 'robot_description_source:=file',
                  '-p', 'step_trigger:=timer'])
    if group is not None:
        # Every service of the node (rclpy's parameter services and the lifecycle services;
        # this rclpy's LifecycleNode takes no callback_group) into the group of their own.
        for service in node.services:
            node.default_callback_group.entities.discard(weakref.ref(service))
            service.callback_group = group
            group.add_entity(service)
    if layout.startswith('multi'):
        executor = MultiThreadedExecutor(num_threads=2, context=context)
    else:
        executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        end = time.monotonic() + 60.0
        while node.status != 'holding' and time.monotonic() < end:
            time.sleep(0.05)
        if node.status != 'holding':
            raise SystemExit(f'{layout}: the controller did not get to holding ({node.status})')
        time.sleep(1.0)
        node.timing = type(node.timing)(node.period, int(seconds * rate) + 10)
        if sets > 0.0:
            setter = subprocess.run([sys.executable, '-c', SETTER, str(sets), str(seconds)],
                                    env=env, capture_output=True, text=True,
                                    timeout=seconds + 60)
            trips, error = setter.stdout.split(), setter.stderr.strip().splitlines()[-1:]
        else:
            time.sleep(seconds)
            trips, error = ['0', '-', '-', '-'], ''
        summary = node.timing.summary()
        refused = node.joint_states_refused
    finally:
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()
        rclpy.shutdown(context=context)
    return {'layout': layout, 'summary': summary, 'trips': trips,
            'parameter_calls': node.parameter_calls, 'during_a_step': node.during_a_step,
            'setter_error': error, 'refused': refused}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--rate', type=float, default=500.0)
    parser.add_argument('--sets', type=float, default=20.0, help='parameter sets per second')
    parser.add_argument('--layouts', default='single,multi-shared,multi,single,multi-shared,multi')
    args = parser.parse_args()
    print(f'{args.rate:g} Hz, {args.sets:g} sets/s of gains.stiffness for {args.seconds:g} s; '
          'load average %.1f' % os.getloadavg()[0])
    print('layout       steps  period p50/p99/max ms  late  duration p50/p99/max ms  '
          'param calls during a step  set round trip p50/p99/max ms  joint states refused')
    for layout in args.layouts.split(','):
        r = run(layout, args.seconds, args.rate, args.sets)
        s = r['summary']
        trips = '/'.join(r['trips'][1:]) if r['trips'] else f'failed {r["setter_error"]}'
        print(f'{layout:12} {s.steps:6d}  {s.period_p50_us / 1e3:.2f}/{s.period_p99_us / 1e3:.2f}/'
              f'{s.period_max_us / 1e3:.1f}  {s.late_ticks:5d}  {s.duration_p50_us / 1e3:.2f}/'
              f'{s.duration_p99_us / 1e3:.2f}/{s.duration_max_us / 1e3:.1f}  '
              f'{r["during_a_step"]}/{r["parameter_calls"]}  {trips}  {r["refused"]}', flush=True)
    print('load average %.1f' % os.getloadavg()[0])


if __name__ == '__main__':
    main()
