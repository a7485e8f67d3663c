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

r"""Twist teleoperation: streamed Cartesian velocity commands and the reference they drive.

A :class:`TwistCommand` is one streamed command (MoveIt Servo's ``TwistStamped``): a linear
velocity of the tool point (m/s) and an angular velocity (rad/s), in the base frame or in the
tool frame. A :class:`TwistReference` turns the stream into the reference the Cartesian QP
tracks, with the interface of :class:`~joint_limits_qp.motion.trajectory.CartesianReference`
(:meth:`~TwistReference.sample` returns a
:class:`~joint_limits_qp.motion.trajectory.TrajectoryPoint`).

The reference twist :math:`\nu = [v; \omega]` is world-aligned, as in ``TrajectoryPoint``:
:math:`v = \dot p` is the velocity of the tool point and :math:`\omega` the angular velocity,
both in base-frame axes, so that :math:`\dot p = v`, :math:`\dot R = [\omega]_\times R`. It
moves towards the commanded twist :math:`\nu^*` along a straight line in twist space, the
linear and the angular part each at its own bounded acceleration:

.. math::

    \dot v = a_{lin} \frac{v^* - v}{\|v^* - v\|}, \qquad
    \dot\omega = a_{ang} \frac{\omega^* - \omega}{\|\omega^* - \omega\|}

until each part reaches its command, then it holds it. A step input is a ramp of duration
:math:`\|\Delta v\| / a_{lin}`, never an impulse. A tool-frame command is rotated into the
base frame with the rotation :math:`R` of the *reference* at the start of each integration
interval (the time from one :meth:`~TwistReference.sample` or
:meth:`~TwistReference.command` to the next): :math:`v^* = R v^*_{tool}`,
:math:`\omega^* = R \omega^*_{tool}`. (The angular part is then constant in the base frame,
:math:`R(t) \omega^*_{tool}` being the rotation's own axis; the linear part turns with the
tool, one interval late.)

Over each interval the motion is integrated in closed form with piecewise-constant
accelerations (split where a part reaches its command and where the command expires): per
piece of length :math:`h` with constant :math:`\dot v = a` and :math:`\dot\omega = \alpha`,

.. math::

    p \leftarrow p + v h + \tfrac12 a h^2, \qquad
    R \leftarrow \exp_3\!\left(\omega h + \tfrac12 \alpha h^2
        - \tfrac{h^3}{12}\, \omega \times \alpha\right) R,

the translation exact, the rotation exact when :math:`\alpha \parallel \omega` (among them a
constant twist, a ramp from rest and a ramp to rest) and otherwise the fourth-order Magnus
expansion of :math:`\dot R = [\omega(t)]_\times R` (pinocchio's ``exp3``). The acceleration a
sample returns is the mean over the interval since the previous one,
:math:`(\nu(t_k) - \nu(t_{k-1})) / (t_k - t_{k-1})`, so that
:math:`\nu(t_k) = \nu(t_{k-1}) + a(t_k)\,(t_k - t_{k-1})` holds exactly, and its norm is within
the bounds. The reference is a function of the times and commands it is given: it reads no
clock.

A command is live until :math:`\min(stamp, t_{received}) + timeout`; after that the reference
ramps to rest within the same acceleration bounds (see :mod:`.commands` for the stamp rules).
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import numpy as np
import pinocchio as pin

from .commands import check_stamp, CommandCounts, CommandRefused, finite_stamp
from ..checks.validation import positive_number
from ..errors import InvalidParameterError, InvalidStateError
from ..motion.trajectory import TrajectoryPoint

#: The frames a twist command may be expressed in: the controller's base frame, or the tool's.
BASE = 'base'
TOOL = 'tool'
FRAMES = (BASE, TOOL)

#: How far a pose's rotation may be from orthonormal (``|R^T R - I|``, max entry).
ROTATION_TOLERANCE = 1e-6

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
#: Twist differences up to this (m/s, rad/s) are rounding: the command counts as reached.
_REACHED = 1e-14


@dataclass(frozen=True)
class TwistParameters:
    """The limits of twist teleoperation (``twist.*``).

    Attributes:
        max_linear_speed: fastest commanded tool speed, m/s (faster commands are refused).
        max_angular_speed: fastest commanded angular speed, rad/s.
        max_linear_acceleration: bound on the reference's linear acceleration, m/s^2.
        max_angular_acceleration: bound on the reference's angular acceleration, rad/s^2.
        timeout: s after which a command is stale (by its stamp, or since it arrived) and the
            reference ramps to rest (MoveIt Servo's ``incoming_command_timeout``).
        stamp_tolerance: s by which a command's stamp may be ahead of the time it is taken at.
    """

    max_linear_speed: float = 0.5
    max_angular_speed: float = 1.0
    max_linear_acceleration: float = 1.0
    max_angular_acceleration: float = 2.0
    timeout: float = 0.1
    stamp_tolerance: float = 0.05

    def __post_init__(self):
        for name in ('max_linear_speed', 'max_angular_speed', 'max_linear_acceleration',
                     'max_angular_acceleration', 'timeout'):
            object.__setattr__(self, name, positive_number(f'twist.{name}', getattr(self, name)))
        object.__setattr__(self, 'stamp_tolerance', positive_number(
            'twist.stamp_tolerance', self.stamp_tolerance, inclusive=True))

    def ramp_time(self, linear_speed: float = 0.0, angular_speed: float = 0.0) -> float:
        """Seconds the reference takes to change its speeds by these amounts (the longer part)."""
        return max(abs(linear_speed) / self.max_linear_acceleration,
                   abs(angular_speed) / self.max_angular_acceleration)


def _vector3(what, value) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise CommandRefused('type', f'{what} {value!r} is not numbers') from None
    if array.shape != (3,):
        raise CommandRefused('shape', f'{what} has shape {array.shape}, expected (3,)')
    if not np.isfinite(array).all():
        raise CommandRefused('not_finite', f'{what} {array.tolist()} is not finite')
    array.setflags(write=False)
    return array


def _norm3(x) -> float:
    """``|x|`` of a 3-vector, without overflow (``math.hypot``) for values near 1e300."""
    return math.hypot(float(x[0]), float(x[1]), float(x[2]))


def _cross(a, b):
    """``a x b`` for 3-vectors (``np.cross`` costs ~40 us a call; this ~1 us)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


@dataclass(frozen=True)
class TwistCommand:
    """One streamed twist command.

    Construction checks the values; :meth:`check_speeds` (or :meth:`create`) also the speeds
    against a :class:`TwistParameters`.

    Attributes:
        stamp: when it was sent, s.
        linear: velocity of the tool point ``(3,)``, m/s.
        angular: angular velocity ``(3,)``, rad/s.
        frame: ``'base'`` (base-frame axes) or ``'tool'`` (tool-frame axes).

    Raises:
        CommandRefused: (an :class:`~joint_limits_qp.errors.InvalidStateError`) a stamp or
            value that is not a finite number (``type``, ``not_finite``), a vector not of
            shape ``(3,)`` (``shape``), or another frame (``frame``).
    """

    stamp: float
    linear: np.ndarray
    angular: np.ndarray
    frame: str = BASE

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, 'stamp', finite_stamp('twist command', self.stamp))
        set_(self, 'linear', _vector3('twist linear velocity', self.linear))
        set_(self, 'angular', _vector3('twist angular velocity', self.angular))
        if self.frame not in FRAMES:
            raise CommandRefused(
                'frame', f'twist frame {self.frame!r} is neither of {list(FRAMES)}')

    @classmethod
    def create(cls, stamp, linear, angular, frame: str = BASE,
               parameters: Optional[TwistParameters] = None) -> 'TwistCommand':
        """A checked command: values and, with ``parameters``, speeds.

        Raises:
            CommandRefused: as the constructor, and ``too_fast`` (see :meth:`check_speeds`).
        """
        command = cls(stamp, linear, angular, frame)
        if parameters is not None:
            command.check_speeds(parameters)
        return command

    @property
    def linear_speed(self) -> float:
        return _norm3(self.linear)

    @property
    def angular_speed(self) -> float:
        return _norm3(self.angular)

    @property
    def is_zero(self) -> bool:
        return not (self.linear.any() or self.angular.any())

    def check_speeds(self, parameters: TwistParameters) -> 'TwistCommand':
        """This command, if its speeds are within the maxima of ``parameters``.

        Raises:
            CommandRefused: ``too_fast``, naming the speed and the maximum.
        """
        speed = self.linear_speed
        if speed > parameters.max_linear_speed:
            raise CommandRefused(
                'too_fast', f'twist linear speed {speed:g} m/s above '
                f'twist.max_linear_speed {parameters.max_linear_speed:g} m/s')
        speed = self.angular_speed
        if speed > parameters.max_angular_speed:
            raise CommandRefused(
                'too_fast', f'twist angular speed {speed:g} rad/s above '
                f'twist.max_angular_speed {parameters.max_angular_speed:g} rad/s')
        return self


