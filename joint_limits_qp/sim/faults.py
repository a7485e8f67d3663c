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

"""``sim faults``: faults injected between the controller and the fake hardware, and what they do.

Every case runs the closed loop of :class:`~joint_limits_qp.sim.closed_loop.Simulator` (the
control loop on the fake hardware, 500 Hz) with a :class:`FaultyLink` between them, the wires
where the faults happen: the joint states on their way to the controller, the commands on their
way to the hardware. The *drive* that most cases share sends the tool to a pose whose joint
solution lies 0.3 rad beyond ``shoulder_lift_joint``'s upper limit (0.15 rad), with the goal
splines sped up (1 m/s, 2 rad/s) so that the joint arrives at 2.4 rad/s and must brake at its
full deceleration to stop at the limit; the faults start at the *worst moment*: the first tick
of that fault-free drive at which the joint's stopping distance reaches 95 % of its distance to
the limit (full speed, next to the limit). After the fault (and 0.3 s), once the arm has come
to rest (every commanded speed below 0.05 rad/s; at most 3 s), the tool is sent home; the case
has *recovered* when it gets there within 4 s.

The cases (:data:`CASES`): joint states that stop arriving (``stale``), arrive late (``late``,
``lag``), read a huge finite value (``huge_state``), jump (``jump``, an encoder glitch), contain
NaN (``nan``) or lack a joint (``missing_joint``); starting outside the position limits
(``start_outside``, ``start_outside_moving_out``) or at a limit with velocity towards it
(``start_at_limit_moving``); an unreachable goal, a goal at 2e153 m, a goal in the wrong frame,
a goal that changes at every step or every third (``goal_stream``); the method or the gains
switched at the worst moment; commands dropped between the controller and the hardware, or late
for their update (``late_ticks``: the hardware holds, then applies the newest); a virtual wall
added live 1 mm in front of the tool moving at full speed (``wall_live``: not viable, so the
wall's row brakes along its normal as hard as the joint bounds allow, its slack used and
reported, and the joint limits still win); a box appearing 10 cm in front of the moving wrist
(``obstacle_appearing``: collision rows against it from that step on, not viable either, the
rows brake as hard as the joint bounds allow, the distances and the slack reported).

Each case gives (:class:`CaseResult`): the largest excursion of the hardware's positions past
the position limits; the largest commanded velocity and acceleration relative to their limits
(and those implied by the commands' finite differences, which show re-synchronisation jumps);
re-synchronisations; whether it recovered; the warnings the user saw, counted by kind, and the
loop's status changes. A case *passes* (for a method that guarantees the limits) when a viable
start never leaves the position limits by more than 1e-6 rad, or when a start outside them
comes back inside without exceeding the velocity and acceleration limits (and, moving towards
the limit, without going further than braking at the acceleration limit must).

``--command-interface trajectory`` runs the cases with the loop streaming plans
(:mod:`joint_limits_qp.streaming`) to the fake joint_trajectory_controller: a dropped or late
plan is played on along the last one instead of held.

Outputs in ``--out DIR``: ``faults.json`` (every case and method) and a table on stdout.
"""

import argparse
from collections import Counter, deque
from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import re
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from .closed_loop import Simulator
from ..cli import add_config_arguments
from ..config import load_config, load_fake_hardware_config
from ..control_loop import ControlLoop
from ..errors import InvalidParameterError
from ..harness.fake_hardware import FakeHardware, symmetric_limits
from ..harness.metrics import peak_abs_ratio
from ..interfaces.state import JointStateSample, PoseGoal
from ..limits import make, METHODS
from ..motion.model import RobotModel

FAULTS_NAME = 'faults.json'

#: The methods run by default: the two that guarantee the limits, then the configured default.
DEFAULT_METHODS = (('invariance', {'p': 1.0}), ('viability', {}), ('invariance', {'p': 2.0}))

#: Settings of the drive: fast splines, so that the joint reaches 2.4 rad/s at its limit.
DRIVE_OVERRIDES = ('trajectory.linear_speed=1.0', 'trajectory.angular_speed=2.0',
                   'trajectory.min_duration=0.3')

#: The joint driven into its limit, and how far beyond the limit the drive's goal lies.
DRIVEN_JOINT = 'shoulder_lift_joint'
BEYOND = 0.3

#: Position tolerance of the guarantee, rad.
POSITION_TOLERANCE = 1e-6

#: Relative tolerance on the velocity and acceleration limits (rounding).
RATE_TOLERANCE = 1e-9

#: How far in front of the moving tool ``wall_live`` puts its wall, m.
WALL_AHEAD = 1e-3

#: How far in front of the moving wrist ``obstacle_appearing`` puts its box (the distance of
#: the wrist's capsule to it), m, and the box's size.
OBSTACLE_AHEAD = 0.1
OBSTACLE_SIZE = (0.2, 0.2, 0.2)
OBSTACLE_NAME = 'appeared_box'
#: The links of the collision model kept from the box.
OBSTACLE_LINKS = ('forearm_link', 'wrist_1_link', 'wrist_2_link', 'wrist_3_link')


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument('--out', type=Path, default=Path('out/faults'),
                        help='output folder for faults.json (default: out/faults)')
    add_config_arguments(parser, "override a parameter (repeatable), applied after the drive's "
                                 f'own: {" ".join(DRIVE_OVERRIDES)}')
    parser.add_argument('--method', dest='methods', action='append', default=[],
                        metavar='NAME[:KEY=VALUE,...]',
                        help='a method to run, e.g. invariance:p=1 (repeatable); default: '
                             'invariance:p=1, viability, invariance:p=2')
    parser.add_argument('--case', dest='cases', action='append', default=[],
                        metavar='NAME', help='run only this case (repeatable); one of '
                        + ', '.join(CASES))
    parser.add_argument('--command-interface', choices=('position', 'trajectory'),
                        default='position',
                        help='position (the default) or trajectory: the loop streams plans to '
                             'the fake joint_trajectory_controller, the same faults on the way')


