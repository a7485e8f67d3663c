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

r"""Virtual walls: half-spaces ``n . p <= d`` kept by points on the robot, at every instant.

A wall is a plane in the base frame, its normal ``n`` (unit, pointing out of the allowed side)
and offset ``d``; each of its points (a frame of the model, optionally offset in the frame's
axes: the tool, a point on the wrist or the elbow) gives one "position" along the normal

.. math::

    s = n \cdot p(q), \qquad \dot s = n \cdot J_p \dot q, \qquad
    \ddot s = n \cdot (J_p \ddot q + \dot J_p \dot q)

with the upper limit ``d``. The joint-limit constructions of Testa et al. (HFR 2023) apply along
``s`` unchanged, with the braking acceleration ``a`` of the wall in place of ``-ddq_m``
(one-sided: there is no lower limit, no velocity limit along ``s``, and the joints bound the
acceleration). The bound ``\ddot s \le U(s, \dot s)`` is one linear row on ``ddq``:

.. math::

    n^T J_p\,\ddot q \;\le\; U(d - s, \dot s) - n^T \dot J_p \dot q

- ``method='viability'`` (the default; Del Prete 2018, Algorithms 1-2, the Appendix of the
  paper): ``U = min(in-step, max(viability root, -ds/dt))``, the in-step bound being (36)
  ``2 (gap - dt ds) / dt^2``, or (35) ``-ds^2 / (2 gap)`` where the extreme of the parabola falls
  inside the step (``0 < 2 gap < dt ds``); the viability root is the larger root of (25) over
  ``dt``, ``sqrt(8 a (gap - dt ds / 2) + a^2 dt^2) / (2 dt) - a / 2 - ds / dt``. Keeps ``s <= d``
  at every instant of every step and the next state viable, from every viable state
  (``gap >= 0`` and ``ds <= 0`` or ``ds^2 <= 2 a gap``).
- ``method='invariance'`` with horizon factor ``p`` (Algorithm 4: (25) over ``p dt`` and (26),
  (26) over ``dt`` as well when ``p > 1``): keeps ``s <= d`` at the step ends only (``p = 1``), as
  :class:`~joint_limits_qp.limits.invariance.InvarianceBounds` does for the joints.

The guarantee is exact for ``\ddot s`` held over the step. The controller holds ``\ddot q``
instead, and ``s(t)`` differs from its parabola by at most ``dt^3 / 6 max |\dddot s|``
(the UR5e pushed into walls: -4e-12 m inside steps at 2 ms, -3.3e-7 m at 32 ms,
test/test_constraints_wall.py); near the wall, where it matters, the approach speed
and that difference vanish together, and a state pushed slightly out of the viable set gets
a bound that brakes a little harder than ``a``, which the joints deliver when ``a`` is below
what they can (:func:`braking_capacity`). ``margin`` moves the plane inwards for what is left
(the tests measure it with the true kinematics).

Out of the viable set (a wall added in front of the moving tool, a start beyond it) the row
asks for more than the joints can: its slack is used, the joint bounds win and the QP brakes
along ``n`` as hard as they allow; the step reports the slack.
"""

import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .base import Constraint, ConstraintRows
from ..errors import InvalidParameterError

#: Bound methods along ``s``.
WALL_METHODS = ('viability', 'invariance')

#: The most a row asks for along ``-n`` (m/s^2): far beyond any arm, so a row that asks for
#: more (a state next to the wall at speed: (35) grows without bound as the gap closes) asks
#: for "as hard as the joints can", with its slack, and stays finite for the QP.
MAX_ROW_DECELERATION = 1e6


class WallPoint(NamedTuple):
    """A point on the robot: a frame of the model and an offset in the frame's axes (m)."""

    frame: str
    offset: Optional[np.ndarray] = None


def _number(name, value, minimum=None, strictly=True):
    if isinstance(value, bool):
        raise InvalidParameterError(f'{name} must be a number, got {value!r}')
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(number) or (minimum is not None and (
            number <= minimum if strictly else number < minimum)):
        relation = '' if minimum is None else (
            f' and > {minimum:g}' if strictly else f' and >= {minimum:g}')
        raise InvalidParameterError(f'{name} must be finite{relation}, got {value!r}')
    return number