def rigid_transform(pose, what: str, error=InvalidStateError) -> Tuple[np.ndarray, np.ndarray]:
    """``(R, p)``, copies, of a :class:`pinocchio.SE3` that is finite and a rotation.

    Raises:
        error: (with ``what`` in the message) not an SE3, not finite, or a rotation that is not
            orthonormal within :data:`ROTATION_TOLERANCE` or has determinant -1.
    """
    if not isinstance(pose, pin.SE3):
        raise error(f'{what} must be a pinocchio.SE3, got {type(pose).__name__}')
    rotation = np.array(pose.rotation, dtype=float)
    translation = np.array(pose.translation, dtype=float)
    if not (np.isfinite(rotation).all() and np.isfinite(translation).all()):
        raise error(f'{what} is not finite')
    deviation = float(np.abs(rotation.T.dot(rotation) - np.eye(3)).max())
    if deviation > ROTATION_TOLERANCE or np.linalg.det(rotation) < 0.0:
        raise error(f'{what} rotation is not a rotation (|R^T R - I| = {deviation:.3g}, '
                    f'det {np.linalg.det(rotation):.3g})')
    return rotation, translation


def _twist6(what, value, error=InvalidStateError) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.shape != (6,) or not np.isfinite(array).all():
        raise error(f'{what} must be 6 finite numbers, got {array.tolist()}')
    return array


