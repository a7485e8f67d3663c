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

"""When a step runs: on each joint state, or on a timer, with a watchdog either way.

The controller node asks a :class:`StepScheduler` on each valid joint state and on each tick of
its timer (at the control rate) whether to step now:

- trigger ``joint_state`` (the default): a joint state steps, in phase with the hardware
  (joint_state_broadcaster publishes once per controller-manager update), unless it comes
  ``min_interval`` or less after the previous step (a late one, or one right after a watchdog
  step: the hardware would apply only the newer of two commands, a double step); it is then
  kept for the next step and counted in :attr:`StepScheduler.deferred`. The timer is the
  watchdog: when no joint state came for more than :data:`WATCHDOG_PERIODS` periods it steps
  without one (counted in :attr:`StepScheduler.watchdog_steps`), so the command stream never
  stops and the loop's stale-state braking still runs;
- trigger ``timer``: every tick steps, with the newest joint state since the previous one.
"""

import math

from ..errors import InvalidParameterError

#: The values of ``step_trigger``.
JOINT_STATE = 'joint_state'
TIMER = 'timer'
STEP_TRIGGERS = (JOINT_STATE, TIMER)
#: Periods without a joint-state-triggered step before the watchdog steps.
WATCHDOG_PERIODS = 1.5


class StepScheduler:
    """Step now, or keep the joint state for the next step (see the module).

    Args:
        trigger: ``joint_state`` or ``timer``.
        period: the control period, s.
        min_interval: periods after a step within which a joint state does not step (0: every
            joint state steps).

    Raises:
        InvalidParameterError: an unknown trigger, a period that is not positive, a negative or
            non-finite interval.
    """

    def __init__(self, trigger: str, period: float, min_interval: float = 0.5):
        if trigger not in STEP_TRIGGERS:
            raise InvalidParameterError(
                f'step_trigger must be one of {", ".join(STEP_TRIGGERS)}, got {trigger!r}')
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0.0):
            raise InvalidParameterError(f'the control period {period!r} must be > 0 s')
        if not (isinstance(min_interval, (int, float)) and math.isfinite(min_interval)
                and min_interval >= 0.0):
            raise InvalidParameterError(
                f'min_step_interval must be >= 0 periods and finite, got {min_interval!r}')
        self.trigger = trigger
        self.period = float(period)
        self._min_interval = float(min_interval) * self.period
        self._watchdog_after = WATCHDOG_PERIODS * self.period
        self.reset()

    def reset(self):
        """Forget the history and the counters (a new activation)."""
        self._last_joint_state = -math.inf
        self._last_step = -math.inf
        self.watchdog_steps = 0
        self.deferred = 0

    def on_joint_state(self, now: float) -> bool:
        """Whether a valid joint state arriving at ``now`` steps now (``False``: keep it)."""
        if self.trigger != JOINT_STATE:
            return False
        self._last_joint_state = now
        if now - self._last_step >= self._min_interval:
            return True
        self.deferred += 1
        return False

    def on_timer(self, now: float) -> bool:
        """The timer ticked at ``now``: step now (with the joint state kept, if any)?"""
        if self.trigger == TIMER:
            return True
        if now - self._last_joint_state > self._watchdog_after:
            self.watchdog_steps += 1
            return True
        return False

    def stepped(self, now: float):
        """A step ran at ``now``."""
        self._last_step = now


__all__ = ['JOINT_STATE', 'STEP_TRIGGERS', 'StepScheduler', 'TIMER', 'WATCHDOG_PERIODS']
