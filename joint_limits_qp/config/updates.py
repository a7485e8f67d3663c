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

"""Changes at run time: a new configuration from changed keys (``ros2 param set``)."""

import dataclasses
from typing import Any, Mapping, Tuple

from .controller import (
    _check_numerics,
    _method_parameters,
    _task_parts,
    _twist,
    _walls,
    config_from_parameters,
    ControllerConfig,
)
from .reading import _check_type, _coerce, _fill, _positive, _suggest, _wall_parameters
from .schema import (
    _FIXED_LENGTHS,
    CONTROLLER_PARAMETERS,
    FIXED_KEYS,
    is_wall_key,
    RUNTIME_SECTIONS,
    wall_name,
)
from ..errors import ConfigError
from ..limits import METHODS


def check_wall_value(key: str, value) -> Any:
    """A ``wall.NAME.*`` value for a wall not (yet) in ``walls``: its key and type only.

    What a ROS node keeps for a wall to be added later (``ros2 param set`` one key at a time,
    then ``walls``); the wall itself is validated when ``walls`` names it.

    Raises:
        ConfigError: not a key of a wall, or a value of the wrong type; named.
    """
    node = 'controller'
    name = wall_name(key)
    table = _wall_parameters(node, {'walls': [name] if name else []})
    spec = table.get(key)
    if spec is None or key == 'walls':
        raise ConfigError(f'{node}: unknown key {key!r}{_suggest(key, table)} (a wall has '
                          'wall.NAME.normal, offset, points, point_offsets, braking, method, '
                          'margin)')
    return _check_type(node, key, _coerce(spec, value), spec)


def _update_walls(node, config: ControllerConfig, v, changes) -> Tuple:
    """The walls after ``changes`` to ``walls`` / ``wall.NAME.*``; ``v`` updated in place.

    The keys of the walls ``walls`` names (the changed list, else the configured one) are
    validated as the file's are (types, the normal, the points' frames in ``config.model``);
    the braking check runs for the walls added or changed, the others were checked when they
    were set. A wall added needs its ``normal`` and ``offset`` in ``changes``; the keys of a
    wall removed from ``walls`` are dropped.
    """
    names = changes.get('walls', v['walls'])
    table = _wall_parameters(node, {'walls': names})
    for key, value in changes.items():
        spec = table.get(key)
        if spec is None:
            name = wall_name(key)
            known = f'; {name!r} is not in walls {list(names)}' if name else ''
            raise ConfigError(f'{node}: unknown key {key!r}{known}{_suggest(key, table)}')
        v[key] = _check_type(node, key, _coerce(spec, value), spec)
    for key in [key for key in v if is_wall_key(key) and key not in table]:
        del v[key]
    values = _fill(node, {key: v[key] for key in table if key in v}, table, None)
    v.update(values)
    before = {spec.name: spec for spec in config.walls}
    touched = {wall_name(key) for key in changes} | (set(names) - set(before))
    return _walls(node, values, config.model, config.limits, config.dt, v['tf_prefix'],
                  checked=touched)


def update_config(config: ControllerConfig, changes: Mapping[str, Any]) -> ControllerConfig:
    """``config`` with ``changes`` applied, validating only what they touch.

    What ``ros2 param set`` needs between two control steps: each changed key's type, the
    methods whose parameters changed (each built once; the others are kept), the gains, the
    regularisation and the spline parameters when one of their keys changed (with the
    numerical checks of :func:`_check_numerics` against ``config.model``: no URDF is parsed),
    the tolerances and thresholds. A key of another section is validated with the whole
    configuration (:func:`config_from_parameters` against ``config.model``). The result is the
    configuration :func:`config_from_parameters` gives for the same values (tested).
    ``walls`` and the ``wall.NAME.*`` keys change, add or remove walls (:func:`_update_walls`:
    each wall changed is validated and its braking checked; the others are kept).

    Raises:
        ConfigError: a bad value, named as the file's validation names it; a key of
            :data:`FIXED_KEYS` (changed only by configuring again); an unknown key.
    """
    node = 'controller'
    v = dict(config.parameters)
    count = len(config.joint_names)
    sections = set()
    wall_changes = {key: value for key, value in changes.items() if is_wall_key(key)}
    for key, value in changes.items():
        if key in wall_changes:
            continue
        spec = CONTROLLER_PARAMETERS.get(key)
        if spec is None:
            raise ConfigError(f'{node}: unknown key {key!r}{_suggest(key, CONTROLLER_PARAMETERS)}')
        if key in FIXED_KEYS:
            raise ConfigError(f'{node}: {key} is fixed once configured (cleanup, set it, '
                              'configure again)')
        fixed = _FIXED_LENGTHS.get(key, count) if spec.type == 'double[]' else None
        v[key] = _check_type(node, key, _coerce(spec, value), spec, fixed)
        sections.add('method' if key == 'method' else key.split('.')[0])
    walls = _update_walls(node, config, v, wall_changes) if wall_changes else config.walls
    if not sections and not wall_changes:
        return config
    if not sections <= RUNTIME_SECTIONS | {'method'}:
        return config_from_parameters(v, config.model)
    if v['method'] not in METHODS:
        raise ConfigError(
            f'{node}: method {v["method"]!r} is not one of {", ".join(METHODS)}'
            f'{_suggest(v["method"], METHODS)}')
    methods = [m for m in METHODS if m in sections or (m == v['method'] and 'method' in sections)]
    method_parameters = dict(config.method_parameters)
    method_parameters.update(_method_parameters(node, v, config.limits, config.rate, methods))
    gains, regularisation, spline = config.gains, config.regularisation, config.spline
    if sections & {'gains', 'regularisation', 'trajectory'}:
        gains, regularisation, spline = _task_parts(node, v)
        _check_numerics(node, config.rate, config.limits, config.model, gains, regularisation,
                        spline)
    twist = _twist(node, v) if 'twist' in sections else config.twist
    for key in ('goal.position_tolerance', 'goal.orientation_tolerance',
                'state.resync_threshold', 'state.timeout'):
        if key in changes:
            _positive(node, key, v[key])
    return dataclasses.replace(
        config, method=v['method'], method_parameters=method_parameters, gains=gains,
        regularisation=regularisation, spline=spline, twist=twist,
        position_tolerance=v['goal.position_tolerance'],
        orientation_tolerance=v['goal.orientation_tolerance'],
        resync_threshold=v['state.resync_threshold'], joint_state_timeout=v['state.timeout'],
        parameters=v, walls=walls)


__all__ = ['check_wall_value', 'update_config']
