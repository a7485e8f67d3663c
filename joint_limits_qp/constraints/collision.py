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

r"""Collision distances: capsules on the links kept apart from each other and from obstacles.

The collision model (``urdf/ur5e_collision.yaml``: one capsule per link, fitted around
ur_description's collision meshes, and the world obstacles of the task) becomes a pinocchio
``GeometryModel`` whose distances and witness points coal computes
(``updateGeometryPlacements`` from the step's forward pass, ``computeDistances``). For each
preselected pair ``(A, B)`` (a link and another link or an obstacle; adjacent links are
refused), with the witness points ``p_A``, ``p_B`` and the unit normal ``n`` from ``A`` to
``B`` (``d = n . (p_B - p_A)``):

.. math::

    \dot d = n^T (J_B(p_B) - J_A(p_A)) \dot q, \qquad
    \ddot d \approx n^T (J_B - J_A) \ddot q + n^T (\dot J_B \dot q - \dot J_A \dot q)

``J_X(p)`` is the Jacobian of the point of body ``X`` at ``p`` and ``\dot J_X \dot q`` its
classical acceleration at ``\ddot q = 0``. ``\dot d`` is exact for convex bodies with unique
witness points (the witness points slide along the surfaces, perpendicular to ``n``, and
``\dot n \perp n``). ``\ddot d`` neglects the terms of the normal's rate and of the sliding,
``e = \dot n^T \Delta v + n^T (\omega_B \times \dot s_B - \omega_A \times \dot s_A)``, quadratic
in the velocities; for a translation they are the curvature of the distance along the motion,
``e >= 0`` (the distance between convex bodies is convex along a relative translation), so
neglecting them brakes earlier; with rotation their sign is not fixed. Their effect on one
step is ``|e| dt^2 / 2`` in distance, and it does not add up: every step starts from the
measured ``d`` and ``\dot d``. The tests measure ``e`` by finite differences over random states
at the UR5e's speeds and bound the distance it costs over a step; ``margin`` covers it.

Along ``d`` the constructions of the paper apply as for a wall
(:mod:`~joint_limits_qp.constraints.wall`) with the "position" ``-d``, the limit
``-(d_min + margin)`` and the braking acceleration ``a`` (m/s^2, the relative deceleration
along ``n``): the gap is ``d - d_min - margin``, the speed towards it ``-\dot d``, and the row

.. math::

    n^T (J_A - J_B)\,\ddot q \;\le\; U(d - d_{min} - margin, -\dot d)
    + n^T (\dot J_B \dot q - \dot J_A \dot q)

(``U`` of :func:`~joint_limits_qp.constraints.wall.wall_acceleration_bound`: Del Prete's
viability, Algorithms 1-2 of the Appendix, by default; the invariance of Algorithm 4 with
``method='invariance'``).

A pair farther than ``detection`` costs nothing: its row is marked inactive
(:attr:`~joint_limits_qp.constraints.base.ConstraintRows.active`, written as ``0 <= 0``) and
the row QP leaves it out. A pair that becomes active at ``detection`` is viable if it
approaches at most at ``sqrt(2 a (detection - d_min - margin))`` m/s
(:attr:`CollisionDistance.entry_speed`); faster, its row asks for more than ``a`` and the
joint bounds may win (the slack is reported).
"""

import math
from pathlib import Path
from typing import Dict, NamedTuple, Optional, Sequence, Tuple

import coal
import numpy as np
import pinocchio as pin

from .base import Constraint, ConstraintRows
from .wall import (
    _barrier_parameters,
    _named,
    _number,
    point_viable,
    VirtualWall,
    wall_acceleration_bound,
    wall_viable,
)
from ..errors import InvalidParameterError
from ..motion.model import package_file

#: coal's GJK tolerance (m) for the distances of pairs without a closed form.
GJK_TOLERANCE = 1e-9


