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

"""ROS 2 parameters declared from the core's parameter tables, and validated by the core.

Every parameter of :data:`~joint_limits_qp.config.CONTROLLER_PARAMETERS` (and of the fake
hardware's and the task's tables) is declared with a ``ParameterDescriptor``: the table's type
and description, ``read_only`` where a change at run time makes no sense (the robot, its frames,
the rate, the limits) and a ``FloatingPointRange`` for the scalars with a natural range. rclpy
checks types, ``read_only`` and ranges before any callback runs; everything else is checked by
building the configuration with :mod:`joint_limits_qp.config`, the same code that validates the
parameter file, so a value the simulator would refuse the node refuses too, with the same
message.

The walls' keys (``walls``, ``wall.NAME.*``) depend on the names in ``walls``: the node
declares them from it and takes keys of walls to come as they are set (:func:`wall_changes`:
``ros2 param set`` the new wall's ``wall.NAME.normal`` and ``offset``, then ``walls``).

Defaults are the values of the package's ``config/ur5e.yaml`` (so ``ros2 run joint_limits_qp
controller`` alone runs the UR5e set-up); ``--params-file`` and ``-p`` override them.
"""

import math
from typing import Any, Dict, Iterable, Mapping, Optional, Tuple

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter as RosParameter

from .. import config as core_config
from ..config import (
    check_wall_value,
    CONTROLLER_PARAMETERS,
    ControllerConfig,
    FAKE_HARDWARE_PARAMETERS,
    FakeHardwareConfig,
    is_wall_key,
    load_config,
    load_fake_hardware_config,
    load_task_config,
    Parameter,
    TASK_PARAMETERS,
    TaskConfig,
    wall_name,
    wall_parameters,
)
from ..errors import ConfigError, JointLimitsQPError

#: The table's type names -> rclpy parameter types.
ROS_TYPES = {
    'double': RosParameter.Type.DOUBLE,
    'double[]': RosParameter.Type.DOUBLE_ARRAY,
    'integer': RosParameter.Type.INTEGER,
    'string': RosParameter.Type.STRING,
    'string[]': RosParameter.Type.STRING_ARRAY,
    'bool': RosParameter.Type.BOOL,
}

#: Controller parameters fixed at start-up: the robot, its frames, the rate and the limits
#: (the bounds, the model and the timer are built for them): the core's FIXED_KEYS.
CONTROLLER_READ_ONLY = core_config.FIXED_KEYS

#: Closed ranges of scalar controller parameters, checked by rclpy before the callbacks (NaN
#: fails them too). Lower ends are the natural bounds where they are closed (``p >= 1``);
#: where the core needs a strict inequality (``alpha > 0``) the range starts at 0 and the core
#: refuses 0 with its own message. Upper ends are generous sanity limits.
CONTROLLER_RANGES: Dict[str, Tuple[float, float]] = {
    'rate': (1.0, 10000.0),
    'psap.p': (1.0, 1.0e6),
    'cbf.alpha': (0.0, 1.0e6),
    'cbf.alpha1': (0.0, 1.0e6),
    'cbf.alpha2': (0.0, 1.0e6),
    'cbf.alpha3': (0.0, 1.0e6),
    'invariance.p': (1.0, 1.0e6),
    'regularisation.damping': (0.0, 1.0e3),
    'regularisation.posture_weight': (0.0, 1.0e3),
    'regularisation.posture_damping': (0.0, 1.0e4),
    'trajectory.linear_speed': (0.0, 10.0),
    'trajectory.angular_speed': (0.0, 100.0),
    'trajectory.min_duration': (0.0, 3600.0),
    'twist.max_linear_speed': (0.0, 10.0),
    'twist.max_angular_speed': (0.0, 100.0),
    'twist.max_linear_acceleration': (0.0, 100.0),
    'twist.max_angular_acceleration': (0.0, 1000.0),
    'twist.timeout': (0.0, 10.0),
    'goal.position_tolerance': (0.0, 10.0),
    'goal.orientation_tolerance': (0.0, math.pi),
    'state.resync_threshold': (0.0, 10.0),
    'state.timeout': (0.0, 10.0),
    'command.latency_margin': (0.0, 1.0),
}

FAKE_HARDWARE_RANGES: Dict[str, Tuple[float, float]] = {
    'rate': (1.0, 10000.0),
    'noise_std': (0.0, 1.0),
    'latency_steps': (0, 10000),
}

TASK_RANGES: Dict[str, Tuple[float, float]] = {
    'goal_timeout': (0.0, 3600.0),
    'settle_time': (0.0, 3600.0),
}


