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

r"""Joint jogging: streamed joint velocity (or displacement) commands, and a joint reference.

A :class:`JointJogCommand` is one streamed command (``control_msgs/JointJog``): joint names
with either velocities (rad/s) or displacements (rad) to make in about ``duration`` s. A
:class:`JointJogReference` turns the stream into a joint-space reference
:math:`(q, \dot q, \ddot q)` (:class:`JointReference`) that never asks for more than the
limits allow: inside :math:`[q_{min} + m, q_{max} - m]` (:math:`m` the position margin),
:math:`[\dot q_{min}, \dot q_{max}]` and :math:`|\ddot q| \le a`, each joint on its own.

Each joint's velocity moves towards its commanded one at :math:`a` (a step is a ramp) and holds
it; joints the command does not name are commanded to rest. Over an interval :math:`h` (from one
:meth:`~JointJogReference.sample` or :meth:`~JointJogReference.command` to the next) the
reference picks the end velocity :math:`v_1` closest to the command within

.. math::

    \max(\dot q_{min}, v - a h, \underline v_1) \le v_1 \le \min(\dot q_{max}, v + a h,
    \overline v_1)

and moves in continuous time: at :math:`\pm a` from :math:`v` to :math:`v_1` (for
:math:`\tau = |v_1 - v| / a \le h`), then at :math:`v_1`, so
:math:`q_1 = q + \tfrac12 (v + v_1)\tau + v_1 (h - \tau)`. The acceleration a sample
returns is the mean over the time since the previous sample (:math:`(v_1 - v) / h` for one
interval), so :math:`\dot q(t_k) = \dot q(t_{k-1}) + \ddot q(t_k)(t_k - t_{k-1})` holds
exactly. :math:`\overline v_1` is the largest end velocity from which the joint still stops
at :math:`a` before :math:`q_{hi} = q_{max} - m`, :math:`q_1 + v_1^2 / (2a) \le q_{hi}`; with
the motion above that is linear in :math:`v_1` for :math:`v_1 \ge v`, and quadratic for
:math:`v_1 < v` (braking; :math:`D = q_{hi} - q - v^2/(2a)`, :math:`b = h - v/a`):

.. math::

    \overline v_1 = \frac{q_{hi} - q + v^2 / (2a)}{h + v / a}
    \ \text{if}\ v h \le D, \qquad
    \overline v_1 = \frac{2 D}{\sqrt{b^2 + 4 D / a} + b} \ \text{otherwise}

(:math:`\underline v_1` the mirror image at :math:`q_{lo}`). A joint that can stop before its
limit can so after the step too, and braking is continuous (a partial last step does not
overshoot, unlike braking with one acceleration held over each period), so the reference rides
its braking curve and comes to rest *at* the limit, never past it. A state that cannot stop in
time (a take-over from outside the limits) brakes as hard as :math:`a` allows, and may only
move back towards the range. :math:`a = s_a \min(\ddot q_{max}, -\ddot q_{min})` (the
acceleration scale times the smaller of the two limits); :math:`[\dot q_{min}, \dot q_{max}]`
are the velocity limits times the velocity scale.

A velocity command is live until :math:`\min(stamp, t_{received}) + timeout`, then the joints
ramp to rest. A displacement command sets each named joint's goal
:math:`q_{goal} = q(t) + d`, reached at no more than :math:`|d| / duration` and at rest (a
stop point like the limits); it does not time out, since it ends by itself (and within the
limits: a goal past them stops at them). The stamp rules are those of :mod:`.commands`.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .commands import check_stamp, CommandCounts, CommandRefused, finite_stamp
from ..checks.validation import positive_number
from ..errors import InvalidParameterError, InvalidStateError
from ..interfaces.state import JointOrder
from ..limits.base import JointLimits

VELOCITY = 'velocity'
DISPLACEMENT = 'displacement'

#: A joint this close to the position it stops at (rad) is there (no crawl of rounding errors).
POSITION_EPS = 1e-12
#: A displacement goal within this (rad) is reached.
REACHED = 1e-9


@dataclass(frozen=True)
class JogParameters:
    """The settings of joint jogging (``jog.*``).

    Attributes:
        timeout: s after which a velocity command is stale (by its stamp, or since it arrived)
            and the joints ramp to rest.
        stamp_tolerance: s by which a command's stamp may be ahead of the time it is taken at.
        position_margin: rad before each position limit where the reference stops.
        velocity_scale: the fraction of the velocity limits jogging may use, in (0, 1].
        acceleration_scale: the fraction of the acceleration limits it uses, in (0, 1].
    """

    timeout: float = 0.1
    stamp_tolerance: float = 0.05
    position_margin: float = 0.0
    velocity_scale: float = 1.0
    acceleration_scale: float = 1.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, 'timeout', positive_number('jog.timeout', self.timeout))
        for name in ('stamp_tolerance', 'position_margin'):
            set_(self, name, positive_number(f'jog.{name}', getattr(self, name),
                                             inclusive=True))
        for name in ('velocity_scale', 'acceleration_scale'):
            value = positive_number(f'jog.{name}', getattr(self, name))
            if value > 1.0:
                raise InvalidParameterError(f'jog.{name} must be <= 1, got {value:g}')
            set_(self, name, value)


class JointReference(NamedTuple):
    """The joint reference at one instant: positions, velocities, accelerations ``(n,)``."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


