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

"""Offline replay of ROS 2 MCAP bags: the controller on a recording.

``python -m joint_limits_qp replay BAG --method NAME|all --out DIR`` reads a bag (a bare
``.mcap`` or a rosbag2 folder with ``metadata.yaml``, :class:`~joint_limits_qp.recording.
BagReader`) and runs :class:`~joint_limits_qp.control_loop.ControlLoop` on it, in one of two
modes:

- ``open-loop`` (default): the recorded joint states and goals are fed to the loop at their
  recorded times. The loop steps at the controller's rate on the grid ``t_k = k dt`` from the
  first joint state; each step gets the newest joint state and goal logged since the previous
  step (``None`` when none arrived), as the ROS node's timer does. What the loop commands does
  not change what the robot did, so this replays what the controller *would have commanded*
  (re-synchronising when the recording drifts away from its command). ``--timing commands``
  steps instead at each recorded command's log time, as the recording controller stepped
  (its timer's jitter and missed ticks included): the closer reproduction of a live bag.
- ``closed-loop``: the recorded goals, at their recorded times, drive
  :class:`~joint_limits_qp.fake_hardware.FakeHardware` started at the first recorded joint
  state, through :class:`~joint_limits_qp.sim.closed_loop.Simulator`, as the simulator does.

Both modes run for the recording's duration (first to last joint state). The report
(``DIR/replay.json``, :func:`summarise`) gives per joint the largest violation, the closest
approach to each limit and the peak ``|dq|`` and ``|ddq|`` of the replayed trajectory (the
command in open loop, the fake hardware in closed loop), the number of steps, the step time,
what the bag reader got and lost, and, when the bag holds commands, the largest difference
between the recorded and the replayed command at matching times (the replayed command of the
last step at or before the recorded command's log time). It also gives the driver's view
(``driver_view``, :func:`commands_driver_view`): the recorded commands and the replayed loop's
commands resampled at the controller's rate the way the UR driver's 500 Hz controller manager
applies them (the newest command by log time at each update, the previous one held when none
arrived), with the updates whose step exceeds ``dq_max dt`` (a protective stop on a UR) and
whose second difference exceeds ``ddq_max dt^2``. ``--method all`` replays every method of
:data:`~joint_limits_qp.limits.METHODS` on the same bag and prints a table (``drv step``,
``drv ddq>1``: the replayed commands' driver's view) and a line on the recorded commands'.

Replay is deterministic: the same bag, method and parameters give bit-identical commands (the
loop, the QP and the fake hardware have no hidden state across runs). Replaying a bag of the
simulator with the method and parameters that produced it reproduces its commands exactly, in
both modes: positions and velocities are float64 in the bag, times are exact nanoseconds.

Bad input gets a one-line :class:`~joint_limits_qp.errors.BagError` naming the problem: a
missing path, an empty or non-MCAP file (from the reader), no joint states or no goals on the
topics, a topic with messages of another type, joint states without names, lacking one of the
controller's joints or holding non-finite values, non-finite goals. A truncated or corrupt bag
is replayed with what could be read, and the report's ``bag_read`` says what was lost; the
command then ends with a one-line error on stderr and exit code 1 (0 with ``--allow-damaged``),
so that a CI job notices. A file without summary whose data are complete (a recorder that was
not finalised after its last chunk) is not damaged.
"""

import argparse
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .errors import BagError, InvalidStateError, JointLimitsQPError
from .topics import COMMAND_TOPIC, GOAL_TOPIC, JOINT_STATES_TOPIC

MODES = ('open-loop', 'closed-loop')
TIMINGS = ('rate', 'commands')
REPORT_NAME = 'replay.json'
FIGURE_NAME = 'replay.png'

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
GOAL_TYPE = 'geometry_msgs/msg/PoseStamped'
COMMAND_TYPE = 'std_msgs/msg/Float64MultiArray'


@dataclass(frozen=True)
class Topics:
    """The topics a replay reads."""

    joint_states: str = JOINT_STATES_TOPIC
    goal: str = GOAL_TOPIC
    commands: str = COMMAND_TOPIC


