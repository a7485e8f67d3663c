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

"""One message of each kind per period: the controller's log throttling, without ROS.

A stale joint state warns every step (500 a second); :class:`MessageThrottle` lets one message
of each *kind* through per ``period`` s, a kind being the text with its numbers replaced (``no
valid joint state for 0.12 s`` and ``... for 0.14 s`` are one kind). It keeps at most
``max_kinds`` kinds (then forgets them all), so a stream of distinct messages cannot grow it.
"""

import math
import re

from ..checks.validation import positive_number

_NUMBERS = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|nan|inf')


def message_kind(text: str) -> str:
    """``text`` with every number replaced by ``#``."""
    return _NUMBERS.sub('#', text)


class MessageThrottle:
    """Lets one message of each kind through per ``period`` s (see the module).

    Args:
        period: s between two messages of a kind (> 0).
        max_kinds: kinds remembered before they are all forgotten.

    Raises:
        InvalidParameterError: a non-positive period.
    """

    def __init__(self, period: float = 1.0, max_kinds: int = 64):
        self.period = positive_number('period', period)
        self.max_kinds = int(max_kinds)
        self._last = {}

    def allow(self, text: str, now: float) -> bool:
        """Whether ``text`` may be logged at ``now`` (s, any monotonic clock); records it if so."""
        kind = message_kind(text)
        if now - self._last.get(kind, -math.inf) < self.period:
            return False
        if len(self._last) >= self.max_kinds:
            self._last.clear()
        self._last[kind] = now
        return True


__all__ = ['MessageThrottle', 'message_kind']
