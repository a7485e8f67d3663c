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

"""What every bound method shares: the joint limits, the typed result and the interface.

Notation follows Testa et al. (HFR 2023), Section 2: per joint ``i``, the position limits
``[q_m, q_M]``, the velocity limits ``[dq_m, dq_M]`` and the acceleration limits
``[ddq_m, ddq_M]`` (with ``dq_m < 0 < dq_M`` and ``ddq_m < 0 < ddq_M``: standing still must be
feasible). A method turns the state ``(q_{k-1}, dq_{k-1})`` and the control period ``dt`` into
per-joint bounds ``b_l <= ddq_k <= b_u`` of the QP's box constraint, eqs. (28) and (31).
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass
import math
from typing import ClassVar, NamedTuple, Optional, Sequence

import numpy as np

from ..checks.validation import positive_number
from ..errors import (
    InvalidLimitsError,
    InvalidStateError,
    PreconditionError,
)


class AccelerationBounds(NamedTuple):
    """Per-joint box ``lower <= ddq <= upper`` on the joint accelerations (rad/s^2)."""

    lower: np.ndarray
    upper: np.ndarray


def _as_vector(value, n, name):
    array = np.array(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array)) if n is not None else array.reshape(1)
    if array.ndim != 1:
        raise InvalidLimitsError(f'{name} must be a vector, got shape {array.shape}')
    if n is not None and array.shape[0] != n:
        raise InvalidLimitsError(f'{name} has {array.shape[0]} entries, expected {n}')
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise InvalidLimitsError(f'{name}[{bad[0]}] is {array[bad[0]]}, not a finite number')
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class JointLimits:
    """Position, velocity and acceleration limits of ``n`` joints, validated on construction.

    Scalars are broadcast to every joint. ``dq_min`` and ``ddq_min`` default to ``-dq_max`` and
    ``-ddq_max`` (symmetric limits, ``|dq| <= dq_max``); asymmetric limits are allowed.
    ``dddq_max``, optional, is the jerk limit ``|dddq| <= dddq_max`` (rad/s^3), used by the
    ``viability_jerk`` method; ``None`` (the default) means no jerk limit, and every other
    method ignores it.

    Raises:
        InvalidLimitsError: a limit is non-finite, of the wrong shape, ``q_min >= q_max``,
            ``dq_min >= 0``, ``dq_max <= 0``, ``ddq_min >= 0``, ``ddq_max <= 0`` or
            ``dddq_max <= 0``. The message names the limit, the joint and the value.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    ddq_max: np.ndarray
    dq_min: Optional[np.ndarray] = None
    ddq_min: Optional[np.ndarray] = None
    names: Optional[Sequence[str]] = None
    dddq_max: Optional[np.ndarray] = None

    def __post_init__(self):
        n = None
        for field in ('q_min', 'q_max', 'dq_max', 'ddq_max'):
            value = np.asarray(getattr(self, field), dtype=float)
            if value.ndim == 1:
                n = value.shape[0]
                break
        if n is None:
            n = len(self.names) if self.names is not None else 1
        if n == 0:
            raise InvalidLimitsError('joint limits need at least one joint')
        names = tuple(self.names) if self.names is not None else None
        if names is not None and len(names) != n:
            raise InvalidLimitsError(f'{len(names)} joint names for {n} joints')
        set_ = object.__setattr__
        set_(self, 'names', names)
        for field in ('q_min', 'q_max', 'dq_max', 'ddq_max'):
            set_(self, field, _as_vector(getattr(self, field), n, field))
        dq_min = -self.dq_max if self.dq_min is None else self.dq_min
        ddq_min = -self.ddq_max if self.ddq_min is None else self.ddq_min
        set_(self, 'dq_min', _as_vector(dq_min, n, 'dq_min'))
        set_(self, 'ddq_min', _as_vector(ddq_min, n, 'ddq_min'))
        if self.dddq_max is not None:
            set_(self, 'dddq_max', _as_vector(self.dddq_max, n, 'dddq_max'))
        self._check(self.q_min < self.q_max, 'q_min must be below q_max', 'q_min', 'q_max')
        self._check(self.dq_max > 0.0, 'dq_max must be positive', 'dq_max')
        self._check(self.dq_min < 0.0, 'dq_min must be negative', 'dq_min')
        self._check(self.ddq_max > 0.0, 'ddq_max must be positive', 'ddq_max')
        self._check(self.ddq_min < 0.0, 'ddq_min must be negative', 'ddq_min')
        if self.dddq_max is not None:
            self._check(self.dddq_max > 0.0, 'dddq_max must be positive', 'dddq_max')

    def _check(self, ok, what, *fields):
        bad = np.flatnonzero(~ok)
        if bad.size:
            i = int(bad[0])
            joint = f"joint {i} ('{self.names[i]}')" if self.names else f'joint {i}'
            values = ', '.join(f'{f} = {getattr(self, f)[i]:g}' for f in fields)
            raise InvalidLimitsError(f'{what}: {joint} has {values}')

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.q_min.shape[0]

    def subset(self, indices) -> 'JointLimits':
        """The limits of the joints at ``indices`` (used to mirror or split a robot)."""
        idx = np.asarray(indices, dtype=int)
        names = None if self.names is None else [self.names[i] for i in idx]
        return JointLimits(
            q_min=self.q_min[idx], q_max=self.q_max[idx], dq_max=self.dq_max[idx],
            ddq_max=self.ddq_max[idx], dq_min=self.dq_min[idx], ddq_min=self.ddq_min[idx],
            names=names, dddq_max=None if self.dddq_max is None else self.dddq_max[idx])

    def is_viable(self, q, dq, tol=0.0):
        """Whether each joint's state is in the viable set.

        Viable: inside the position and velocity limits, and able to stop before the position
        limit it moves towards with the acceleration limits (``q + dq^2 / (2 |ddq_m|) <= q_M``
        when ``dq > 0``, and the mirror image).
        """
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        inside = (q >= self.q_min - tol) & (q <= self.q_max + tol)
        inside &= (dq >= self.dq_min - tol) & (dq <= self.dq_max + tol)
        stop_up = q + np.where(dq > 0.0, dq * dq / (-2.0 * self.ddq_min), 0.0)
        stop_down = q - np.where(dq < 0.0, dq * dq / (2.0 * self.ddq_max), 0.0)
        return inside & (stop_up <= self.q_max + tol) & (stop_down >= self.q_min - tol)