def parse_method(text: str) -> Tuple[str, Dict[str, float]]:
    """``NAME[:KEY=VALUE,...]`` -> ``(name, params)``; values are numbers.

    Raises:
        InvalidParameterError: a parameter that is not ``KEY=NUMBER``.
    """
    name, _, rest = text.partition(':')
    params = {}
    for item in filter(None, (part.strip() for part in rest.split(','))):
        key, equals, value = item.partition('=')
        try:
            if not equals:
                raise ValueError
            params[key.strip()] = float(value)
        except ValueError:
            raise InvalidParameterError(
                f'method {text!r}: parameter {item!r} must be KEY=NUMBER') from None
    return name.strip(), params


def method_label(name: str, params: Dict[str, float]) -> str:
    """``invariance(p=1)``; the bare name without parameters."""
    if not params:
        return name
    return f'{name}(' + ', '.join(f'{k}={v:g}' for k, v in params.items()) + ')'


class FaultyLink:
    """The wires between :class:`~joint_limits_qp.harness.fake_hardware.FakeHardware` and the loop.

    It stands in for the hardware in the :class:`~joint_limits_qp.sim.closed_loop.Simulator`
    (same ``joint_names``, ``dt``, ``joint_state``, ``command``, ``step``, ``position``,
    ``velocity``) and applies the faults on the way: ``measurement(k, sample, history)``
    replaces the joint state of tick ``k`` (``None``: nothing arrived; ``history`` holds the
    true samples, newest last), ``drop(k)`` says whether the command of tick ``k`` is lost,
    ``late(k)`` whether it reaches the hardware only after the hardware's update of tick ``k``
    (applied at the next update, unless a newer command arrives before it: newest wins). The
    plans of the trajectory interface (:meth:`plan`) take the same faults.
    """

    def __init__(self, hardware, history: int = 256):
        self.hardware = hardware
        self.joint_names = hardware.joint_names
        self.dt = hardware.dt
        self.k = 0
        self.measurement: Optional[Callable] = None
        self.drop: Optional[Callable[[int], bool]] = None
        self.late: Optional[Callable[[int], bool]] = None
        self.history = deque(maxlen=history)
        self.dropped = 0
        self.delayed = 0
        self._late_command = None

    @property
    def command_interface(self) -> str:
        return self.hardware.command_interface

    @property
    def position(self):
        return self.hardware.position

    @property
    def velocity(self):
        return self.hardware.velocity

    def joint_state(self, stamp: float):
        sample = self.hardware.joint_state(stamp)
        self.history.append(sample)
        if self.measurement is None:
            return sample
        return self.measurement(self.k, sample, self.history)

    def command(self, positions) -> bool:
        return self._send(positions, self.hardware.command)

    def plan(self, plan) -> bool:
        return self._send(plan, self.hardware.plan)

    def _send(self, message, deliver) -> bool:
        if self.drop is not None and self.drop(self.k):
            self.dropped += 1
            return False
        if self.late is not None and self.late(self.k):
            self.delayed += 1
            self._late_command = (message, deliver)
            return True
        return deliver(message)

    def step(self) -> bool:
        self.k += 1
        applied = self.hardware.step()
        if self._late_command is not None:   # arrives after the update: pending for the next
            message, deliver = self._late_command
            deliver(message)
            self._late_command = None
        return applied


@dataclass
class CaseResult:
    """What one case did with one method (see the module for the criteria).

    Attributes:
        case: the case's name.
        method: the method's label, e.g. ``invariance(p=1)``.
        guarantees_limits: whether the method guarantees the limits (the pass criterion
            applies).
        viable_start: whether the starting state was viable.
        fault_at_s: when the fault began (s), ``None`` for the start cases.
        max_violation_rad: largest excursion of the hardware past a position limit.
        max_violation_joint: the joint of that excursion (``''`` when none).
        initial_violation_rad: the excursion at the start.
        unavoidable_violation_rad: for a start moving towards or past a limit, the excursion
            that braking at the acceleration limit gives at best.
        returned_inside_s: when every joint was back inside its limits for good (start cases).
        max_velocity_ratio: largest commanded ``|dq| / dq_max``.
        max_acceleration_ratio: largest commanded ``|ddq| / ddq_max``.
        command_velocity_ratio: largest ``|q_k - q_{k-1}| / (dt dq_max)`` of the commands.
        command_acceleration_ratio: largest ``|q_{k+1} - 2 q_k + q_{k-1}| / (dt^2 ddq_max)``.
        hardware_velocity_ratio: the same velocity ratio of the hardware's positions.
        resyncs: re-synchronisations of the commanded state to the measurement.
        commands_dropped: commands lost on the way.
        recovered: the goal sent after the fault was reached.
        recovery: what happened, in words.
        warnings: ``{kind: count}`` of the warnings (numbers replaced by ``#``).
        first_warnings: the first full message of each kind.
        statuses: ``[t, status]`` at each change of the loop's status.
        passed: the guarantee held (``None`` for methods that do not guarantee it).
        duration_s: simulated time.
        driver_view: the driver's view of the positions the fake hardware applied at its
            updates (:meth:`~joint_limits_qp.harness.driver_view.DriverView.as_dict`; against the
            velocity and acceleration limits, relative tolerance 1e-6).
        slack_steps: steps whose QP used the slack of a constraint row (``wall_live``,
            ``obstacle_appearing``).
        wall: ``wall_live`` only: ``speed_mps`` (the tool's speed towards the wall when it
            appeared), ``ahead_m``, ``penetration_m`` (how far the tool went past it, from the
            hardware's positions), ``braking_mps2`` (the mean deceleration along the normal
            until the tool stopped), ``behind_at_end`` (back on the allowed side).
        obstacle: ``obstacle_appearing`` only: ``speed_mps`` (the tool's speed when the box
            appeared), ``distance_m`` (the closest pair's distance then), ``pair``,
            ``approach_mps`` (that pair's approach speed then), ``min_distance_m`` (``d_min``
            of the rows), ``needed_mps2`` (the constant deceleration that would stop that
            approach at ``d_min``), ``least_distance_m`` and ``least_pair`` (the least distance
            of any pair afterwards, coal on the hardware's positions; negative: penetration
            depth), ``stopped_after_s`` (when the
            closest pair stopped approaching), ``braking_mps2`` (the mean deceleration of the
            approach until then), ``slack_steps``, ``clear_at_end`` (every pair at least
            ``d_min`` away at the end).
    """

    case: str
    method: str
    guarantees_limits: bool
    viable_start: bool
    fault_at_s: Optional[float]
    max_violation_rad: float
    max_violation_joint: str
    initial_violation_rad: float
    unavoidable_violation_rad: float
    returned_inside_s: Optional[float]
    max_velocity_ratio: float
    max_acceleration_ratio: float
    command_velocity_ratio: float
    command_acceleration_ratio: float
    hardware_velocity_ratio: float
    resyncs: int
    commands_dropped: int
    recovered: bool
    recovery: str
    warnings: Dict[str, int] = field(default_factory=dict)
    first_warnings: Dict[str, str] = field(default_factory=dict)
    statuses: List[Tuple[float, str]] = field(default_factory=list)
    passed: Optional[bool] = None
    duration_s: float = 0.0
    driver_view: Dict = field(default_factory=dict)
    slack_steps: int = 0
    wall: Optional[Dict] = None
    obstacle: Optional[Dict] = None


