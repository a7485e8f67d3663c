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

"""The report of a replay (``replay.json``): limits, peaks, timing, commands, the bag read."""

from typing import Any, Dict, List, Optional, Sequence, Tuple, TYPE_CHECKING

import numpy as np

from .loading import Session
from ..errors import BagError
from ..harness.driver_view import driver_view, resample_newest
from ..harness.fake_hardware import symmetric_limits
from ..harness.metrics import joint_summary, limits_report, max_abs_jerk, peak_ratio, percentiles
from ..streaming import hermite
from ..streaming.played import play_plans

if TYPE_CHECKING:  # the engine imports this module
    from .engine import ReplayRun


def command_difference(session: Session, run: 'ReplayRun',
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


def plan_difference(session: Session, run: 'ReplayRun') -> Optional[Dict[str, Any]]:
    """Recorded against replayed plans; ``None`` without recorded plans.

    A recorded plan logged at ``L`` is compared with the replayed plan of the last step at or
    before ``L`` that published one: the replayed plan sampled at the recorded plan's knots,
    against the recorded positions there. ``identical``: every compared pair has the same knots
    (positions and velocities bit for bit, times within the bag's nanosecond).
    """
    if not session.plans:
        return None
    published_ns, replayed_plans = published_plans(run)
    # The replayed plan in force at each recorded plan's log time (-1: none yet).
    in_force = np.searchsorted(published_ns, session.plan_times, side='right') - 1
    worst = 0.0
    compared = 0
    identical = True
    for at, recorded in zip(in_force.tolist(), session.plans, strict=True):
        if at < 0:
            continue
        replayed = replayed_plans[at]
        compared += 1
        worst = max(worst, float(np.abs(hermite(replayed, recorded.times)[0]
                                        - recorded.positions).max()))
        identical = identical and (
            replayed.times.shape == recorded.times.shape
            and np.array_equal(replayed.positions, recorded.positions)
            and np.array_equal(replayed.velocities, recorded.velocities)
            and float(np.abs(replayed.times - recorded.times).max()) <= 2e-9)
    return {'recorded': len(session.plans), 'compared': compared,
            'max_abs_difference_rad': worst if compared else None,
            'identical': bool(identical and compared)}


def published_plans(run: 'ReplayRun') -> Tuple[np.ndarray, List[Any]]:
    """The replayed steps' plans, where one was published, and their steps' times (ns).

    A step ahead of its plan publishes none.
    """
    steps = [k for k, plan in enumerate(run.plans or []) if plan is not None]
    return run.t_ns[steps] if steps else np.zeros(0, dtype=np.int64), [
        run.plans[k] for k in steps]


def plans_driver_view(times_ns: np.ndarray, plans, config) -> Optional[Dict[str, Any]]:
    """The driver's view of timed plans as joint_trajectory_controller plays them.

    :func:`~joint_limits_qp.streaming.played.play_plans` at the controller's rate from the
    first plan's arrival, judged as :func:`commands_driver_view` judges positions. ``None``
    without plans.
    """
    if not plans:
        return None
    period_ns = round(config.dt * 1e9)
    applied = play_plans(times_ns, plans, period_ns)
    dq_max, ddq_max = symmetric_limits(config.limits)
    view = driver_view(applied, dq_max, ddq_max, period_ns * 1e-9)
    return {**view.as_dict(), 'plans': len(plans)}


def commands_driver_view(times_ns: np.ndarray, commands: Optional[np.ndarray], config,
                         ) -> Optional[Dict[str, Any]]:
    """The driver's view of timed commands: resampled at the controller's rate, then judged.

    The commands are resampled with :func:`~joint_limits_qp.harness.driver_view.resample_newest` at
    updates every ``dt`` from the first command (in integer nanoseconds, so that commands
    logged on the grid land on it exactly), as a 500 Hz controller manager applies them; rows
    with a non-finite value are dropped first (the driver drops them). The figures are
    :func:`~joint_limits_qp.harness.driver_view.driver_view` against the configured velocity and
    acceleration limits (made symmetric). ``None`` without commands.
    """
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


def read_report(session: Session) -> Dict[str, Any]:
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


def jerk_figures(acceleration: np.ndarray, config) -> Tuple[float, Optional[float]]:
    r"""The peak jerk of the commanded accelerations, and its ratio to the jerk limit.

    :math:`\max_{k,j} |\ddot q_{k,j} - \ddot q_{k-1,j}| / dt` over consecutive steps that both
    have a command (:func:`~joint_limits_qp.harness.metrics.max_abs_jerk`), rad/s^3; the ratio is
    the largest over the joints of each joint's peak over its limit ``limits.dddq_max`` (a scalar
    or one value per joint), ``None`` when the configuration has no (positive, finite) limit.
    """
    per_joint = max_abs_jerk(acceleration, config.dt)
    peak = float(per_joint.max()) if per_joint.size else 0.0
    limit = getattr(config.limits, 'dddq_max', None)
    if limit is None or per_joint.size == 0:
        return peak, None
    try:
        limit = np.broadcast_to(np.abs(np.asarray(limit, dtype=float)), per_joint.shape)
    except ValueError:
        return peak, None   # not one limit per joint: no ratio to give
    if not (np.isfinite(limit).all() and (limit > 0).all()):
        return peak, None
    return peak, float(np.max(per_joint / limit))


def summarise(session: Session, run: 'ReplayRun', config) -> Dict[str, Any]:
    """The report of one replay (the ``replay.json`` of a single method)."""
    limits = config.limits
    keep = np.isfinite(run.q).all(axis=1) & np.isfinite(run.acceleration).all(axis=1)
    q, dq, ddq = run.q[keep], run.dq[keep], run.acceleration[keep]
    if q.shape[0] == 0:
        raise BagError(f'{session.bag}: the controller never got a valid joint state')
    joints = joint_summary(config.joint_names, q, dq, ddq, limits.q_min, limits.q_max)
    chatter = limits_report(q, dq, ddq, limits, config.dt)
    commands = command_difference(session, run, config.joint_names)
    jerk, jerk_ratio = jerk_figures(run.acceleration, config)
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
        'velocity_limit_ratio': peak_ratio(dq, limits.dq_min, limits.dq_max),
        'acceleration_limit_ratio': peak_ratio(ddq, limits.ddq_min, limits.ddq_max),
        'max_abs_jerk': jerk,
        'jerk_limit_ratio': jerk_ratio,
        'velocity_excursion_rad_s': chatter['velocity_excursion_rad_s'],
        'acceleration_excursion_rad_s2': chatter['acceleration_excursion_rad_s2'],
        'chattering_index': chatter['chattering_index'],
        'chattering_per_s': chatter['chattering_per_s'],
        'step_time_us': percentiles(run.step_time_us),
        'qp_solve_time_us': percentiles(run.solve_time_us),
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
        'command_interface': run.command_interface,
        'recorded_commands': commands,
        'recorded_plans': plan_difference(session, run),
        'driver_view': {
            'replayed_commands': commands_driver_view(run.t_ns, run.command, config),
            'recorded_commands': commands_driver_view(session.command_times,
                                                      session.commands, config),
            'replayed_plans': plans_driver_view(*published_plans(run), config),
            'recorded_plans': plans_driver_view(session.plan_times, session.plans, config),
        },
        'bag_read': read_report(session),
    }


def damaged(report) -> bool:
    """Whether a read lost data (a file without summary but with all its data is not)."""
    return bool(report.truncated or report.bytes_unread or report.errors or report.undecodable
                or report.messages_lost)