def _body_map():
    r"""The Levi-Civita symbol ``E`` (9 x 3) and the 24 x 12 map ``B`` of :func:`_point_terms`.

    ``(a b^T).reshape(9) @ E = a \times b``. ``B`` takes a body's ``[a_o; \alpha;
    (\omega [v_o; \omega]^T).reshape(18)]`` to ``[a_o + \omega \times v_o;
    E \alpha + (\omega \omega^T - |\omega|^2 I).reshape(9)]``.
    """
    levi_civita = np.zeros((9, 3))
    body = np.zeros((24, 12))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        for sign, (b, c) in ((1.0, (j, k)), (-1.0, (k, j))):
            levi_civita[3 * b + c, i] = sign
            body[6 + 6 * b + c, i] += sign              # (omega x v_o)_i
            body[3 + i, 3 + 3 * b + c] += sign          # (E alpha)_{3b+c}
    for i in range(3):
        body[i, i] = 1.0                                # a_o
        for b in range(3):
            body[6 + 6 * i + 3 + b, 3 + 3 * i + b] += 1.0      # omega_i omega_b
            body[6 + 6 * b + 3 + b, 3 + 3 * i + i] -= 1.0      # -|omega|^2 on the diagonal
    levi_civita.setflags(write=False)
    body.setflags(write=False)
    return levi_civita, body


_LEVI_CIVITA, _BODY_MAP = _body_map()


def default_collision_model_path() -> Path:
    """``urdf/ur5e_collision.yaml``: next to the package in a source tree, else its share."""
    return package_file('urdf', 'ur5e_collision.yaml')


class Shape(NamedTuple):
    """One collision body as described.

    Attributes:
        name: the link (robot bodies) or the obstacle's name.
        kind: ``'capsule'``, ``'sphere'``, ``'box'`` or ``'plane'``.
        geometry: the coal shape.
        placement: the shape's pose in the link's frame (robot) or in the base frame.
    """

    name: str
    kind: str
    geometry: object
    placement: pin.SE3


class CollisionGeometry(NamedTuple):
    """A parsed collision model: robot bodies, obstacles and pairs (names)."""

    links: Dict[str, Shape]
    obstacles: Dict[str, Shape]
    pairs: Tuple[Tuple[str, str], ...]


def _vector(where, value, length=3):
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(f'{where} must be {length} numbers, got {value!r}') from None
    if array.shape != (length,) or not np.isfinite(array).all():
        raise InvalidParameterError(f'{where} must be {length} finite numbers, got {value!r}')
    return array


def _rotation_z_to(axis):
    """A rotation taking ``z`` onto the unit vector ``axis``."""
    z = np.array((0.0, 0.0, 1.0))
    return pin.Quaternion.FromTwoVectors(z, axis).matrix()


def _shape(where, name, description) -> Shape:
    if not isinstance(description, dict) or len(description) != 1:
        raise InvalidParameterError(
            f'{where}: one of capsule, sphere, box, plane expected, got {description!r}')
    (kind, p), = description.items()
    if not isinstance(p, dict):
        raise InvalidParameterError(f'{where}: {kind} needs a mapping, got {p!r}')
    try:
        if kind == 'capsule':
            a = _vector(f'{where}: capsule.a', p['a'])
            b = _vector(f'{where}: capsule.b', p['b'])
            radius = _number(f'{where}: capsule.radius', p['radius'], 0.0)
            length = float(np.linalg.norm(b - a))
            rotation = _rotation_z_to((b - a) / length) if length > 1e-12 else np.eye(3)
            return Shape(name, kind, coal.Capsule(radius, length),
                         pin.SE3(rotation, 0.5 * (a + b)))
        if kind == 'sphere':
            center = _vector(f'{where}: sphere.center', p['center'])
            radius = _number(f'{where}: sphere.radius', p['radius'], 0.0)
            return Shape(name, kind, coal.Sphere(radius), pin.SE3(np.eye(3), center))
        if kind == 'box':
            center = _vector(f'{where}: box.center', p['center'])
            size = _vector(f'{where}: box.size', p['size'])
            if (size <= 0.0).any():
                raise InvalidParameterError(f'{where}: box.size must be > 0, got {p["size"]!r}')
            return Shape(name, kind, coal.Box(*size), pin.SE3(np.eye(3), center))
        if kind == 'plane':
            normal = _vector(f'{where}: plane.normal', p['normal'])
            norm = float(np.linalg.norm(normal))
            if norm < 1e-9:
                raise InvalidParameterError(f'{where}: plane.normal must not be zero')
            offset = _number(f'{where}: plane.offset', p['offset'])
            # coal's half-space is the solid n . x <= offset.
            return Shape(name, kind, coal.Halfspace(normal / norm, offset / norm),
                         pin.SE3.Identity())
    except KeyError as error:
        raise InvalidParameterError(f'{where}: {kind} needs {error.args[0]!r}') from None
    raise InvalidParameterError(
        f'{where}: one of capsule, sphere, box, plane expected, got {kind!r}')