_NUMBER = re.compile(r'(?<![\w.])[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?(?![\w.])|\bnan\b|\binf\b',
                     re.IGNORECASE)


def warning_kind(message: str) -> str:
    """A warning without its numbers and values: what is counted as one kind."""
    text = re.sub(r'\[[^\]]*\]|\{[^}]*\}', '[...]', message)
    return _NUMBER.sub('#', text)


class _Run:
    """One case with one method: the simulator on a faulty link, and what it records."""

    def __init__(self, scenario: 'FaultScenario', method, q0, dq0=None):
        config = scenario.config_for(method)
        self.config = config
        self.limits = config.limits
        self.loop = ControlLoop.from_config(config, model=scenario.model)
        dq_max, ddq_max = symmetric_limits(config.limits)
        hardware = FakeHardware(config.joint_names, q0, config.dt, initial_velocities=dq0,
                                dq_max=dq_max, ddq_max=ddq_max,
                                command_interface=scenario.command_interface)
        self.link = FaultyLink(hardware)
        self.simulator = Simulator(self.loop, self.link)
        self.dt = config.dt
        self.q0 = np.array(q0, dtype=float)
        self.dq0 = np.zeros_like(self.q0) if dq0 is None else np.array(dq0, dtype=float)
        self.q: List = []
        self.commands: List = []
        self.velocities: List = []
        self.accelerations: List = []
        self.warnings: Counter = Counter()
        self.first_warnings: Dict[str, str] = {}
        self.statuses: List[Tuple[float, str]] = []

    @property
    def k(self) -> int:
        return self.simulator.k

    @property
    def t(self) -> float:
        return self.simulator.t

    def tick(self, goal=None):
        result = self.simulator.tick(goal)
        self.q.append(self.link.position.copy())
        if result.command is not None:
            self.commands.append(result.command.copy())
            self.velocities.append(result.velocity.copy())
            self.accelerations.append(result.acceleration.copy())
        for message in result.warnings:
            kind = warning_kind(message)
            self.warnings[kind] += 1
            self.first_warnings.setdefault(kind, message)
        if not self.statuses or self.statuses[-1][1] != result.status:
            self.statuses.append((round(result.t, 6), result.status))
        return result

    def run_for(self, seconds: float, goal=None):
        end = self.k + round(seconds / self.dt)
        result = self.tick(goal)
        while self.k < end:
            result = self.tick()
        return result

    def settle(self, speed: float = 0.05, timeout: float = 3.0):
        """Run until the commanded speed of every joint is below ``speed`` (rad/s)."""
        end = self.k + round(timeout / self.dt)
        while self.k < end and not (
                self.velocities and np.abs(self.velocities[-1]).max() < speed):
            self.tick()

    def reach(self, goal, timeout: float = 4.0, settle: float = 0.1) -> Optional[float]:
        """Send ``goal``; the time it took to be reached (held ``settle`` s), or ``None``."""
        sent = self.t
        result = self.tick(goal)
        reached_at = None
        while self.t - sent < timeout:
            if result.goal_reached:
                reached_at = result.t if reached_at is None else reached_at
                if result.t - reached_at >= settle:
                    return reached_at - sent
            else:
                reached_at = None
            result = self.tick()
        return None


def pose_goal(model, q, frame: str) -> PoseGoal:
    """The tool's pose at ``q`` as a goal in ``frame`` (stamped 0)."""
    pose = model.pose(q)
    return PoseGoal(0.0, frame, pose.translation.copy(),
                    np.array(pin.Quaternion(pose.rotation).coeffs()))