#: Relative slack of :func:`check_fits_control_period`: a limit exactly at its bound (up to the
#: rounding of ``dt = 1 / rate``) fits.
_FIT_SLACK = 1e-12


def fit_margins(limits: JointLimits, dt: float):
    r"""How well each joint's limits fit the control period ``dt``: the Appendix's conditions.

    With the acceleration held over a step, keeping the position inside its limits at every
    instant, (33)-(36), can ask for the full braking ``ddq_m`` next to the upper limit: from the
    boundary of the viable set at a small speed ``dq -> 0+`` it is the only admissible
    acceleration (35). That step ends at ``q_M - dt^2 |ddq_m| / 2`` with the velocity
    ``-dt |ddq_m|``, which must still be viable: within the velocity limit and able to stop
    before the *lower* limit with ``ddq_M``. Per joint, with the mirror image for the lower
    limit:

    .. math::

        dt\,|\ddot q_m| \le |\dot q_m|, \qquad
        \tfrac{dt^2}{2} |\ddot q_m| \left(1 + \tfrac{|\ddot q_m|}{\ddot q_M}\right)
            \le q_M - q_m

        dt\,\ddot q_M \le \dot q_M, \qquad
        \tfrac{dt^2}{2} \ddot q_M \left(1 + \tfrac{\ddot q_M}{|\ddot q_m|}\right)
            \le q_M - q_m

    These are exact: each is reached by the limit ``dq -> 0+`` of boundary states, so a joint
    just beyond one of them has viable states from which no acceleration keeps the limits
    (tested), and together they suffice (the property tests). For symmetric limits they are
    ``dt ddq_max <= dq_max`` and ``ddq_max dt^2 <= q_max - q_min``.

    Returns:
        ``(conditions, max_dt)``: ``conditions`` a list of ``(description, left, right,
        bound_dt)`` per condition, arrays over the joints (``left <= right`` must hold;
        ``bound_dt`` the longest period at which it does), and ``max_dt`` the longest period
        at which every joint fits.
    """
    brake = -limits.ddq_min          # |ddq_m|: braking towards q_max
    push = limits.ddq_max            # ddq_M: braking towards q_min
    span = limits.q_max - limits.q_min
    up_factor = 0.5 * brake * (1.0 + brake / push)
    down_factor = 0.5 * push * (1.0 + push / brake)
    conditions = [
        ('one step of full braking towards q_max, dt |ddq_min|, must fit in the velocity '
         'range |dq_min|', dt * brake, -limits.dq_min, -limits.dq_min / brake),
        ('one step of full braking towards q_min, dt ddq_max, must fit in the velocity '
         'range dq_max', dt * push, limits.dq_max, limits.dq_max / push),
        ('the position range q_max - q_min must hold one step of full braking at q_max and '
         'the stop before q_min, dt^2 |ddq_min| (1 + |ddq_min| / ddq_max) / 2',
         dt * dt * up_factor, span, np.sqrt(span / up_factor)),
        ('the position range q_max - q_min must hold one step of full braking at q_min and '
         'the stop before q_max, dt^2 ddq_max (1 + ddq_max / |ddq_min|) / 2',
         dt * dt * down_factor, span, np.sqrt(span / down_factor)),
    ]
    max_dt = float(min(np.min(c[3]) for c in conditions))
    return conditions, max_dt


