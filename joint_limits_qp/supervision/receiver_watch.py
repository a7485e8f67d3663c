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

"""Commands that go nowhere, named: no receiver on the command topic, or an arm not following.

Tried as a user who forgot to switch controllers would (the UR driver's
joint_trajectory_controller active, the node streaming to forward_position_controller, or the
other way round): the arm never moves, and without this the loop re-synchronises to the
measurement every few seconds for ever, saying nothing useful. :class:`ReceiverWatch` is
checked a few times a second (the node's diagnostics timer) with the command topic's subscriber
count and the loop's re-synchronisation count, and says once, by an event, when to stop:

- ``MISSING``: no subscriber for :data:`NO_RECEIVER_AFTER` s. The arm is held (the node skips
  its steps: nothing could move it), until
- ``BACK``: a subscriber again: the caller starts the loop afresh from the measured state (as at
  activation) and calls :meth:`ReceiverWatch.restart`;
- ``NOT_FOLLOWING``: :data:`FOLLOW_RESYNCS` re-synchronisations within :data:`FOLLOW_WINDOW` s
  while a subscriber is there (a controller takes the commands but is not the one driving the
  arm, or the robot is not in remote control). Held until :meth:`ReceiverWatch.reset` (a new
  activation): the watch cannot tell when that changes.

:attr:`ReceiverWatch.reason` and :attr:`ReceiverWatch.advice` say what is wrong and what to
check, naming the topic, the command interface and the controller that should take it.
"""

from collections import deque
from typing import Optional

#: Seconds without a subscriber on the command topic before the watch says so and holds.
NO_RECEIVER_AFTER = 1.0
#: This many re-synchronisations to the measurement within FOLLOW_WINDOW s: the arm does not
#: follow the commands.
FOLLOW_RESYNCS = 3
FOLLOW_WINDOW = 10.0

#: The controller that takes each command interface's topic.
RECEIVERS = {'position': 'forward_position_controller',
             'trajectory': 'joint_trajectory_controller (scaled_joint_trajectory_controller '
                           'on the UR driver)'}

#: The events of :meth:`ReceiverWatch.check`.
MISSING = 'missing'
BACK = 'back'
NOT_FOLLOWING = 'not_following'


class ReceiverWatch:
    """Whether the commands reach an arm that follows them (see the module).

    Args:
        topic: the command topic (resolved), for the messages.
        command_interface: ``position`` or ``trajectory``.
    """

    def __init__(self, topic: str, command_interface: str):
        self.topic = topic
        self.command_interface = command_interface
        self.reason = ''
        self.advice = ''
        self.reset()

    def reset(self):
        """A new activation: nothing known, nothing held."""
        self.missing = False
        self.not_following = False
        self._missing_since: Optional[float] = None
        self.restart(0)

    def restart(self, resync_count: int = 0):
        """A fresh loop (after ``BACK``): its re-synchronisations count from ``resync_count``."""
        self._resync_times = deque()
        self._resyncs_seen = int(resync_count)

    @property
    def holding(self) -> bool:
        """Whether the caller must hold the arm (skip its steps)."""
        return self.missing or self.not_following

    def check(self, now: float, subscribers: int, resync_count: int) -> Optional[str]:
        """One look at the command topic and the loop; an event when something changed.

        Args:
            now: the time, s.
            subscribers: subscribers on the command topic.
            resync_count: the loop's re-synchronisations so far.

        Returns:
            ``MISSING``, ``BACK``, ``NOT_FOLLOWING`` (each once, when it happens), else ``None``.
        """
        if self.not_following:
            return None
        if subscribers > 0:
            self._missing_since = None
            if self.missing:
                self.missing = False
                return BACK
            return NOT_FOLLOWING if self._not_following(now, resync_count) else None
        if self._missing_since is None:
            self._missing_since = now
        if self.missing or now - self._missing_since < NO_RECEIVER_AFTER:
            return None
        receiver = RECEIVERS.get(self.command_interface, 'its controller')
        other = 'position' if self.command_interface == 'trajectory' else 'trajectory'
        self.reason = (f'no subscriber on {self.topic}: the {self.command_interface} interface '
                       f'sends its commands to {receiver}')
        self.advice = (
            f'{self.reason}, which is not running or not active, so the commands go nowhere and '
            'the arm does not move. Holding. Check `ros2 control list_controllers`; activate it '
            'with `ros2 control switch_controllers --activate <controller> --deactivate <the '
            'active one>` (or the switch_controller parameter), or run this node with '
            f"command_interface:={other} if that is the active controller's.")
        self.missing = True
        return MISSING

    def _not_following(self, now: float, resync_count: int) -> bool:
        if resync_count > self._resyncs_seen:
            self._resync_times.extend([now] * (resync_count - self._resyncs_seen))
        self._resyncs_seen = max(self._resyncs_seen, resync_count)
        while self._resync_times and now - self._resync_times[0] > FOLLOW_WINDOW:
            self._resync_times.popleft()
        if len(self._resync_times) < FOLLOW_RESYNCS:
            return False
        receiver = RECEIVERS.get(self.command_interface, 'its controller')
        self.reason = (f'the arm does not follow the commands on {self.topic}: '
                       f'{len(self._resync_times)} re-synchronisations to the measurement '
                       f'within {FOLLOW_WINDOW:g} s')
        self.advice = (
            f'{self.reason}. Is {receiver} the controller that drives the arm, and the robot in '
            'remote control? Check `ros2 control list_controllers`. Holding; deactivate and '
            'activate the controller to start again.')
        self.not_following = True
        return True


__all__ = ['BACK', 'FOLLOW_RESYNCS', 'FOLLOW_WINDOW', 'MISSING', 'NO_RECEIVER_AFTER',
           'NOT_FOLLOWING', 'RECEIVERS', 'ReceiverWatch']