def parse_collision_model(document, where='collision model') -> CollisionGeometry:
    """The :class:`CollisionGeometry` of a loaded YAML document.

    The document has ``links``, ``obstacles`` and ``pairs`` (see ``urdf/ur5e_collision.yaml``).

    Raises:
        InvalidParameterError: a missing section, a bad shape, a pair naming an unknown body.
    """
    if not isinstance(document, dict):
        raise InvalidParameterError(f'{where}: a mapping with links, obstacles, pairs expected')
    links_in = document.get('links') or {}
    obstacles_in = document.get('obstacles') or {}
    pairs_in = document.get('pairs') or []
    if not isinstance(links_in, dict) or not isinstance(obstacles_in, dict) or not isinstance(
            pairs_in, list):
        raise InvalidParameterError(
            f'{where}: links and obstacles must be mappings, pairs a list')
    links = {name: _shape(f'{where}: link {name!r}', name, d) for name, d in links_in.items()}
    obstacles = {name: _shape(f'{where}: obstacle {name!r}', name, d)
                 for name, d in obstacles_in.items()}
    shared = set(links) & set(obstacles)
    if shared:
        raise InvalidParameterError(
            f'{where}: names both a link and an obstacle: {sorted(shared)}')
    pairs = []
    for pair in pairs_in:
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2
                and all(isinstance(x, str) for x in pair)):
            raise InvalidParameterError(f'{where}: a pair is two names, got {pair!r}')
        first, second = pair
        if first not in links:
            raise InvalidParameterError(
                f'{where}: pair {pair!r}: the first body must be a link of {sorted(links)}')
        if second not in links and second not in obstacles:
            raise InvalidParameterError(
                f'{where}: pair {pair!r}: {second!r} is neither a link nor an obstacle')
        if first == second:
            raise InvalidParameterError(f'{where}: pair {pair!r} pairs a body with itself')
        pairs.append((first, second))
    if len(set(pairs)) != len(pairs):
        raise InvalidParameterError(f'{where}: a pair is listed twice')
    return CollisionGeometry(links, obstacles, tuple(pairs))


def load_collision_model(path=None) -> CollisionGeometry:
    """:func:`parse_collision_model` of a YAML file (default: the package's UR5e model)."""
    import yaml
    path = Path(path) if path is not None else default_collision_model_path()
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as error:
        raise InvalidParameterError(f'collision model {path}: cannot be read: {error}') from None
    except yaml.YAMLError as error:
        raise InvalidParameterError(f'collision model {path}: not YAML: {error}') from None
    return parse_collision_model(document, f'collision model {path.name}')


def prefix_links(geometry: CollisionGeometry, tf_prefix: str) -> CollisionGeometry:
    """``geometry`` with ``tf_prefix`` on every link name (the UR driver's prefixed links).

    A collision model names the links as the package's URDF does (``shoulder_link``); a
    description with the driver's ``tf_prefix`` has ``ur_shoulder_link``: the prefix goes on
    the links and on the pairs' links, as it goes on the joint names and frames of the
    configuration. The obstacles are the world's and keep their names.

    Raises:
        InvalidParameterError: a prefixed link that has an obstacle's name.
    """
    if not tf_prefix:
        return geometry
    links = {tf_prefix + name: shape._replace(name=tf_prefix + name)
             for name, shape in geometry.links.items()}
    shared = set(links) & set(geometry.obstacles)
    if shared:
        raise InvalidParameterError(
            f'collision model with tf_prefix {tf_prefix!r}: names both a link and an obstacle: '
            f'{sorted(shared)}')
    pairs = tuple((tf_prefix + first, tf_prefix + second if second in geometry.links else second)
                  for first, second in geometry.pairs)
    return CollisionGeometry(links, dict(geometry.obstacles), pairs)


