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

"""The inputs the benchmarks time: closed-loop runs that record what each part of a step saw.

The UR5e runs the pick-and-place of Section 4 (``config/ur5e.yaml``: home, pick,
intermediate, place, home, over and over) against the fake hardware at 500 Hz; the longer
serial chains (:func:`~joint_limits_qp.motion.model.serial_chain`) go back and forth between two
poses; the joint-space problems of ``n`` joints track targets that switch every second, some
beyond the limits, so that the bounds are active for part of the run. Each run times the whole
step as the ROS node calls it and records, per step, what the parts of the step received (the
commanded state, the Cartesian reference, the QP's matrices), so that each part can then be
timed alone on exactly the same inputs, in the same order (warm starts included).

The joint states reach the loop as the ROS node gets them: a ``sensor_msgs/msg/JointState``
object with the message's fields (``header.stamp.sec``, ``name``, ``position``...), float64
sequences as ``array.array('d')`` as rclpy delivers them, converted with
:func:`~joint_limits_qp.interfaces.messages.joint_state_from_msg` inside the timed step.
"""

from array import array
import dataclasses
import math
import time
from types import SimpleNamespace
from typing import List, NamedTuple, Optional, Sequence

import numpy as np

from ..control_loop import ControlLoop
from ..harness.fake_hardware import FakeHardware
from ..interfaces.messages import joint_state_from_msg
from ..interfaces.state import JointStateSample, PoseGoal
from ..limits import JointLimits, make
from ..motion.integration import integrate
from ..motion.qp import clip_solution, joint_space_reference


def joint_state_message(sample: JointStateSample, frame_id: str = '') -> SimpleNamespace:
    """A ``sensor_msgs/msg/JointState``-shaped object of ``sample``, as rclpy delivers it."""
    sec, nanosec = divmod(round(sample.stamp * 1e9), 1_000_000_000)
    header = SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec),
                             frame_id=frame_id)
    velocity = array('d') if sample.velocity is None else array('d', sample.velocity)
    return SimpleNamespace(header=header, name=list(sample.names),
                           position=array('d', sample.position), velocity=velocity,
                           effort=array('d'))


class _RecordingQP:
    """Forwards to a :class:`~joint_limits_qp.motion.qp.BoxQP` and keeps a copy of each problem."""

    def __init__(self, qp, limit):
        self._qp = qp
        self._limit = limit
        self.problems = []

    def solve(self, H, g, lower, upper):
        if len(self.problems) < self._limit:
            self.problems.append((H.copy(), g.copy(), lower.copy(), upper.copy()))
        return self._qp.solve(H, g, lower, upper)


class LoopRun(NamedTuple):
    """A closed-loop run: the timed steps and what the parts of each step received.

    Attributes:
        step_ns: wall time of each step (conversion + ``ControlLoop.step``), ns.
        step_cpu_ns: the thread's CPU time of each step, ns (the wall time less preemption).
        t: the step times, s.
        q, dq: the commanded state each step started from (where the bounds, the kinematics
            and the QP were evaluated).
        points: the Cartesian reference each step tracked.
        lower, upper: the bounds each step reported.
        messages: the first joint-state messages (for timing the conversion alone).
        goals_sent, goals_reached: goal counts over the run.
        statuses: how many steps had each status.
        warnings: steps with at least one warning.
        command, velocity, acceleration: what each step commanded (``q_cmd``, ``dq_cmd`` after
            the step, and its ``ddq``), for the limits report.
    """

    step_ns: np.ndarray
    step_cpu_ns: np.ndarray
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    points: list
    lower: np.ndarray
    upper: np.ndarray
    messages: list
    goals_sent: int
    goals_reached: int
    statuses: dict
    warnings: int
    command: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __len__(self):
        return self.t.shape[0]


