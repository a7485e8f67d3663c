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

"""The plain data that flows between the parts: measured joint states and pose goals.

These are what the message conversions (:mod:`joint_limits_qp.interfaces.messages`) produce from
ROS 2 messages, live or read from a bag, and what
:class:`~joint_limits_qp.control_loop.ControlLoop` consumes; the simulator builds them directly.
Times are seconds (float) on one clock.

Beside them, the two checks every consumer of these types shares: :class:`JointOrder` puts a
joint state, whatever its order, into the controller's joint order (the UR driver publishes
``/joint_states`` alphabetically, not in its command order), and :func:`goal_values` checks a
goal's position and orientation (the messages, the control loop and the task configuration
call it).
"""

from dataclasses import dataclass
from typing import Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..errors import InvalidParameterError, InvalidStateError

#: A quaternion of a smaller norm has no orientation.
MIN_QUATERNION_NORM = 1e-6


@dataclass(frozen=True)
class JointStateSample:
    """A measured joint state, with joints identified by name in whatever order they came.

    Attributes:
        stamp: measurement time in seconds (``header.stamp``).
        names: joint names, any order (the UR driver publishes them alphabetically).
        position: positions in rad, one per name.
        velocity: velocities in rad/s, one per name, or ``None`` when not measured.
    """

    stamp: float
    names: Tuple[str, ...]
    position: np.ndarray
    velocity: Optional[np.ndarray] = None


@dataclass(frozen=True)
class PoseGoal:
    """A Cartesian goal for the tool frame.

    Attributes:
        stamp: time the goal was sent, in seconds.
        frame_id: the frame the pose is expressed in (must be the controller's base frame).
        position: ``(x, y, z)`` in metres.
        quaternion_xyzw: orientation as a unit quaternion ``(x, y, z, w)`` (ROS order).
    """

    stamp: float
    frame_id: str
    position: np.ndarray
    quaternion_xyzw: np.ndarray


def goal_values(position, quaternion_xyzw, unit_tolerance=None,
                prefix='goal pose: ') -> Tuple[np.ndarray, np.ndarray]:
    """A goal's position ``(3,)`` and unit quaternion ``(4,)``, or an error naming the problem.

    The one check of a goal's values in the package: the quaternion (ROS order x, y, z, w) is
    normalised (senders such as RViz send quaternions that are unit only to float precision).

    Args:
        position: ``(x, y, z)`` in metres.
        quaternion_xyzw: the orientation.
        unit_tolerance: when given, also refuse a quaternion whose norm differs from 1 by more
            (a configuration file states unit quaternions).
        prefix: starts each message.

    Raises:
        InvalidStateError: not numbers, wrong lengths, non-finite values, a quaternion of (near)
            zero norm, which has no orientation, or one that is not unit.
    """
    try:
        position = np.array(position, dtype=float)
        quaternion = np.array(quaternion_xyzw, dtype=float)
    except (TypeError, ValueError) as error:
        raise InvalidStateError(f'{prefix}position and orientation must be numbers ({error})'
                                ) from None
    if position.shape != (3,) or quaternion.shape != (4,):
        raise InvalidStateError(
            f'{prefix}position has shape {position.shape}, orientation {quaternion.shape}; '
            'expected (3,) and (4,)')
    if not np.isfinite(position).all():
        raise InvalidStateError(f'{prefix}non-finite position {position.tolist()}')
    if not np.isfinite(quaternion).all():
        raise InvalidStateError(f'{prefix}non-finite orientation {quaternion.tolist()}')
    norm = float(np.linalg.norm(quaternion))
    if norm < MIN_QUATERNION_NORM:
        raise InvalidStateError(
            f'{prefix}orientation quaternion {quaternion.tolist()} has zero norm')
    if unit_tolerance is not None and abs(norm - 1.0) > unit_tolerance:
        raise InvalidStateError(
            f'{prefix}orientation must be a unit quaternion, has norm {norm:g}')
    return position, quaternion / norm


