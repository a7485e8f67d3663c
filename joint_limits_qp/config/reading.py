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

"""Reading the parameter file: its sections, types, lengths and overrides, named when wrong."""

import difflib
import math
from pathlib import Path
from typing import Any, Dict, Mapping, Sequence, Tuple

import yaml

from .schema import _FIXED_LENGTHS, Parameter
from ..checks.validation import positive_number
from ..errors import ConfigError, JointLimitsQPError
from ..motion.model import package_file


def default_config_path() -> Path:
    """``config/ur5e.yaml``: next to the package in a source tree, else in its ament share."""
    return package_file('config', 'ur5e.yaml')


def _suggest(key, known):
    close = difflib.get_close_matches(key, known, n=1)
    return f' (did you mean {close[0]!r}?)' if close else ''


def _check_type(section, key, value, spec: Parameter, length=None):
    where = f'{section}: {key}'
    kind = spec.type
    if kind == 'double':
        if isinstance(value, bool) or not isinstance(value, float):
            hint = f' (write {float(value)!r})' if isinstance(value, int) and not isinstance(
                value, bool) else ''
            raise ConfigError(f'{where} must be a double, got {value!r}{hint}')
        if not math.isfinite(value):
            raise ConfigError(f'{where} must be finite, got {value!r}')
        return value
    if kind == 'integer':
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'{where} must be an integer, got {value!r}')
        return value
    if kind == 'bool':
        if not isinstance(value, bool):
            raise ConfigError(f'{where} must be true or false, got {value!r}')
        return value
    if kind == 'string':
        if not isinstance(value, str):
            raise ConfigError(f'{where} must be a string, got {value!r}')
        return value
    if not isinstance(value, list):
        raise ConfigError(f'{where} must be a list ({kind}), got {value!r}')
    if kind == 'string[]':
        for item in value:
            if not isinstance(item, str) or not item:
                raise ConfigError(f'{where} must be a list of names, got {item!r} in it')
        return list(value)
    # double[]; an empty list is allowed where the default is empty (gains.damping).
    for item in value:
        if isinstance(item, bool) or not isinstance(item, float):
            hint = f' (write {float(item)!r})' if isinstance(item, int) and not isinstance(
                item, bool) else ''
            raise ConfigError(f'{where} must be a list of doubles, got {item!r} in it{hint}')
        if not math.isfinite(item):
            raise ConfigError(f'{where} must be finite, got {item!r} in it')
    if length is not None and len(value) != length and not (value == [] and spec.default == []):
        raise ConfigError(f'{where} needs {length} values, got {len(value)}')
    return list(value)


def _coerce(spec: Parameter, value):
    """A command-line override's value in the parameter's type (integers to doubles)."""
    if spec.type == 'double' and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if spec.type == 'double[]' and isinstance(value, list):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                for v in value]
    if spec.type == 'double[]' and isinstance(value, (int, float)) and not isinstance(
            value, bool):
        return value   # a scalar for an array: refused by _check_type with the key named
    return value