class TwistReference:
    """The reference the controller tracks under twist teleoperation (see the module).

    The interface of :class:`~joint_limits_qp.motion.trajectory.CartesianReference` where it makes
    sense: :meth:`sample`, :meth:`hold`, :meth:`restart`, :meth:`finished`, :attr:`goal`
    (always ``None``) and :meth:`set_parameters`; commands arrive with :meth:`command`, and
    :meth:`take_over` continues from another reference's state.

    Args:
        pose: the pose to hold at rest until the first command (e.g. the measured tool pose).
        parameters: the limits (default :class:`TwistParameters`).
        t: the current time, s.

    Raises:
        InvalidParameterError: a pose that is not a finite rigid transform, or a time that is
            not finite.
    """

    def __init__(self, pose: pin.SE3, parameters: Optional[TwistParameters] = None, t=0.0):
        self.parameters = parameters if parameters is not None else TwistParameters()
        if not isinstance(self.parameters, TwistParameters):
            raise InvalidParameterError(
                f'parameters must be TwistParameters, got {type(self.parameters).__name__}')
        t = float(t)
        if not math.isfinite(t):
            raise InvalidParameterError(f'TwistReference: start time {t} is not finite')
        rotation, translation = rigid_transform(pose, 'TwistReference pose',
                                                InvalidParameterError)
        self.counts = CommandCounts()
        self._command: Optional[TwistCommand] = None
        self._expiry = -math.inf
        self._last_stamp: Optional[float] = None
        self._set_state(t, rotation, translation, np.zeros(3), np.zeros(3), np.zeros(6))

    def _set_state(self, t, rotation, translation, linear, angular, acceleration):
        self._t = self._sampled_t = float(t)
        self._rotation = rotation
        self._p = translation
        self._v = linear
        self._w = angular
        self._point = TrajectoryPoint(pin.SE3(rotation, translation),
                                      np.concatenate((linear, angular)), acceleration)

    @property
    def goal(self) -> None:
        """Always ``None``: a twist stream has no goal pose."""
        return None

    @property
    def t(self) -> float:
        """The time of the reference's state (of the last sample, command or take-over), s."""
        return self._t

    @property
    def command_live(self) -> bool:
        """Whether a command is live at the reference's time :attr:`t`."""
        return self._command is not None and self._t < self._expiry

    @property
    def expiry(self) -> float:
        """When the current command goes stale, s (``-inf`` without one)."""
        return self._expiry if self._command is not None else -math.inf

    def command(self, t, command: TwistCommand, tool_pose: Optional[pin.SE3] = None):
        """Take a new command at time ``t``; it replaces the previous one from ``t`` on.

        The reference's state is first advanced to ``t`` under the previous command (when
        ``t`` is earlier than its state, the command applies from the state's time: it does
        not integrate backwards); the next :meth:`sample` integrates on from there.

        Args:
            t: the time it is taken at (received), s.
            command: the command.
            tool_pose: the measured tool pose, optional. When the reference is idle (at rest,
                with no live command or a zero one) it re-starts at rest from this pose, so a
                new stream starts where the tool is and not where an earlier reference was
                left (e.g. against a joint limit the arm could not pass). Ignored otherwise:
                while it moves the reference stays continuous.

        Raises:
            CommandRefused: (counted in :attr:`counts` by its reason) not a
                :class:`TwistCommand` (``type``), a time that is not finite (``not_finite``),
                too fast (``too_fast``), a stamp before the last accepted one
                (``stamp_backward``), older than the timeout (``stale``) or too far ahead
                (``future``), or a tool pose that is not a finite rigid transform
                (``tool_pose``).
        """
        try:
            if not isinstance(command, TwistCommand):
                raise CommandRefused(
                    'type', f'twist command must be a TwistCommand, got {type(command).__name__}')
            t = finite_stamp('twist command time', t)
            command.check_speeds(self.parameters)
            check_stamp('twist command', t, command.stamp, self._last_stamp,
                        self.parameters.timeout, self.parameters.stamp_tolerance)
            anchor = None
            if tool_pose is not None:
                anchor = rigid_transform(tool_pose, 'twist command tool pose',
                                         lambda message: CommandRefused('tool_pose', message))
        except CommandRefused as error:
            self.counts.refuse(error)
            raise
        self._advance(t)
        if anchor is not None and self._idle():
            self._set_state(self._t, anchor[0], anchor[1], np.zeros(3), np.zeros(3),
                            np.zeros(6))
        self._command = command
        self._expiry = min(command.stamp, self._t) + self.parameters.timeout
        self._last_stamp = command.stamp
        self.counts.accept()

    def _idle(self) -> bool:
        return not (self._v.any() or self._w.any()) and (
            not self.command_live or self._command.is_zero)

    def stop(self, t):
        """Drop the command at ``t``: the reference ramps to rest from there."""
        self._advance(float(t))
        self._command = None

    def hold(self, pose: pin.SE3):
        """Drop the command and hold ``pose`` at rest (e.g. after an error).

        Raises:
            InvalidStateError: a pose that is not a finite rigid transform.
        """
        rotation, translation = rigid_transform(pose, 'TwistReference.hold pose')
        self._command = None
        self._set_state(self._t, rotation, translation, np.zeros(3), np.zeros(3), np.zeros(6))

    def take_over(self, t, point: TrajectoryPoint):
        """Continue from ``point`` at ``t`` (e.g. a goal spline's sample): pose and twist carry.

        :meth:`sample` at ``t`` returns ``point`` as given (its acceleration too); from there
        the twist moves towards the live command (or to rest) within the acceleration bounds,
        so a switch from a pose goal to teleoperation is continuous in pose and twist. A live
        command is kept.

        Raises:
            InvalidStateError: a time, pose, twist or acceleration that is not finite, or of
                the wrong shape.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InvalidStateError(f'TwistReference.take_over: time {t} is not finite')
        rotation, translation = rigid_transform(point.pose, 'TwistReference.take_over pose')
        twist = _twist6('TwistReference.take_over twist', point.twist)
        acceleration = _twist6('TwistReference.take_over acceleration', point.acceleration)
        self._set_state(t, rotation, translation, twist[:3].copy(), twist[3:].copy(),
                        acceleration)

    def restart(self, t, pose: pin.SE3, twist=None):
        """Continue from ``pose`` moving at ``twist`` (default at rest), zero acceleration."""
        twist = np.zeros(6) if twist is None else twist
        self.take_over(t, TrajectoryPoint(pose, twist, np.zeros(6)))

    def set_parameters(self, parameters: TwistParameters):
        """New limits, from the next sample on; a live command now too fast is dropped."""
        if not isinstance(parameters, TwistParameters):
            raise InvalidParameterError(
                f'parameters must be TwistParameters, got {type(parameters).__name__}')
        self.parameters = parameters
        if self._command is not None:
            try:
                self._command.check_speeds(parameters)
            except CommandRefused:
                self._command = None

    def finished(self, t) -> bool:
        """Whether the reference is at rest (as of its last sample) with no motion commanded.

        No motion commanded: no command, a zero one, or one that is stale at ``t``.
        """
        if self._v.any() or self._w.any():
            return False
        return self._command is None or t >= self._expiry or self._command.is_zero

    def sample(self, t) -> TrajectoryPoint:
        """The reference at ``t``, integrated from the previous sample (see the module).

        A time not after the previous sample's (an earlier one, a repeat, NaN) returns the
        latest point unchanged: the reference does not integrate backwards. (Nor when a
        command taken at a later time has already advanced it: then the point is the one at
        that time, :attr:`t`.)
        """
        t = float(t)
        if not t > self._sampled_t:
            return self._point
        self._advance(t)
        twist = np.concatenate((self._v, self._w))
        acceleration = twist - self._point.twist
        acceleration /= self._t - self._sampled_t
        self._sampled_t = self._t
        self._point = TrajectoryPoint(pin.SE3(self._rotation, self._p), twist, acceleration)
        return self._point

    def _advance(self, t):
        """Integrate the state up to ``t`` (nothing if it is there already)."""
        s = self._t
        if not t > s:
            return
        while s < t:
            command = self._command
            if command is not None and s < self._expiry:
                end = min(t, self._expiry)
                if command.frame == TOOL:
                    linear = self._rotation.dot(command.linear)
                    angular = self._rotation.dot(command.angular)
                else:
                    linear, angular = command.linear, command.angular
            else:
                end = t
                linear = angular = _ZERO3
            self._ramp(end - s, linear, angular)
            s = end
        self._t = t

    def _ramp(self, h, linear, angular):
        """Integrate ``h`` s of the twist moving towards ``(linear, angular)`` (see module)."""
        parameters = self.parameters
        dv = linear - self._v
        dw = angular - self._w
        nv = _norm3(dv)
        nw = _norm3(dw)
        # A difference of rounding size (a tool-frame command rotated again) is no ramp.
        if nv <= _REACHED:
            self._v, dv, nv = linear.copy(), None, 0.0
        if nw <= _REACHED:
            self._w, dw, nw = angular.copy(), None, 0.0
        tv = nv / parameters.max_linear_acceleration
        tw = nw / parameters.max_angular_acceleration
        a = dv * (parameters.max_linear_acceleration / nv) if nv > 0.0 else None
        alpha = dw * (parameters.max_angular_acceleration / nw) if nw > 0.0 else None
        if tv >= h and tw >= h:
            self._piece(h, a, alpha)
            return
        s = 0.0
        for boundary in sorted((min(tv, h), min(tw, h), h)):
            if boundary > s:
                self._piece(boundary - s, a if s < tv else None, alpha if s < tw else None)
                s = boundary
            # Land on the command exactly (no drift from summing the ramp's steps).
            if s >= tv and a is not None:
                self._v = linear.copy()
                a = None
            if s >= tw and alpha is not None:
                self._w = angular.copy()
                alpha = None

    def _piece(self, h, a, alpha):
        """One piece of constant accelerations ``a``, ``alpha`` (``None``: zero)."""
        v, w = self._v, self._w
        if a is None:
            self._p = self._p + v * h
        else:
            self._p = self._p + v * h + a * (0.5 * h * h)
            self._v = v + a * h
        if alpha is None:
            rotation = w * h
        else:
            rotation = w * h + alpha * (0.5 * h * h) - _cross(w, alpha) * (h * h * h / 12.0)
            self._w = w + alpha * h
        if rotation.any():
            self._rotation = pin.exp3(rotation).dot(self._rotation)


__all__ = ['BASE', 'FRAMES', 'rigid_transform', 'ROTATION_TOLERANCE', 'TOOL', 'TwistCommand',
           'TwistParameters', 'TwistReference']
