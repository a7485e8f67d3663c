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

r"""What a 500 Hz position driver applies, and whether the robot would accept it.

The UR driver's ``forward_position_controller`` runs in the ros2_control controller manager at
500 Hz: at each update it copies the *newest* command received into the hardware's position
interface; when no new command arrived since the previous update, the previous one holds. The
robot then has to reach each applied position within one period ``dt``. This module judges a
run by those applied positions :math:`q_k` (one per update), not by what a controller computed:

- :func:`resample_newest`: the applied positions of a driver updating every ``period``, from
  commands stamped with their arrival times;
- :func:`driver_view`: the figures of a ``(k, n)`` array of applied positions
  (:class:`DriverView`);
- :class:`DriverViewMonitor`: the same figures, computed one position at a time in O(1) memory.

The figures, per joint :math:`j`, with the velocity limit :math:`\dot q_{max,j}` and the
acceleration limit :math:`\ddot q_{max,j}`:

.. math::

    s_{k,j} = \frac{|q_{k,j} - q_{k-1,j}|}{\dot q_{max,j}\,dt}, \qquad
    a_{k,j} = \frac{|q_{k,j} - 2\,q_{k-1,j} + q_{k-2,j}|}{\ddot q_{max,j}\,dt^2}.

:math:`s_{k,j} > 1` is a step that needs more than the velocity limit to be reached within one
period (on a UR, a protective stop: "velocity required to reach the received target within
0.002 s"); :math:`a_{k,j} > 1` is a change of the per-period velocity above the acceleration
limit. A sample counts as *over* when any joint's ratio exceeds ``1 + tolerance`` (the
tolerance absorbs the rounding of the positions, whose second difference at 500 Hz carries
errors of about :math:`4 \epsilon |q| / dt^2 \approx 10^{-9}` rad/s\ :sup:`2`).

Limits are symmetric: for asymmetric ones, pass :math:`\max(|\dot q_{min}|, |\dot q_{max}|)`
(and likewise for the acceleration), the limit that a step of either sign must respect to be
certainly inside (the stricter view would use the bound of the step's own sign).

Non-finite positions (NaN, inf) are counted, per sample, in ``non_finite``; a difference that
involves a non-finite value is left out of the ratios and of the counts over (it is no step the
robot could take). Huge finite positions whose differences overflow give infinite ratios, which
count as over.
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import numpy as np

from ..checks.validation import positive_number
from ..errors import InvalidLimitsError, InvalidParameterError, InvalidStateError


def _limit(value, what: str, n: Optional[int]) -> np.ndarray:
    """A positive, finite per-joint limit: a scalar (broadcast) or an ``(n,)`` array."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidLimitsError(f'{what}={value!r} is not numbers') from None
    if array.ndim > 1:
        raise InvalidLimitsError(f'{what} must be a scalar or a vector, got shape {array.shape}')
    if array.ndim == 1 and n is not None and array.shape[0] != n:
        raise InvalidLimitsError(f'{what} has {array.shape[0]} entries for {n} joints')
    if array.size == 0 or not (np.isfinite(array) & (array > 0.0)).all():
        raise InvalidLimitsError(f'{what}={array.tolist()} must be positive and finite')
    return array