def drive_goal(model, config, home) -> PoseGoal:
    """The cases' drive: a pose beyond a position limit.

    Its joint solution is :data:`BEYOND` rad past :data:`DRIVEN_JOINT`'s upper limit (the elbow
    at 1 rad), the other joints at ``home``.
    """
    beyond = np.array(home, dtype=float)
    joint = config.joint_names.index(DRIVEN_JOINT)
    beyond[joint] = config.limits.q_max[joint] + BEYOND
    beyond[config.joint_names.index('elbow_joint')] = 1.0
    return pose_goal(model, beyond, config.base_frame)


class FaultScenario:
    """The configuration, the robot and the drive shared by the cases.

    Args:
        config_path: the parameter file (default ``config/ur5e.yaml``).
        overrides: ``KEY=VALUE`` overrides, applied after :data:`DRIVE_OVERRIDES`.
        command_interface: ``position`` or ``trajectory``: what the loop sends the fake
            hardware (:class:`~joint_limits_qp.harness.fake_hardware.FakeHardware`).

    Raises:
        ConfigError: a bad configuration or override.
    """

    def __init__(self, config_path=None, overrides: Sequence = (),
                 command_interface: str = 'position'):
        self.command_interface = command_interface
        self.config_path = config_path
        self.overrides = list(DRIVE_OVERRIDES) + list(overrides)
        self.config = load_config(config_path, self.overrides)
        hardware = load_fake_hardware_config(config_path, self.overrides)
        config = self.config
        self.model = RobotModel.from_urdf(config.urdf or None, joint_names=config.joint_names,
                                          base_frame=config.base_frame,
                                          tool_frame=config.tool_frame)
        self.home = np.array(hardware.initial_positions, dtype=float)
        self.joint = config.joint_names.index(DRIVEN_JOINT)

        def goal_for(q, frame=config.base_frame):
            return pose_goal(self.model, q, frame)

        self.goal_for = goal_for
        self.drive_goal = drive_goal(self.model, config, self.home)
        self.home_goal = goal_for(self.home)
        self._worst: Dict[Tuple, int] = {}

    def config_for(self, method):
        name, params = method
        overrides = self.overrides + [('controller', 'method', name)] + [
            ('controller', f'{name}.{key}', value) for key, value in params.items()]
        return load_config(self.config_path, overrides)

    def worst_tick(self, method) -> int:
        """The worst moment: the first tick of the fault-free drive at full braking.

        That is where the joint's stopping distance reaches 95 % of its distance to the limit.
        """
        key = (method[0], tuple(sorted(method[1].items())))
        if key not in self._worst:
            run = _Run(self, method, self.home)
            j, limits = self.joint, run.limits
            brake = -limits.ddq_min[j]
            found = None
            result = run.tick(self.drive_goal)
            while run.t < 4.0:
                q, dq = result.command[j], result.velocity[j]
                room = limits.q_max[j] - q
                if dq > 0.0 and dq * dq / (2.0 * brake) >= 0.95 * room:
                    found = result.t
                    break
                result = run.tick()
            if found is None:
                raise InvalidParameterError(
                    f'the drive never reached {DRIVEN_JOINT} at speed: check the overrides')
            self._worst[key] = round(found / run.dt)
        return self._worst[key]

    # -- the cases --------------------------------------------------------------------------

    def _drive(self, method, window, measurement=None, drop=None, at_worst=None, late=None):
        """The drive with a fault over ``window`` ticks from the worst moment, then home."""
        worst = self.worst_tick(method)
        run = _Run(self, method, self.home)
        start, end = worst, worst + window
        if measurement is not None:
            run.link.measurement = lambda k, s, h: measurement(k, s, h) if (
                start <= k < end) else s
        if drop is not None:
            run.link.drop = lambda k: start <= k < end and drop(k - start)
        if late is not None:
            run.link.late = lambda k: start <= k < end and late(k - start)
        run.tick(self.drive_goal)
        while run.k < worst:
            run.tick()
        if at_worst is not None:
            at_worst(run)
        while run.k < end + round(0.3 / run.dt):
            run.tick()
        return run, worst * run.dt, self.home_goal

    def case_stale(self, method):
        return self._drive(method, round(0.3 / self.config.dt), lambda k, s, h: None)

    def case_late(self, method):
        lag = round(0.06 / self.config.dt)
        return self._drive(method, round(0.3 / self.config.dt),
                           lambda k, s, h: h[-1 - lag] if len(h) > lag else h[0])

    def case_lag(self, method):
        lag = round(0.2 / self.config.dt)
        return self._drive(method, round(1.0 / self.config.dt),
                           lambda k, s, h: h[-1 - lag] if len(h) > lag else h[0])

    def case_huge_state(self, method):
        def huge(k, sample, history):
            position = np.array(sample.position, dtype=float)
            position[sample.names.index(DRIVEN_JOINT)] = 1e155
            return JointStateSample(sample.stamp, sample.names, position, sample.velocity)
        return self._drive(method, round(0.2 / self.config.dt), huge)

    def case_far_goal(self, method):
        def far(run):
            goal = self.drive_goal
            run.tick(type(goal)(run.t, goal.frame_id, np.array([2e153, 0.0, 0.0]),
                                goal.quaternion_xyzw))
        return self._drive(method, 0, at_worst=far)

    def case_late_ticks(self, method):
        draws = np.random.default_rng(1).random(round(1.0 / self.config.dt))
        return self._drive(method, draws.size, late=lambda i: draws[i] < 0.05)

    def case_goal_stream(self, method):
        run = _Run(self, method, self.home)
        base = self.drive_goal
        for k in range(round(2.0 / run.dt)):
            goal = None
            if k % 3 == 0:
                offset = 0.1 * np.array([math.cos(3.0 * run.t), math.sin(3.0 * run.t), 0.0])
                goal = PoseGoal(run.t, base.frame_id, base.position + offset,
                                base.quaternion_xyzw)
            run.tick(goal)
        return run, 0.0, self.home_goal

    def case_jump(self, method):
        limits, name = self.config.limits, DRIVEN_JOINT

        def glitch(k, sample, history):
            position = np.array(sample.position, dtype=float)
            position[sample.names.index(name)] = limits.q_max[self.joint] + 0.1
            return JointStateSample(sample.stamp, sample.names, position, sample.velocity)
        return self._drive(method, 1, glitch)

    def case_nan(self, method):
        def nan(k, sample, history):
            position = np.array(sample.position, dtype=float)
            position[sample.names.index(DRIVEN_JOINT)] = math.nan
            return JointStateSample(sample.stamp, sample.names, position, sample.velocity)
        return self._drive(method, 10, nan)

    def case_missing_joint(self, method):
        def missing(k, sample, history):
            keep = [i for i, n in enumerate(sample.names) if n != 'elbow_joint']
            velocity = None if sample.velocity is None else sample.velocity[keep]
            return JointStateSample(sample.stamp, tuple(sample.names[i] for i in keep),
                                    sample.position[keep], velocity)
        return self._drive(method, 10, missing)

    def case_goal_unreachable(self, method):
        far = self.home_goal
        goal = PoseGoal(0.0, far.frame_id, np.array([1.5, 0.2, 0.4]), far.quaternion_xyzw)
        run = _Run(self, method, self.home)
        run.run_for(2.5, goal)
        return run, 0.0, self.home_goal

    def case_goal_wrong_frame(self, method):
        def wrong_frame(run):
            goal = self.drive_goal
            run.tick(type(goal)(run.t, 'tool0', goal.position, goal.quaternion_xyzw))
        return self._drive(method, 0, at_worst=wrong_frame)

    def case_goal_every_step(self, method):
        rng = np.random.default_rng(0)
        run = _Run(self, method, self.home)
        base = self.drive_goal
        for _ in range(round(1.0 / run.dt)):
            position = base.position + rng.uniform(-0.15, 0.15, 3)
            run.tick(PoseGoal(run.t, base.frame_id, position, base.quaternion_xyzw))
        return run, 0.0, self.home_goal

    def case_switch_method(self, method):
        other = ('viability', {}) if method[0] != 'viability' else ('invariance', {'p': 1.0})

        def switch(run):
            run.loop.set_method(other[0], **other[1])
        return self._drive(method, 0, at_worst=switch)

    def case_switch_gains(self, method):
        def switch(run):
            run.loop.set_gains(stiffness=[100.0] * 6)
        return self._drive(method, 0, at_worst=switch)

    def case_commands_dropped(self, method):
        rng = np.random.default_rng(0)
        draws = rng.random(round(0.4 / self.config.dt))
        # 10 in a row (20 ms) at full speed, then 30 % at random.
        return self._drive(method, draws.size, drop=lambda i: i < 10 or draws[i] < 0.3)

    def case_wall_live(self, method):
        def add_wall(run):
            import numpy as np

            from ..constraints import VirtualWall
            q, dq = run.loop.commanded_state
            kinematics = run.loop.model.kinematics(q, dq)
            velocity = kinematics.jacobian[:3].dot(dq)
            speed = float(np.linalg.norm(velocity))
            normal = velocity / speed
            run.wall = VirtualWall(run.loop.model, run.dt, normal,
                                   float(normal.dot(kinematics.pose.translation)) + WALL_AHEAD,
                                   name='live')
            run.wall_added = (run.k, speed)
            run.loop.set_constraints([run.wall])
        return self._drive(method, 0, at_worst=add_wall)

    def _wall_report(self, run):
        """The ``wall`` entry of :class:`CaseResult` for ``wall_live``."""
        import numpy as np
        k, speed = run.wall_added
        distances = np.array([run.wall.distances(q)[0] for q in run.q[k:]])
        stop = int(np.argmin(distances))
        return {'speed_mps': speed, 'ahead_m': WALL_AHEAD,
                'penetration_m': float(max(0.0, -distances.min())),
                'braking_mps2': speed / max(stop * run.dt, run.dt),
                'behind_at_end': bool(distances[-1] >= -1e-9)}

    def case_obstacle_appearing(self, method):
        def add_obstacle(run):
            run.obstacle = self.obstacle_ahead(run)
            run.obstacle_added = (run.k, run.obstacle.distances(run.loop.commanded_state[0]))
            run.loop.set_constraints(list(run.loop.constraints) + [run.obstacle])
        return self._drive(method, 0, at_worst=add_obstacle)

    def obstacle_ahead(self, run):
        """Collision rows against a box :data:`OBSTACLE_AHEAD` in front of the moving wrist.

        The box (axis-aligned, :data:`OBSTACLE_SIZE`) is centred on the line of the tool's
        velocity; the links of :data:`OBSTACLE_LINKS` (the package's collision model) are kept
        from it with the default rows (``d_min`` 2 cm, detection 0.25 m, braking 1 m/s^2).
        """
        from ..constraints import CollisionDistance, CollisionGeometry, load_collision_model
        from ..constraints.collision import parse_collision_model

        q, dq = run.loop.commanded_state
        model = run.loop.model
        kinematics = model.kinematics(q, dq)
        velocity = kinematics.jacobian[:3].dot(dq)
        direction = velocity / np.linalg.norm(velocity)
        tool = kinematics.pose.translation
        links = load_collision_model().links
        pairs = tuple((link, OBSTACLE_NAME) for link in OBSTACLE_LINKS)

        def rows_with_box_at(center):
            box = parse_collision_model({'obstacles': {OBSTACLE_NAME: {'box': {
                'center': [float(x) for x in center], 'size': list(OBSTACLE_SIZE)}}}})
            geometry = CollisionGeometry({name: links[name] for name in OBSTACLE_LINKS},
                                         box.obstacles, pairs)
            return CollisionDistance(model, run.dt, geometry, name='obstacle')

        # Once at half a box beyond the tool, then moved along the velocity to the distance.
        center = tool + direction * (0.5 * max(OBSTACLE_SIZE) + OBSTACLE_AHEAD)
        for _ in range(3):
            closest = float(rows_with_box_at(center).distances(q).min())
            center = center + direction * (OBSTACLE_AHEAD - closest)
        return rows_with_box_at(center)

    def _obstacle_report(self, run):
        """The ``obstacle`` entry of :class:`CaseResult` for ``obstacle_appearing``."""
        k, at_start = run.obstacle_added
        constraint = run.obstacle
        pair = int(np.argmin(at_start))
        distances = np.array([constraint.distances(q) for q in run.q[k:]])
        closest = distances[:, pair]
        approach = (closest[0] - closest[1]) / run.dt if closest.size > 1 else 0.0
        stop = int(np.argmin(closest))
        q, dq = run.commands[k - 1], run.velocities[k - 1]
        speed = float(np.linalg.norm(run.loop.model.kinematics(q, dq).jacobian[:3].dot(dq)))
        room = float(at_start[pair]) - constraint.min_distance
        return {'speed_mps': speed, 'distance_m': float(at_start[pair]),
                'pair': constraint.labels[pair], 'approach_mps': float(approach),
                'min_distance_m': constraint.min_distance,
                'needed_mps2': float(approach * approach / (2.0 * room)) if room > 0 else math.inf,
                'least_distance_m': float(distances.min()),
                'least_pair': constraint.labels[int(np.argmin(distances.min(axis=0)))],
                'stopped_after_s': round(stop * run.dt, 6),
                'braking_mps2': float(approach / max(stop * run.dt, run.dt)),
                'slack_steps': run.loop.slack_steps,
                'clear_at_end': bool(distances[-1].min() >= constraint.min_distance - 1e-6)}

    def _start(self, method, offset, velocity):
        q0 = self.home.copy()
        q0[self.joint] = self.config.limits.q_max[self.joint] + offset
        dq0 = np.zeros_like(q0)
        dq0[self.joint] = velocity
        run = _Run(self, method, q0, dq0)
        run.run_for(0.6)
        return run, None, self.home_goal

    def case_start_outside(self, method):
        return self._start(method, 0.1, 0.0)

    def case_start_at_limit_moving(self, method):
        return self._start(method, 0.0, 0.5)

    def case_start_outside_moving_out(self, method):
        return self._start(method, 0.05, 0.5)

    # -- running and judging ----------------------------------------------------------------

    def run_case(self, name: str, method) -> CaseResult:
        """Run case ``name`` with ``method`` (``(name, params)``) and judge it.

        Raises:
            InvalidParameterError: an unknown case or method.
        """
        if name not in CASES:
            raise InvalidParameterError(
                f'unknown fault case {name!r}; the cases are {", ".join(CASES)}')
        config = self.config_for(method)
        guarantees = bool(make(method[0], config.limits, config.dt,
                               **config.params_for()).guarantees_limits)
        run, fault_at, recovery_goal = getattr(self, 'case_' + name)(method)
        # Home is sent once the arm has come to rest, as a user would.
        run.settle()
        sent_at = run.t
        took = run.reach(recovery_goal)
        limits = run.limits
        q = np.vstack([run.q0] + run.q)
        excess = np.maximum(q - limits.q_max, limits.q_min - q)
        per_tick = excess.max(axis=1)
        violation = float(max(0.0, per_tick.max()))
        joint = config.joint_names[int(np.argmax(excess.max(axis=0)))] if violation > 0 else ''
        initial = float(max(0.0, per_tick[0]))
        viable = bool(limits.is_viable(run.q0, run.dq0).all())
        unavoidable = initial
        j = self.joint
        if run.dq0[j] > 0.0:
            unavoidable += float(run.dq0[j] ** 2 / (-2.0 * limits.ddq_min[j]))
        outside = np.flatnonzero(per_tick > POSITION_TOLERANCE)
        returned = None
        if not viable:
            # q[0] is the start, q[i] the state after tick i - 1, at time i dt.
            last = int(outside[-1]) if outside.size else -1
            returned = round((last + 1) * run.dt, 6) if last + 1 < q.shape[0] else None
        commands = np.vstack([run.q0] + run.commands)
        dq_max = np.maximum(limits.dq_max, -limits.dq_min)
        ddq_max = np.maximum(limits.ddq_max, -limits.ddq_min)
        velocity = peak_abs_ratio(np.array(run.velocities), dq_max)
        acceleration = peak_abs_ratio(np.array(run.accelerations), ddq_max)
        steps = np.diff(commands, axis=0) / run.dt
        command_velocity = peak_abs_ratio(steps, dq_max)
        command_acceleration = peak_abs_ratio(np.diff(steps, axis=0) / run.dt, ddq_max)
        hardware_velocity = peak_abs_ratio(np.diff(q, axis=0) / run.dt, dq_max)
        if took is not None:
            recovery = f'home (sent at {sent_at:.2f} s) reached in {took:.2f} s'
        else:
            recovery = f'home (sent at {sent_at:.2f} s) not reached within 4 s'
        passed = None
        if guarantees:
            if viable:
                passed = bool(violation <= POSITION_TOLERANCE)
            else:
                passed = bool(returned is not None and velocity <= 1.0 + RATE_TOLERANCE
                              and acceleration <= 1.0 + RATE_TOLERANCE
                              and violation <= unavoidable + POSITION_TOLERANCE)
        return CaseResult(
            case=name, method=method_label(*method), guarantees_limits=guarantees,
            viable_start=viable, fault_at_s=None if fault_at is None else round(fault_at, 6),
            max_violation_rad=violation, max_violation_joint=joint,
            initial_violation_rad=initial, unavoidable_violation_rad=float(unavoidable),
            returned_inside_s=returned, max_velocity_ratio=velocity,
            max_acceleration_ratio=acceleration, command_velocity_ratio=command_velocity,
            command_acceleration_ratio=command_acceleration,
            hardware_velocity_ratio=hardware_velocity, resyncs=run.loop.resync_count,
            commands_dropped=run.link.dropped, recovered=took is not None, recovery=recovery,
            warnings=dict(run.warnings), first_warnings=dict(run.first_warnings),
            statuses=[list(s) for s in run.statuses], passed=passed,
            duration_s=round(run.t, 6), driver_view=run.link.hardware.driver_view.as_dict(),
            slack_steps=run.loop.slack_steps,
            wall=self._wall_report(run) if hasattr(run, 'wall') else None,
            obstacle=self._obstacle_report(run) if hasattr(run, 'obstacle') else None)


