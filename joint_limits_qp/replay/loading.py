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

"""Reading a bag for replay: the joint states, goals and commands, checked, on one clock."""

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..bag import BagReader
from ..errors import BagError, InvalidStateError, JointLimitsQPError
from ..interfaces.messages import (
    command_from_msg,
    joint_state_from_msg,
    JointOrder,
    plan_from_trajectory_msg,
    pose_goal_from_msg,
)
from ..interfaces.topics import (
    COMMAND_TOPIC,
    COMMAND_TYPE,
    GOAL_TOPIC,
    GOAL_TYPE,
    JOINT_STATE_TYPE,
    JOINT_STATES_TOPIC,
    TRAJECTORY_TOPIC,
    TRAJECTORY_TYPE,
)


@dataclass(frozen=True)
class Topics:
    """The topics a replay reads."""

    joint_states: str = JOINT_STATES_TOPIC
    goal: str = GOAL_TOPIC
    commands: str = COMMAND_TOPIC
    trajectory: str = TRAJECTORY_TOPIC


#: The session's topics (:mod:`joint_limits_qp.interfaces.topics`).
DEFAULT_TOPICS = Topics()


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
        plan_times: log times of the recorded plans (the trajectory interface), relative, ns.
        plans: the recorded plans (:class:`~joint_limits_qp.streaming.JointPlan`, controller
            order, times in s relative to the first joint state's log time).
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
    plan_times: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    plans: List[Any] = field(default_factory=list)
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


def load_session(bag, joint_names: Sequence[str], topics: Topics = DEFAULT_TOPICS,
                 allow_bad: bool = False) -> Session:
    """Read and check the joint states, goals, commands and plans of ``bag``.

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
    wanted = (topics.joint_states, topics.goal, topics.commands, topics.trajectory)
    reader = BagReader(bag, wanted)
    expected_types = {topics.joint_states: JOINT_STATE_TYPE, topics.goal: GOAL_TYPE,
                      topics.commands: COMMAND_TYPE, topics.trajectory: TRAJECTORY_TYPE}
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
    plan_times: List[int] = []
    plans: List[Any] = []
    refused = 0
    for log_ns, message in sort(raw[topics.trajectory]):
        try:
            plan = plan_from_trajectory_msg(message, order.names, t0_ns).check()
        except InvalidStateError:
            refused += 1
            continue
        plan_times.append(log_ns - t0_ns)
        plans.append(plan)
    if refused:
        notes.append(f'{refused} recorded plans on {topics.trajectory} not compared (not a '
                     f"plan joint_trajectory_controller would play for the controller's joints)")
    if not raw[topics.commands] and not raw[topics.trajectory]:
        notes.append(f'no recorded commands on {topics.commands} or plans on '
                     f'{topics.trajectory}: nothing to compare')
    return Session(
        bag=str(bag), topics=topics, t0_ns=t0_ns,
        state_times=np.array(state_times, dtype=np.int64), states=states,
        goal_times=np.array(goal_times, dtype=np.int64), goals=goals,
        command_times=np.array(command_times, dtype=np.int64),
        commands=np.array(commands) if commands else None, report=report,
        plan_times=np.array(plan_times, dtype=np.int64), plans=plans,
        bad_messages=bad_messages, notes=notes)


def _missing_topic(bag, topic, what, option, report) -> str:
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
