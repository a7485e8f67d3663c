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

"""The pick-and-place goals, sent one after another: the goal sender's logic, without ROS.

:class:`GoalSequence` is what the ``pick_and_place`` node does, driven by the controller's
status and a clock: it waits until the controller is ready (``holding`` or ``reached``), then for
each waypoint hands out a :class:`~joint_limits_qp.interfaces.state.PoseGoal` to send and follows
the status:

- ``tracking`` means the goal was accepted; without it within ``accept_timeout`` s the goal was
  refused (wrong frame, out of reach, no valid joint state) and the sequence stops (a goal sent
  while the status is ``tracking`` already, the previous one given up, counts as accepted: the
  latched status does not change);
- ``reached`` held for ``settle_time`` s: the next goal;
- ``stopping`` or ``error``, or ``holding`` once the goal was accepted: the controller dropped
  the goal (a stall of its joint states, an error; ``holding`` alone when the statuses between
  were missed); once it holds again the same goal is sent again (at most :data:`RESENDS` times a
  goal; its ``goal_timeout`` starts anew), where it used to give up: a stall of a loaded
  machine is no reason to abandon the task. Dropped again after that, the sequence stops;
- a goal not reached within ``goal_timeout`` s is given up and the next one sent.

Times are seconds on whatever clock the caller uses (the node's: sim time with
``use_sim_time``). :class:`GoalOutcome` records each goal, for the node and for the simulator.

The simulator (:meth:`~joint_limits_qp.sim.closed_loop.Simulator.run_sequence`) drives the same
class: after each step it passes the loop's status on (when it changed) and calls :meth:`tick`
with the step's time, and ``send_at`` the next step's, which takes the goal handed out (its
stamp and send time); its controller takes its first joint state and the first goal in one
step, so it starts without waiting for a ready status (``wait_for_ready=False``).
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

from ..control_loop import ERROR, HOLDING, REACHED, STOPPING, TRACKING
from ..errors import InvalidParameterError
from ..interfaces.state import PoseGoal

#: The controller's statuses in which it takes a first goal: active, with joint states.
READY = (HOLDING, REACHED)

#: Seconds to wait for ``tracking`` after a goal was sent (the node's ``accept_timeout``).
ACCEPT_TIMEOUT = 2.0

#: Times a goal the controller dropped is sent again once it holds again.
RESENDS = 3


@dataclass
class GoalOutcome:
    """How one goal went (times in s since the first goal was sent).

    Attributes:
        name: the waypoint's name.
        sent: when it was sent.
        reached_at: when it was reached (``None``: not reached).
        accepted: when the controller started tracking it (``None``: not seen).
        failure: why it was not reached (empty when it was, or not yet known).
        goal: the goal sent.
        position_error: distance (m) of the tool from the goal at the end (NaN: not measured).
        orientation_error: the angle (rad) likewise.
        resent: times it was sent again after the controller dropped it.
    """

    name: str
    sent: float
    reached_at: Optional[float] = None
    accepted: Optional[float] = None
    failure: str = ''
    goal: Optional[PoseGoal] = None
    position_error: float = math.nan
    orientation_error: float = math.nan
    resent: int = 0

    @property
    def reached(self) -> bool:
        return self.reached_at is not None


class GoalSequence:
    """The goal sender's state machine (see the module).

    Args:
        waypoints: :class:`~joint_limits_qp.config.Waypoint` s in order.
        frame_id: the goals' frame.
        accept_timeout: s to wait for ``tracking`` after a goal was sent.
        goal_timeout: s to wait for a goal to be reached.
        settle_time: s a goal must stay ``reached``.
        wait_for_ready: the first goal waits for a status in :data:`READY` (the node: the
            controller may not be up yet); ``False``: it is handed out at the first tick.

    Raises:
        InvalidParameterError: no waypoints or a negative or non-finite time.
    """

    def __init__(self, waypoints: Sequence, frame_id: str, accept_timeout: float,
                 goal_timeout: float, settle_time: float, wait_for_ready: bool = True):
        if not waypoints:
            raise InvalidParameterError('a goal sequence needs at least one waypoint')
        for name, value in (('accept_timeout', accept_timeout), ('goal_timeout', goal_timeout),
                            ('settle_time', settle_time)):
            if not (math.isfinite(value) and value >= 0.0):
                raise InvalidParameterError(f'{name} must be finite and >= 0, got {value!r}')
        self.waypoints = tuple(waypoints)
        self.frame_id = frame_id
        self.accept_timeout = float(accept_timeout)
        self.goal_timeout = float(goal_timeout)
        self.settle_time = float(settle_time)
        self.wait_for_ready = bool(wait_for_ready)
        self.outcomes: List[GoalOutcome] = []
        self.status: Optional[str] = None
        self.done = False
        self._index = -1
        self._start: Optional[float] = None
        self._reached_since: Optional[float] = None
        self._dropped = False

    @property
    def reached_count(self) -> int:
        return sum(o.reached for o in self.outcomes)

    @property
    def all_reached(self) -> bool:
        return self.done and len(self.outcomes) == len(self.waypoints) and all(
            o.reached for o in self.outcomes)

    def on_status(self, status: str, now: float):
        """The controller's status changed to ``status`` at ``now``."""
        self.status = status
        outcome = self.outcomes[-1] if self.outcomes else None
        if outcome is None or outcome.failure or outcome.reached:
            return
        if status == TRACKING and outcome.accepted is None:
            outcome.accepted = now - self._start
        if status == REACHED and outcome.accepted is not None:
            self._reached_since = now
        else:
            self._reached_since = None

    def tick(self, now: float, ready: bool = True,
             send_at: Optional[float] = None) -> Tuple[Optional[PoseGoal], List[tuple]]:
        """What to do at ``now``: ``(goal to send or None, [(level, message), ...])``.

        Args:
            now: the clock, s.
            ready: the controller can be sent goals (it subscribes to them); the first goal
                waits for it and for a status in :data:`READY` (unless ``wait_for_ready`` is
                false).
            send_at: when a goal handed out now gets to the controller, s (``None``: now):
                its stamp, its ``sent`` time, and the time against which ``goal_timeout``
                runs out (the simulator: its next step).
        Levels are ``info``, ``warning`` and ``error``.
        """
        messages = []
        send_at = now if send_at is None else send_at
        if self.done:
            return None, messages
        if self._index < 0:
            if ready and (self.status in READY or not self.wait_for_ready):
                return self._send(0, send_at, messages), messages
            return None, messages
        outcome = self.outcomes[-1]
        elapsed = now - self._start - outcome.sent
        if outcome.accepted is None:
            if elapsed > self.accept_timeout:
                self._fail(outcome, f'not accepted within {self.accept_timeout:g} s (status '
                                    f"{self.status!r}; see the controller's log)", messages)
            return None, messages
        # Holding after the goal was accepted: the controller dropped it too, whatever the
        # statuses between (a status subscriber on a loaded machine can miss a ``stopping``).
        if self.status in (STOPPING, ERROR) or (self.status == HOLDING and not self._dropped):
            if outcome.resent >= RESENDS:
                self._fail(outcome, f'dropped by the controller (status {self.status!r}) after '
                                    f'{RESENDS} re-sends', messages)
            elif not self._dropped:
                self._dropped = True
                messages.append(('warning', f'{outcome.name!r}: dropped by the controller '
                                            f'(status {self.status!r}); sent again once it '
                                            'holds again'))
            return None, messages
        if self._dropped:
            if self.status not in READY:
                return None, messages
            self._dropped = False
            return self._resend(outcome, send_at, messages), messages
        if self._reached_since is not None and now - self._reached_since >= self.settle_time:
            outcome.reached_at = self._reached_since - self._start
            messages.append(('info', f'{outcome.name!r} reached after '
                                     f'{outcome.reached_at - outcome.sent:.2f} s'))
            return self._next(send_at, messages), messages
        if send_at - self._start - outcome.sent >= self.goal_timeout:
            outcome.failure = f'not reached within {self.goal_timeout:g} s'
            messages.append(('warning', f'{outcome.name!r}: {outcome.failure}; next goal'))
            return self._next(send_at, messages), messages
        return None, messages

    def _send(self, index: int, now: float, messages) -> PoseGoal:
        waypoint = self.waypoints[index]
        if self._start is None:
            self._start = now
        self._index = index
        self._reached_since = None
        goal = PoseGoal(now, self.frame_id, waypoint.position, waypoint.quaternion_xyzw)
        # Sent while the controller still tracks the previous goal (given up), its acceptance
        # is a ``tracking`` status again: the controller publishes it for every goal it takes.
        outcome = GoalOutcome(waypoint.name, now - self._start, goal=goal)
        self.outcomes.append(outcome)
        messages.append(('info', f'goal {index + 1}/{len(self.waypoints)} {waypoint.name!r}: '
                                 f'position {waypoint.position.tolist()}, orientation '
                                 f'{waypoint.quaternion_xyzw.tolist()}'))
        return goal

    def _resend(self, outcome: GoalOutcome, now: float, messages) -> PoseGoal:
        """The dropped goal again, as new: waiting for its acceptance, its timeout anew."""
        waypoint = self.waypoints[self._index]
        outcome.resent += 1
        outcome.accepted = None
        outcome.sent = now - self._start
        self._reached_since = None
        goal = PoseGoal(now, self.frame_id, waypoint.position, waypoint.quaternion_xyzw)
        outcome.goal = goal
        messages.append(('info', f'goal {self._index + 1}/{len(self.waypoints)} '
                                 f'{waypoint.name!r} sent again ({outcome.resent}/{RESENDS})'))
        return goal

    def _next(self, now: float, messages) -> Optional[PoseGoal]:
        if self._index + 1 < len(self.waypoints):
            return self._send(self._index + 1, now, messages)
        self._finish(messages)
        return None

    def _fail(self, outcome: GoalOutcome, reason: str, messages):
        outcome.failure = reason
        messages.append(('error', f'{outcome.name!r}: {reason}; stopping'))
        self._finish(messages)

    def _finish(self, messages):
        self.done = True
        messages.append(('info', f'{self.reached_count}/{len(self.waypoints)} goals reached'))


__all__ = ['ACCEPT_TIMEOUT', 'GoalOutcome', 'GoalSequence', 'READY', 'RESENDS']