@dataclass
class Session:
    """What a replay uses from a bag, checked, times in ns relative to the first joint state.

    Attributes:
        bag: the bag's path.
        topics: the topics read.
        t0_ns: log time of the first joint state (absolute), ns.
        state_times: log times of the joint states, relative, ns (sorted).
        states: the joint states (a ``None`` for a message that could not be converted,
            kept only with ``allow_bad``).
        goal_times: log times of the goals, relative, ns (sorted).
        goals: the goals.
        command_times: log times of the recorded commands, relative, ns.
        commands: the recorded commands, ``(count, n)``, controller order (``None`` if none).
        report: the :class:`~joint_limits_qp.recording.BagReadReport` of the read.
        bad_messages: messages refused (when ``allow_bad``), one line each.
        notes: remarks for the report.
    """

    bag: str
    topics: Topics
    t0_ns: int
    state_times: np.ndarray
    states: List[Any]
    goal_times: np.ndarray
    goals: List[Any]
    command_times: np.ndarray
    commands: Optional[np.ndarray]
    report: Any
    bad_messages: List[str] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)

    @property
    def duration_ns(self) -> int:
        return int(self.state_times[-1]) if self.state_times.size else 0


def _bad(topic: str, index: int, total: int, log_ns: int, t0_ns: int, problem: str,
         count: int) -> BagError:
    others = f' ({count} of {total} messages on {topic} are unusable)' if count > 1 else ''
    return BagError(f'{topic}: message {index} (log time {(log_ns - t0_ns) * 1e-9:.3f} s '
                    f'into the bag) unusable: {problem}{others}')


def load_session(bag, joint_names: Sequence[str], topics: Topics = Topics(),
                 allow_bad: bool = False) -> Session:
    """Read and check the joint states, goals and commands of ``bag``.

    Args:
        bag: a ``.mcap`` file or a rosbag2 folder.
        joint_names: the controller's joints (every joint state must have them).
        topics: the topics to read.
        allow_bad: keep going past unusable joint states and goals (they reach the loop as the
            ROS node would pass them: a state lacking a joint or non-finite is given to the
            loop, which brakes; an unconvertible one or a bad goal is dropped) instead of
            raising.

    Raises:
        BagError: the bag cannot be read, lacks the topics, or holds unusable messages (named).
    """
    from .bag import BagReader
    from .messages import command_from_msg, joint_state_from_msg, JointOrder, pose_goal_from_msg

    wanted = (topics.joint_states, topics.goal, topics.commands)
    reader = BagReader(bag, wanted)
    expected_types = {topics.joint_states: JOINT_STATE_TYPE, topics.goal: GOAL_TYPE,
                      topics.commands: COMMAND_TYPE}
    raw: Dict[str, List[Tuple[int, Any]]] = {topic: [] for topic in wanted}
    for topic, msgtype, log_ns, message in reader:
        expected = expected_types[topic]
        if msgtype != expected:
            raise BagError(f'{topic} carries {msgtype} messages, expected {expected}')
        raw[topic].append((log_ns, message))
    report = reader.report
    if not raw[topics.joint_states]:
        raise BagError(_missing_topic(bag, topics.joint_states, 'joint states',
                                      '--joint-states-topic', report))
    if not raw[topics.goal]:
        raise BagError(_missing_topic(bag, topics.goal, 'goals', '--goal-topic', report))

    order = JointOrder(joint_names)
    bad_messages: List[str] = []

    def sort(entries):
        # Stable: messages logged in the same nanosecond keep their file order.
        return sorted(entries, key=lambda entry: entry[0])

    state_entries = sort(raw[topics.joint_states])
    t0_ns = state_entries[0][0]
    states: List[Any] = []
    state_times: List[int] = []
    failures: List[Tuple[int, int, str]] = []
    for index, (log_ns, message) in enumerate(state_entries):
        sample = None
        try:
            sample = joint_state_from_msg(message)
            order.order(sample)
        except InvalidStateError as exc:
            failures.append((index, log_ns, str(exc)))
            if not allow_bad:
                continue
        states.append(sample)
        state_times.append(log_ns - t0_ns)
    if failures and not allow_bad:
        index, log_ns, problem = failures[0]
        raise _bad(topics.joint_states, index, len(state_entries), log_ns, t0_ns, problem,
                   len(failures))
    bad_messages.extend(f'{topics.joint_states} message {i} at {(n - t0_ns) * 1e-9:.3f} s: {p}'
                        for i, n, p in failures)

    goals: List[Any] = []
    goal_times: List[int] = []
    goal_entries = sort(raw[topics.goal])
    for index, (log_ns, message) in enumerate(goal_entries):
        try:
            goal = pose_goal_from_msg(message)
        except InvalidStateError as exc:
            if not allow_bad:
                raise _bad(topics.goal, index, len(goal_entries), log_ns, t0_ns, str(exc),
                           1) from None
            bad_messages.append(f'{topics.goal} message {index} at '
                                f'{(log_ns - t0_ns) * 1e-9:.3f} s: {exc} (dropped)')
            continue
        goals.append(goal)
        goal_times.append(log_ns - t0_ns)

    notes: List[str] = []
    command_times: List[int] = []
    commands: List[np.ndarray] = []
    skipped = 0
    for log_ns, message in sort(raw[topics.commands]):
        try:
            values = command_from_msg(message)
        except InvalidStateError:
            values = None
        if values is None or values.shape != (len(order),) or not np.isfinite(values).all():
            skipped += 1
            continue
        command_times.append(log_ns - t0_ns)
        commands.append(values)
    if skipped:
        notes.append(f'{skipped} recorded commands on {topics.commands} not compared (not '
                     f'{len(order)} finite values)')
    if not raw[topics.commands]:
        notes.append(f'no recorded commands on {topics.commands}: nothing to compare')
    return Session(
        bag=str(bag), topics=topics, t0_ns=t0_ns,
        state_times=np.array(state_times, dtype=np.int64), states=states,
        goal_times=np.array(goal_times, dtype=np.int64), goals=goals,
        command_times=np.array(command_times, dtype=np.int64),
        commands=np.array(commands) if commands else None, report=report,
        bad_messages=bad_messages, notes=notes)