@dataclass(frozen=True)
class JointJogCommand:
    """One streamed joint jog: velocities, or displacements over a duration, by joint name.

    Attributes:
        stamp: when it was sent, s.
        joint_names: the joints it commands (any order, any subset; the others rest).
        velocities: rad/s, one per name; or ``None`` with ``displacements``.
        displacements: rad, one per name; or ``None`` with ``velocities``.
        duration: s over which to make the displacements (> 0 with them; ignored with
            velocities, but finite and >= 0).

    Raises:
        CommandRefused: a stamp, duration or value that is not a finite number (``type``,
            ``not_finite``, ``duration``), names that are not strings (``type``) or name a
            joint twice (``duplicate_joint``), both or neither of velocities and displacements
            (``mode``), or as many values as names (``shape``).
    """

    stamp: float
    joint_names: Tuple[str, ...]
    velocities: Optional[np.ndarray] = None
    displacements: Optional[np.ndarray] = None
    duration: float = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, 'stamp', finite_stamp('jog command', self.stamp))
        if isinstance(self.joint_names, str):
            raise CommandRefused('type', f'jog joint names {self.joint_names!r} is one string')
        try:
            names = tuple(self.joint_names)
        except TypeError:
            raise CommandRefused(
                'type', f'jog joint names {self.joint_names!r} are not a sequence') from None
        for name in names:
            if not isinstance(name, str) or not name:
                raise CommandRefused('type', f'jog joint name {name!r} is not a name')
        if len(set(names)) != len(names):
            twice = sorted({name for name in names if names.count(name) > 1})
            raise CommandRefused('duplicate_joint', f'jog names joint(s) {twice} twice')
        set_(self, 'joint_names', names)
        if (self.velocities is None) == (self.displacements is None):
            raise CommandRefused('mode', 'jog needs either velocities or displacements, '
                                 f'got {"both" if self.velocities is not None else "neither"}')
        field = 'velocities' if self.velocities is not None else 'displacements'
        set_(self, field, self._values(field, getattr(self, field), len(names)))
        try:
            duration = float(self.duration)
        except (TypeError, ValueError):
            raise CommandRefused(
                'duration', f'jog duration {self.duration!r} is not a number') from None
        if not (math.isfinite(duration) and duration >= 0.0):
            raise CommandRefused('duration', f'jog duration {duration} s is not >= 0 and finite')
        if self.displacements is not None and not duration > 0.0:
            raise CommandRefused(
                'duration', f'jog displacements need a duration > 0, got {duration:g} s')
        set_(self, 'duration', duration)

    @staticmethod
    def _values(field, value, n) -> np.ndarray:
        try:
            array = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise CommandRefused('type', f'jog {field} {value!r} are not numbers') from None
        if array.shape != (n,):
            raise CommandRefused(
                'shape', f'jog {field} have shape {array.shape} for {n} joint names')
        if not np.isfinite(array).all():
            raise CommandRefused('not_finite', f'jog {field} {array.tolist()} are not finite')
        array.setflags(write=False)
        return array

    @property
    def mode(self) -> str:
        """``'velocity'`` or ``'displacement'``."""
        return VELOCITY if self.velocities is not None else DISPLACEMENT

    @property
    def values(self) -> np.ndarray:
        """The velocities or the displacements."""
        return self.velocities if self.velocities is not None else self.displacements