def check_fits_control_period(limits: JointLimits, dt: float, method: str) -> None:
    """Raise unless every joint's limits fit the control period (:func:`fit_margins`).

    The precondition of the discrete-time guarantee of ``viability`` (Appendix, Del Prete
    2018) and of ``invariance`` with ``p = 1``.

    Raises:
        PreconditionError: naming the method, the first joint and condition that fail, the
            numbers, and the longest period (the lowest rate) at which all joints fit.
    """
    conditions, max_dt = fit_margins(limits, dt)
    failing = [(i, c) for c in conditions
               for i in np.flatnonzero(c[1] > c[2] * (1.0 + _FIT_SLACK))]
    if not failing:
        return

    def joint(i):
        return f"joint {i} ('{limits.names[i]}')" if limits.names else f'joint {i}'
    i, (description, left, right, _) = failing[0]
    others = sorted({int(j) for j, _ in failing} - {int(i)})
    also = f'; also joint(s) {", ".join(joint(j) for j in others)}' if others else ''
    raise PreconditionError(
        f'{method} at dt = {dt:g} s: the limits of {joint(int(i))} do not fit the control '
        f'period: {description} (Appendix, Del Prete 2018): {left[i]:.6g} > {right[i]:.6g}'
        f'{also}; every joint fits at dt <= {max_dt:.6g} s (rate >= {1.0 / max_dt:.6g} Hz)',
        max_dt=max_dt)


def check_flipping_bounds(lower, upper, ddq_min, ddq_max):
    """Algorithm 2 (checkFlippingBounds), vectorised over the joints.

    Where ``lower > upper`` the two are swapped; the result is then clipped into the
    acceleration limits. Its output always satisfies ``ddq_min <= lower <= upper <= ddq_max``
    when the inputs were already within those limits, as in Algorithms 1, 3 and 5.
    """
    low = np.minimum(lower, upper)
    high = np.maximum(lower, upper)
    return np.maximum(low, ddq_min, out=low), np.minimum(high, ddq_max, out=high)


def prioritized_bounds(acc, vel, pos):
    """Intersect boxes in priority order: acceleration, then velocity, then position.

    Inside the viable set the three boxes always intersect and this is their intersection.
    Outside it (a state that already exceeds a limit, after a fault or a bad start) they may not:
    then each lower-priority box is projected onto the higher-priority one, so the acceleration
    limit is never exceeded, the velocity limit is kept whenever one step can keep it, and the
    position is brought back as fast as those allow. Checkflipping (Algorithm 2) instead swaps
    the bounds, which there lets the QP accelerate past the velocity limit (see the tests).

    Args:
        acc: ``(lower, upper)`` of the acceleration limits.
        vel: ``(lower, upper)`` that keeps the velocity limits, eq. (3).
        pos: ``(lower, upper)`` from the position limits (the method's own).

    Returns:
        An :class:`AccelerationBounds` with ``acc.lower <= lower <= upper <= acc.upper``.
    """
    acc_low, acc_high = acc
    # The velocity box never crosses itself (dq_min < dq_max), so clipping it is enough.
    low = np.minimum(np.maximum(vel[0], acc_low), acc_high)
    high = np.maximum(np.minimum(vel[1], acc_high), acc_low)
    pos_low, pos_high = pos
    new_low = np.minimum(np.maximum(pos_low, low), high)
    new_high = np.maximum(np.minimum(pos_high, high), low)
    crossed = pos_low > pos_high
    if crossed.any():
        # Both position limits ask for the impossible: meet in the middle, within the others.
        middle = np.minimum(np.maximum(0.5 * (pos_low + pos_high), low), high)
        new_low = np.where(crossed, middle, new_low)
        new_high = np.where(crossed, middle, new_high)
    return AccelerationBounds(new_low, new_high)


#: Multiplies an ``(n,)`` vector into the ``(2, n)`` mirrored layout ``[x; -x]``.
MIRROR = np.array([[1.0], [-1.0]])


def mirrored(upper, lower) -> np.ndarray:
    """Upper-side values and lower-side ones in the mirrored layout: ``[upper; -lower]``."""
    return np.vstack((np.asarray(upper, dtype=float), -np.asarray(lower, dtype=float)))


