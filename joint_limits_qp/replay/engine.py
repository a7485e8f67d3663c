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

"""The control loop on a recording: open loop on the recorded states, or closed loop."""

from dataclasses import dataclass
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import MODES, TIMINGS
from .loading import DEFAULT_TOPICS, load_session, Session, Topics
from .report import read_report, summarise
from .table import table_rows
from ..config import load_config
from ..control_loop import ControlLoop, StepResult
from ..errors import BagError, InvalidParameterError, InvalidStateError
from ..harness.fake_hardware import FakeHardware
from ..interfaces.messages import JointOrder
from ..limits import METHODS
from ..motion.model import RobotModel
from ..sim.closed_loop import Simulator
from ..streaming import PlanStream, POSITION, TRAJECTORY


@dataclass
class ReplayRun:
    """The per-step arrays of one replay (controller joint order).

    ``t`` is the loop's time (s from the first joint state), ``t_ns`` the same in integer ns
    (what the bag's log times are compared with). ``command``, ``velocity`` and
    ``acceleration`` are the loop's (NaN while it waits for a
    joint state); ``q`` and ``dq`` the replayed trajectory that the report measures: the
    command in open loop, the fake hardware's state in closed loop. With the trajectory
    interface (a bag that holds plans) ``plans`` holds each step's plan (``None`` where the
    step published none), on the loop's time base.
    """

    method: str
    params: Dict[str, float]
    mode: str
    timing: str
    t: np.ndarray
    t_ns: np.ndarray
    command: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    step_time_us: np.ndarray
    solve_time_us: np.ndarray
    status: List[str]
    goals_sent: int
    goals_accepted: int
    goals_reached: int
    warnings: Dict[str, int]
    resync_count: int
    states_refused: int = 0
    fallbacks: int = 0
    command_interface: str = POSITION
    plans: Optional[List[Any]] = None

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])


def _grid(session: Session, dt: float) -> np.ndarray:
    """Step times in ns relative to the first joint state: ``round(k dt 1e9)``."""
    dt_ns = dt * 1e9
    count = int(math.floor(session.duration_ns / dt_ns + 1e-9)) + 1
    return np.round(np.arange(count) * dt * 1e9).astype(np.int64)


def _check_timing(timing: str, mode: str, session: Session):
    if timing not in TIMINGS:
        raise InvalidParameterError(f'timing {timing!r}: choose one of {", ".join(TIMINGS)}')
    if timing == 'commands':
        if mode != 'open-loop':
            raise InvalidParameterError('--timing commands replays open loop only (closed '
                                        'loop the fake hardware steps at the rate)')
        if session.commands is None:
            raise BagError(f'{session.bag}: --timing commands needs recorded commands on '
                           f'{session.topics.commands}, and there are none')