def upper_end_velocity(q: float, v: float, h: float, a: float, q_hi: float) -> float:
    r"""The largest end velocity :math:`\overline v_1` of a step that still stops by ``q_hi``.

    The step ramps at ``a`` from ``v`` to the end velocity and then holds it for the rest of
    ``h`` (see the module). A joint already past its braking curve gets the hardest braking
    the bound allows, to rest at the least.

    Args:
        q: position, rad.
        v: velocity, rad/s.
        h: step, s (> 0).
        a: acceleration bound, rad/s^2 (> 0).
        q_hi: the position to stop by, rad.

    Returns:
        rad/s; ``inf`` when no end velocity reachable within ``a h`` is positive.
    """
    gap = q_hi - q
    if gap <= POSITION_EPS:
        gap = 0.0 if gap > -POSITION_EPS else gap
    if v > 0.0:
        room = gap - v * v / (2.0 * a)
        if room < 0.0:
            return max(v - a * h, 0.0)
        if v * h <= room:
            return (gap + v * v / (2.0 * a)) / (h + v / a)
        b = h - v / a
        root = math.sqrt(b * b + 4.0 * room / a)
        return 2.0 * room / (root + b) if b > 0.0 else 0.5 * a * (root - b)
    reach = h + v / a
    if reach <= 0.0:
        return math.inf
    return max(gap + v * v / (2.0 * a), 0.0) / reach


def step_joint(q: float, v: float, h: float, target: float, q_lo: float, q_hi: float,
               v_lo: float, v_hi: float, a: float) -> Tuple[float, float]:
    """One joint over ``h`` s: ``(q1, v1)`` towards the velocity ``target`` (see the module).

    Args:
        q: position, rad.
        v: velocity, rad/s.
        h: step, s (> 0).
        target: the commanded velocity, rad/s.
        q_lo: the position to stop by below, rad.
        q_hi: the position to stop by above, rad.
        v_lo: the velocity limit below (< 0), rad/s.
        v_hi: the velocity limit above (> 0), rad/s.
        a: the acceleration bound (> 0), rad/s^2.
    """
    step = a * h
    top = min(v_hi, v + step, upper_end_velocity(q, v, h, a, q_hi))
    bottom = max(v_lo, v - step, -upper_end_velocity(-q, -v, h, a, -q_lo))
    if bottom <= top:
        v1 = min(max(target, bottom), top)
    else:
        # No end velocity meets every bound (a state taken over from outside them): brake
        # towards rest as hard as the acceleration bound allows.
        v1 = min(max(0.0, v - step), v + step)
    tau = min(abs(v1 - v) / a, h)
    q1 = q + 0.5 * (v + v1) * tau + v1 * (h - tau)
    # Rounding only: never past a limit, nor further out than a state that started outside.
    q1 = min(max(q1, min(q_lo, q)), max(q_hi, q))
    return q1, v1


def _vector(what, value, n, error) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise error(f'{what} {value!r} are not numbers') from None
    if array.shape != (n,) or not np.isfinite(array).all():
        raise error(f'{what} must be {n} finite numbers, got {array.tolist()}')
    return array