def _missing_topic(bag, topic, what, option, report) -> str:
    from .bag import BagReader

    try:
        everything = BagReader(bag)
        for _ in everything:
            pass
        found = sorted(everything.report.topics)
    except JointLimitsQPError:
        found = []
    listed = ', '.join(f'{t} ({everything.report.topics[t][0]})' for t in found) or 'none'
    lost = '' if report.complete else f' (the bag is damaged: {report.describe()})'
    return f'{bag}: no {what} on {topic}{lost}; topics in the bag: {listed}; see {option}'


@dataclass
class ReplayRun:
    """The per-step arrays of one replay (controller joint order).

    ``t`` is the loop's time (s from the first joint state), ``t_ns`` the same in integer ns
    (what the bag's log times are compared with). ``command``, ``velocity`` and
    ``acceleration`` are the loop's (NaN while it waits for a
    joint state); ``q`` and ``dq`` the replayed trajectory that the report measures: the
    command in open loop, the fake hardware's state in closed loop.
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

    @property
    def steps(self) -> int:
        return int(self.t.shape[0])


def _grid(session: Session, dt: float) -> np.ndarray:
    """Step times in ns relative to the first joint state: ``round(k dt 1e9)``."""
    dt_ns = dt * 1e9
    count = int(math.floor(session.duration_ns / dt_ns + 1e-9)) + 1
    return np.round(np.arange(count) * dt * 1e9).astype(np.int64)


def _check_timing(timing: str, mode: str, session: Session):
    from .errors import InvalidParameterError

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
    from .control_loop import ControlLoop
    from .errors import InvalidParameterError
    from .fake_hardware import FakeHardware
    from .messages import JointOrder
    from .sim.closed_loop import Simulator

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
    if mode == 'closed-loop':
        q0, dq0 = _first_state(session, JointOrder(loop.joint_names))
        hardware = FakeHardware(loop.joint_names, q0, dt, initial_velocities=dq0)
        simulator = Simulator(loop, hardware, None, capacity=count)
    reached = False
    for k in range(count):
        goal = None
        if goal_at[k] > last_goal:
            last_goal = goal_at[k]
            goal = session.goals[last_goal]
            goals_sent += 1
        if simulator is not None:
            result = simulator.tick(goal)
        else:
            measured = None
            if state_at[k] > last_state:
                last_state = state_at[k]
                measured = session.states[last_state]
            result = loop.step(times[k], measured, goal)
        if goal is not None and result.goal_active:
            goals_accepted += 1
        if result.goal_reached and not reached:
            goals_reached += 1
        reached = result.goal_reached
        if result.command is not None:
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
        fallbacks=loop.fallback_count)


def _first_state(session: Session, order) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    for sample in session.states:
        if sample is not None:
            try:
                return order.order(sample)
            except InvalidStateError:
                continue
    raise BagError(f'{session.bag}: no usable joint state to start the fake hardware from')


def _peak_ratio(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> float:
    """Largest ``value / limit`` over the joints, each side against its own limit."""
    if values.size == 0:
        return 0.0
    return float(np.max(np.maximum(values / high, values / low)))


def command_difference(session: Session, run: ReplayRun,
                       joint_names: Sequence[str] = ()) -> Optional[Dict[str, Any]]:
    """Recorded against replayed commands at matching times; ``None`` without commands.

    A recorded command logged at ``L`` is compared with the replayed command of the last step
    at or before ``L`` (the command in force then); recorded commands before the first step
    with a command are not compared.
    """
    if session.commands is None:
        return None
    step = np.searchsorted(run.t_ns, session.command_times, side='right') - 1
    usable = step >= 0
    step = step[usable]
    recorded = session.commands[usable]
    replayed = run.command[step]
    has = np.isfinite(replayed).all(axis=1)
    recorded, replayed, step = recorded[has], replayed[has], step[has]
    names = list(joint_names)
    if recorded.shape[0] == 0:
        return {'recorded': int(session.commands.shape[0]), 'compared': 0,
                'max_abs_difference_rad': None, 'identical': False}
    difference = np.abs(replayed - recorded)
    worst = np.unravel_index(int(np.argmax(difference)), difference.shape)
    return {
        'recorded': int(session.commands.shape[0]),
        'compared': int(recorded.shape[0]),
        'max_abs_difference_rad': float(difference[worst]),
        'at_t_s': float(run.t[step[worst[0]]]),
        'joint': names[worst[1]] if names else int(worst[1]),
        'identical': bool(np.array_equal(replayed, recorded)),
        'steps_differing': int(np.count_nonzero((difference > 0.0).any(axis=1))),
    }


def commands_driver_view(times_ns: np.ndarray, commands: Optional[np.ndarray], config,
                         ) -> Optional[Dict[str, Any]]:
    """The driver's view of timed commands: resampled at the controller's rate, then judged.

    The commands are resampled with :func:`~joint_limits_qp.driver_view.resample_newest` at
    updates every ``dt`` from the first command (in integer nanoseconds, so that commands
    logged on the grid land on it exactly), as a 500 Hz controller manager applies them; rows
    with a non-finite value are dropped first (the driver drops them). The figures are
    :func:`~joint_limits_qp.driver_view.driver_view` against the configured velocity and
    acceleration limits (made symmetric). ``None`` without commands.
    """
    from .driver_view import driver_view, resample_newest
    from .fake_hardware import symmetric_limits

    if commands is None or commands.shape[0] == 0:
        return None
    finite = np.isfinite(commands).all(axis=1)
    if not finite.any():
        return None
    period_ns = round(config.dt * 1e9)
    _, applied = resample_newest(np.asarray(times_ns, dtype=float)[finite], commands[finite],
                                 float(period_ns))
    dq_max, ddq_max = symmetric_limits(config.limits)
    view = driver_view(applied, dq_max, ddq_max, period_ns * 1e-9)
    return {**view.as_dict(), 'commands': int(finite.sum()),
            'dropped_non_finite': int((~finite).sum())}


def _read_report(session: Session) -> Dict[str, Any]:
    report = session.report
    lost_range = None
    if report.lost_time_range_ns is not None:
        first, last = report.lost_time_range_ns
        lost_range = [(first - session.t0_ns) * 1e-9, (last - session.t0_ns) * 1e-9]
    return {
        'description': report.describe(),
        'complete': report.complete,
        'damaged': damaged(report),
        'messages_read': report.messages_read,
        'messages_expected': report.messages_expected,
        'messages_lost': report.messages_lost,
        'topics': {topic: {'type': kind, 'messages': count}
                   for topic, (kind, count) in sorted(report.topics.items())},
        'bytes_total': report.bytes_total,
        'bytes_unread': report.bytes_unread,
        'truncated': report.truncated,
        'summary_missing': report.summary_missing,
        'needs_recovery': report.needs_recovery,
        'lost_time_range_s': lost_range,
        'undecodable': report.undecodable,
        'out_of_order': report.out_of_order,
        'errors': list(report.errors),
        'notes': list(report.notes) + list(session.notes),
        'bad_messages': list(session.bad_messages),
        'joint_states': len(session.states),
        'goals': len(session.goals),
        'commands': 0 if session.commands is None else int(session.commands.shape[0]),
        'largest_joint_state_gap_s': float(np.max(np.diff(session.state_times))) * 1e-9
        if session.state_times.size > 1 else 0.0,
    }


def summarise(session: Session, run: ReplayRun, config) -> Dict[str, Any]:
    """The report of one replay (the ``replay.json`` of a single method)."""
    from .bench.peers import limits_report
    from .sim.pick_and_place import _percentiles, joint_summary

    limits = config.limits
    keep = np.isfinite(run.q).all(axis=1) & np.isfinite(run.acceleration).all(axis=1)
    q, dq, ddq = run.q[keep], run.dq[keep], run.acceleration[keep]
    if q.shape[0] == 0:
        raise BagError(f'{session.bag}: the controller never got a valid joint state')
    joints = joint_summary(config.joint_names, q, dq, ddq, limits.q_min, limits.q_max)
    chatter = limits_report(q, dq, ddq, limits, config.dt)
    commands = command_difference(session, run, config.joint_names)
    statuses: Dict[str, int] = {}
    for status in run.status:
        statuses[status] = statuses.get(status, 0) + 1
    return {
        'method': run.method,
        'params': run.params,
        'mode': run.mode,
        'timing': run.timing,
        'bag': session.bag,
        'topics': {'joint_states': session.topics.joint_states, 'goal': session.topics.goal,
                   'commands': session.topics.commands},
        'rate_hz': config.rate,
        'measured': 'the commanded trajectory' if run.mode == 'open-loop'
        else 'the fake hardware driven by the commands',
        'steps': run.steps,
        'steps_with_command': int(keep.sum()),
        'duration_s': float(run.t[-1]),
        'joints': joints,
        'max_violation_rad': max(j['max_violation_rad'] for j in joints.values()),
        'closest_approach_rad': min(min(j['closest_to_upper_rad'], j['closest_to_lower_rad'])
                                    for j in joints.values()),
        'max_abs_velocity': max(j['max_abs_velocity'] for j in joints.values()),
        'max_abs_acceleration': max(j['max_abs_acceleration'] for j in joints.values()),
        'velocity_limit_ratio': _peak_ratio(dq, limits.dq_min, limits.dq_max),
        'acceleration_limit_ratio': _peak_ratio(ddq, limits.ddq_min, limits.ddq_max),
        'velocity_excursion_rad_s': chatter['velocity_excursion_rad_s'],
        'acceleration_excursion_rad_s2': chatter['acceleration_excursion_rad_s2'],
        'chattering_index': chatter['chattering_index'],
        'chattering_per_s': chatter['chattering_per_s'],
        'step_time_us': _percentiles(run.step_time_us),
        'qp_solve_time_us': _percentiles(run.solve_time_us),
        'goals_sent': run.goals_sent,
        'goals_accepted': run.goals_accepted,
        'goals_reached': run.goals_reached,
        'status_steps': statuses,
        'resynchronisations': run.resync_count,
        # Joint states the loop refused as implausible (outside the robot's limits, too fast,
        # out of order), and steps whose command was the braking fallback: a bag can read
        # completely and still hold states no robot produced.
        'joint_states_refused': run.states_refused,
        'braking_fallbacks': run.fallbacks,
        'warnings': {'total': sum(run.warnings.values()),
                     'first': sorted(run.warnings, key=run.warnings.get, reverse=True)[:5]},
        'recorded_commands': commands,
        'driver_view': {
            'replayed_commands': commands_driver_view(run.t_ns, run.command, config),
            'recorded_commands': commands_driver_view(session.command_times,
                                                      session.commands, config),
        },
        'bag_read': _read_report(session),
    }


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


def _method_config(config_path, overrides, method):
    from .config import load_config

    overrides = list(overrides)
    if method is not None:
        overrides.append(('controller', 'method', method))
    return load_config(config_path, overrides)


def replay_bag(bag, method: Optional[str] = None, config_path=None,
               overrides: Sequence = (), mode: str = 'open-loop',
               topics: Topics = Topics(), allow_bad: bool = False,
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
    from .errors import InvalidParameterError
    from .limits import METHODS
    from .model import RobotModel

    if mode not in MODES:
        raise InvalidParameterError(f'mode {mode!r}: choose one of {", ".join(MODES)}')
    if method == 'all':
        # viability_jerk needs a jerk limit, which the configuration does not hold (yet).
        names = [name for name, cls in METHODS.items() if not cls.uses_previous_acceleration]
    else:
        names = [method]
    configs = {}
    for name in names:
        config = _method_config(config_path, overrides, name)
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
                  'table': table_rows(reports), 'methods': reports,
                  'bag_read': _read_report(session)}
    else:
        report = reports[base.method]
    return ReplayResult(report, runs, session)


def _view_figure(report: Dict[str, Any], key: str) -> Optional[float]:
    view = report['driver_view']['replayed_commands']
    return None if view is None else view[key]


def recorded_driver_view_line(report: Dict[str, Any]) -> Optional[str]:
    """One line on the bag's own commands as the driver applied them, or ``None``."""
    if 'driver_view' not in report:   # --method all: the first method's (the same bag)
        report = next(iter(report['methods'].values()))
    view = report['driver_view']['recorded_commands']
    if view is None:
        return None
    return (f"recorded commands, driver's view ({view['samples']} updates at "
            f"{report['rate_hz']:g} Hz, newest by log time): worst step "
            f"{view['worst_step_ratio']:.3g} x dq_max dt, {view['steps_over']} over; worst "
            f"second difference {view['worst_second_difference_ratio']:.3g} x ddq_max dt^2, "
            f"{view['share_second_differences_over']:.2%} over")