def _delivery(times: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """For each step, the index of the newest message logged at or before it (-1: none)."""
    return np.searchsorted(times, grid, side='right') - 1


def replay(session: Session, config, mode: str = 'open-loop', model=None,
           timing: str = 'rate') -> ReplayRun:
    """Run the control loop of ``config`` on ``session``.

    A bag that holds plans (recorded with the trajectory interface) is replayed with it too:
    each step through :class:`~joint_limits_qp.streaming.PlanStream` with the configured
    latency margin (in closed loop the fake hardware plays the plans as
    joint_trajectory_controller does), so that the report can compare the plans.

    Args:
        session: from :func:`load_session`.
        config: a :class:`~joint_limits_qp.config.ControllerConfig` (its method and
            parameters are replayed).
        mode: ``open-loop`` or ``closed-loop``.
        model: the robot (default: loaded from the config; pass one to save the loading).
        timing: ``rate``: steps at the controller's rate from the first joint state;
            ``commands`` (open loop only): one step at each recorded command's log time, as
            the recording controller stepped (its timer's jitter and missed ticks included).

    Raises:
        InvalidParameterError: an unknown mode or timing, or ``commands`` timing without
            recorded commands or in closed loop.
    """
    if mode not in MODES:
        raise InvalidParameterError(f'mode {mode!r}: choose one of {", ".join(MODES)}')
    _check_timing(timing, mode, session)
    loop = ControlLoop.from_config(config, model)
    dt = loop.dt
    if timing == 'commands':
        grid = session.command_times
        # A log time on the rate's grid (a simulator's bag) is the simulator's k dt, to the
        # last bit; others are what they are.
        k = np.rint(grid / (dt * 1e9))
        on_grid = np.round(k * dt * 1e9).astype(np.int64) == grid
        times = np.where(on_grid, k * dt, grid * 1e-9)
    else:
        grid = _grid(session, dt)
        times = np.arange(grid.shape[0]) * dt    # k dt exactly, as the simulator's clock
    count = grid.shape[0]
    n = loop.n
    state_at = _delivery(session.state_times, grid)
    goal_at = _delivery(session.goal_times, grid)
    command = np.full((count, n), math.nan)
    velocity = np.full((count, n), math.nan)
    acceleration = np.full((count, n), math.nan)
    step_time = np.zeros(count)
    solve_time = np.zeros(count)
    status: List[str] = []
    warnings: Dict[str, int] = {}
    goals_sent = goals_accepted = goals_reached = 0
    last_state = last_goal = -1
    simulator = None
    interface = TRAJECTORY if session.plans else POSITION
    stream = plans = None
    if interface == TRAJECTORY:
        plans = [None] * count
        if mode == 'open-loop':
            stream = PlanStream(loop.limits, dt, config.latency_margin, jerk=loop.jerk_limited)
    if mode == 'closed-loop':
        q0, dq0 = _first_state(session, JointOrder(loop.joint_names))
        hardware = FakeHardware(loop.joint_names, q0, dt, initial_velocities=dq0,
                                command_interface=interface)
        simulator = Simulator(loop, hardware, None, capacity=count,
                              margin=config.latency_margin)
    reached = False
    last = held_goal = None
    for k in range(count):
        goal, held_goal = held_goal, None
        if goal_at[k] > last_goal:
            last_goal = goal_at[k]
            goal = session.goals[last_goal]
            goals_sent += 1
        skipped = False
        if simulator is not None:
            result = simulator.tick(goal)
            if plans is not None:
                plans[k] = simulator.last_plan
        else:
            measured = None
            if state_at[k] > last_state:
                last_state = state_at[k]
                measured = session.states[last_state]
            if stream is not None:
                planned = stream.step(loop, times[k], measured, goal)
                plans[k] = planned.plan
                result = planned.result
                if result is None:      # ahead of its plan: no step, the goal waits for the next
                    held_goal, goal, skipped = goal, None, True
                    result = last if last is not None else StepResult(t=times[k],
                                                                      status='waiting')
            else:
                result = loop.step(times[k], measured, goal)
        last = result
        if goal is not None and result.goal_active:
            goals_accepted += 1
        if result.goal_reached and not reached:
            goals_reached += 1
        reached = result.goal_reached
        if result.command is not None and not skipped:
            command[k] = result.command
            velocity[k] = result.velocity
            acceleration[k] = result.acceleration
        step_time[k] = result.step_time_us
        solve_time[k] = result.solve_time_us
        status.append(result.status)
        for warning in result.warnings:
            warnings[warning] = warnings.get(warning, 0) + 1
    if simulator is not None:
        trace = simulator.trace()
        q, dq = trace.q, trace.dq
    else:
        q, dq = command, velocity
    return ReplayRun(
        method=loop.method, params=dict(loop.method_params), mode=mode, timing=timing,
        t=times, t_ns=grid,
        command=command, velocity=velocity, acceleration=acceleration, q=q, dq=dq,
        step_time_us=step_time, solve_time_us=solve_time, status=status,
        goals_sent=goals_sent, goals_accepted=goals_accepted, goals_reached=goals_reached,
        warnings=warnings, resync_count=loop.resync_count, states_refused=loop.states_refused,
        fallbacks=loop.fallback_count, command_interface=interface, plans=plans)


def _first_state(session: Session, order) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    for sample in session.states:
        if sample is not None:
            try:
                return order.order(sample)
            except InvalidStateError:
                continue
    raise BagError(f'{session.bag}: no usable joint state to start the fake hardware from')


@dataclass
class ReplayResult:
    """What :func:`replay_bag` returns: the report (dict) and the runs, per method."""

    report: Dict[str, Any]
    runs: Dict[str, ReplayRun]
    session: Session

    @property
    def messages_read(self) -> int:
        return int(self.session.report.messages_read)

    @property
    def steps(self) -> int:
        return sum(run.steps for run in self.runs.values())


def method_config(config_path, overrides, method):
    overrides = list(overrides)
    if method is not None:
        overrides.append(('controller', 'method', method))
    return load_config(config_path, overrides)


def replay_bag(bag, method: Optional[str] = None, config_path=None,
               overrides: Sequence = (), mode: str = 'open-loop',
               topics: Topics = DEFAULT_TOPICS, allow_bad: bool = False,
               timing: str = 'rate') -> ReplayResult:
    """Replay ``bag`` with one method (``None``: the configured one) or ``'all'``.

    Args:
        bag: a ``.mcap`` file or a rosbag2 folder.
        method: a name of :data:`~joint_limits_qp.limits.METHODS`, ``'all'`` or ``None``.
        config_path: the parameter file (default ``config/ur5e.yaml``).
        overrides: ``KEY=VALUE`` strings or ``(section, key, value)`` tuples.
        mode: ``open-loop`` or ``closed-loop``.
        topics: the topics to read.
        allow_bad: see :func:`load_session`.
        timing: ``rate`` or ``commands``, see :func:`replay`.

    Raises:
        BagError, ConfigError, InvalidParameterError: bad input, named.
    """
    if mode not in MODES:
        raise InvalidParameterError(f'mode {mode!r}: choose one of {", ".join(MODES)}')
    skipped = {}
    if method == 'all':
        names = list(METHODS)
        # The methods on the jerk (viability_jerk) need a jerk limit: without one in the
        # configuration they are left out, and the report says why.
        if method_config(config_path, overrides, None).limits.dddq_max is None:
            for name, cls in METHODS.items():
                if cls.uses_previous_acceleration:
                    names.remove(name)
                    skipped[name] = ('needs a jerk limit (limits.dddq_max), which the '
                                     'configuration does not set')
    else:
        names = [method]
    configs = {}
    for name in names:
        config = method_config(config_path, overrides, name)
        configs[config.method] = config
    base = next(iter(configs.values()))
    session = load_session(bag, base.joint_names, topics, allow_bad)
    model = RobotModel.from_urdf(base.urdf or None, joint_names=base.joint_names,
                                 base_frame=base.base_frame, tool_frame=base.tool_frame)
    runs, reports = {}, {}
    for name, config in configs.items():
        runs[name] = replay(session, config, mode, model, timing)
        reports[name] = summarise(session, runs[name], config)
    if method == 'all':
        report = {'method': 'all', 'mode': mode, 'timing': timing, 'bag': session.bag,
                  'table': table_rows(reports), 'methods': reports, 'skipped': skipped,
                  'bag_read': read_report(session)}
    else:
        report = reports[base.method]
    return ReplayResult(report, runs, session)