def descriptor(name: str, spec: Parameter, read_only: bool = False,
               value_range: Optional[Tuple[float, float]] = None) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one table entry.

    Args:
        name: the parameter's name.
        spec: its :class:`~joint_limits_qp.config.Parameter` (type, default, description).
        read_only: refuse changes after declaration.
        value_range: ``(from, to)``, closed; a ``FloatingPointRange`` for doubles, an
            ``IntegerRange`` for integers.
    """
    result = ParameterDescriptor(name=name, type=ROS_TYPES[spec.type].value,
                                 description=spec.description, read_only=read_only)
    if value_range is not None:
        low, high = value_range
        if spec.type == 'double':
            result.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif spec.type == 'integer':
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        else:
            raise ConfigError(f'{name}: a range needs a double or integer, not {spec.type}')
    return result


def plain(value: Any) -> Any:
    """A parameter value as plain Python (``array.array`` and tuples become lists)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return list(value)


class DeclaredParameters:
    """A table's parameters declared on a node, read back as plain values.

    Args:
        node: the rclpy node.
        table: ``{name: Parameter}`` (type, default, description).
        defaults: values that replace the table's defaults (the package's configuration).
        read_only: names declared read-only.
        ranges: ``{name: (from, to)}`` for scalars.
        extra: more ``{name: Parameter}`` of the node alone (not in the parameter file).
        extra_read_only: which of ``extra`` are read-only.

    An array whose default is empty, and a required entry without a default, are declared
    with their type only: they stay unset unless the parameter file sets them, and the core
    then reports the missing key.

    Raises:
        rclpy's ``InvalidParameterTypeException`` / ``InvalidParameterValueException``: an
            override of the wrong type or out of its range (the parameter is named).
    """

    def __init__(self, node, table: Mapping[str, Parameter],
                 defaults: Optional[Mapping[str, Any]] = None, read_only: Iterable[str] = (),
                 ranges: Optional[Mapping[str, Tuple[float, float]]] = None,
                 extra: Optional[Mapping[str, Parameter]] = None,
                 extra_read_only: Iterable[str] = ()):
        self.node = node
        self.table = dict(table)
        self.extra = dict(extra or {})
        read_only = frozenset(read_only) | frozenset(extra_read_only)
        ranges = dict(ranges or {})
        defaults = dict(defaults or {})
        for name, spec in list(self.table.items()) + list(self.extra.items()):
            if node.has_parameter(name):
                continue      # declared by an earlier table (the walls' names)
            value = plain(defaults.get(name, spec.default))
            desc = descriptor(name, spec, name in read_only, ranges.get(name))
            if value is None or value == []:
                node.declare_parameter(name, ROS_TYPES[spec.type], desc)
            else:
                node.declare_parameter(name, value, desc)

    def values(self, changes: Iterable[RosParameter] = ()) -> Dict[str, Any]:
        """The current value of each set parameter of the table, with ``changes`` applied."""
        values = {}
        for name in self.table:
            parameter = self.node.get_parameter_or(name, None)
            if parameter is not None and parameter.type_ != RosParameter.Type.NOT_SET:
                values[name] = plain(parameter.value)
        for parameter in changes:
            if parameter.name in self.table:
                if parameter.type_ == RosParameter.Type.NOT_SET:
                    values.pop(parameter.name, None)
                else:
                    values[parameter.name] = plain(parameter.value)
        return values

    def extra_value(self, name: str) -> Any:
        """The value of one of the node's own parameters."""
        return plain(self.node.get_parameter(name).value)


#: The array types of rclpy; ``ros2 param set KEY "[]"`` guesses a bool array.
_ARRAYS = frozenset((RosParameter.Type.BYTE_ARRAY, RosParameter.Type.BOOL_ARRAY,
                     RosParameter.Type.INTEGER_ARRAY, RosParameter.Type.DOUBLE_ARRAY,
                     RosParameter.Type.STRING_ARRAY))


def typed_empty_arrays(node, parameters: Iterable[RosParameter]) -> list:
    """``parameters`` with each empty array given its declared parameter's array type.

    ``ros2 param set /controller walls "[]"`` sends a bool array (it guesses the type from the
    YAML, and an empty list has none), which a ``string[]`` parameter would refuse: a node's
    pre-set callback passes it on as the empty list of the declared type.
    """
    typed = []
    for parameter in parameters:
        if (parameter.type_ in _ARRAYS and len(parameter.value) == 0
                and node.has_parameter(parameter.name)):
            declared = RosParameter.Type(node.describe_parameter(parameter.name).type)
            if declared in _ARRAYS and declared != parameter.type_:
                parameter = RosParameter(parameter.name, declared, [])
        typed.append(parameter)
    return typed


# -- the walls' keys ------------------------------------------------------------------------

def _value(node, name):
    parameter = node.get_parameter_or(name, None)
    if parameter is None or parameter.type_ == RosParameter.Type.NOT_SET:
        return None
    return plain(parameter.value)


def wall_values(node) -> Dict[str, Any]:
    """The node's ``walls`` and the set keys of the walls it names (what configure reads)."""
    walls = _value(node, 'walls')
    values = {} if walls is None else {'walls': walls}
    for name in wall_parameters(walls or []):
        value = _value(node, name)
        if name != 'walls' and value is not None:
            values[name] = value
    return values