def table_rows(reports: Dict[str, Dict[str, Any]]) -> List[Dict[str, Any]]:
    """One row per method: the numbers of the ``--method all`` table."""
    rows = []
    for name, rep in reports.items():
        commands = rep['recorded_commands']
        rows.append({
            'method': name,
            'max_violation_rad': rep['max_violation_rad'],
            'closest_approach_rad': rep['closest_approach_rad'],
            'max_abs_velocity': rep['max_abs_velocity'],
            'max_abs_acceleration': rep['max_abs_acceleration'],
            'velocity_limit_ratio': rep['velocity_limit_ratio'],
            'acceleration_limit_ratio': rep['acceleration_limit_ratio'],
            'chattering_index': rep['chattering_index'],
            'step_p50_us': rep['step_time_us']['p50'],
            'step_p99_us': rep['step_time_us']['p99'],
            'goals_reached': rep['goals_reached'],
            'goals_sent': rep['goals_sent'],
            'command_difference_rad': None if commands is None
            else commands['max_abs_difference_rad'],
            'driver_step_ratio': _view_figure(rep, 'worst_step_ratio'),
            'driver_share_over': _view_figure(rep, 'share_second_differences_over'),
        })
    return rows


def format_table(rows: List[Dict[str, Any]]) -> str:
    """The rows of :func:`table_rows` as aligned text.

    ``max|dq|`` and ``max|ddq|`` are the peaks over the joints, with in brackets the largest
    share of its own limit that any joint used (the joints' limits differ). ``drv step`` and
    ``drv ddq>1`` are the driver's view of the replayed commands (resampled at the rate): the
    largest step over ``dq_max dt`` and the share of updates whose second difference exceeds
    ``ddq_max dt^2``.
    """
    header = (f'{"method":<11}{"violation":>10}{"closest":>10}{"max|dq|":>13}'
              f'{"max|ddq|":>13}{"chatter":>10}{"p50":>6}{"p99":>6}{"goals":>7}'
              f'{"cmd diff":>10}{"drv step":>10}{"drv ddq>1":>11}')
    units = (f'{"":<11}{"rad":>10}{"rad":>10}{"rad/s (lim)":>13}{"rad/s2 (lim)":>13}'
             f'{"rad/s2":>10}{"us":>6}{"us":>6}{"":>7}{"rad":>10}{"x dq dt":>10}'
             f'{"updates":>11}')
    lines = [header, units]
    for row in rows:
        diff = row['command_difference_rad']
        velocity = f'{row["max_abs_velocity"]:.3g} ({row["velocity_limit_ratio"]:.0%})'
        acceleration = (f'{row["max_abs_acceleration"]:.3g} '
                        f'({row["acceleration_limit_ratio"]:.0%})')
        goals = f'{row["goals_reached"]}/{row["goals_sent"]}'
        lines.append(
            f'{row["method"]:<11}{row["max_violation_rad"]:>10.3g}'
            f'{row["closest_approach_rad"]:>10.3g}{velocity:>13}{acceleration:>13}'
            f'{row["chattering_index"]:>10.4g}{row["step_p50_us"]:>6.0f}'
            f'{row["step_p99_us"]:>6.0f}{goals:>7}'
            f'{"-" if diff is None else format(diff, ".3g"):>10}'
            f'{_cell(row.get("driver_step_ratio"), ".3g"):>10}'
            f'{_cell(row.get("driver_share_over"), ".2%"):>11}')
    return '\n'.join(lines)