def parse_override(text: str) -> Tuple[str, str, Any]:
    """``[SECTION:]KEY=VALUE`` (VALUE in YAML) -> ``(section, key, value)``.

    The section defaults to ``controller``; ``fake_hardware:noise_std=0.001`` sets another.

    Raises:
        ConfigError: no ``=``, or a value that is not YAML.
    """
    if '=' not in text:
        raise ConfigError(f'override {text!r} must be KEY=VALUE')
    key, raw = text.split('=', 1)
    section = 'controller'
    if ':' in key:
        section, key = key.split(':', 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as error:
        raise ConfigError(f'override {key}: value {raw!r} is not YAML: {error}') from None
    return section.strip(), key.strip(), value


def _node_parameters(document, node):
    if not isinstance(document, Mapping):
        raise ConfigError('the configuration must be a mapping of node names to sections')
    for name in (node, '/' + node):
        if name in document:
            section = document[name]
            if not isinstance(section, Mapping) or 'ros__parameters' not in section:
                raise ConfigError(f'{node}: needs a ros__parameters mapping')
            parameters = section['ros__parameters']
            if not isinstance(parameters, Mapping):
                raise ConfigError(f'{node}: ros__parameters must be a mapping')
            return dict(parameters)
    return None


def _read_file(path):
    path = Path(path) if path is not None else default_config_path()
    try:
        text = path.read_text()
    except OSError as error:
        raise ConfigError(f'cannot read configuration {str(path)!r}: {error}') from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError(f'{str(path)!r} is not valid YAML: {error}') from None
    return document


def _section(document, node, table, overrides, dynamic=None):
    raw = _node_parameters(document, node)
    if raw is None:
        raw = {}
        if not overrides.get(node) and node == 'controller':
            raise ConfigError('the file has no controller: ros__parameters section')
    for key, value in overrides.get(node, {}).items():
        if key in table:
            value = _coerce(table[key], value)
        raw[key] = value
    if dynamic is not None:
        table = {**table, **dynamic(node, raw)}
        for key in overrides.get(node, {}):
            if key in table:
                raw[key] = _coerce(table[key], raw[key])
    unknown = sorted(set(raw) - set(table))
    if unknown:
        key = unknown[0]
        raise ConfigError(f'{node}: unknown key {key!r}{_suggest(key, table)}')
    return raw


def _fill(node, raw, table, length):
    values = {}
    for key, spec in table.items():
        if key not in raw:
            if spec.default is None:
                raise ConfigError(f'{node}: missing required key {key!r} ({spec.description})')
            values[key] = spec.default
            continue
        fixed = _FIXED_LENGTHS.get(key, length) if spec.type == 'double[]' else None
        values[key] = _check_type(node, key, raw[key], spec, fixed)
    return values


def _positive(node, key, value, allow_zero=False):
    try:
        return positive_number(key, value, inclusive=allow_zero)
    except JointLimitsQPError as error:
        raise ConfigError(f'{node}: {error}') from None


def _group_overrides(overrides) -> Dict[str, Dict[str, Any]]:
    grouped: Dict[str, Dict[str, Any]] = {}
    for item in overrides or ():
        section, key, value = parse_override(item) if isinstance(item, str) else item
        grouped.setdefault(section, {})[key] = value
    for section in grouped:
        if section not in ('controller', 'fake_hardware', 'pick_and_place'):
            raise ConfigError(f'override for unknown section {section!r}')
    return grouped


def _above(node, key, value, bound, why, index=None, strict=False):
    """Refuse ``value > bound`` (``>=`` if ``strict``), naming the key, the value and the bound."""
    if value > bound or (strict and value == bound):
        where = key if index is None else f'{key}[{index}]'
        raise ConfigError(f'{node}: {where} {value:g} is above {bound:.3g} ({why})')


def _below(node, key, value, bound, why, index=None):
    """Refuse ``value < bound``, naming the key, the value and the bound."""
    if value < bound:
        where = key if index is None else f'{key}[{index}]'
        raise ConfigError(f'{node}: {where} {value:g} is below {bound:.3g} ({why})')


def _wall_parameters(node, raw) -> Dict[str, Parameter]:
    """The keys of the virtual walls named in ``walls`` (none without).

    ``walls: [NAME, ...]``; per wall ``wall.NAME.normal`` (3 doubles, base frame, out of the
    allowed side) and ``wall.NAME.offset`` (m: the plane ``n . p = offset``, ``n``
    normalised), optionally ``wall.NAME.points`` (frames; default the tool frame),
    ``wall.NAME.point_offsets`` (3 doubles per point, in the frame's axes; default none),
    ``wall.NAME.braking`` (m/s^2), ``wall.NAME.method`` and ``wall.NAME.margin`` (m).
    """
    spec = Parameter('string[]', [], 'virtual walls n . p <= d; each has wall.NAME.*')
    table = {'walls': spec}
    names = _check_type(node, 'walls', raw.get('walls', []), spec)
    for name in names:
        key = f'wall.{name}.'
        table.update({
            key + 'normal': Parameter('double[]', None, f'{name}: normal n, base frame'),
            key + 'offset': Parameter('double', None, f'{name}: d of n . p <= d, m'),
            key + 'points': Parameter('string[]', [], f'{name}: frames kept behind it'),
            key + 'point_offsets': Parameter('double[]', [], f'{name}: 3 per point, m'),
            key + 'braking': Parameter('double', 1.0, f'{name}: braking along n, m/s^2'),
            key + 'method': Parameter('string', 'viability', f'{name}: viability, invariance'),
            key + 'margin': Parameter('double', 0.0, f'{name}: plane moved inwards by, m'),
        })
    return table


def wall_parameters(walls: Sequence[str]) -> Dict[str, Parameter]:
    """The keys of the named walls, ``walls`` itself included: what a ROS node declares.

    Raises:
        ConfigError: ``walls`` is not a list of strings.
    """
    return _wall_parameters('controller', {'walls': list(walls)})


def _urdf_model(**frames):
    """The package's robot model (the one the fake hardware simulates), or ``None``."""
    from ..motion.model import RobotModel
    try:
        return RobotModel.from_urdf(None, **frames)
    except JointLimitsQPError:
        return None


__all__ = ['default_config_path', 'parse_override', 'wall_parameters']