def run_loop(loop: ControlLoop, hardware: FakeHardware, goals: Sequence[PoseGoal], steps: int,
             goal_timeout: float, settle_time: float, keep_messages: int = 2000,
             once: bool = False) -> LoopRun:
    """Step ``loop`` against ``hardware`` for ``steps`` ticks, cycling through ``goals``.

    A goal is sent once the previous one has been reached for ``settle_time`` s, or after
    ``goal_timeout`` s, as :meth:`~joint_limits_qp.sim.closed_loop.Simulator.run_goals` does.
    With ``once`` the run ends when the last goal is done (``steps`` is then a cap).
    """
    n = loop.n
    dt = loop.dt
    step_ns = np.empty(steps, dtype=np.int64)
    step_cpu_ns = np.empty(steps, dtype=np.int64)
    times = np.empty(steps)
    q_in = np.full((steps, n), math.nan)
    dq_in = np.full((steps, n), math.nan)
    lower = np.full((steps, n), math.nan)
    upper = np.full((steps, n), math.nan)
    commanded = {name: np.full((steps, n), math.nan) for name in ('q', 'dq', 'ddq')}
    points: List[Optional[object]] = []
    messages = []
    statuses = {}
    warnings = 0
    goals_sent = goals_reached = 0
    goal_index = 0
    pending: Optional[PoseGoal] = goals[0] if goals else None
    sent_at = 0.0
    reached_at = None
    wall = time.perf_counter_ns
    cpu = time.thread_time_ns
    done = steps
    for k in range(steps):
        t = k * dt
        msg = joint_state_message(hardware.joint_state(t))
        if len(messages) < keep_messages:
            messages.append(msg)
        state = loop.commanded_state
        goal = None
        if pending is not None:
            goal = PoseGoal(t, pending.frame_id, pending.position, pending.quaternion_xyzw)
            pending = None
            goals_sent += 1
            sent_at = t
            reached_at = None
        start_cpu = cpu()
        start = wall()
        result = loop.step(t, joint_state_from_msg(msg), goal)
        end = wall()
        end_cpu = cpu()
        step_ns[k] = end - start
        step_cpu_ns[k] = end_cpu - start_cpu
        times[k] = t
        if state is not None:
            q_in[k], dq_in[k] = state
        # The reference the step tracked: sampling it again at t gives the same point.
        reference = loop._reference
        points.append(None if reference is None else reference.sample(t))
        if result.lower is not None:
            lower[k], upper[k] = result.lower, result.upper
        statuses[result.status] = statuses.get(result.status, 0) + 1
        warnings += bool(result.warnings)
        if result.command is not None:
            hardware.command(result.command)
            commanded['q'][k] = result.command
            commanded['dq'][k] = result.velocity
            commanded['ddq'][k] = result.acceleration
        hardware.step()
        if not goals:
            continue
        if result.goal_reached:
            if reached_at is None:
                reached_at = t
                goals_reached += 1
            done_with_goal = t - reached_at >= settle_time
        else:
            done_with_goal = t - sent_at >= goal_timeout
        if done_with_goal:
            if once and goals_sent == len(goals):
                done = k + 1
                break
            goal_index = (goal_index + 1) % len(goals)
            pending = goals[goal_index]
    return LoopRun(step_ns[:done], step_cpu_ns[:done], times[:done], q_in[:done],
                   dq_in[:done], points[:done], lower[:done], upper[:done], messages,
                   goals_sent, goals_reached, statuses, warnings, commanded['q'][:done],
                   commanded['dq'][:done], commanded['ddq'][:done])


def ur5e_setup(config_path=None, method=None):
    """The UR5e loop, its fake hardware and the pick-and-place goals, from the configuration.

    Returns:
        ``(config, loop, hardware, goals, task)``.
    """
    from ..config import load_config, load_fake_hardware_config, load_task_config

    overrides = [] if method is None else [('controller', 'method', method)]
    config = load_config(config_path, overrides)
    hardware_config = load_fake_hardware_config(config_path)
    task = load_task_config(config_path)
    loop = ControlLoop.from_config(config)
    hardware = FakeHardware.from_config(hardware_config, dt=config.dt)
    goals = [PoseGoal(0.0, task.frame_id, w.position, w.quaternion_xyzw)
             for w in task.waypoints]
    return config, loop, hardware, goals, task


def chain_setup(n: int, dt: float = 0.002, ddq_max: float = 10.0):
    """An ``n``-DoF :func:`~.motion.model.serial_chain` loop, hardware and two goals.

    The chain starts bent (every joint at 0.5 rad, away from the stretched singularity) and is
    sent to the pose of a second bent configuration and back. Its position limits are +-2 rad,
    so that the bounds are computed against limits the arm can reach.
    """
    from ..motion.model import serial_chain

    model = serial_chain(n, q_limit=2.0)
    names = model.joint_names
    limits = JointLimits(q_min=model.q_min, q_max=model.q_max, dq_max=model.dq_max,
                         ddq_max=ddq_max, names=names)
    loop = ControlLoop(model, limits, dt, method='invariance', method_params={'p': 2.0})
    start = np.full(n, 0.5)
    other = start + np.where(np.arange(n) % 2 == 0, 0.4, -0.3)
    goals = []
    for q in (other, start):
        pose = model.pose(q)
        quaternion = _quaternion_xyzw(pose.rotation)
        goals.append(PoseGoal(0.0, model.base_frame, pose.translation.copy(), quaternion))
    hardware = FakeHardware(names, start, dt)
    return loop, hardware, goals


def _quaternion_xyzw(rotation) -> np.ndarray:
    import pinocchio as pin

    quaternion = pin.Quaternion(rotation)
    return np.array([quaternion.x, quaternion.y, quaternion.z, quaternion.w])


