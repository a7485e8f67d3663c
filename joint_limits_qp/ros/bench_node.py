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

"""The controller node at 500 Hz with real rclpy: timing, CPU, and what the hardware applied.

``python -m joint_limits_qp bench-node [--hardware mock|fake] [--trigger joint_state timer]
[--hog 0 1] --out DIR`` (or ``python -m joint_limits_qp.ros.bench_node``), in a shell where
ROS 2 and the package's colcon workspace are sourced.

``--hardware mock`` (the default where controller_manager is installed): for each step trigger
and each CPU load, ``launch/ur5e_mock.launch.py`` runs the controller, the goal sender and
ros2_control's mock hardware at 500 Hz (joint_state_broadcaster, forward_position_controller,
as the UR driver) in processes of their own; this process only listens. ``--hog 1`` adds a busy
Python loop pinned to core 0 (``taskset``) for the run. Per run, from the moment the first goal
is accepted to the last goal reached:

- the controller's step period p50/p99/p99.9, deadline misses (more than 1.5 periods between two
  steps), callbacks longer than the period, the callback's CPU time (its ``/diagnostics``);
- the controller process's CPU share (``/proc``: 100 % is one core);
- the driver's view: every ``/joint_states`` of the broadcaster (one per update; the mock
  applies the newest command at each update), matched by name, judged by
  :func:`~joint_limits_qp.harness.timing.applied_motion`: updates stepping more than ``dq_max dt``
  (a UR protective stop), the share of updates whose second difference exceeds
  ``ddq_max dt^2`` and the worst ratio, updates that got no new command, the update-time
  jitter (the stamps' second differences, p99: what JTC's sampling by clock time makes of it);
- with the trajectory interface, what JTC played against the plans it got
  (:mod:`~joint_limits_qp.streaming.played`): the steps over ``dq_max dt`` right after a late
  update of the controller manager itself told apart from the others, and the largest distance
  of a seventh of the joint states from the plans at their fitted sample times.

And once per load an empty-callback node: a 500 Hz timer whose callback does nothing, in this
process: the floor of rclpy's timer.

``--hardware fake``: the older run, the controller in this process against the
``fake_hardware`` node (which integrates each command when it arrives, so it has no driver's
view), next to the empty-callback node.

Writes ``DIR/bench_ros.json`` and prints a table.
"""

import argparse
import gc
import json
import os
from pathlib import Path
import platform
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Optional

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from .bench_relay import FaultyRelay
from ..errors import InvalidStateError
from ..harness.timing import applied_motion, TimingStats
from ..interfaces.state import JointOrder
from ..sim.latency import Latency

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


def log_file(log_dir: Optional[Path], name: str):
    """Where a child's output goes: ``log_dir/name.log`` (kept), or nowhere without a folder.

    Never a pipe nobody reads: a child that logs more than the pipe holds (64 KiB) would
    block in its next write, the controller in its 2 ms path.
    """
    if log_dir is None:
        return subprocess.DEVNULL
    log_dir.mkdir(parents=True, exist_ok=True)
    return open(log_dir / f'{name}.log', 'w')   # noqa: SIM115 (closed by the caller)


def _close(output):
    if output is not subprocess.DEVNULL:
        output.close()


def _child(module: str, env: dict, config: Path, log_dir: Optional[Path] = None):
    code = f'from joint_limits_qp.ros.{module} import main; main()'
    output = log_file(log_dir, module)
    try:
        return subprocess.Popen([sys.executable, '-c', code, '--ros-args', '--params-file',
                                 str(config), '--log-level', 'warn'],
                                cwd=ROOT, env=env, stdout=output, stderr=output, text=True)
    finally:
        _close(output)     # the child holds its own descriptor


class Probe:
    """The thread CPU time of every call of the callables it wraps, ns, by part.

    CPU time (``time.thread_time_ns``), not wall time: on a shared machine the wall time of a
    part is mostly when the thread lost its core. :meth:`wrap` replaces ``owner.name`` with a
    timed call of the original (an instance's attribute shadows its method; a module's
    function is replaced in the module). :meth:`overhead_ns` is what the wrapping itself adds
    to a call (subtracted nowhere: the table prints it next to the parts).
    """

    clock = staticmethod(time.thread_time_ns)

    def __init__(self):
        self.samples = {}

    def wrap(self, owner, name: str, part: str):
        original = getattr(owner, name)
        samples = self.samples.setdefault(part, [])
        clock = self.clock

        def timed(*args, **kwargs):
            start = clock()
            try:
                return original(*args, **kwargs)
            finally:
                samples.append(clock() - start)

        setattr(owner, name, timed)
        return timed

    @staticmethod
    def overhead_ns(calls: int = 20000) -> float:
        """Median extra time of a wrapped call over a bare one, ns."""
        probe = Probe()
        holder = type('Holder', (), {'nothing': staticmethod(lambda: None)})()
        bare, clock = holder.nothing, Probe.clock
        probe.wrap(holder, 'nothing', 'nothing')
        wrapped, outer = holder.nothing, []
        for call in (bare, wrapped):
            times = []
            for _ in range(calls):
                start = clock()
                call()
                times.append(clock() - start)
            outer.append(float(np.median(times)))
        return outer[1] - outer[0]

    def summary(self, steps: int) -> dict:
        """Per part: calls, p50/p99/max (us) and the mean time per step (us)."""
        out = {}
        for part, samples in self.samples.items():
            if not samples:
                continue
            values = np.asarray(samples, dtype=float) * 1e-3
            p50, p99 = np.percentile(values, (50.0, 99.0))
            out[part] = {'calls': len(values), 'p50_us': float(p50), 'p99_us': float(p99),
                         'max_us': float(values.max()),
                         'per_step_us': float(values.sum() / max(steps, 1))}
        return out