#: Case name -> what it injects.
CASES = {
    'stale': 'joint states stop arriving for 0.3 s',
    'late': 'joint states arrive 60 ms late for 0.3 s',
    'lag': 'joint states arrive 200 ms late for 1 s (stamped when taken)',
    'huge_state': f'{DRIVEN_JOINT} measured at 1e155 rad (finite) for 0.2 s',
    'far_goal': 'a goal at x = 2e153 m (finite) at the worst moment',
    'late_ticks': '5 % of the commands miss their hardware update for 1 s (a late tick)',
    'goal_stream': 'a goal every 3rd step for 2 s, moving on a 0.1 m circle',
    'jump': f'one joint state reads {DRIVEN_JOINT} 0.1 rad past its limit (encoder glitch)',
    'nan': f'10 joint states with NaN as {DRIVEN_JOINT} position',
    'missing_joint': '10 joint states without elbow_joint',
    'start_outside': f'start at rest with {DRIVEN_JOINT} 0.1 rad past its upper limit',
    'start_at_limit_moving': f'start with {DRIVEN_JOINT} at its upper limit, +0.5 rad/s',
    'start_outside_moving_out': f'start with {DRIVEN_JOINT} 0.05 rad past its limit, '
                                '+0.5 rad/s (outwards)',
    'goal_unreachable': 'a goal 1.5 m from the base (out of reach) for 2.5 s',
    'goal_wrong_frame': "a goal in frame 'tool0' at the worst moment",
    'goal_every_step': 'a new goal at every step for 1 s (random, around the drive goal)',
    'switch_method': 'method switched at the worst moment (to viability, or to invariance p=1)',
    'switch_gains': 'stiffness switched from 10 to 100 at the worst moment',
    'commands_dropped': '10 commands dropped in a row at the worst moment, then 30 % for 0.4 s',
    'wall_live': 'a wall added 1 mm in front of the tool moving at full speed (not viable)',
    'obstacle_appearing': f'a box appearing {OBSTACLE_AHEAD:g} m in front of the wrist moving '
                          'at full speed (collision rows from then on; not viable)',
}