class Witness(NamedTuple):
    """A pair's distance ``d`` (m), witness points on ``A``, ``B``, the normal ``A -> B``.

    All in the base frame.
    """

    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray


class CollisionDistance(Constraint):
    """Distances ``d >= d_min`` of preselected pairs of capsules and obstacles (the module).

    Args:
        model: the :class:`~joint_limits_qp.motion.model.RobotModel`.
        dt: the control period (s).
        geometry: a :class:`CollisionGeometry` (default :func:`load_collision_model`).
        obstacles: the obstacles in use (names; default all of the geometry's): pairs with
            another obstacle are dropped.
        min_distance: ``d_min`` (m, >= 0).
        detection: pairs farther than this (m, > ``d_min + margin``) have inactive rows.
        braking: ``a`` (m/s^2), the relative deceleration along ``n`` the rows plan with.
        method: ``'viability'`` (every instant) or ``'invariance'`` (step ends).
        p: the horizon factor of ``'invariance'`` (>= 1).
        margin: m added to ``d_min`` by the rows (not by the reported margin).
        name: the constraint's name in reports.

    Raises:
        InvalidParameterError: a bad number, an unknown obstacle or link, adjacent links as a
            pair, no pair left; the message names the value.
    """

    def __init__(self, model, dt, geometry: Optional[CollisionGeometry] = None,
                 obstacles: Optional[Sequence[str]] = None, min_distance=0.02, detection=0.25,
                 braking=1.0, method='viability', p=1.0, margin=0.0, name='collision'):
        where = _named('collision constraint', 'collision', name)
        self.name = name
        self.dt = _number(f'{where}: dt', dt, 0.0)
        self.min_distance = _number(f'{where}: min_distance', min_distance, 0.0, strictly=False)
        _barrier_parameters(self, where, braking, method, p, margin)
        self.detection = _number(f'{where}: detection', detection, 0.0)
        if self.detection <= self.min_distance + self.margin:
            raise InvalidParameterError(
                f'{where}: detection {self.detection:g} m must exceed min_distance + margin '
                f'{self.min_distance + self.margin:g} m')
        geometry = load_collision_model() if geometry is None else geometry
        if obstacles is None:
            obstacles = tuple(geometry.obstacles)
        if isinstance(obstacles, str):
            obstacles = (obstacles,)
        for obstacle in obstacles:
            if obstacle not in geometry.obstacles:
                raise InvalidParameterError(
                    f'{where}: obstacle {obstacle!r} is not in the collision model; it has '
                    f'{sorted(geometry.obstacles)}')
        self.obstacles = tuple(obstacles)
        self.model = model
        pm = model.model
        pairs = tuple(pair for pair in geometry.pairs
                      if pair[1] in geometry.links or pair[1] in self.obstacles)
        if not pairs:
            raise InvalidParameterError(f'{where}: no pair left to check')
        self.pairs = pairs
        self.geometry = geometry
        geom = pin.GeometryModel()
        index = {}
        joints = []
        for link in sorted({name for pair in pairs for name in pair if name in geometry.links}):
            if not pm.existFrame(link):
                raise InvalidParameterError(f'{where}: link {link!r} is not a frame of the model')
            frame = pm.frames[pm.getFrameId(link)]
            shape = geometry.links[link]
            index[link] = geom.addGeometryObject(pin.GeometryObject(
                link, frame.parentJoint, frame.placement * shape.placement, shape.geometry))
            joints.append(frame.parentJoint)
        base = model._base_inverse.inverse()          # base frame in pinocchio's world
        for obstacle in sorted({pair[1] for pair in pairs if pair[1] in geometry.obstacles}):
            shape = geometry.obstacles[obstacle]
            geometry_object = shape.geometry
            placement = base * shape.placement
            if shape.kind == 'plane':
                # A half-space is placed by its own n, d: express them in pinocchio's world.
                n = base.rotation.dot(shape.geometry.n)
                geometry_object = coal.Halfspace(n, shape.geometry.d + n.dot(base.translation))
                placement = pin.SE3.Identity()
            index[obstacle] = geom.addGeometryObject(pin.GeometryObject(
                obstacle, 0, placement, geometry_object))
        for first, second in pairs:
            if second in geometry.links:
                ja = pm.frames[pm.getFrameId(first)].parentJoint
                jb = pm.frames[pm.getFrameId(second)].parentJoint
                if ja == jb or pm.parents[ja] == jb or pm.parents[jb] == ja:
                    raise InvalidParameterError(
                        f'{where}: {first!r} and {second!r} are adjacent links (one joint '
                        'apart): their distance is kept by the joint, not by a row')
            geom.addCollisionPair(pin.CollisionPair(index[first], index[second]))
        self._geom = geom
        self._geom_data = self._new_geometry_data()
        # The results' wrappers, kept: indexing coal's vector makes new ones (~4x the cost).
        self._results = list(self._geom_data.distanceResults)
        # The joints the pairs' bodies move with; slot 0 is the world (no motion).
        self._joints = tuple(sorted(set(joints)))
        slot = {joint: i + 1 for i, joint in enumerate(self._joints)}
        self._slot_a = np.array([slot[pm.frames[pm.getFrameId(a)].parentJoint] for a, _ in pairs])
        self._slot_b = np.array([
            slot[pm.frames[pm.getFrameId(b)].parentJoint] if b in geometry.links else 0
            for _, b in pairs])
        k = len(pairs)
        self.n_rows = k
        self.labels = tuple(f'{name}/{a}-{b}' for a, b in pairs)
        # Per slot, the velocity columns of the joints its body moves with (its support).
        support = np.zeros((len(self._joints) + 1, pm.nv))
        for i, joint in enumerate(self._joints, start=1):
            for ancestor in pm.supports[joint]:
                if ancestor > 0:
                    start = pm.joints[ancestor].idx_v
                    support[i, start:start + pm.joints[ancestor].nv] = 1.0
        self._support = support
        self._support.setflags(write=False)
        self._data = pm.createData()
        self._order = None if model._identity_order else model._index   # model -> controller
        self._lower = np.full(k, -np.inf)
        self._slots = np.concatenate((self._slot_a, self._slot_b))
        # The rows of a step without a pair within detection (shared: read-only).
        self._no_matrix = np.zeros((k, model.n))
        self._no_upper = np.zeros(k)
        self._all_viable = np.ones(k, dtype=bool)
        self._none_active = np.zeros(k, dtype=bool)
        for array in (self._lower, self._slots, self._no_matrix, self._no_upper,
                      self._all_viable, self._none_active):
            array.setflags(write=False)
        #: Rows active at the last :meth:`rows` (pairs within ``detection``).
        self.active = 0

    def _new_geometry_data(self):
        geom_data = pin.GeometryData(self._geom)
        for request in geom_data.distanceRequests:
            # GJK's default 1e-6 m would be 0.5 m/s^2 in the in-step bound 2 gap / dt^2.
            request.gjk_tolerance = GJK_TOLERANCE
        return geom_data

    @property
    def entry_speed(self) -> float:
        """The fastest approach (m/s) at which a pair entering ``detection`` is still viable."""
        return math.sqrt(2.0 * self.braking * (self.detection - self.min_distance - self.margin))

    def _witness_arrays(self, data, geom_data):
        """Every pair's distance, witness points and normal (coal), from ``data``'s placements."""
        pin.updateGeometryPlacements(self.model.model, data, self._geom, geom_data)
        pin.computeDistances(self._geom, geom_data)
        results = list(geom_data.distanceResults)
        return (np.array([result.min_distance for result in results]),
                np.array([result.getNearestPoint1() for result in results]),
                np.array([result.getNearestPoint2() for result in results]),
                np.array([result.normal for result in results]))

    def rows(self, q, dq, kinematics) -> ConstraintRows:
        r"""One row per pair: the module's inequality, or ``0 <= 0`` beyond ``detection``.

        Its own pinocchio data: one pass of ``computeJointJacobiansTimeVariation`` gives the
        placements, the world Jacobians ``J`` and ``\dot J``; a body's spatial velocity and
        acceleration at ``ddq = 0`` are ``J_X dq`` and ``\dot J_X dq`` (``J_X``: the columns
        of its joint's support). Only the pairs within ``detection`` are differentiated
        (:func:`_point_terms`); the others are marked inactive.
        """
        pm, data = self.model.model, self._data
        model = self.model
        qm, dqm = model._to_model(q), model._to_model(dq)
        pin.computeJointJacobiansTimeVariation(pm, data, qm, dqm)
        pin.updateGeometryPlacements(pm, data, self._geom, self._geom_data)
        pin.computeDistances(self._geom, self._geom_data)
        k = self.n_rows
        results = self._results
        distance = np.array([result.min_distance for result in results])
        margin = distance - self.min_distance
        mask = distance <= self.detection
        index = mask.nonzero()[0]          # not mask.any(): ~1 us of Python-level wrapper
        if not index.size:
            self.active = 0
            return ConstraintRows(self.name, self.labels, self._no_matrix, self._lower,
                                  self._no_upper, margin, self._all_viable, self._none_active)
        self.active = m = index.size
        picked = [results[i] for i in index.tolist()]
        points = np.array([result.getNearestPoint1() for result in picked]
                          + [result.getNearestPoint2() for result in picked])
        normal = np.array([result.normal for result in picked])
        terms = _point_terms(np.concatenate((normal, normal)), points, data.J, data.dJ,
                             self._support, dqm, self._slots[np.concatenate((index, index + k))])
        difference = terms[:m] - terms[m:]
        rows = difference[:, :-1]                      # n^T (J_A - J_B), model order
        approach = rows.dot(dqm)                       # -dd: the speed towards d_min
        gap = distance[index] - (self.min_distance + self.margin)
        if m <= 16:      # numpy's per-call cost dominates for a few pairs (measured)
            bound, braking = VirtualWall.bound, self.braking
            pairs = list(zip(gap.tolist(), approach.tolist(), strict=True))
            bounds = np.array([bound(self, x, v) for x, v in pairs])
            viable_pairs = [point_viable(x, v, braking) for x, v in pairs]
        else:
            bounds = wall_acceleration_bound(gap, approach, self.braking, self.dt, self.method,
                                             self.p)
            viable_pairs = wall_viable(gap, approach, self.braking)
        matrix = np.zeros((k, model.n))
        matrix[index] = rows if self._order is None else rows[:, self._order]
        upper = np.zeros(k)
        upper[index] = bounds - difference[:, -1]    # + n^T (dJ_B dq - dJ_A dq)
        viable = np.ones(k, dtype=bool)
        viable[index] = viable_pairs
        return ConstraintRows(self.name, self.labels, matrix, self._lower, upper, margin,
                              viable, mask)

    def witnesses(self, q) -> Tuple[Witness, ...]:
        """Every pair's :class:`Witness` at ``q``, in the base frame.

        Its own pinocchio data: not the hot path, and the step's pass is left alone.
        """
        model = self.model
        data = model.model.createData()
        pin.forwardKinematics(model.model, data, model._to_model(np.asarray(q, dtype=float)))
        distance, point_a, point_b, normal = self._witness_arrays(
            data, self._new_geometry_data())
        inverse = model._base_inverse
        return tuple(Witness(float(distance[k]), inverse.act(point_a[k]),
                             inverse.act(point_b[k]), inverse.rotation.dot(normal[k]))
                     for k in range(self.n_rows))

    def distances(self, q) -> np.ndarray:
        """``d`` (m) of every pair at ``q`` (:meth:`witnesses`' distances)."""
        return np.array([witness.distance for witness in self.witnesses(q)])