#: The parts of the controller's step path the breakdown times (see :func:`_probe_parts`).
BREAKDOWN_PARTS = (
    ('callback', 'the whole /joint_states or timer callback that stepped'),
    ('step', 'ControllerNode._step (loop step, publishing, bookkeeping)'),
    ('loop.step', 'ControlLoop.step'),
    ('joint_state_from_msg', 'the JointState message to a sample (raw_joint_states false)'),
    ('decode joint state', 'the JointState CDR bytes to a sample (raw_joint_states, default)'),
    ('stamp check', 'StampAge.check'),
    ('clock', "ControllerNode._seconds: the node's clock"),
    ('publish', 'ControllerNode._publish: fills, publishes, counters, status'),
    ('publish command', 'rclpy publish of the command'),
    ('publish bounds', 'rclpy publish of the bounds'),
    ('status', 'ControllerNode._set_status'),
    ('timing', 'TimingStats.record'),
    ('diagnostics', 'the /diagnostics timer callback (10 Hz, same thread)'),
)


def _probe_parts(node, probe: Probe):
    """Wrap the parts of ``node``'s step path (after ``activate``; see BREAKDOWN_PARTS)."""
    from . import controller_node

    probe.wrap(node, '_step', 'step')
    probe.wrap(node.loop, 'step', 'loop.step')
    probe.wrap(controller_node, 'joint_state_from_msg', 'joint_state_from_msg')
    decoder = getattr(node, '_joint_state_decoder', None)
    if decoder is not None:
        probe.wrap(decoder, 'decode', 'decode joint state')
    probe.wrap(node._stamp_age, 'check', 'stamp check')
    probe.wrap(node, '_seconds', 'clock')
    probe.wrap(node, '_publish', 'publish')
    probe.wrap(node._command_pub, 'publish', 'publish command')
    probe.wrap(node._bounds_pub, 'publish', 'publish bounds')
    probe.wrap(node, '_set_status', 'status')
    probe.wrap(node.timing, 'record', 'timing')


def run_controller(seconds: float, domain_id: int, config: Path, breakdown: bool = False,
                   parameters=(), log_dir: Optional[Path] = None) -> dict:
    """The controller in this process against fake_hardware and pick_and_place (children).

    With ``breakdown``, each part of the step path is timed (:class:`Probe`) and the result
    has ``breakdown``: per part, calls, p50/p99/max and the mean per step, us.
    """
    from . import controller_node
    from .controller_node import ControllerNode

    probe = Probe()

    class MeasuredController(ControllerNode):
        """The controller, its step's CPU time noted too (and its callbacks timed)."""

        def __init__(self, **kwargs):
            self.callback_cpu_ns = []
            self.probing = False
            super().__init__(**kwargs)

        def _step(self, *args):
            cpu = time.thread_time_ns()
            super()._step(*args)
            self.callback_cpu_ns.append(time.thread_time_ns() - cpu)

        def _timed(self, part, callback, *args):
            if not self.probing:
                return callback(*args)
            steps = self.timing.steps
            start = Probe.clock()
            callback(*args)
            if part != 'callback' or self.timing.steps != steps:
                probe.samples.setdefault(part, []).append(Probe.clock() - start)

        def _on_joint_state(self, msg):
            self._timed('callback', super()._on_joint_state, msg)

        def _on_joint_state_bytes(self, data):
            self._timed('callback', super()._on_joint_state_bytes, data)

        def _on_timer(self):
            self._timed('callback', super()._on_timer)

        def _publish_diagnostics(self):
            self._timed('diagnostics', super()._publish_diagnostics)

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               args=['--ros-args', '--params-file', str(config), '--log-level', 'warn'])
    hardware = sender = None
    original = controller_node.joint_state_from_msg
    try:
        # The URDF file (no description publisher here), configured and activated at once.
        node = MeasuredController(context=context, parameter_overrides=[
            RosParameter('robot_description_source', value='file'),
            *(RosParameter(name, value=value) for name, value in parameters)])
        node.trigger_configure()
        node.trigger_activate()
        node.timing = TimingStats(node.period, window=int(seconds / node.period) + 1000)
        if breakdown:
            _probe_parts(node, probe)
            node.probing = True
        hardware = _child('fake_hardware_node', env, config, log_dir)
        sender = _child('pick_and_place_node', env, config, log_dir)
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
            'parameters': dict(parameters),
            'check_fields': os.environ.get('ROS_PYTHON_CHECK_FIELDS', '') == '1',
        })
        if breakdown:
            summary['breakdown'] = probe.summary(node.timing.steps)
            summary['probe_overhead_ns'] = Probe.overhead_ns()
        return summary
    finally:
        controller_node.joint_state_from_msg = original
        for child in (sender, hardware):
            if child is not None and child.poll() is None:
                child.terminate()
                try:
                    child.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    child.kill()
        rclpy.try_shutdown(context=context)