def record_qp_problems(model, gains, regularisation, run: LoopRun, dt: float, method: str,
                       params: dict, limits: JointLimits, count: int):
    """The box QPs of the first ``count`` steps of ``run``, as the Cartesian step builds them.

    The Cartesian step is replayed (bounds, (31)-(32), integration) on the recorded states
    with a controller whose QP keeps a copy of each ``(H, g, lower, upper)``.
    """
    from ..motion.cartesian import CartesianController

    controller = CartesianController(model, gains, regularisation)
    recorder = _RecordingQP(controller._qp, count)
    controller._qp = recorder
    bounds = make(method, limits, dt, **params)
    for q, dq, point in cartesian_inputs(run)[:count]:
        lower, upper = bounds.bounds(q, dq)
        solution = controller.solve(q, dq, point, lower, upper)
        integrate(q, dq, solution.ddq, dt)
    return recorder.problems


def cartesian_inputs(run: LoopRun) -> list:
    """``(q, dq, point)`` of every step of ``run`` that solved the Cartesian QP."""
    return [(run.q[k], run.dq[k], run.points[k]) for k in range(len(run.points))
            if run.points[k] is not None and np.isfinite(run.q[k, 0])]


def previous_accelerations(run: LoopRun) -> list:
    """The acceleration commanded before each step of :func:`cartesian_inputs` (0 at first)."""
    zero = np.zeros(run.q.shape[1])
    return [np.nan_to_num(run.acceleration[k - 1]) if k else zero
            for k in range(len(run.points))
            if run.points[k] is not None and np.isfinite(run.q[k, 0])]


class JointSpaceRun(NamedTuple):
    """A joint-space closed loop of ``n`` joints: states, references and bounds per step."""

    limits: JointLimits
    q: np.ndarray
    dq: np.ndarray
    reference: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    ddq_prev: Optional[np.ndarray] = None


def random_limits(n: int, seed: int = 0) -> JointLimits:
    """Limits of ``n`` joints drawn once from a seeded generator (UR5e-like magnitudes)."""
    rng = np.random.default_rng(seed)
    return JointLimits(q_min=rng.uniform(-3.0, -1.0, n), q_max=rng.uniform(1.0, 3.0, n),
                       dq_max=rng.uniform(1.0, 3.2, n), ddq_max=rng.uniform(5.0, 20.0, n))


def run_joint_space(n: int, steps: int, dt: float = 0.002, seed: int = 0,
                    method: str = 'invariance', params: Optional[dict] = None,
                    jerk_per_acceleration: Optional[float] = None) -> JointSpaceRun:
    """The joint-space task of eqs. (28)-(29) for ``n`` joints, closed in form (clipping).

    Targets switch every second, uniformly over 1.3 times the position range, so that about a
    quarter of them lie beyond a limit; gains ``K = 100``, ``D = 20``. With
    ``jerk_per_acceleration`` the limits get ``dddq_max = jerk_per_acceleration * ddq_max``
    and the bounds the previous acceleration (recorded as ``ddq_prev``).
    """
    rng = np.random.default_rng(seed + 1)
    limits = random_limits(n, seed)
    if jerk_per_acceleration is not None:
        limits = dataclasses.replace(limits, dddq_max=jerk_per_acceleration * limits.ddq_max)
    bounds = make(method, limits, dt, **({'p': 2.0} if params is None else params))
    middle = 0.5 * (limits.q_min + limits.q_max)
    half = 0.5 * (limits.q_max - limits.q_min)
    q = middle.copy()
    dq = np.zeros(n)
    ddq = np.zeros(n)
    names = ('q', 'dq', 'reference', 'lower', 'upper', 'ddq_prev')
    arrays = {name: np.empty((steps, n)) for name in names}
    switch = max(1, round(1.0 / dt))
    target = middle
    for k in range(steps):
        if k % switch == 0:
            target = middle + 1.3 * half * rng.uniform(-1.0, 1.0, n)
        lower, upper = bounds.bounds(q, dq, ddq)
        reference = joint_space_reference(target, q, dq, 100.0, 20.0)
        arrays['q'][k], arrays['dq'][k], arrays['ddq_prev'][k] = q, dq, ddq
        arrays['reference'][k], arrays['lower'][k], arrays['upper'][k] = reference, lower, upper
        ddq = clip_solution(reference, lower, upper)
        q, dq = integrate(q, dq, ddq, dt)
    return JointSpaceRun(limits, **arrays)


__all__ = ['JointSpaceRun', 'LoopRun', 'cartesian_inputs', 'chain_setup', 'previous_accelerations',
           'joint_state_message', 'random_limits', 'record_qp_problems', 'run_joint_space',
           'run_loop', 'ur5e_setup']