class JointOrder:
    """Puts joint states, in any order, into a fixed joint order (the controller's).

    The map from a message's name order to ours is computed once per distinct name order and
    cached, so the 500 Hz path costs one dictionary lookup and two fancy-indexing copies.
    Joints the state has but we do not use are ignored.

    Args:
        names: the joint names in the controller's order (unique, non-empty strings).

    Raises:
        InvalidParameterError: empty, duplicate or non-string names.
    """

    #: Distinct name orders remembered (a misbehaving publisher cannot grow the cache forever).
    CACHE_SIZE = 8

    def __init__(self, names: Sequence[str]):
        names = tuple(names)
        if not names:
            raise InvalidParameterError('JointOrder: no joint names')
        for name in names:
            if not isinstance(name, str) or not name:
                raise InvalidParameterError(f'JointOrder: joint name {name!r} is not a name')
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise InvalidParameterError(f'JointOrder: duplicate joint names {duplicates}')
        self._names = names
        self._position_of = {name: i for i, name in enumerate(names)}
        self._cache: Dict[Tuple[str, ...], np.ndarray] = {}

    @property
    def names(self) -> Tuple[str, ...]:
        """The joint names, in order."""
        return self._names

    def __len__(self) -> int:
        return len(self._names)

    def index(self, name: str) -> int:
        """Position of joint ``name`` in this order.

        Raises:
            InvalidParameterError: an unknown name.
        """
        try:
            return self._position_of[name]
        except KeyError:
            raise InvalidParameterError(
                f'unknown joint {name!r}; the joints are {list(self._names)}') from None

    def permutation(self, names: Sequence[str]) -> np.ndarray:
        """Indices ``idx`` such that ``values[idx]`` is in this order, for values in ``names``.

        Raises:
            InvalidStateError: a joint of ours missing from ``names``, or ``names`` naming one
                joint twice.
        """
        key = tuple(names)
        perm = self._cache.get(key)
        if perm is None:
            perm = self._build(key)
            if len(self._cache) >= self.CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = perm
        return perm

    def _build(self, names: Tuple[str, ...]) -> np.ndarray:
        where: Dict[str, int] = {}
        for i, name in enumerate(names):
            if name in where:
                raise InvalidStateError(f'joint state names joint {name!r} twice')
            where[name] = i
        missing = [name for name in self._names if name not in where]
        if missing:
            raise InvalidStateError(
                f'joint state lacks joint(s) {missing} (it has {list(names)})')
        perm = np.array([where[name] for name in self._names], dtype=np.intp)
        perm.setflags(write=False)
        return perm

    def order(self, sample: JointStateSample,
              check_finite: bool = True) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """``(q, dq)`` of ``sample`` in this order; ``dq`` is ``None`` when not measured.

        Args:
            sample: a joint state with at least our joints, in any order.
            check_finite: refuse NaN/inf in the joints we use (those of other joints do not
                matter).

        Raises:
            InvalidStateError: a joint missing (named), a non-finite value (joint named), or
                positions or velocities of another length than the names.
        """
        names = sample.names
        if len(sample.position) != len(names):
            raise InvalidStateError(
                f'joint state has {len(sample.position)} positions for {len(names)} names')
        if sample.velocity is not None and len(sample.velocity) != len(names):
            raise InvalidStateError(
                f'joint state has {len(sample.velocity)} velocities for {len(names)} names')
        perm = self.permutation(names)
        q = sample.position[perm]
        dq = None if sample.velocity is None else sample.velocity[perm]
        if check_finite:
            # np.count_nonzero of np.isfinite: ~0.8 us, no arithmetic that could overflow
            # (ndarray.all() alone costs ~1.5 us).
            if np.count_nonzero(np.isfinite(q)) != q.size:
                self._raise_non_finite('position', q)
            if dq is not None and np.count_nonzero(np.isfinite(dq)) != dq.size:
                self._raise_non_finite('velocity', dq)
        return q, dq

    def _raise_non_finite(self, what: str, values: np.ndarray):
        bad = {self._names[i]: float(values[i]) for i in np.flatnonzero(~np.isfinite(values))}
        raise InvalidStateError(f'joint state: non-finite {what} {bad}')

    def values(self, mapping: Mapping[str, float]) -> np.ndarray:
        """An array in this order from ``{name: value}`` (e.g. limits from a config file).

        Raises:
            InvalidParameterError: a joint missing from ``mapping`` (named).
        """
        missing = [name for name in self._names if name not in mapping]
        if missing:
            raise InvalidParameterError(f'no value for joint(s) {missing}')
        return np.array([float(mapping[name]) for name in self._names])


__all__ = ['goal_values', 'JointOrder', 'JointStateSample', 'MIN_QUATERNION_NORM', 'PoseGoal']