@dataclass(frozen=True)
class DriverView:
    r"""The figures of a run's applied positions (see the module for the ratios).

    Attributes:
        samples: applied positions seen (driver updates).
        max_step_ratio: per joint, :math:`\max_k s_{k,j}`; 0 with fewer than two samples.
        max_second_difference_ratio: per joint, :math:`\max_k a_{k,j}`; 0 with fewer than
            three samples.
        steps_over: samples whose step ratio exceeds ``1 + tolerance`` for some joint.
        second_differences_over: samples whose second-difference ratio exceeds
            ``1 + tolerance`` for some joint.
        non_finite: samples with a NaN or inf position.
        second_difference_samples: samples that have a second difference (``samples - 2`` for
            one run; the sum over the runs of a :meth:`merge`); ``None`` means ``samples - 2``.
    """

    samples: int
    max_step_ratio: np.ndarray
    max_second_difference_ratio: np.ndarray
    steps_over: int
    second_differences_over: int
    non_finite: int
    second_difference_samples: Optional[int] = None

    def __post_init__(self):
        if self.second_difference_samples is None:
            object.__setattr__(self, 'second_difference_samples', max(0, self.samples - 2))

    @property
    def worst_step_ratio(self) -> float:
        """The largest step ratio over every joint (0 when there is none)."""
        return float(np.max(self.max_step_ratio, initial=0.0))

    @property
    def worst_second_difference_ratio(self) -> float:
        """The largest second-difference ratio over every joint (0 when there is none)."""
        return float(np.max(self.max_second_difference_ratio, initial=0.0))

    @property
    def share_second_differences_over(self) -> float:
        """The fraction of the second-difference samples that are over (0 when there is none)."""
        count = self.second_difference_samples
        return self.second_differences_over / count if count else 0.0

    def as_dict(self) -> dict:
        """The figures as JSON-ready values (lists and floats; an infinite ratio stays inf)."""
        return {
            'samples': int(self.samples),
            'max_step_ratio': [float(v) for v in self.max_step_ratio],
            'max_second_difference_ratio': [float(v) for v in self.max_second_difference_ratio],
            'worst_step_ratio': self.worst_step_ratio,
            'worst_second_difference_ratio': self.worst_second_difference_ratio,
            'steps_over': int(self.steps_over),
            'second_differences_over': int(self.second_differences_over),
            'second_difference_samples': int(self.second_difference_samples),
            'share_second_differences_over': self.share_second_differences_over,
            'non_finite': int(self.non_finite),
        }

    def merge(self, other: 'DriverView') -> 'DriverView':
        """The figures of two separate runs together (counts summed, maxima per joint).

        The step between the last position of one run and the first of the other is not
        counted: merge views of separate runs, or feed one monitor for a contiguous run.

        Raises:
            InvalidStateError: the views have different numbers of joints (an empty view,
                with no joints, merges with any).
        """
        mine, theirs = self.max_step_ratio, other.max_step_ratio
        if mine.size and theirs.size and mine.shape != theirs.shape:
            raise InvalidStateError(
                f'DriverView.merge: {mine.size} joints and {theirs.size} joints')

        def combined(a, b):
            if not a.size:
                return b.copy()
            if not b.size:
                return a.copy()
            return np.maximum(a, b)

        return DriverView(
            samples=self.samples + other.samples,
            max_step_ratio=combined(mine, theirs),
            max_second_difference_ratio=combined(self.max_second_difference_ratio,
                                                 other.max_second_difference_ratio),
            steps_over=self.steps_over + other.steps_over,
            second_differences_over=self.second_differences_over + other.second_differences_over,
            non_finite=self.non_finite + other.non_finite,
            second_difference_samples=(self.second_difference_samples
                                       + other.second_difference_samples))


def resample_newest(times, commands, period: float, start: Optional[float] = None,
                    end: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray]:
    r"""The positions a driver updating every ``period`` applies, from timed commands.

    The update instants are :math:`t_k = start + k\,period` for :math:`k = 0, 1, \dots` while
    :math:`t_k \le end`; at each, the applied position is the newest command with
    :math:`time \le t_k` (the controller manager's "newest command wins; none new: the
    previous one holds"). Instants before the first command are dropped (nothing is applied
    yet). Commands are taken as they are: drop the ones a driver would refuse (wrong length,
    non-finite) before calling.

    Unsorted and duplicate times: the commands are sorted by time with a stable sort, and of
    commands with equal times the later one (in the given order) wins, as a subscriber that
    received both would keep the second.

    Args:
        times: ``(m,)`` arrival times of the commands, s (finite).
        commands: ``(m, n)`` commanded positions.
        period: the driver's update period, s (0.002 at 500 Hz).
        start: the first update instant; default the first command's time.
        end: the last instant that may be an update; default the last command's time.

    Returns:
        ``(instants, positions)``: the ``(k,)`` update instants from the first one at or after
        the first command, and the ``(k, n)`` positions applied at them.

    Raises:
        InvalidStateError: ``times`` not 1-D, ``commands`` not ``(len(times), n)``, or a
            non-finite time, start or end.
        InvalidParameterError: ``period`` not positive and finite.
    """
    period = positive_number('period', period)
    times = np.asarray(times, dtype=float)
    commands = np.asarray(commands, dtype=float)
    if times.ndim != 1:
        raise InvalidStateError(f'resample_newest: times must be 1-D, got shape {times.shape}')
    if commands.ndim != 2 or commands.shape[0] != times.shape[0]:
        raise InvalidStateError(
            f'resample_newest: commands of shape {commands.shape} for {times.shape[0]} times '
            '(expected (m, n))')
    if not np.isfinite(times).all():
        raise InvalidStateError('resample_newest: non-finite command times')
    for what, value in (('start', start), ('end', end)):
        if value is not None and not math.isfinite(float(value)):
            raise InvalidStateError(f'resample_newest: {what}={value!r} is not finite')
    empty = np.empty(0), np.empty((0, commands.shape[1]))
    if times.size == 0:
        return empty
    order = np.argsort(times, kind='stable')
    sorted_times = times[order]
    start = float(sorted_times[0]) if start is None else float(start)
    end = float(sorted_times[-1]) if end is None else float(end)
    if end < start:
        return empty
    # A relative margin keeps an ``end`` that is a whole number of periods from ``start``.
    count = int(math.floor((end - start) / period * (1.0 + 1e-12) + 1e-9)) + 1
    instants = start + period * np.arange(count)
    newest = np.searchsorted(sorted_times, instants, side='right') - 1
    kept = newest >= 0
    return instants[kept], commands[order[newest[kept]]]