def _point_terms(normal, points, jacobian, rate, support, dq, slots):
    r"""Per body point, ``[n^T J(p), n^T \dot J(p) \dot q]`` (``(k, nv + 1)``).

    ``normal``, ``points``: ``(k, 3)``; ``slots``: each point's body (a row of ``support``,
    the mask of the velocity columns its joint moves with); ``jacobian``, ``rate``: the world
    (spatial) ``J`` and ``\dot J`` (6 x nv). With a body's velocity ``[v_o; \omega] = J_X dq``
    and acceleration ``[a_o; \alpha] = \dot J_X dq`` at ``\ddot q = 0`` (``J_X``: ``J`` on the
    body's support), ``n^T J(p) = [n; p \times n]^T J_X`` and the component along ``n`` of the
    classical acceleration ``a_o + \alpha \times p + \omega \times (v_o + \omega \times p)``
    is ``n . (a_o + \omega \times v_o) + (p \times n) . \alpha + (n . \omega)(\omega . p)
    - |\omega|^2 (n . p)``.

    Both are linear in the point's features ``f = [n; (p n^T).reshape(9)]``
    (``p \times n = (p n^T) E``, :func:`_body_map`): ``f^T K_X`` with the body's 12 x (nv + 1)
    ``K_X = [[J_v; E J_\omega] masked by its support, [a_o + \omega \times v_o;
    E \alpha + \omega \omega^T - |\omega|^2 I]]``, one product for every point and body:
    numpy's per-call cost, not the arithmetic, is what a step pays for.
    """
    count = points.shape[0]
    features = np.concatenate(
        (normal, (points[:, :, None] * normal[:, None, :]).reshape(count, 9)), axis=1)
    masked = support * dq
    velocity = masked.dot(jacobian.T)                 # bodies x 6: [v_o; omega]
    bodies = velocity.shape[0]
    quadratic = (velocity[:, 3:, None] * velocity[:, None, :]).reshape(bodies, 18)
    drift = np.concatenate((masked.dot(rate.T), quadratic), axis=1).dot(_BODY_MAP)
    lifted = np.concatenate((jacobian[:3], _LEVI_CIVITA.dot(jacobian[3:])))   # 12 x nv
    per_body = np.concatenate((lifted[:, None, :] * support, drift.T[:, :, None]), axis=2)
    out = features.dot(per_body.reshape(12, -1)).reshape(count, bodies, -1)
    return out[np.arange(count), slots]