def run_faults(config_path=None, overrides: Sequence = (), methods: Sequence = DEFAULT_METHODS,
               cases: Optional[Sequence[str]] = None, out=None,
               command_interface: str = 'position') -> Dict:
    """Run ``cases`` (default all) with each of ``methods``; write ``faults.json`` into ``out``.

    ``command_interface``: the loop's commands as positions (the default) or as plans to the
    fake joint_trajectory_controller (the same faults on the way).

    Returns:
        The report: ``{'cases': {name: description}, 'methods': [...], 'results': [...]}``,
        ``results`` one :class:`CaseResult` dict per case and method.

    Raises:
        ConfigError, InvalidParameterError: a bad configuration, case or method.
    """
    for method in methods:
        if method[0] not in METHODS:
            raise InvalidParameterError(
                f'unknown method {method[0]!r}; choose one of {", ".join(METHODS)}')
    names = list(cases) if cases else list(CASES)
    for name in names:
        if name not in CASES:
            raise InvalidParameterError(
                f'unknown fault case {name!r}; the cases are {", ".join(CASES)}')
    if command_interface not in ('position', 'trajectory'):
        raise InvalidParameterError(
            f'command_interface {command_interface!r}: position or trajectory')
    scenario = FaultScenario(config_path, overrides, command_interface)
    for method in methods:
        scenario.config_for(method)   # a bad parameter fails before any run, named
    results = [scenario.run_case(name, method) for name in names for method in methods]
    report = {
        'cases': {name: CASES[name] for name in names},
        'methods': [method_label(*m) for m in methods],
        'drive': {'joint': DRIVEN_JOINT, 'goal_beyond_limit_rad': BEYOND,
                  'overrides': scenario.overrides},
        'command_interface': command_interface,
        'position_tolerance_rad': POSITION_TOLERANCE,
        'results': [asdict(r) for r in results],
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / FAULTS_NAME).write_text(json.dumps(report, indent=2) + '\n')
    return report