def wall_changes(node, parameters: Iterable[RosParameter],
                 config: ControllerConfig) -> Dict[str, Any]:
    """The controller keys of a set-parameters request, for :func:`~..config.update_config`.

    Keys of a wall that ``walls`` (as changed) does not name are checked for their type and
    kept by the node for later, not passed on; when ``walls`` changes, the node's values of
    the keys of the walls it adds come with it (set one by one before).

    Raises:
        ConfigError: a wall key of the wrong type, or one of a wall in use being unset.
    """
    changes = {}
    unset = []
    for parameter in parameters:
        if parameter.name in CONTROLLER_PARAMETERS or is_wall_key(parameter.name):
            if parameter.type_ == RosParameter.Type.NOT_SET:
                unset.append(parameter.name)
            else:
                changes[parameter.name] = plain(parameter.value)
    in_use = wall_parameters(changes.get('walls', config.parameters.get('walls', [])))
    for name in unset:
        if name in in_use:
            raise ConfigError(f'controller: {name} is in use by wall {wall_name(name)!r}'
                              if name != 'walls' else 'controller: walls cannot be unset '
                              '(set it to [] for none)')
    for name in [name for name in changes if is_wall_key(name) and name not in in_use]:
        check_wall_value(name, changes.pop(name))
    if 'walls' in changes:
        for name in in_use:
            if name not in changes and name not in config.parameters:
                value = _value(node, name)
                if value is not None:
                    changes[name] = value
    return changes


# -- building the core's configurations from parameter values --------------------------------

def controller_config(values: Mapping[str, Any], model=None) -> ControllerConfig:
    """The validated :class:`~joint_limits_qp.config.ControllerConfig` of parameter values.

    The same validation as :func:`~joint_limits_qp.config.load_config`, without reading a
    file, against ``model`` (the configured robot, or the ``robot_description`` just parsed)
    when given, else the ``urdf`` parameter's file.

    Raises:
        ConfigError: an invalid value; the message names the key.
    """
    return core_config.config_from_parameters(values, model)


def fake_hardware_config(values: Mapping[str, Any]) -> FakeHardwareConfig:
    """The validated fake-hardware configuration of parameter values.

    Raises:
        ConfigError: an invalid value, named.
    """
    return core_config.fake_hardware_from_parameters(values)


def task_config(values: Mapping[str, Any]) -> TaskConfig:
    """The validated pick-and-place goals of parameter values.

    Raises:
        ConfigError: an invalid value, named.
    """
    return core_config.task_from_parameters(values)


# -- defaults: the package's configuration ---------------------------------------------------

def _package_defaults(read):
    try:
        return read()
    except (JointLimitsQPError, OSError):
        return {}


def controller_defaults() -> Dict[str, Any]:
    """The controller values of the package's ``config/ur5e.yaml`` (empty if unreadable)."""
    return _package_defaults(lambda: dict(load_config().parameters))


def fake_hardware_defaults() -> Dict[str, Any]:
    """The fake-hardware values of the package's ``config/ur5e.yaml``."""
    def read():
        config = load_fake_hardware_config()
        return {'joint_names': list(config.joint_names),
                'initial_positions': config.initial_positions.tolist(), 'rate': config.rate,
                'noise_std': config.noise_std, 'latency_steps': config.latency_steps,
                'seed': config.seed}
    return _package_defaults(read)


def task_values(task: TaskConfig) -> Dict[str, Any]:
    """Parameter values of a :class:`~joint_limits_qp.config.TaskConfig` (its waypoints too)."""
    values: Dict[str, Any] = {
        'frame_id': task.frame_id, 'waypoints': [w.name for w in task.waypoints],
        'goal_timeout': task.goal_timeout, 'settle_time': task.settle_time}
    for waypoint in task.waypoints:
        values[f'{waypoint.name}.position'] = [float(v) for v in waypoint.position]
        values[f'{waypoint.name}.orientation'] = [float(v) for v in waypoint.quaternion_xyzw]
    return values


def task_defaults() -> Dict[str, Any]:
    """The pick-and-place values of the package's ``config/ur5e.yaml``."""
    return _package_defaults(lambda: task_values(load_task_config()))


#: The table entries of each waypoint (the core's table, one source).
waypoint_parameters = core_config.waypoint_parameters


__all__ = ['CONTROLLER_RANGES', 'CONTROLLER_READ_ONLY', 'DeclaredParameters',
           'FAKE_HARDWARE_PARAMETERS', 'FAKE_HARDWARE_RANGES', 'ROS_TYPES', 'TASK_PARAMETERS',
           'TASK_RANGES', 'controller_config', 'controller_defaults', 'descriptor',
           'fake_hardware_config', 'fake_hardware_defaults', 'plain', 'task_config',
           'task_defaults', 'task_values', 'waypoint_parameters', 'CONTROLLER_PARAMETERS',
           'typed_empty_arrays', 'wall_changes', 'wall_values']