class CollisionSpec(NamedTuple):
    """Collision distances as configured, before they are built for a model and a rate.

    Attributes: those of :class:`CollisionDistance`; ``model`` is the collision model's path
    (empty: the package's ``urdf/ur5e_collision.yaml``), ``obstacles`` empty: all of its;
    ``tf_prefix`` goes on the model's link names (:func:`prefix_links`).
    """

    model: str = ''
    obstacles: Tuple[str, ...] = ()
    min_distance: float = 0.02
    detection: float = 0.25
    braking: float = 1.0
    method: str = 'viability'
    margin: float = 0.0
    name: str = 'collision'
    tf_prefix: str = ''

    def build(self, model, dt) -> CollisionDistance:
        """The :class:`CollisionDistance` for ``model`` at period ``dt`` (validated there)."""
        geometry = prefix_links(load_collision_model(self.model or None), self.tf_prefix)
        return CollisionDistance(model, dt, geometry, self.obstacles or None,
                                 min_distance=self.min_distance, detection=self.detection,
                                 braking=self.braking, method=self.method, margin=self.margin,
                                 name=self.name)


__all__ = ['CollisionDistance', 'CollisionGeometry', 'CollisionSpec', 'Shape', 'Witness',
           'default_collision_model_path', 'load_collision_model', 'parse_collision_model',
           'prefix_links']