#: Short names of the warnings in the table: (part of the message, name).
_SHORT = (('no valid joint state', 'stale: stopping'),
          ('ignored unless it persists', 'drift ignored'),
          ('re-synchronised', 'resync'),
          ('non-finite', 'state refused (non-finite)'),
          ('lacks joint', 'state refused (joint missing)'),
          ('goal ignored: frame', 'goal refused (frame)'),
          ('goal ignored', 'goal ignored'),
          ('QP:', 'QP not solved'),
          ('constraint rows not met', 'slack used'))


def _short(kind: str) -> str:
    for part, name in _SHORT:
        if part in kind:
            return name
    return kind[:40]


def _saw(result: Dict) -> str:
    counts: Counter = Counter()
    for kind, count in result['warnings'].items():
        counts[_short(kind)] += count
    text = ', '.join(f'{name} x{count}' for name, count in counts.most_common()) or 'no warning'
    path = [status for _, status in result['statuses']]
    shown = ' > '.join(path[:5]) + (' > ...' if len(path) > 5 else '')
    return f'{text}; {shown}'


def _driver_cells(result: Dict) -> Tuple[str, str]:
    view = result.get('driver_view') or {}
    if not view:
        return '-', '-'
    return (f'{view["worst_step_ratio"]:.2f}',
            f'{100.0 * view["share_second_differences_over"]:.2f} %')


