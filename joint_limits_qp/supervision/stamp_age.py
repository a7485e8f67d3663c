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

r"""A joint state's age, judged from its stamp against the controller's clock.

:class:`~joint_limits_qp.control_loop.ControlLoop` stops the arm when no valid joint state
*arrived* for ``state.timeout``; a state that arrives on time but was measured long ago (a
driver re-publishing a stale sample, a bag played without ``--clock``, a clock that jumped) is
no fresher for it. :class:`StampAge` refuses a state whose ``header.stamp`` is more than
``timeout + tolerance`` behind the clock, or more than ``tolerance`` ahead of it:

.. math:: -\tau \le t_{now} - t_{stamp} \le T + \tau

The tolerance :math:`\tau` absorbs the offset between the clocks of two machines (the driver's
and the controller's; zero when both run on the robot PC, as the UR driver's set-up does) and
the delivery latency. A refused state is not used; a stream of them stops the arm after the
timeout, as missing ones do.
"""

import math
from typing import Optional

from ..checks.validation import positive_number
from ..errors import InvalidParameterError

#: Why a state is refused while the clock reads zero: ROS time before the first ``/clock``
#: message with ``use_sim_time`` (a bag played with ``--clock`` starts both at once, and the
#: first joint states may come first). Not the state's fault: counted apart by the node.
CLOCK_NOT_STARTED = 'the clock has not started (use_sim_time and no /clock yet)'


class StampAge:
    """Refuses joint states stamped too long ago or in the future (see the module).

    Args:
        timeout: ``state.timeout``, s (> 0).
        tolerance: the clock offset and latency allowed, s (>= 0, finite).

    Raises:
        InvalidParameterError: a non-positive timeout or a negative or non-finite tolerance.
    """

    def __init__(self, timeout: float, tolerance: float):
        self.timeout = positive_number('timeout', timeout)
        if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)) or not (
                math.isfinite(tolerance) and tolerance >= 0.0):
            raise InvalidParameterError(
                f'stamp_tolerance must be a finite number >= 0 s, got {tolerance!r}')
        self.tolerance = float(tolerance)

    def check(self, stamp: float, now: float) -> Optional[str]:
        """``None`` for a fresh state, else why it is refused.

        Args:
            stamp: the state's ``header.stamp``, s.
            now: the controller's clock, s (the node's clock: sim time with ``use_sim_time``).
        """
        if not math.isfinite(stamp) or stamp <= 0.0:
            return f'unstamped (header.stamp {stamp!r})'
        if now <= 0.0:
            return CLOCK_NOT_STARTED
        age = now - stamp
        if age > self.timeout + self.tolerance:
            return (f'stamped {age:.3g} s ago (more than state.timeout {self.timeout:g} s + '
                    f'stamp_tolerance {self.tolerance:g} s): stale')
        if -age > self.tolerance:
            return (f'stamped {-age:.3g} s ahead of the clock (more than stamp_tolerance '
                    f'{self.tolerance:g} s: clocks of two machines apart, or use_sim_time on '
                    'one side only?)')
        return None


__all__ = ['CLOCK_NOT_STARTED', 'StampAge']