class JointJogReference:
    """The joint reference under joint jogging (see the module).

    Args:
        limits: the joint limits (positions, velocities and accelerations are used).
        q: the positions to hold at rest until the first command (e.g. the measured ones).
        t: the current time, s.
        parameters: the settings (default :class:`JogParameters`).
        names: the joint names in the order of ``limits`` and ``q`` (default
            ``limits.names``).

    Raises:
        InvalidParameterError: no names or names that do not fit the limits, margins that
            leave no range, or positions that are not finite numbers, one per joint.
    """

    def __init__(self, limits: JointLimits, q, t=0.0, parameters: Optional[JogParameters] = None,
                 names: Optional[Sequence[str]] = None):
        if not isinstance(limits, JointLimits):
            raise InvalidParameterError(
                f'limits must be JointLimits, got {type(limits).__name__}')
        self.parameters = parameters if parameters is not None else JogParameters()
        if not isinstance(self.parameters, JogParameters):
            raise InvalidParameterError(
                f'parameters must be JogParameters, got {type(self.parameters).__name__}')
        names = names if names is not None else limits.names
        if names is None:
            raise InvalidParameterError('JointJogReference: no joint names (neither given nor '
                                        'in the limits)')
        self.order = JointOrder(names)
        n = len(self.order)
        if n != limits.n:
            raise InvalidParameterError(f'{n} joint names for {limits.n} joints of the limits')
        self.limits = limits
        margin = self.parameters.position_margin
        lo = limits.q_min + margin
        hi = limits.q_max - margin
        narrow = np.flatnonzero(lo >= hi)
        if narrow.size:
            i = int(narrow[0])
            raise InvalidParameterError(
                f'jog.position_margin {margin:g} rad leaves no range for {self.order.names[i]} '
                f'([{limits.q_min[i]:g}, {limits.q_max[i]:g}] rad)')
        self._lo = lo.tolist()
        self._hi = hi.tolist()
        self._v_lo = (self.parameters.velocity_scale * limits.dq_min).tolist()
        self._v_hi = (self.parameters.velocity_scale * limits.dq_max).tolist()
        self._a = (self.parameters.acceleration_scale
                   * np.minimum(limits.ddq_max, -limits.ddq_min)).tolist()
        t = float(t)
        if not math.isfinite(t):
            raise InvalidParameterError(f'JointJogReference: start time {t} is not finite')
        q = _vector('JointJogReference positions', q, n, InvalidParameterError)
        self.counts = CommandCounts()
        self._command: Optional[JointJogCommand] = None
        self._expiry = -math.inf
        self._last_stamp: Optional[float] = None
        self._targets = [0.0] * n
        self._zeros = [0.0] * n
        self._goals: Optional[list] = None
        self._set_state(t, q.tolist(), [0.0] * n, np.zeros(n))

    def _set_state(self, t, q, v, ddq):
        self._t = self._sampled_t = float(t)
        self._q = q
        self._v = v
        self._point = JointReference(np.array(q), np.array(v), ddq)

    @property
    def names(self) -> Tuple[str, ...]:
        return self.order.names

    @property
    def t(self) -> float:
        """The time of the reference's state (of the last sample, command or take-over), s."""
        return self._t

    @property
    def acceleration(self) -> np.ndarray:
        """The acceleration bound ``a`` of each joint, rad/s^2 (see the module)."""
        return np.array(self._a)

    def command(self, t, command: JointJogCommand):
        """Take a new command at time ``t``; it replaces the previous one from ``t`` on.

        The reference's state is first advanced to ``t`` under the previous command (when
        ``t`` is earlier than its state, the command applies from the state's time);
        displacements are from the positions then.

        Raises:
            CommandRefused: (counted in :attr:`counts` by its reason) not a
                :class:`JointJogCommand` (``type``), a time that is not finite
                (``not_finite``), a joint the reference does not have (``unknown_joint``),
                a velocity or a displacement's speed outside the scaled velocity limits
                (``too_fast``), a stamp before the last accepted one (``stamp_backward``),
                older than the timeout (``stale``) or too far ahead (``future``).
        """
        try:
            if not isinstance(command, JointJogCommand):
                raise CommandRefused('type', 'jog command must be a JointJogCommand, got '
                                     f'{type(command).__name__}')
            t = finite_stamp('jog command time', t)
            indices = self._indices(command.joint_names)
            self._check_speeds(command, indices)
            check_stamp('jog command', t, command.stamp, self._last_stamp,
                        self.parameters.timeout, self.parameters.stamp_tolerance)
        except CommandRefused as error:
            self.counts.refuse(error)
            raise
        self._advance(t)
        n = len(self.order)
        targets = [0.0] * n
        goals = None
        if command.mode == VELOCITY:
            for i, value in zip(indices, command.velocities.tolist(), strict=True):
                targets[i] = value
        else:
            goals = [None] * n
            for i, value in zip(indices, command.displacements.tolist(), strict=True):
                if value != 0.0:
                    targets[i] = value / command.duration
                    goals[i] = self._q[i] + value
        self._command = command
        self._targets = targets
        self._goals = goals
        self._expiry = min(command.stamp, self._t) + self.parameters.timeout
        self._last_stamp = command.stamp
        self.counts.accept()

    def _indices(self, names):
        position = self.order.index
        unknown = [name for name in names if name not in self.order.names]
        if unknown:
            raise CommandRefused('unknown_joint', f'jog names unknown joint(s) {unknown}; the '
                                 f'joints are {list(self.order.names)}')
        return [position(name) for name in names]

    def _check_speeds(self, command, indices):
        scale = self.parameters.velocity_scale
        for name, i, value in zip(command.joint_names, indices, command.values.tolist(),
                                  strict=True):
            if command.mode == VELOCITY:
                speed, what = value, f'jog velocity {value:g} rad/s of {name}'
            else:
                speed = value / command.duration
                what = (f'jog displacement {value:g} rad of {name} in {command.duration:g} s '
                        f'({speed:g} rad/s)')
            if speed > self._v_hi[i]:
                raise CommandRefused('too_fast', f'{what} above its maximum {self._v_hi[i]:g} '
                                     f'rad/s (jog.velocity_scale {scale:g} of the limit)')
            if speed < self._v_lo[i]:
                raise CommandRefused('too_fast', f'{what} below its minimum {self._v_lo[i]:g} '
                                     f'rad/s (jog.velocity_scale {scale:g} of the limit)')

    def stop(self, t):
        """Drop the command at ``t``: the joints ramp to rest from there."""
        self._advance(float(t))
        self._command = None
        self._goals = None

    def hold(self, q):
        """Drop the command and hold ``q`` at rest.

        Raises:
            InvalidStateError: positions that are not finite numbers, one per joint.
        """
        q = _vector('JointJogReference.hold positions', q, len(self.order), InvalidStateError)
        self._command = None
        self._goals = None
        self._set_state(self._t, q.tolist(), [0.0] * len(self.order),
                        np.zeros(len(self.order)))

    def take_over(self, t, point: JointReference):
        """Continue from ``point`` at ``t``: positions and velocities carry (a live command too).

        :meth:`sample` at ``t`` returns ``point`` as given. A state outside the limits is
        taken as it is (see the module).

        Raises:
            InvalidStateError: a time or values that are not finite, or not one per joint.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InvalidStateError(f'JointJogReference.take_over: time {t} is not finite')
        n = len(self.order)
        q = _vector('JointJogReference.take_over q', point.q, n, InvalidStateError)
        dq = _vector('JointJogReference.take_over dq', point.dq, n, InvalidStateError)
        ddq = _vector('JointJogReference.take_over ddq', point.ddq, n, InvalidStateError)
        self._set_state(t, q.tolist(), dq.tolist(), ddq)

    def finished(self, t) -> bool:
        """Whether the reference is at rest (as of its last sample) with no motion commanded.

        No motion commanded: no command, a velocity command that is zero or stale at ``t``, or
        a displacement command whose goals are reached (or the limits they lie past).
        """
        if any(self._v):
            return False
        command = self._command
        if command is None:
            return True
        if command.mode == VELOCITY:
            return t >= self._expiry or not any(self._targets)
        for i, goal in enumerate(self._goals):
            if goal is not None:
                end = min(max(goal, self._lo[i]), self._hi[i])
                if abs(self._q[i] - end) > REACHED:
                    return False
        return True

    def sample(self, t) -> JointReference:
        """The reference at ``t``, integrated from the previous sample (see the module).

        A time not after the previous sample's (an earlier one, a repeat, NaN) returns the
        latest point unchanged. (Nor when a command taken at a later time has already advanced
        it: then the point is the one at that time, :attr:`t`.)
        """
        t = float(t)
        if not t > self._sampled_t:
            return self._point
        self._advance(t)
        dq = np.array(self._v)
        ddq = dq - self._point.dq
        ddq /= self._t - self._sampled_t
        self._sampled_t = self._t
        self._point = JointReference(np.array(self._q), dq, ddq)
        return self._point

    def _advance(self, t):
        """Integrate the state up to ``t`` (nothing if it is there already)."""
        s = self._t
        if not t > s:
            return
        q, v = self._q, self._v
        n = len(q)
        while s < t:
            command = self._command
            goals = self._goals
            if command is not None and (goals is not None or s < self._expiry):
                end = t if goals is not None else min(t, self._expiry)
                targets = self._targets
            else:
                end = t
                targets = self._zeros
            h = end - s
            for i in range(n):
                lo, hi = self._lo[i], self._hi[i]
                target = targets[i]
                if goals is not None and goals[i] is not None:
                    if target > 0.0:
                        hi = min(hi, goals[i])
                    else:
                        lo = max(lo, goals[i])
                q[i], v[i] = step_joint(q[i], v[i], h, target, lo, hi, self._v_lo[i],
                                        self._v_hi[i], self._a[i])
            s = end
        self._t = t


__all__ = ['DISPLACEMENT', 'JogParameters', 'JointJogCommand', 'JointJogReference',
           'JointReference', 'POSITION_EPS', 'REACHED', 'step_joint', 'upper_end_velocity',
           'VELOCITY']