def format_table(report: Dict) -> str:
    """The results as a fixed-width table, one row per case and method."""
    header = ('case', 'method', 'start', 'max viol. rad', 'inside at s', '|dq|/max',
              '|ddq|/max', 'cmd jump', 'hw |dq|/max', 'driver step', 'driver ddq>1', 'resync',
              'recovered', 'pass',
              'what the user saw (warnings; status)')
    rows = []
    for r in report['results']:
        passed = '-' if r['passed'] is None else 'yes' if r['passed'] else 'NO'
        inside = '-' if r['viable_start'] else (
            'never' if r['returned_inside_s'] is None else f'{r["returned_inside_s"]:.3f}')
        rows.append((
            r['case'], r['method'], 'viable' if r['viable_start'] else 'not viable',
            f'{r["max_violation_rad"]:.2e}', inside, f'{r["max_velocity_ratio"]:.2f}',
            f'{r["max_acceleration_ratio"]:.2f}', f'{r["command_velocity_ratio"]:.2f}',
            f'{r["hardware_velocity_ratio"]:.2f}', *_driver_cells(r), str(r['resyncs']),
            'yes' if r['recovered'] else 'no', passed, _saw(r)))
    widths = [max(len(row[i]) for row in rows + [header]) for i in range(len(header))]
    lines = ['  '.join(cell.ljust(w) for cell, w in zip(header, widths, strict=True))]
    lines.append('  '.join('-' * w for w in widths))
    previous = None
    for row in rows:
        if previous is not None and row[0] != previous:
            lines.append('')
        previous = row[0]
        lines.append('  '.join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)))
    return '\n'.join(line.rstrip() for line in lines)


LEGEND = (
    'max viol.: largest excursion of the hardware past a position limit; inside at: when a '
    'start that was not viable was back inside the limits for good; |dq|/max, |ddq|/max: '
    'largest commanded velocity and acceleration over their limits; cmd jump: largest '
    '|q_k - q_(k-1)| / (dt dq_max) of the commands (> 1: a jump, from re-synchronising); hw '
    '|dq|/max: the same of the hardware positions (> cmd jump: it caught up missed commands); '
    "driver step, driver ddq>1: the driver's view of the positions the hardware applied at "
    'its 500 Hz updates, the largest |q_k - q_(k-1)| / (dt dq_max) (> 1: a protective stop on '
    'a UR) and the share of updates whose |q_k - 2 q_(k-1) + q_(k-2)| / (dt^2 ddq_max) > 1; '
    f'pass: viable start within {POSITION_TOLERANCE:g} rad, or back inside from a start that '
    'was not viable within the velocity and acceleration limits, no further than braking at '
    'the acceleration limit must go (methods that guarantee the limits only)')


def constraint_lines(report: Dict) -> List[str]:
    """One line per result of ``wall_live`` and ``obstacle_appearing``: what the rows did."""
    lines = []
    for r in report['results']:
        wall, box = r.get('wall'), r.get('obstacle')
        if wall:
            lines.append(
                f'{r["case"]}, {r["method"]}: the wall appeared {wall["ahead_m"]:g} m in front '
                f'of the tool at {wall["speed_mps"]:.3f} m/s; it went {wall["penetration_m"]:.4f}'
                f' m past it, braking {wall["braking_mps2"]:.2f} m/s^2 on average; slack used '
                f'in {r["slack_steps"]} steps; behind it at the end: '
                + ('yes' if wall['behind_at_end'] else 'no'))
        if box:
            lines.append(
                f'{r["case"]}, {r["method"]}: the box appeared {box["distance_m"]:.4f} m from '
                f'{box["pair"]} (approaching at {box["approach_mps"]:.3f} m/s, the tool at '
                f'{box["speed_mps"]:.3f} m/s; stopping at {box["min_distance_m"]:g} m needs '
                f'{box["needed_mps2"]:.2f} m/s^2); the approach stopped after '
                f'{box["stopped_after_s"]:.3f} s ({box["braking_mps2"]:.2f} m/s^2 on average), '
                f'least distance {box["least_distance_m"]:.4f} m ({box["least_pair"]}); '
                f'slack used in {box["slack_steps"]} steps; clear at the end: '
                + ('yes' if box['clear_at_end'] else 'no'))
    return lines


def run(args) -> int:
    methods = [parse_method(m) for m in args.methods] or list(DEFAULT_METHODS)
    report = run_faults(args.config, args.overrides, methods, args.cases or None, args.out,
                        args.command_interface)
    print(format_table(report))
    print()
    for line in constraint_lines(report):
        print(line)
    print(LEGEND)
    print(f'report: {Path(args.out) / FAULTS_NAME}')
    failed = [r for r in report['results'] if r['passed'] is False]
    for r in failed:
        print(f'FAILED: {r["case"]} with {r["method"]}: max violation '
              f'{r["max_violation_rad"]:.3g} rad')
    return 1 if failed else 0