def breakdown_table(controller: dict) -> list:
    """The breakdown's lines: per part, calls, p50/p99 and the mean per step, us."""
    parts = controller.get('breakdown', {})
    lines = [f'callback breakdown over {controller["steps"]} steps (thread CPU per call, us; '
             f'probe overhead {controller["probe_overhead_ns"] / 1e3:.2f} us a call; '
             f'ROS_PYTHON_CHECK_FIELDS={"1" if controller["check_fields"] else "unset"})',
             f'{"part":<24}{"calls":>8}{"p50":>9}{"p99":>9}{"max":>9}{"per step":>10}']
    for part, _ in BREAKDOWN_PARTS:
        if part in parts:
            row = parts[part]
            lines.append(f'{part:<24}{row["calls"]:>8}{row["p50_us"]:>9.1f}'
                         f'{row["p99_us"]:>9.1f}{row["max_us"]:>9.0f}{row["per_step_us"]:>10.1f}')
    return lines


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


# -- against ros2_control's mock hardware ----------------------------------------------------

#: The goals of the pick_and_place section.
GOALS = 4


def start_hog(cpu: int = 0) -> subprocess.Popen:
    """A busy Python loop pinned to one core (``taskset``; unpinned where it is missing)."""
    command = [sys.executable, '-c', 'while True: pass']
    if shutil.which('taskset'):
        command = ['taskset', '-c', str(cpu)] + command
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(process, sig=signal.SIGINT, timeout=20.0):
    """End a child this module started (``sig``, then SIGKILL), and reap it."""
    if process is None or process.poll() is not None:
        return
    process.send_signal(sig)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=5.0)


