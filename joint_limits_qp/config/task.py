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

"""The pick-and-place section: the goals, checked against the arm's reach."""

from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Tuple

import numpy as np

from .reading import (
    _check_type,
    _coerce,
    _group_overrides,
    _node_parameters,
    _positive,
    _read_file,
    _suggest,
    _urdf_model,
)
from .schema import TASK_PARAMETERS, waypoint_parameters
from ..errors import ConfigError, InvalidStateError
from ..interfaces.state import goal_values


class Waypoint(NamedTuple):
    name: str
    position: np.ndarray
    quaternion_xyzw: np.ndarray


@dataclass(frozen=True)
class TaskConfig:
    """The pick-and-place goals (Section 4): poses in ``frame_id``, sent in order."""

    frame_id: str
    waypoints: Tuple[Waypoint, ...]
    goal_timeout: float
    settle_time: float


def _check_task_reach(node, frame_id, waypoints):
    """Every goal position within the reach of the package's arm (in ``frame_id``).

    The sphere of :class:`~joint_limits_qp.checks.reach.ReachCheck` (1.04 m around the UR5e's
    shoulder): a goal beyond it can never be reached, and one at 1e300 m makes the spline's
    duration, and the command, overflow.
    """
    from ..checks.reach import ReachCheck
    model = _urdf_model(base_frame=frame_id)
    if model is None:
        return
    reach = ReachCheck(model)
    for waypoint in waypoints:
        with np.errstate(over='ignore'):       # 1e300 m: an infinite distance, refused
            distance = reach.distance(waypoint.position)
        if not distance <= reach.radius:
            raise ConfigError(
                f'{node}: {waypoint.name}.position {waypoint.position.tolist()} is '
                f'{distance:.4g} m from {reach.first_joint}, above the reach {reach.radius:.4g} '
                'm of the arm')


def load_task_config(path=None, overrides=None) -> TaskConfig:
    """Read and validate the ``pick_and_place`` section (its goals).

    Each waypoint ``NAME`` in ``waypoints`` needs ``NAME.position`` (3 doubles, m) and
    ``NAME.orientation`` (a unit quaternion x, y, z, w).

    Raises:
        ConfigError: as :func:`load_config`.
    """
    node = 'pick_and_place'
    grouped = _group_overrides(overrides)
    raw = _node_parameters(_read_file(path), node) or {}
    raw.update(grouped.get(node, {}))
    return _task(raw)


def task_from_parameters(parameters: Mapping[str, Any]) -> TaskConfig:
    """Validate a ``pick_and_place`` parameter dictionary (the ROS node's), as the file's.

    Raises:
        ConfigError: as :func:`load_task_config`, naming the key.
    """
    return _task(dict(parameters))


def _task(raw) -> TaskConfig:
    node = 'pick_and_place'
    spec_waypoints = TASK_PARAMETERS['waypoints']
    names = _check_type(node, 'waypoints', raw.get('waypoints', spec_waypoints.default),
                        spec_waypoints)
    table = dict(TASK_PARAMETERS)
    table.update(waypoint_parameters(names))
    for key, value in list(raw.items()):
        if key in table:
            raw[key] = _coerce(table[key], value)
    unknown = sorted(set(raw) - set(table))
    if unknown:
        raise ConfigError(f'{node}: unknown key {unknown[0]!r}{_suggest(unknown[0], table)}')
    v = {}
    for key, spec in table.items():
        if key not in raw:
            if spec.default is None:
                raise ConfigError(f'{node}: missing required key {key!r} ({spec.description})')
            v[key] = spec.default
            continue
        length = 3 if key.endswith('.position') else 4 if key.endswith('.orientation') else None
        v[key] = _check_type(node, key, raw[key], spec, length)
    waypoints = []
    for name in names:
        try:
            position, quaternion = goal_values(v[f'{name}.position'], v[f'{name}.orientation'],
                                               unit_tolerance=1e-6, prefix=f'{node}: {name}.')
        except InvalidStateError as error:
            raise ConfigError(str(error)) from None
        waypoints.append(Waypoint(name, position, quaternion))
    _positive(node, 'goal_timeout', v['goal_timeout'])
    _positive(node, 'settle_time', v['settle_time'], allow_zero=True)
    _check_task_reach(node, v['frame_id'], waypoints)
    return TaskConfig(v['frame_id'], tuple(waypoints), v['goal_timeout'], v['settle_time'])


__all__ = ['TaskConfig', 'Waypoint', 'load_task_config', 'task_from_parameters']
