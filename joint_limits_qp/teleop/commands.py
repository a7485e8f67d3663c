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

r"""What the teleoperation references share: refusals with a reason, their counts, stamp rules.

A streaming command (a twist, a joint jog) is *live* from the moment it is taken until

.. math::

    t_{expiry} = \min(stamp, t_{received}) + timeout,

so a command goes stale both when its stamp is old and when no newer command arrived for
``timeout`` s; a flood of commands that repeat one stamp cannot keep the reference moving. A
command is refused (:class:`CommandRefused`, with a :attr:`~CommandRefused.reason` from
:data:`REASONS`) when its stamp is before the last accepted one (``stamp_backward``; an equal
stamp is accepted and replaces it), when it is already stale on arrival (``stale``:
``t - stamp > timeout``), or when its stamp lies more than ``stamp_tolerance`` s after the
time it is taken at (``future``: a stamp from a clock ahead of ours would otherwise keep the
command live for longer than ``timeout``).
"""

from typing import Dict, Union

from ..errors import InvalidStateError

#: Why a command is refused.
REASONS = (
    'type',             # not a command object
    'shape',            # wrong lengths or shapes
    'not_finite',       # NaN or inf in a value or the stamp
    'frame',            # a twist frame other than 'base' or 'tool'
    'too_fast',         # a speed above its maximum
    'stamp_backward',   # a stamp before the last accepted one
    'stale',            # older than the timeout on arrival
    'future',           # a stamp more than stamp_tolerance after the time it is taken at
    'unknown_joint',    # a jog naming a joint the reference does not have
    'duplicate_joint',  # a jog naming a joint twice
    'mode',             # a jog with both or neither of velocities and displacements
    'duration',         # a displacement jog without a positive, finite duration
    'tool_pose',        # a measured tool pose that is not a finite rigid transform
)


class CommandRefused(InvalidStateError):
    """A teleoperation command that is not taken; the message names the problem.

    Args:
        reason: one of :data:`REASONS`.
        message: what is wrong, with the values.

    Attributes:
        reason: one of :data:`REASONS`.
    """

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class CommandCounts:
    """How many commands a reference accepted, and how many it refused for each reason."""

    def __init__(self):
        self.accepted = 0
        self.refused: Dict[str, int] = {}

    def accept(self):
        self.accepted += 1

    def refuse(self, error: Union[CommandRefused, str]):
        """Count one refusal: a :class:`CommandRefused` or a reason."""
        reason = error.reason if isinstance(error, CommandRefused) else str(error)
        self.refused[reason] = self.refused.get(reason, 0) + 1

    @property
    def total_refused(self) -> int:
        return sum(self.refused.values())

    def as_dict(self) -> Dict[str, object]:
        """``{'accepted': n, 'refused': {reason: n}}`` (a copy)."""
        return {'accepted': self.accepted, 'refused': dict(self.refused)}

    def __repr__(self):
        return f'CommandCounts(accepted={self.accepted}, refused={self.refused})'


def check_stamp(what: str, t: float, stamp: float, last_stamp, timeout: float,
                stamp_tolerance: float):
    """Refuse a stamp that goes backwards, is stale or lies in the future (see the module).

    Args:
        what: names the command in the message (``'twist command'``).
        t: the time the command is taken at, s.
        stamp: its stamp, s (finite: the commands check it).
        last_stamp: the last accepted command's stamp, or ``None``.
        timeout: s after which a command is stale.
        stamp_tolerance: s by which a stamp may be ahead of ``t``.

    Raises:
        CommandRefused: ``stamp_backward``, ``stale`` or ``future``.
    """
    if last_stamp is not None and stamp < last_stamp:
        raise CommandRefused(
            'stamp_backward', f'{what} stamp {stamp:.9g} s is before the last accepted one '
            f'({last_stamp:.9g} s)')
    if t - stamp > timeout:
        raise CommandRefused(
            'stale', f'{what} stamp {stamp:.9g} s is {t - stamp:.3g} s old at {t:.9g} s, '
            f'above the timeout {timeout:g} s')
    if stamp - t > stamp_tolerance:
        raise CommandRefused(
            'future', f'{what} stamp {stamp:.9g} s is {stamp - t:.3g} s ahead of {t:.9g} s, '
            f'above the tolerance {stamp_tolerance:g} s')


def finite_stamp(what: str, stamp) -> float:
    """``stamp`` as a float, or :class:`CommandRefused` (``type``/``not_finite``)."""
    try:
        value = float(stamp)
    except (TypeError, ValueError):
        raise CommandRefused('type', f'{what} stamp {stamp!r} is not a number') from None
    if not value - value == 0.0:     # NaN and inf
        raise CommandRefused('not_finite', f'{what} stamp {value} is not finite')
    return value


__all__ = ['check_stamp', 'CommandCounts', 'CommandRefused', 'finite_stamp', 'REASONS']