def stop_group(pgid: int, timeout: float = 5.0):
    """End what is left of a session this module started (``start_new_session``).

    SIGINT, then SIGKILL: a node that outlived its launch would go on publishing into the
    next run (seen on a saturated machine).
    """
    for sig in (signal.SIGINT, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except (ProcessLookupError, PermissionError):
            return
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                os.killpg(pgid, 0)
            except (ProcessLookupError, PermissionError):
                return
            time.sleep(0.1)


def _children(pid: int) -> list:
    """All descendants of ``pid`` (from ``/proc``)."""
    parents = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            parents.setdefault(int(stat.rsplit(')', 1)[1].split()[1]), []).append(
                int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def find_process(parent: int, needle: str):
    """The descendant of ``parent`` whose command line contains ``needle``, or ``None``."""
    for pid in _children(parent):
        try:
            cmdline = Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
        except OSError:
            continue
        if needle in cmdline:
            return pid
    return None


def process_cpu_s(pid) -> float:
    """The user + system CPU time of a process, s (NaN if it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except (OSError, TypeError):
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _permutation(order: JointOrder, names):
    """``order.permutation(names)``, or ``None`` for a message lacking one of the joints."""
    try:
        return order.permutation(names)
    except InvalidStateError:
        return None


class MockObserver(Node):
    """Records the broadcaster's joint states, the controller's status and diagnostics."""

    def __init__(self, joint_names, plans_topic: Optional[str] = None, **kwargs):
        super().__init__('bench_observer', **kwargs)
        self.joint_names = list(joint_names)
        self._joint_order = JointOrder(joint_names)
        self.lock = threading.Lock()
        self.states = []          # (arrival, stamp, positions in joint_names order)
        self.statuses = []        # (arrival, status)
        self.diagnostics = []     # (arrival, {key: value})
        self.plans = []           # the JointTrajectory messages' CDR bytes, in order
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        self._order = None
        self._names = None
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        from .conversions import STATUS_SUBSCRIPTION_QOS

        self.create_subscription(JointState, '/joint_states', self._on_state, deep)
        # Deep: a starved executor (this process beside the hog) must not lose a transition,
        # or 'goals reached' undercounts (seen: 3 of 4 while the goal sender reached 4).
        self.create_subscription(String, '/controller/status', self._on_status,
                                 STATUS_SUBSCRIPTION_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        if plans_topic is not None:
            from trajectory_msgs.msg import JointTrajectory

            # Raw: the bytes kept, decoded after the run (no relay then: see run_mock).
            self.create_subscription(JointTrajectory, plans_topic, self._on_plan, deep, raw=True)

    def _on_plan(self, msg):
        with self.lock:
            self.plans.append(msg)

    def _on_state(self, msg):
        names = list(msg.name)
        if names != self._names:
            self._names, self._order = names, _permutation(self._joint_order, names)
        if self._order is None:
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.lock:
            self.states.append((time.monotonic(), stamp,
                                np.asarray(msg.position, dtype=float)[self._order]))

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append((time.monotonic(), msg.data))

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.endswith(': controller'):
                with self.lock:
                    self.diagnostics.append(
                        (time.monotonic(), {v.key: v.value for v in status.values}))

    def reached(self) -> int:
        """Goals reached so far (transitions into ``reached``)."""
        with self.lock:
            statuses = [s for _, s in self.statuses]
        return sum(1 for a, b in zip(statuses, statuses[1:], strict=False)
                   if b == 'reached' and a != b)

    def first(self, status: str):
        with self.lock:
            return next((t for t, s in self.statuses if s == status), None)


def status_timeline(statuses, start: float) -> list:
    """The status changes as ``[s after start, status]``, repeats collapsed."""
    timeline = []
    for arrival, status in statuses:
        if not timeline or timeline[-1][1] != status:
            timeline.append([round(arrival - start, 3), status])
    return timeline


def _wait(condition, timeout: float, poll: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(poll)
    return condition()


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return text


def realtime_threads(pid, priority: int) -> int:
    """SCHED_FIFO at ``priority`` for every thread of ``pid`` that has none; how many were set."""
    count = 0
    for task in Path(f'/proc/{pid}/task').iterdir():
        tid = int(task.name)
        try:
            if os.sched_getscheduler(tid) == os.SCHED_OTHER:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
                count += 1
        except OSError:
            pass
    return count


#: The faults ``--faults`` injects at the controller's output (the relay's): every 20th
#: command 5 ms late, 1 % lost, one 100 ms transport stall 10 s after the first command.
FAULTS = Latency(late_every=20, late_delay=0.005, drop_rate=0.01, stalls=((10.0, 0.1),),
                 seed=7)


def update_jitter_p99_us(stamps) -> float:
    """The joint states' update-time second differences, p99, us.

    Spacings over 1.5 periods (a lost joint state) are left out. The controller manager's
    wake-up jitter, which JTC's sampling by clock time turns into position noise of about
    velocity x jitter.
    """
    t = np.asarray(stamps, dtype=float)
    if len(t) < 3:
        return 0.0
    h = np.diff(t)
    ok = (h[1:] < 1.5 * PERIOD) & (h[:-1] < 1.5 * PERIOD)
    jitter = np.abs(np.diff(t, 2))[ok]
    return float(np.percentile(jitter, 99) * 1e6) if len(jitter) else 0.0


def decode_plans(raw_plans) -> list:
    """``trajectory_msgs/JointTrajectory`` messages of their CDR bytes (after a run)."""
    if not raw_plans:
        return []
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    return [deserialize_message(data, JointTrajectory) for data in raw_plans]


def played_figures(messages, stamps, positions, joint_names, dq_max, ddq_max=None) -> dict:
    """What JTC played against the plans it got (:mod:`~joint_limits_qp.streaming.played`).

    With ``ddq_max``, also how many of the second differences over the limit by update index
    the update-time jitter explains (:func:`~joint_limits_qp.streaming.played.jitter_explained`).
    """
    from ..interfaces.messages import plan_from_trajectory_msg
    from ..streaming.played import fit_states, jitter_explained, played_view

    if not messages or len(stamps) < 2:
        return {}
    origin_ns = int(stamps[0]) * 1_000_000_000
    plans = [plan_from_trajectory_msg(msg, joint_names, origin_ns) for msg in messages]
    local = np.asarray(stamps, dtype=float) - origin_ns * 1e-9
    view = played_view(plans, local, positions, dq_max, PERIOD)
    residuals = fit_states(plans, local, positions, PERIOD, every=7)
    finite = residuals[np.isfinite(residuals)]
    if ddq_max is not None:
        jitter = jitter_explained(plans, local, positions, ddq_max, PERIOD)
        over = jitter['second_differences_over']
        view = {**view, 'jitter': jitter,
                'explained_by_jitter_percent': (100.0 * jitter['explained_by_jitter'] / over
                                                if over else 100.0)}
    return {**view, 'worst_late_update_ms': view['worst_late_update'] * 1e3,
            'fit_residual_rad': float(finite.max()) if finite.size else float('nan'),
            'unmatched': int(residuals.size - finite.size), 'plans': len(plans)}


def run_mock(trigger: str, domain_id: int, timeout: float, launch_arguments=(),
             manager_priority: int = 0, interface: str = 'position',
             faults: Optional[Latency] = None, log: Optional[Path] = None) -> dict:
    """One pick-and-place against the mock hardware (see the module); the figures."""
    from ..config import load_config

    config = load_config()
    limits = config.limits
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    from .conversions import TRAJECTORY_TOPIC

    observer = MockObserver(config.joint_names, context=context,
                            plans_topic=(TRAJECTORY_TOPIC if interface == 'trajectory'
                                         and faults is None else None))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(observer)
    relay = None
    arguments = [f'command_interface:={interface}']
    if faults is not None:
        if interface == 'trajectory':
            from trajectory_msgs.msg import JointTrajectory

            from .conversions import TRAJECTORY_QOS
            relay = FaultyRelay(JointTrajectory, '/bench/joint_trajectory', TRAJECTORY_TOPIC,
                                faults, TRAJECTORY_QOS, context=context)
            arguments.append('trajectory_topic:=/bench/joint_trajectory')
        else:
            from std_msgs.msg import Float64MultiArray

            from .conversions import COMMAND_QOS, COMMAND_TOPIC
            relay = FaultyRelay(Float64MultiArray, '/bench/commands', COMMAND_TOPIC, faults,
                                COMMAND_QOS, context=context)
            arguments.append('command_topic:=/bench/commands')
        executor.add_node(relay)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    output = log_file(log.parent, log.stem) if log is not None else subprocess.DEVNULL
    try:
        launch = subprocess.Popen(
            ['ros2', 'launch', 'joint_limits_qp', 'ur5e_mock.launch.py',
             f'step_trigger:={trigger}', 'pick_and_place:=true', 'log_level:=warn',
             'timing_window:=100000', *arguments, *launch_arguments],
            env=env, stdout=output, stderr=output, text=True, start_new_session=True)
    finally:
        _close(output)
    try:
        if not _wait(lambda: observer.first('tracking') is not None, 120.0):
            raise RuntimeError(f'no goal accepted within 120 s (trigger {trigger}, interface '
                               f'{interface})')
        start = observer.first('tracking')
        pid = find_process(launch.pid, 'lib/joint_limits_qp/controller')
        if manager_priority:
            manager = find_process(launch.pid, 'ros2_control_node')
            if manager is None or not realtime_threads(manager, manager_priority):
                raise RuntimeError('could not make the controller manager real-time')
        cpu0, wall0 = process_cpu_s(pid), time.monotonic()
        done = _wait(lambda: observer.reached() >= GOALS, timeout)
        end = time.monotonic()
        cpu1, wall1 = process_cpu_s(pid), time.monotonic()
        _wait(lambda: observer.diagnostics and observer.diagnostics[-1][0] > end, 2.0)
    finally:
        stop(launch)
        stop_group(launch.pid)
        if relay is not None:
            relay.close()
        executor.shutdown(timeout_sec=2.0)
        observer.destroy_node()
        if relay is not None:
            relay.destroy_node()
        rclpy.try_shutdown(context=context)
        spinner.join(timeout=2.0)
    with observer.lock:
        states = [(stamp, q) for t, stamp, q in observer.states if start <= t <= end]
        diagnostics = observer.diagnostics[-1][1] if observer.diagnostics else {}
        # With the relay, the plans it forwarded (what JTC got): a subscription to them in
        # this process took the GIL from the relay, which then forwarded plans late
        # (50-60 takeovers from a played plan a run instead of 7-11, and jumps in what JTC
        # played, 2-4 a run up to 18x dq_max dt, that were the bench's own).
        raw_plans = (list(relay.forwarded_data) if relay is not None and interface == 'trajectory'
                     else list(observer.plans))
        timeline = status_timeline(observer.statuses, start)
    messages = decode_plans(raw_plans)
    stamps = np.array([stamp for stamp, _ in states])
    positions = np.array([q for _, q in states]).reshape(-1, len(limits.dq_max))
    view = applied_motion(positions, limits.dq_max, limits.ddq_max, PERIOD, stamps=stamps)
    view['held_share_percent'] = 100.0 * view['held_while_moving'] / max(view['samples'], 1)
    played = played_figures(messages, stamps, positions, config.joint_names, limits.dq_max,
                            limits.ddq_max)
    excess = (np.maximum(limits.q_min - positions, positions - limits.q_max).max()
              if len(positions) else float('nan'))
    keys = ('steps', 'deadline_misses', 'late_ticks', 'timer_period_p50_us',
            'timer_period_p99_us', 'timer_period_p999_us', 'timer_period_max_us',
            'callback_cpu_p50_us', 'callback_cpu_p99_us', 'callback_duration_p99_us',
            'watchdog_steps', 'joint_states_deferred', 'step_exceptions', 'solve_time_us',
            'late_takeovers', 'periods_late', 'steps_ahead', 'latency_margin_ms',
            'plans_seen_late', 'taken_over_from_played_plan')
    delay_ms = PERIOD * 1e3 + (config.latency_margin * 1e3 if interface == 'trajectory' else 0.0)
    return {
        'interface': interface, 'faults': faults is not None,
        'relay': relay.counts() if relay is not None else None,
        'command_delay_ms': delay_ms, 'update_jitter_p99_us': update_jitter_p99_us(stamps),
        'played': played,
        'trigger': trigger, 'goals_reached': observer.reached(), 'all_goals': done,
        'status_timeline': timeline,
        'moving_s': end - start, 'cpu_share_percent': 100.0 * (cpu1 - cpu0) / (wall1 - wall0),
        'position_limit_excess_rad': float(excess),
        'driver_view': view,
        'controller': {key: _number(diagnostics.get(key)) for key in keys},
    }


def run_echo(domain_id: int, seconds: float, log_dir: Optional[Path] = None) -> dict:
    """The echo node against the mock (no controller): the floor of the position chain."""
    from ..config import load_config

    config = load_config()
    limits = config.limits
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    observer = MockObserver(config.joint_names, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(observer)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    output = log_file(log_dir, 'echo_mock')
    try:
        launch = subprocess.Popen(
            ['ros2', 'launch', 'joint_limits_qp', 'ur5e_mock.launch.py', 'controller:=false',
             'log_level:=warn'], env=env, stdout=output, stderr=output, text=True,
            start_new_session=True)
    finally:
        _close(output)
    echo = None
    try:
        if not _wait(lambda: len(observer.states) > 100, 120.0):
            raise RuntimeError('no joint states from the mock within 120 s')
        output = log_file(log_dir, 'echo')
        try:
            echo = subprocess.Popen(
                [sys.executable, '-c', 'from joint_limits_qp.ros.bench_relay import echo_main; '
                 'echo_main()'], env=env, stdout=output, stderr=output, text=True)
        finally:
            _close(output)
        time.sleep(3.0)
        start = time.monotonic()
        time.sleep(seconds)
        end = time.monotonic()
    finally:
        stop(echo)
        stop(launch)
        stop_group(launch.pid)
        executor.shutdown(timeout_sec=2.0)
        observer.destroy_node()
        rclpy.try_shutdown(context=context)
        spinner.join(timeout=2.0)
    with observer.lock:
        states = [(stamp, q) for t, stamp, q in observer.states if start <= t <= end]
    stamps = np.array([stamp for stamp, _ in states])
    positions = np.array([q for _, q in states]).reshape(-1, len(limits.dq_max))
    view = applied_motion(positions, limits.dq_max, limits.ddq_max, PERIOD, stamps=stamps)
    view['held_share_percent'] = 100.0 * view['held_while_moving'] / max(view['samples'], 1)
    return {'interface': 'echo', 'trigger': 'joint_state', 'driver_view': view,
            'moving_s': end - start, 'command_delay_ms': PERIOD * 1e3,
            'update_jitter_p99_us': update_jitter_p99_us(stamps)}


MOCK_ROWS = (
    ('interface', 'command interface'),
    ('faults', 'faults at the output'),
    ('command_delay_ms', 'command delay, ms'),
    ('goals_reached', 'goals reached'),
    ('controller.timer_period_p50_us', 'step period p50, us'),
    ('controller.timer_period_p99_us', 'step period p99, us'),
    ('controller.timer_period_p999_us', 'step period p99.9, us'),
    ('controller.late_ticks', 'deadline misses (>1.5 T)'),
    ('controller.deadline_misses', 'callbacks > T'),
    ('controller.callback_cpu_p50_us', 'callback CPU p50, us'),
    ('controller.callback_cpu_p99_us', 'callback CPU p99, us'),
    ('controller.watchdog_steps', 'watchdog steps'),
    ('controller.joint_states_deferred', 'joint states deferred'),
    ('cpu_share_percent', 'controller CPU, % core'),
    ('empty_cpu_share_percent', 'empty node CPU, % core'),
    ('moving_s', 'moving, s'),
    ('driver_view.samples', 'updates (driver view)'),
    ('driver_view.steps_over', 'updates > dq_max dt'),
    ('driver_view.share_second_differences_over', '% updates > ddq_max'),
    ('driver_view.worst_second_difference_ratio', 'worst / ddq_max'),
    ('played.explained_by_jitter_percent', '  % of those the jitter explains'),
    ('driver_view.held_while_moving', 'updates w/o new command'),
    ('driver_view.held_share_percent', '% updates held'),
    ('update_jitter_p99_us', 'update jitter p99, us'),
    ('played.steps_over_in_plans', 'JTC: > dq_max dt in plans'),
    ('played.steps_over_late_update', '  after a late CM update'),
    ('played.fit_residual_rad', 'JTC vs plans, rad'),
    ('controller.late_takeovers', 'late takeovers'),
    ('controller.plans_seen_late', 'states on an older plan'),
    ('controller.taken_over_from_played_plan', 'taken over from it'),
    ('driver_view.gaps', 'lost joint states'),
)


def _get(result, dotted):
    value = result
    for part in dotted.split('.'):
        value = value.get(part) if isinstance(value, dict) else None
    return value


def mock_table(result: dict) -> list:
    runs = result['runs']
    machine = result['machine']
    lines = [f'controller against ros2_control mock hardware at {1.0 / PERIOD:g} Hz '
             f'({machine["rmw"]}, Python {machine["python"]}, {machine["cpu"]}, '
             f'{machine["cores"]} cores)',
             f'{"":<28}' + ''.join(f'{run["label"]:>18}' for run in runs)]
    for key, label in MOCK_ROWS:
        cells = []
        for run in runs:
            value = _get(run, key)
            cells.append(f'{value:>18.4g}' if isinstance(value, (int, float)) else
                         f'{str(value):>18}')
        lines.append(f'{label:<28}' + ''.join(cells))
    return lines


def main_mock(args, machine, result) -> int:
    result['runs'] = []
    failures = 0
    for hog in args.hog:
        hog_process = start_hog() if hog else None
        try:
            time.sleep(1.0 if hog else 0.0)
            empty = run_empty(args.empty_duration, args.domain_id)
            if args.echo:
                print(f'echo{" +hog" if hog else ""}: the position chain without a step',
                      file=sys.stderr, flush=True)
                run = run_echo(args.domain_id, args.echo_duration, args.out / 'logs')
                run.update(label=f'echo{" +hog" if hog else ""}', hog=bool(hog))
                result['runs'].append(run)
            for repeat in range(args.repeat):
                for interface in args.interface:
                    for faults in args.faults:
                        for trigger in args.trigger:
                            label = (f'{interface[:4]} {trigger[:5]}{" +hog" if hog else ""}'
                                     f'{" +faults" if faults else ""}')
                            print(f'{label}: pick-and-place on the mock hardware',
                                  file=sys.stderr, flush=True)
                            log = args.out / 'logs' / (
                                label.replace(' +', '-').replace(' ', '-') + f'-{repeat}.log')
                            run = run_mock(trigger, args.domain_id, args.duration,
                                           args.launch_argument, args.manager_priority,
                                           interface, FAULTS if faults else None, log)
                            run.update(label=label, hog=bool(hog), repeat=repeat,
                                       empty_cpu_share_percent=empty['cpu_share_percent'],
                                       empty=empty)
                            failures += not run['all_goals']
                            result['runs'].append(run)
        finally:
            stop(hog_process, signal.SIGTERM)
    machine['load_average_end'] = _load()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'bench_ros.json').write_text(json.dumps(result, indent=2) + '\n')
    print('\n'.join(mock_table(result)))
    print(f'\nwrote {args.out / "bench_ros.json"}')
    return 1 if failures else 0


def _load():
    from ..bench.machine import load_average

    return load_average()


def _mock_available() -> bool:
    try:
        from ament_index_python.packages import get_package_share_directory

        get_package_share_directory('controller_manager')
        get_package_share_directory('ur_description')
    except (ImportError, LookupError):
        return False
    return shutil.which('xacro') is not None and shutil.which('ros2') is not None


def _parameter(text: str):
    """``NAME:=VALUE`` as a (name, value) pair, the value parsed as YAML (``0.0``: a float)."""
    import yaml

    name, sep, value = text.partition(':=')
    if not sep or not name:
        raise SystemExit(f'--parameter {text!r}: expected NAME:=VALUE')
    return name, yaml.safe_load(value)


def fill_alternatives(calls: int = 20000) -> dict:
    """p50/p99 (us) of the ways to put six floats into a ``Float64MultiArray``.

    With the field checks (``ROS_PYTHON_CHECK_FIELDS=1``, as the node tests run) and without:
    ``tolist()`` through the ``data`` setter, an ``array.array`` from the array's bytes through
    the setter, a numpy array through the setter (without checks only: the checks refuse it),
    and an in-place copy into a preallocated ``array.array`` through a numpy view of it
    (:class:`~joint_limits_qp.ros.conversions.Float64Message`, the node's way: no setter, no
    allocation).
    """
    import array

    from std_msgs.msg import Float64MultiArray

    from .conversions import Float64Message

    values = np.linspace(-1.0, 1.0, 6)
    clock = time.perf_counter_ns

    def timed(call):
        times = []
        for _ in range(calls):
            start = clock()
            call()
            times.append(clock() - start)
        p50, p99 = np.percentile(np.asarray(times, dtype=float) * 1e-3, (50.0, 99.0))
        return {'p50_us': float(p50), 'p99_us': float(p99)}

    out = {}
    for checks in (True, False):
        msg = Float64MultiArray(check_fields=checks)
        label = 'checks' if checks else 'no checks'
        out[f'tolist + setter ({label})'] = timed(lambda m=msg: setattr(m, 'data',
                                                                     values.tolist()))
        out[f'array.array + setter ({label})'] = timed(
            lambda m=msg: setattr(m, 'data', array.array('d', values.tobytes())))
        if not checks:
            out['ndarray + setter (no checks)'] = timed(lambda m=msg: setattr(m, 'data', values))
    preallocated = Float64Message(6)
    out['preallocated, in place'] = timed(lambda: preallocated.fill(values))
    return out


def fills_table(fills: dict) -> list:
    lines = [f'{"Float64MultiArray fill, 6 values":<40}{"p50 us":>9}{"p99 us":>9}']
    for label, row in fills.items():
        lines.append(f'{label:<40}{row["p50_us"]:>9.2f}{row["p99_us"]:>9.2f}')
    return lines


def add_arguments(parser: argparse.ArgumentParser):
    """The command's options (``python -m joint_limits_qp bench-node``)."""
    parser.add_argument('--out', type=Path, default=Path('out/bench'))
    parser.add_argument('--hardware', choices=('mock', 'fake', 'auto'), default='auto',
                        help='mock: ros2_control mock hardware via ur5e_mock.launch.py; fake: '
                             'the fake_hardware node (auto: mock where controller_manager '
                             'is installed)')
    parser.add_argument('--trigger', nargs='+', choices=('joint_state', 'timer'),
                        default=['joint_state', 'timer'],
                        help='step triggers to run (mock; default both)')
    parser.add_argument('--hog', nargs='+', type=int, choices=(0, 1), default=[0, 1],
                        help='without (0) and with (1) a busy loop on core 0 (mock)')
    parser.add_argument('--interface', nargs='+', choices=('position', 'trajectory'),
                        default=['position', 'trajectory'],
                        help='command interfaces to run (mock; default both)')
    parser.add_argument('--faults', nargs='+', type=int, choices=(0, 1), default=[0],
                        help="without (0) and with (1) faults at the controller's output: "
                             'every 20th command 5 ms late, 1 %% lost, one 100 ms stall '
                             '(mock; default 0)')
    parser.add_argument('--echo', action='store_true',
                        help='also the echo node (mock): each joint state answered with a '
                             'position, no step: the floor of the position chain')
    parser.add_argument('--echo-duration', type=float, default=20.0,
                        help='run of the echo node, s (default 20)')
    parser.add_argument('--repeat', type=int, default=1, help='runs of each (mock)')
    parser.add_argument('--launch-argument', action='append', default=[],
                        metavar='NAME:=VALUE',
                        help='more arguments of ur5e_mock.launch.py (mock; repeatable)')
    parser.add_argument('--manager-priority', type=int, default=0, metavar='N',
                        help="also run the controller manager's other threads (its executor, "
                             'which receives the commands, and the publishers) SCHED_FIFO at N '
                             '(mock; needs the permission; default 0: as started)')
    parser.add_argument('--duration', type=float, default=120.0,
                        help='longest run of the controller, s (default 120; a run ends when '
                             'the goals are done)')
    parser.add_argument('--empty-duration', type=float, default=10.0,
                        help='run of the empty-callback node, s (default 10)')
    parser.add_argument('--config', type=Path, default=ROOT / 'config' / 'ur5e.yaml')
    parser.add_argument('--breakdown', action='store_true',
                        help='fake: time each part of the step path (the loop step, the '
                             'conversion, each publish, the bookkeeping) and the ways to fill '
                             'a Float64MultiArray')
    parser.add_argument('--parameter', action='append', default=[], metavar='NAME:=VALUE',
                        help='fake: a parameter of the controller in this process '
                             '(bounds_rate:=0.0; repeatable)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='DDS domain (default: ROS_DOMAIN_ID, else a random one in 0-101)')


def _interrupt_on_sigterm():
    """SIGTERM (``kill``, ``timeout``) ends the run as Ctrl-C does, through the ``finally``s.

    Without it the launched nodes outlived a killed bench and, on the same DDS domain,
    published into the next run (seen: a stray controller's plans and diagnostics mixed in).
    """
    def interrupt(signum, frame):
        raise KeyboardInterrupt(f'signal {signum}')

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, interrupt)


def run(args) -> int:
    """Run the benchmark (see the module)."""
    from ..bench.machine import cpu_model

    _interrupt_on_sigterm()

    if args.domain_id is None:
        env = os.environ.get('ROS_DOMAIN_ID', '')
        args.domain_id = int(env) if env.isdigit() else random.randint(0, 101)
    hardware = args.hardware
    if args.breakdown and hardware != 'fake':
        hardware = 'fake'    # the breakdown times the controller in this process
    if hardware == 'auto':
        hardware = 'mock' if _mock_available() else 'fake'
    machine = {'cpu': cpu_model(), 'cores': os.cpu_count(),
               'python': platform.python_version(),
               'rmw': os.environ.get('RMW_IMPLEMENTATION', 'default'),
               'ros_distro': os.environ.get('ROS_DISTRO'),
               'load_average_start': _load()}
    result = {'command': 'python -m joint_limits_qp bench-node ' + ' '.join(sys.argv[2:]),
              'hardware': hardware, 'domain_id': args.domain_id, 'machine': machine}
    if hardware == 'mock':
        return main_mock(args, machine, result)
    print(f'empty-callback node, {args.empty_duration:g} s', file=sys.stderr, flush=True)
    result['empty'] = run_empty(args.empty_duration, args.domain_id)
    print('controller node with fake_hardware and pick_and_place', file=sys.stderr,
          flush=True)
    result['controller'] = run_controller(
        args.duration, args.domain_id, args.config, breakdown=args.breakdown,
        parameters=[_parameter(text) for text in args.parameter], log_dir=args.out / 'logs')
    if args.breakdown:
        result['fills'] = fill_alternatives()
    machine['load_average_end'] = _load()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'bench_ros.json').write_text(json.dumps(result, indent=2) + '\n')
    print('\n'.join(table(result)))
    if args.breakdown:
        print()
        print('\n'.join(breakdown_table(result['controller'])))
        print()
        print('\n'.join(fills_table(result['fills'])))
    print(f'\nwrote {args.out / "bench_ros.json"}')
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