def _cell(value, spec: str) -> str:
    return '-' if value is None else format(value, spec)


def _recorded_positions(session: Session, names) -> np.ndarray:
    from .messages import JointOrder

    order = JointOrder(names)
    rows = np.full((len(session.states), len(names)), math.nan)
    for k, sample in enumerate(session.states):
        try:
            rows[k] = order.order(sample, check_finite=False)[0]
        except (InvalidStateError, AttributeError):
            pass  # an unusable state kept by allow_bad: a gap in the line
    return rows


def plot(result: ReplayResult, config, path):
    """Each joint's replayed position against its limits (dashed), one line per method.

    Two rows of the six joints, and a third that zooms on the three joints that come closest
    to a limit: the signed distance past the nearest limit (positive: a violation).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    limits = config.limits
    names = config.joint_names
    fig, axes = plt.subplots(3, 3, figsize=(13, 9), sharex=True)
    session = result.session
    recorded = None
    if result.report.get('mode') == 'open-loop':
        recorded = _recorded_positions(session, names)
    state_t = session.state_times * 1e-9
    for i, (ax, name) in enumerate(zip(axes[:2].ravel(), names, strict=False)):
        if recorded is not None:
            ax.plot(state_t, recorded[:, i], color='0.6', lw=2.5, label='recorded', zorder=1)
        for method, run in result.runs.items():
            ax.plot(run.t, run.q[:, i], lw=1.0, label=method, zorder=2)
        for bound in (limits.q_min[i], limits.q_max[i]):
            ax.axhline(bound, ls='--', lw=1.0, color='black')
        ax.set_title(f'joint {i + 1}: {name}', fontsize=9)
        ax.set_ylabel('q [rad]')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc='best')

    def past_limit(q, i):
        return np.maximum(q - limits.q_max[i], limits.q_min[i] - q)

    closest = {}
    for run in result.runs.values():
        for i in range(len(names)):
            closest[i] = max(closest.get(i, -math.inf), float(np.nanmax(past_limit(run.q[:, i],
                                                                                   i))))
    for ax, i in zip(axes[2], sorted(closest, key=closest.get, reverse=True)[:3],
                     strict=False):
        if recorded is not None:
            ax.plot(state_t, past_limit(recorded[:, i], i), color='0.6', lw=2.5, zorder=1)
        for run in result.runs.values():
            ax.plot(run.t, past_limit(run.q[:, i], i), lw=1.0, zorder=2)
        ax.axhline(0.0, ls='--', lw=1.0, color='black')
        top = max(closest[i], 0.0)
        ax.set_ylim(-max(0.05, 2.0 * top), 1.3 * top + 0.005)
        ax.set_title(f'{names[i]}: past its nearest limit (zoom)', fontsize=9)
        ax.set_ylabel('rad')
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('t [s] from the first joint state')
    mode = result.report.get('mode')
    fig.suptitle(f'replay of {Path(session.bag).name} ({mode}): joints against their '
                 'limits (dashed)')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument('bag', type=Path, help='a ROS 2 MCAP bag: a .mcap file or a rosbag2 '
                        'folder with metadata.yaml')
    parser.add_argument('--method', default=None,
                        help="bound method (naive, psap, cbf, invariance, viability) or 'all'; "
                             "default: the configuration's")
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS 2 parameter file (default: config/ur5e.yaml)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='KEY=VALUE',
                        help='override a controller parameter, e.g. gains.stiffness='
                             '[20.0,20.0,20.0,10.0,10.0,10.0] (repeatable)')
    parser.add_argument('--mode', choices=MODES, default='open-loop',
                        help='open-loop: the recorded joint states; closed-loop: the recorded '
                             'goals drive the fake hardware (default: open-loop)')
    parser.add_argument('--timing', choices=TIMINGS, default='rate',
                        help="open loop: step at the controller's rate from the first joint "
                             "state (rate, default) or at each recorded command's log time, "
                             'as the recording controller stepped (commands)')
    parser.add_argument('--joint-states-topic', default=JOINT_STATES_TOPIC)
    parser.add_argument('--goal-topic', default=GOAL_TOPIC)
    parser.add_argument('--commands-topic', default=COMMAND_TOPIC)
    parser.add_argument('--allow-bad-messages', action='store_true',
                        help='replay past unusable joint states and goals, as the controller '
                             'node would receive them, instead of refusing the bag')
    parser.add_argument('--allow-damaged', action='store_true',
                        help='exit 0 on a truncated or corrupt bag (it is replayed with what '
                             'could be read either way; the report says what was lost)')
    parser.add_argument('--out', type=Path, default=Path('out/replay'),
                        help='output folder (default: out/replay)')
    parser.add_argument('--no-figure', action='store_true', help='skip the PNG')


def run(args) -> int:
    topics = Topics(args.joint_states_topic, args.goal_topic, args.commands_topic)
    result = replay_bag(args.bag, args.method, args.config, args.overrides, args.mode,
                        topics, args.allow_bad_messages, args.timing)
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BagError(f'{out}: cannot create the output folder ({error.strerror})') from None
    report = result.report
    config = _method_config(args.config, args.overrides,
                            None if args.method == 'all' else args.method)
    if not args.no_figure:
        plot(result, config, out / FIGURE_NAME)
        report['figure'] = FIGURE_NAME
    (out / REPORT_NAME).write_text(json.dumps(report, indent=2) + '\n')
    read = report['bag_read']
    print(f'replay of {result.session.bag} ({args.mode}): {read["description"]}')
    if args.method == 'all':
        print(format_table(report['table']))
    else:
        rows = table_rows({report['method']: report})
        print(format_table(rows))
        commands = report['recorded_commands']
        if commands is not None and commands['compared']:
            print(f'recorded commands: {commands["compared"]} compared, largest difference '
                  f'{commands["max_abs_difference_rad"]:.3g} rad'
                  + (' (identical)' if commands['identical'] else ''))
    line = recorded_driver_view_line(report)
    if line is not None:
        print(line)
    figure = '' if args.no_figure else f'; figure: {out / FIGURE_NAME}'
    print(f'report: {out / REPORT_NAME}{figure}')
    if result.session.report.needs_recovery:
        print(f'note: {result.session.bag} needs recovery to open in ros2 bag, rosbags or '
              f'Foxglove: python -m joint_limits_qp bag recover {result.session.bag} --out '
              'FIXED.mcap')
    if damaged(result.session.report):
        states = result.session.state_times
        print(f'{"warning" if args.allow_damaged else "error"}: {result.session.bag} is '
              f'damaged ({read["description"]}); replayed the {states.size} joint states that '
              f'could be read (0-{states[-1] * 1e-9:.3f} s); see {out / REPORT_NAME}',
              file=sys.stderr)
        return 0 if args.allow_damaged else 1
    return 0


def damaged(report) -> bool:
    """Whether a read lost data (a file without summary but with all its data is not)."""
    return bool(report.truncated or report.bytes_unread or report.errors or report.undecodable
                or report.messages_lost)