def _named(noun: str, kind: str, name) -> str:
    """A constraint's name checked; the ``where`` its other messages start with."""
    if not isinstance(name, str) or not name:
        raise InvalidParameterError(f'a {noun} name must be a non-empty string, got {name!r}')
    return f'{kind} {name!r}'


def _barrier_parameters(constraint, where: str, braking, method, p, margin):
    """The parameters every barrier row shares, checked and set on ``constraint``.

    ``braking`` (> 0, the share of the acceleration that stops the point), ``method`` (one of
    :data:`WALL_METHODS`), ``p`` (>= 1, invariance's) and ``margin`` (>= 0, m).
    """
    constraint.braking = _number(f'{where}: braking', braking, 0.0)
    if method not in WALL_METHODS:
        raise InvalidParameterError(
            f'{where}: method must be one of {", ".join(WALL_METHODS)}, got {method!r}')
    constraint.method = method
    constraint.p = _number(f'{where}: p', p, 1.0, strictly=False)
    constraint.margin = _number(f'{where}: margin', margin, 0.0, strictly=False)


def _point(name, value) -> WallPoint:
    if isinstance(value, str):
        return WallPoint(value, None)
    try:
        frame, offset = value
    except (TypeError, ValueError):
        raise InvalidParameterError(
            f'{name}: a point is a frame name or (frame, [x, y, z]), got {value!r}') from None
    if not isinstance(frame, str):
        raise InvalidParameterError(f'{name}: frame must be a string, got {frame!r}')
    try:
        offset = np.array(offset, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(f'{name}: offset must be 3 numbers, got {offset!r}') from None
    if offset.shape != (3,) or not np.isfinite(offset).all():
        raise InvalidParameterError(f'{name}: offset must be 3 finite numbers, got {value!r}')
    return WallPoint(frame, None if not offset.any() else offset)


def wall_acceleration_bound(gap, velocity, braking, dt, method='viability', p=1.0):
    r"""The upper bound ``U`` on ``\ddot s`` (see the module), element-wise.

    Args:
        gap: ``d - s`` (m); negative beyond the wall.
        velocity: ``\dot s`` (m/s), positive towards the wall.
        braking: ``a > 0`` (m/s^2).
        dt: the control period (s).
        method: ``'viability'`` or ``'invariance'``.
        p: the horizon factor of ``'invariance'``.
    """
    gap = np.asarray(gap, dtype=float)
    v = np.asarray(velocity, dtype=float)
    a = float(braking)
    if method == 'viability':
        in_step = (2.0 / (dt * dt)) * (gap - dt * v)                               # (36)
        peak = (gap > 0.0) & (gap < 0.5 * dt * v)
        if peak.any():
            in_step = np.where(peak, (v * v) / (-2.0 * np.maximum(gap, 1e-300)), in_step)  # (35)
        disc = 8.0 * a * (gap - 0.5 * dt * v) + (a * dt) ** 2
        root = np.sqrt(np.maximum(disc, 0.0)) / (2.0 * dt) - (0.5 * a + v / dt)    # (25), Alg. 2
        return np.minimum(in_step, np.maximum(root, -v / dt))
    h = p * dt
    disc = 8.0 * a * (gap - 0.5 * h * v) + (a * h) ** 2
    stop = np.sqrt(np.maximum(disc, 0.0)) / (2.0 * h) - (0.5 * a + v / h)        # (25)
    bound = np.minimum(stop, (2.0 / (h * h)) * (gap - h * v))                      # (26)
    if p != 1.0:
        bound = np.minimum(bound, (2.0 / (dt * dt)) * (gap - dt * v))
    return bound


def wall_viable(gap, velocity, braking, tol=0.0):
    """Whether ``(gap, ds)`` can still stop before the wall braking with ``a`` (element-wise)."""
    gap = np.asarray(gap, dtype=float)
    v = np.asarray(velocity, dtype=float)
    return (gap >= -tol) & ((v <= 0.0) | (v * v <= 2.0 * braking * np.maximum(gap, 0.0) + tol))


def point_viable(gap: float, velocity: float, braking: float) -> bool:
    """:func:`wall_viable` for one point, in Python floats (a few points a step)."""
    return gap >= 0.0 and (velocity <= 0.0 or velocity * velocity <= 2.0 * braking * gap)


class VirtualWall(Constraint):
    """One half-space ``n . p <= d`` in the base frame, kept by each of ``points``.

    Args:
        model: the :class:`~joint_limits_qp.motion.model.RobotModel`.
        dt: the control period (s).
        normal: ``n`` (3), pointing out of the allowed side; normalised here.
        offset: ``d`` (m): the plane is ``n . p = d`` with ``n`` normalised.
        points: frames (names) or ``(frame, [x, y, z])`` offsets in the frame's axes;
            default the tool frame.
        braking: ``a`` (m/s^2), the braking acceleration along ``n`` the rows plan with.
        method: ``'viability'`` (every instant) or ``'invariance'`` (step ends).
        p: the horizon factor of ``'invariance'`` (>= 1).
        margin: m the plane is moved inwards by (>= 0).
        name: the wall's name in reports.

    Raises:
        InvalidParameterError: a zero or non-finite normal, an unknown frame, a non-positive
            braking, an unknown method; the message names the wall and the value.
    """

    def __init__(self, model, dt, normal, offset, points: Sequence = None, braking=1.0,
                 method='viability', p=1.0, margin=0.0, name='wall'):
        where = _named('wall', 'wall', name)
        self.name = name
        self.dt = _number(f'{where}: dt', dt, 0.0)
        try:
            n = np.array(normal, dtype=float)
        except (TypeError, ValueError):
            raise InvalidParameterError(f'{where}: normal must be 3 numbers, got {normal!r}') \
                from None
        norm = float(np.linalg.norm(n)) if n.shape == (3,) else 0.0
        if n.shape != (3,) or not math.isfinite(norm) or norm < 1e-9:
            raise InvalidParameterError(
                f'{where}: normal must be 3 finite numbers, not all zero, got {normal!r}')
        self.normal = n / norm
        self.normal.setflags(write=False)
        self.offset = _number(f'{where}: offset', offset)
        _barrier_parameters(self, where, braking, method, p, margin)
        if points is None:
            points = (model.tool_frame,)
        if isinstance(points, str):
            points = (points,)
        points = tuple(_point(f'{where}: point {i}', point) for i, point in enumerate(points))
        if not points:
            raise InvalidParameterError(f'{where}: needs at least one point')
        self.points: Tuple[WallPoint, ...] = points
        try:
            self._frame_ids = tuple(model.frame_index(point.frame) for point in points)
        except InvalidParameterError as error:
            raise InvalidParameterError(f'{where}: {error}') from None
        self.model = model
        self.n_rows = len(points)
        self.labels = tuple(f'{name}/{point.frame}' + (
            '' if point.offset is None else '+' + ','.join(f'{x:g}' for x in point.offset))
            for point in points)
        self._limit = self.offset - self.margin
        self._tool_id = model.tool_id
        self._lower = np.full(self.n_rows, -np.inf)
        self._lower.setflags(write=False)

    def bound(self, gap, velocity) -> float:
        """:func:`wall_acceleration_bound` for one point, in scalar arithmetic.

        The hot path: a few points per wall, where numpy's per-call cost dominates; equal to
        the vectorised bound (tested).
        """
        dt, a, v = self.dt, self.braking, velocity
        if self.method == 'viability':
            if 0.0 < gap < 0.5 * dt * v:
                # As the vectorised bound: the floor keeps a subnormal gap from overflowing.
                in_step = (v * v) / (-2.0 * max(gap, 1e-300))                       # (35)
            else:
                in_step = (2.0 / (dt * dt)) * (gap - dt * v)                        # (36)
            disc = 8.0 * a * (gap - 0.5 * dt * v) + (a * dt) ** 2
            root = math.sqrt(max(disc, 0.0)) / (2.0 * dt) - (0.5 * a + v / dt)      # Alg. 2
            return min(in_step, max(root, -v / dt))
        h = self.p * dt
        disc = 8.0 * a * (gap - 0.5 * h * v) + (a * h) ** 2
        bound = min(math.sqrt(max(disc, 0.0)) / (2.0 * h) - (0.5 * a + v / h),       # (25)
                    (2.0 / (h * h)) * (gap - h * v))                                 # (26)
        if self.p != 1.0:
            bound = min(bound, (2.0 / (dt * dt)) * (gap - dt * v))
        return bound

    def _points(self, kinematics):
        """``(positions, jacobians, drifts)`` of the points, stacked: (k, 3), (k, 3, n), (k, 3)."""
        model = self.model
        out = []
        for frame_id, point in zip(self._frame_ids, self.points, strict=True):
            if frame_id == self._tool_id and point.offset is None:
                out.append((kinematics.pose.translation, kinematics.jacobian[:3],
                            kinematics.drift[:3]))
            else:
                out.append(model.point_kinematics(frame_id, point.offset))
        return out

    def rows(self, q, dq, kinematics) -> ConstraintRows:
        """One row per point: ``n^T J_p ddq <= U(d - s, ds) - n^T dJ_p dq`` (the module).

        The right-hand side is floored at ``-MAX_ROW_DECELERATION``.
        """
        n = self.normal
        k = self.n_rows
        matrix = np.empty((k, self.model.n))
        upper = np.empty(k)
        margin = np.empty(k)
        viable = np.empty(k, dtype=bool)
        a = self.braking
        for i, (position, jacobian, point_drift) in enumerate(self._points(kinematics)):
            row = n.dot(jacobian)
            matrix[i] = row
            s = float(n.dot(position))
            v = float(row.dot(dq))
            gap = self._limit - s
            upper[i] = max(self.bound(gap, v) - float(n.dot(point_drift)),
                           -MAX_ROW_DECELERATION)
            margin[i] = self.offset - s
            viable[i] = point_viable(gap, v, a)
        return ConstraintRows(self.name, self.labels, matrix, self._lower, upper, margin,
                              viable)

    def distances(self, q) -> np.ndarray:
        """``d - n . p(q)`` (m) of each point at ``q`` (not the hot path: its own pass)."""
        model = self.model
        q = np.asarray(q, dtype=float)
        kinematics = model.kinematics(q, np.zeros(model.n))
        return np.array([self.offset - self.normal.dot(position)
                         for position, _, _ in self._points(kinematics)])


class WallSpec(NamedTuple):
    """A wall as configured, before it is built for a model and a rate (:meth:`build`).

    Attributes: those of :class:`VirtualWall`; ``points`` are frame names or
    ``(frame, [x, y, z])`` pairs.
    """

    name: str
    normal: Tuple[float, float, float]
    offset: float
    points: Tuple = ()
    braking: float = 1.0
    method: str = 'viability'
    margin: float = 0.0

    def build(self, model, dt) -> 'VirtualWall':
        """The :class:`VirtualWall` for ``model`` at period ``dt`` (validated there)."""
        return VirtualWall(model, dt, self.normal, self.offset, self.points or None,
                           braking=self.braking, method=self.method, margin=self.margin,
                           name=self.name)


class BrakingCapacity(NamedTuple):
    """The worst case of :func:`braking_capacity` over the sampled configurations.

    Attributes:
        deceleration: the least deceleration along ``n`` (m/s^2) the joints can give at rest.
        point: the label of the point where it occurs.
        q: the configuration.
    """

    deceleration: float
    point: str
    q: np.ndarray


#: Sampled kinematics of :func:`braking_capacity`, by model, points, limits and seed (a few).
_SAMPLED: dict = {}
_SAMPLED_KEPT = 8


def _sampled_points(wall: VirtualWall, q_min, q_max, samples, seed):
    """``(qs, positions, jacobians)`` of the wall's points at rest over the seeded samples.

    Shapes (S, n), (S, k, 3), (S, k, 3, n). They depend on the model, the points, the limits
    and the seed, not on the normal, the offset or the braking: a wall moved at run time is
    checked again without one forward pass (cached for the last few point sets).
    """
    model = wall.model
    offsets = tuple(None if point.offset is None else tuple(point.offset.tolist())
                    for point in wall.points)
    key = (id(model), wall._frame_ids, offsets, tuple(np.asarray(q_min, dtype=float).tolist()),
           tuple(np.asarray(q_max, dtype=float).tolist()), int(samples), seed)
    hit = _SAMPLED.get(key)
    if hit is not None and hit[0] is model:
        return hit[1:]
    rng = np.random.default_rng(seed)
    qs = rng.uniform(q_min, q_max, size=(int(samples), model.n))
    k = wall.n_rows
    positions = np.empty((qs.shape[0], k, 3))
    jacobians = np.empty((qs.shape[0], k, 3, model.n))
    zero = np.zeros(model.n)
    for s, q in enumerate(qs):
        for i, (position, jacobian, _) in enumerate(wall._points(model.kinematics(q, zero))):
            positions[s, i] = position
            jacobians[s, i] = jacobian
    while len(_SAMPLED) >= _SAMPLED_KEPT:
        _SAMPLED.pop(next(iter(_SAMPLED)))
    _SAMPLED[key] = (model, qs, positions, jacobians)
    return qs, positions, jacobians


def braking_capacity(wall: VirtualWall, ddq_min, ddq_max, q_min, q_max, samples=1500,
                     seed=0, reach=math.inf) -> BrakingCapacity:
    r"""The least deceleration along the wall's normal the joints can deliver, at rest.

    At rest (``\dot J \dot q = 0``) the largest deceleration of ``s`` within the acceleration
    limits is the linear program's optimum ``\sum_i \max(-c_i ddq_{M,i}, -c_i ddq_{m,i})``,
    ``c = n^T J_p``; this returns its minimum over ``samples`` uniform configurations within
    ``[q_min, q_max]`` (seeded) where the point is on the allowed side within ``reach`` m of the
    plane (where the wall can bind), like the configuration's RNEA check of the acceleration
    limits. A wall whose ``braking`` exceeds it cannot always be kept. The points' kinematics
    over the samples are kept for the next call (:func:`_sampled_points`).
    """
    qs, positions, jacobians = _sampled_points(wall, q_min, q_max, samples, seed)
    ddq_min = np.asarray(ddq_min, dtype=float)
    ddq_max = np.asarray(ddq_max, dtype=float)
    n = wall.normal
    gap = wall.offset - positions.dot(n)                                  # (S, k)
    c = np.einsum('j,skjn->skn', n, jacobians)                            # (S, k, n)
    capacity = np.maximum(-c * ddq_max, -c * ddq_min).sum(axis=2)
    capacity = np.where((gap >= 0.0) & (gap <= reach), capacity, math.inf)
    if not capacity.size or not np.isfinite(capacity).any():
        return BrakingCapacity(math.inf, '', np.zeros(wall.model.n))
    s, i = np.unravel_index(int(np.argmin(capacity)), capacity.shape)  # first of the least
    return BrakingCapacity(float(capacity[s, i]), wall.labels[i], qs[s].copy())


def check_braking(wall: VirtualWall, ddq_min, ddq_max, q_min, q_max, samples=1500, seed=0,
                  reach=0.3) -> BrakingCapacity:
    """:func:`braking_capacity`, refusing a wall whose ``braking`` the joints cannot deliver.

    Raises:
        InvalidParameterError: naming the wall, the point, the capacity and the configuration.
    """
    worst = braking_capacity(wall, ddq_min, ddq_max, q_min, q_max, samples, seed, reach)
    if worst.deceleration < wall.braking:
        raise InvalidParameterError(
            f'wall {wall.name!r}: braking {wall.braking:g} m/s^2 exceeds what the joints can '
            f'deliver within their acceleration limits at {worst.point}: '
            f'{worst.deceleration:.4g} m/s^2 at q = {np.round(worst.q, 4).tolist()} '
            f'(within {reach:g} m of the plane, {samples} configurations)')
    return worst


__all__ = ['BrakingCapacity', 'VirtualWall', 'WALL_METHODS', 'WallPoint', 'braking_capacity',
           'WallSpec', 'check_braking', 'point_viable', 'wall_acceleration_bound',
           'wall_viable']