def prioritized_mirrored(acc, acc_box, acc_floor, vel, pos) -> AccelerationBounds:
    r""":func:`prioritized_bounds` for both sides of every joint at once, bit for bit.

    The methods near a limit are symmetric: the lower limit of ``q`` is the upper limit of
    ``-q``. In the *mirrored* layout a ``(2, n)`` array holds the upper bounds in row 0 and
    the negated lower bounds in row 1, so that both rows are upper bounds and one numpy call
    does the work of two (each costs ~0.4 us at n = 6 whatever the size: the bounds are
    dominated by the number of calls). Negation is exact, so the result is the same to the
    last bit as with separate lower and upper arrays.

    Args:
        acc: ``(ddq_min, ddq_max)``, for the rare case of crossed position bounds.
        acc_box: ``[ddq_max; -ddq_min]``.
        acc_floor: ``[ddq_min; -ddq_max]`` (``acc_box`` with its rows swapped, negated).
        vel: the velocity bounds (3), mirrored.
        pos: the method's position bounds, mirrored.
    """
    box = np.maximum(np.minimum(vel, acc_box), acc_floor)
    if np.count_nonzero(pos[1] < -pos[0]):      # crossed: pos_low > pos_high
        return prioritized_bounds(acc, (-vel[1], vel[0]), (-pos[1], pos[0]))
    bounds = np.maximum(np.minimum(pos, box), -box[::-1])
    return AccelerationBounds(-bounds[1], bounds[0])


class BoundMethod(ABC):
    """A way to turn joint limits into acceleration bounds: the interface of every method.

    Subclasses set :attr:`name`, :attr:`parameters` (accepted keyword names) and implement
    :meth:`_bounds` on validated arrays. A method that needs the previous acceleration (the jerk
    limit) sets :attr:`uses_previous_acceleration`; its :meth:`_bounds` then takes it as a third
    argument. The others ignore it.
    """

    name: ClassVar[str]
    parameters: ClassVar[tuple] = ()
    guarantees_limits: ClassVar[bool] = False
    uses_previous_acceleration: ClassVar[bool] = False

    def __init__(self, limits: JointLimits, dt: float):
        if not isinstance(limits, JointLimits):
            raise InvalidLimitsError(
                f'limits must be a JointLimits, got {type(limits).__name__}')
        self.limits = limits
        self.dt = positive_number('dt', dt)
        self._n = limits.n

    @property
    def params(self) -> dict:
        """The method's parameters as keyword arguments of :func:`make`."""
        return {name: getattr(self, name) for name in self.parameters}

    def bounds(self, q, dq, ddq_prev=None) -> AccelerationBounds:
        """Acceleration bounds for the state ``(q_{k-1}, dq_{k-1})``.

        Args:
            q: joint positions ``q_{k-1}``, shape ``(n,)``.
            dq: joint velocities ``dq_{k-1}``, shape ``(n,)``.
            ddq_prev: the acceleration of the previous step, ``ddq_{k-1}``, shape ``(n,)``.
                Only the methods with :attr:`uses_previous_acceleration` (``viability_jerk``)
                read it, and take ``None`` as zero (a joint at rest, or a first step); the
                others ignore it, so their bounds are the same with or without it.

        Raises:
            InvalidStateError: wrong shape or a non-finite entry.
        """
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        if q.shape != (self._n,) or dq.shape != (self._n,):
            raise InvalidStateError(
                f'state of shape q {q.shape}, dq {dq.shape}; expected ({self._n},) each')
        # One dot product each is the cheapest all-finite test: NaN or inf anywhere, or an
        # absurd magnitude, makes it non-finite.
        if not (math.isfinite(q.dot(q)) and math.isfinite(dq.dot(dq))):
            raise InvalidStateError(f'non-finite joint state: q = {q}, dq = {dq}')
        if not self.uses_previous_acceleration:
            return self._bounds(q, dq)
        if ddq_prev is None:
            ddq_prev = np.zeros(self._n)
        else:
            ddq_prev = np.asarray(ddq_prev, dtype=float)
            if ddq_prev.shape != (self._n,):
                raise InvalidStateError(
                    f'previous acceleration of shape {ddq_prev.shape}; expected ({self._n},)')
            if not math.isfinite(ddq_prev.dot(ddq_prev)):
                raise InvalidStateError(f'non-finite previous acceleration: ddq = {ddq_prev}')
        return self._bounds(q, dq, ddq_prev)

    @abstractmethod
    def _bounds(self, q: np.ndarray, dq: np.ndarray) -> AccelerationBounds:
        """Bounds for validated ``(n,)`` float arrays."""

    def __repr__(self):
        params = ', '.join(f'{k}={v:g}' for k, v in self.params.items())
        return f'{type(self).__name__}(n={self._n}, dt={self.dt:g}' + (
            f', {params})' if params else ')')