class DriverViewMonitor:
    """The figures of :func:`driver_view`, one applied position at a time, in O(1) memory.

    It keeps the last two positions and the running maxima and counts; after the same
    positions, :attr:`view` equals ``driver_view(positions, ...)`` exactly.

    Args:
        dq_max: velocity limits, rad/s: a scalar or one per joint (positive, symmetric).
        ddq_max: acceleration limits, rad/s^2: a scalar or one per joint.
        dt: the period between positions, s.
        tolerance: a ratio counts as over above ``1 + tolerance``.

    Raises:
        InvalidLimitsError: limits not positive and finite, or of different lengths.
        InvalidParameterError: ``dt`` not positive, ``tolerance`` negative or not finite.
    """

    def __init__(self, dq_max, ddq_max, dt: float, tolerance: float = 1e-6):
        dt = positive_number('dt', dt)
        if not (math.isfinite(tolerance) and tolerance >= 0.0):
            raise InvalidParameterError(f'tolerance={tolerance!r} must be >= 0 and finite')
        dq = _limit(dq_max, 'dq_max', None)
        ddq = _limit(ddq_max, 'ddq_max', dq.shape[0] if dq.ndim == 1 else None)
        if dq.ndim == 1 or ddq.ndim == 1:
            self._n: Optional[int] = dq.shape[0] if dq.ndim == 1 else ddq.shape[0]
        else:
            self._n = None
        self._dq_max, self._ddq_max = dq, ddq
        self._dt = dt
        self._threshold = 1.0 + float(tolerance)
        self._step_scale = dq * dt
        self._second_scale = ddq * (dt * dt)
        self._previous: Optional[np.ndarray] = None
        self._before: Optional[np.ndarray] = None
        self._previous_finite: Optional[np.ndarray] = None
        self._before_finite: Optional[np.ndarray] = None
        self._samples = 0
        self._steps_over = 0
        self._second_over = 0
        self._non_finite = 0
        self._max_step: Optional[np.ndarray] = None
        self._max_second: Optional[np.ndarray] = None
        if self._n is not None:
            self._start(self._n)

    def _start(self, n: int):
        self._n = n
        self._step_scale = np.broadcast_to(self._step_scale, (n,)).copy()
        self._second_scale = np.broadcast_to(self._second_scale, (n,)).copy()
        self._max_step = np.zeros(n)
        self._max_second = np.zeros(n)

    @property
    def dt(self) -> float:
        """The period between positions, s."""
        return self._dt

    def update(self, position):
        """Add the next applied position (``(n,)``, the joints in a fixed order).

        Raises:
            InvalidStateError: a position of another length than the previous ones (or the
                limits), or not numbers.
        """
        try:
            q = np.array(position, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InvalidStateError(f'DriverViewMonitor: {position!r} is not numbers') from None
        if self._n is None:
            self._start(q.shape[0])
        if q.shape[0] != self._n:
            raise InvalidStateError(
                f'DriverViewMonitor: a position of {q.shape[0]} values for {self._n} joints')
        self._samples += 1
        with np.errstate(over='ignore', invalid='ignore', under='ignore'):
            self._add(q)

    def _add(self, q: np.ndarray):
        # One reduction tells "all finite" in the common case; only a NaN, an inf or a sum
        # that overflows needs the per-joint mask (the same numbers either way).
        if math.isfinite(float(np.add.reduce(q))):
            finite, all_finite = None, True
        else:
            finite = np.isfinite(q)
            all_finite = bool(finite.all())
            if not all_finite:
                self._non_finite += 1
        previous, before = self._previous, self._before
        if previous is not None:
            masked = not (all_finite and self._previous_finite is None
                          and (before is None or self._before_finite is None))
            step = np.abs(q - previous)
            step /= self._step_scale
            second = None
            if before is not None:
                second = np.abs(q - 2.0 * previous + before)
                second /= self._second_scale
            if masked:
                ok = self._mask(finite, q) & self._mask(self._previous_finite, previous)
                step = np.where(ok, step, 0.0)
                if second is not None:
                    second = np.where(ok & self._mask(self._before_finite, before), second,
                                      0.0)
            np.maximum(self._max_step, step, out=self._max_step)
            if step.max() > self._threshold:
                self._steps_over += 1
            if second is not None:
                np.maximum(self._max_second, second, out=self._max_second)
                if second.max() > self._threshold:
                    self._second_over += 1
            self._before, self._before_finite = previous, self._previous_finite
        self._previous = q
        self._previous_finite = None if all_finite else finite

    @staticmethod
    def _mask(finite: Optional[np.ndarray], q: np.ndarray) -> np.ndarray:
        """Per joint, whether ``q`` is finite (``finite`` is ``None`` when all are)."""
        return np.isfinite(q) if finite is None else finite

    @property
    def view(self) -> DriverView:
        """The figures so far (a snapshot: later updates do not change it)."""
        n = self._n or 0
        return DriverView(
            samples=self._samples,
            max_step_ratio=np.zeros(n) if self._max_step is None else self._max_step.copy(),
            max_second_difference_ratio=(np.zeros(n) if self._max_second is None
                                         else self._max_second.copy()),
            steps_over=self._steps_over, second_differences_over=self._second_over,
            non_finite=self._non_finite)


def ratios(q: np.ndarray, dq_max, ddq_max, dt: float):
    """Per update and joint, the step and second-difference ratios of the module.

    ``|q_k - q_(k-1)| / (dq_max dt)``, ``(k - 1, n)``, and ``|q_k - 2 q_(k-1) + q_(k-2)| /
    (ddq_max dt^2)``, ``(k - 2, n)``, for ``(k, n)`` positions; a difference with a non-finite
    position in it is 0 (counted apart by :func:`driver_view`). The one place these ratios are
    computed (:func:`joint_limits_qp.harness.timing.applied_motion` judges with them too).
    """
    n = q.shape[1]
    step_scale = np.broadcast_to(_limit(dq_max, 'dq_max', n) * dt, (n,))
    second_scale = np.broadcast_to(_limit(ddq_max, 'ddq_max', n) * (dt * dt), (n,))
    finite = np.isfinite(q)
    with np.errstate(over='ignore', invalid='ignore', under='ignore'):
        step = np.abs(q[1:] - q[:-1]) / step_scale
        second = np.abs(q[2:] - 2.0 * q[1:-1] + q[:-2]) / second_scale
    step = np.where(finite[1:] & finite[:-1], step, 0.0)
    second = np.where(finite[2:] & finite[1:-1] & finite[:-2], second, 0.0)
    return step, second


def driver_view(positions, dq_max, ddq_max, dt: float, tolerance: float = 1e-6) -> DriverView:
    """The figures of a run's applied positions (see the module for the ratios).

    Args:
        positions: ``(k, n)`` applied positions, one per driver update, rad.
        dq_max: velocity limits, rad/s: a scalar or ``(n,)`` (positive; symmetric: for
            asymmetric limits pass the larger magnitude of the two, see the module).
        ddq_max: acceleration limits, rad/s^2: a scalar or ``(n,)``.
        dt: the period between positions, s.
        tolerance: a ratio counts as over above ``1 + tolerance``.

    Returns:
        The :class:`DriverView`.

    Raises:
        InvalidStateError: ``positions`` not a 2-D array of numbers.
        InvalidLimitsError: limits not positive and finite, or not one per joint.
        InvalidParameterError: ``dt`` not positive, ``tolerance`` negative or not finite.
    """
    try:
        q = np.asarray(positions, dtype=float)
    except (TypeError, ValueError):
        raise InvalidStateError('driver_view: positions are not numbers') from None
    if q.ndim != 2:
        raise InvalidStateError(f'driver_view: positions must be (k, n), got shape {q.shape}')
    dt = positive_number('dt', dt)
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise InvalidParameterError(f'tolerance={tolerance!r} must be >= 0 and finite')
    k, n = q.shape
    threshold = 1.0 + float(tolerance)
    finite = np.isfinite(q)
    step, second = ratios(q, dq_max, ddq_max, dt)
    return DriverView(
        samples=k,
        max_step_ratio=np.max(step, axis=0, initial=0.0),
        max_second_difference_ratio=np.max(second, axis=0, initial=0.0),
        steps_over=int((step > threshold).any(axis=1).sum()),
        second_differences_over=int((second > threshold).any(axis=1).sum()),
        non_finite=int((~finite).any(axis=1).sum()))


__all__ = ['DriverView', 'DriverViewMonitor', 'driver_view', 'ratios', 'resample_newest']
