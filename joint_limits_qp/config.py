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

"""The controller's configuration: one ROS 2 parameter file for the node and the simulator.

``config/ur5e.yaml`` is a ROS 2 parameter file (``<node>: ros__parameters: {flat keys}``), so the
ROS node loads it unchanged (``--params-file``); :func:`load_config` reads the same file into a
validated, typed :class:`ControllerConfig`. Every key, its type, default and meaning is in
:data:`CONTROLLER_PARAMETERS` (the ROS node declares its parameters from this table too).

Validation happens at load and names the key: unknown keys (with the closest known one
suggested), missing required keys (the limits), wrong types, wrong array lengths, ``q_min >=
q_max``, task limits outside the robot's, non-positive rates, gains or thresholds, and method
parameters that the method refuses; against the URDF (loaded with ``joint_names``,
``base_frame`` and ``tool_frame``, which must exist in it): robot limits beyond its position
limits and velocity limits above its own (the signs of degrees where radians are meant), and a
rate below 1 Hz (a period given for the rate). Values that would overflow the step's arithmetic
or make it meaningless are refused with the bound and its reason (:func:`_check_numerics`:
gains against the rate, K dt^2 < 1 for the stability of (32) through (1)-(2); regularisation
against the task weights and the QP's tolerance; spline durations the time resolves; the
highest rate; docs/faults.md derives each), and so is a rate at which the configured method's
precondition fails (the Appendix's viability conditions,
:func:`~joint_limits_qp.limits.base.check_fits_control_period`). The fake hardware's start, noise
and rate are checked against the URDF, the task's goals against the arm's reach. Types are those
of ROS parameters: a ``double`` must be written with a decimal point (``500.0``, not ``500``),
as rclpy would refuse an integer for a declared double; command-line overrides
(:func:`parse_override`) are converted instead.

Sections: ``controller`` (:class:`ControllerConfig`), ``fake_hardware``
(:class:`FakeHardwareConfig`) and ``pick_and_place`` (:class:`TaskConfig`, the goals of the
Section 4 task). Other nodes' sections are left alone.
"""

import dataclasses
from dataclasses import dataclass, field
import difflib
import math
from pathlib import Path
from typing import Any, Dict, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np
import yaml

from .checks.validation import positive_number
from .errors import ConfigError, InvalidStateError, JointLimitsQPError, PreconditionError
from .interfaces.state import goal_values
from .limits import accepted_parameters, JointLimits, make, METHODS
from .motion.cartesian import CartesianGains, Regularisation
from .motion.model import package_file
from .motion.trajectory import QUINTIC_PEAK, SplineParameters
from .streaming import COMMAND_INTERFACES

#: Machine epsilon of the doubles every computation uses.
EPS = float(np.finfo(float).eps)


class Parameter(NamedTuple):
    """One ROS parameter: type, default (``None``: required) and description.

    Types: ``double``, ``double[]``, ``integer``, ``string``, ``string[]``, ``bool``.
    """

    type: str  # noqa: A003 (a field of this NamedTuple, not a shadowed builtin)
    default: Any
    description: str


#: Per-joint arrays have one value per entry of ``joint_names``.
CONTROLLER_PARAMETERS: Dict[str, Parameter] = {
    'joint_names': Parameter(
        'string[]', ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint',
                     'wrist_1_joint', 'wrist_2_joint', 'wrist_3_joint'],
        "joints in the order of the position command (the UR driver's)"),
    'urdf': Parameter('string', '', "URDF file; empty: the package's urdf/ur5e.urdf"),
    'tf_prefix': Parameter(
        'string', '', "prefix of every joint and frame name (the UR driver's tf_prefix); "
        'joint_names, base_frame and tool_frame are given without it'),
    'base_frame': Parameter('string', 'base_link', 'frame of goals, J and the tool pose'),
    'tool_frame': Parameter('string', 'tool0', 'the controlled frame'),
    'rate': Parameter('double', 500.0, 'control rate, Hz; dt = 1/rate in eqs. (1)-(36)'),
    'method': Parameter('string', 'invariance', f'bound method: {", ".join(METHODS)}'),
    'psap.p': Parameter('double', 100.0, 'PSAP horizon in steps, >= 1 (Section 3: 100)'),
    'cbf.alpha': Parameter('double', 15.0, 'CBF alpha_1 = alpha_2 = alpha_3, > 0 (Section 3: 15)'),
    'cbf.alpha1': Parameter('double', 0.0, 'CBF alpha_1 alone, > 0; 0: cbf.alpha'),
    'cbf.alpha2': Parameter('double', 0.0, 'CBF alpha_2 alone, > 0; 0: cbf.alpha'),
    'cbf.alpha3': Parameter('double', 0.0, 'CBF alpha_3 alone, > 0; 0: cbf.alpha'),
    'invariance.p': Parameter('double', 2.0, 'invariance horizon factor, >= 1 (paper: 2)'),
    'limits.q_min': Parameter('double[]', None, 'enforced lower position limits, rad'),
    'limits.q_max': Parameter('double[]', None, 'enforced upper position limits, rad'),
    'limits.dq_max': Parameter(
        'double[]', [], "velocity limits |dq| <= dq_max, rad/s; empty: the URDF's"),
    'limits.ddq_max': Parameter('double[]', None, 'acceleration limits |ddq| <= ddq_max, rad/s^2'),
    'limits.dddq_max': Parameter(
        'double[]', [], 'jerk limits |dddq| <= dddq_max, rad/s^3 (viability_jerk); empty: none'),
    'robot_limits.q_min': Parameter(
        'double[]', [], "the robot's own lower position limits, rad; empty: the URDF's"),
    'robot_limits.q_max': Parameter(
        'double[]', [], "the robot's own upper position limits, rad; empty: the URDF's"),
    'gains.stiffness': Parameter('double[]', [10.0] * 6, 'K of eq. (32), [linear 3, angular 3]'),
    'gains.damping': Parameter('double[]', [], 'D of eq. (32); empty: 2 sqrt(K)'),
    'regularisation.damping': Parameter('double', 1e-4, 'lambda^2 on ||ddq||^2 at a singularity'),
    'regularisation.damping_min': Parameter('double', 1e-6, 'lambda^2 away from singularities'),
    'regularisation.posture_weight': Parameter(
        'double', 3e-4, 'weight w of the joint damping task at a singularity'),
    'regularisation.posture_weight_min': Parameter(
        'double', 1e-5, 'w away from singularities (damps null-space motion)'),
    'regularisation.posture_damping': Parameter('double', 10.0, 'D_p of ddq_p = -D_p dq, 1/s'),
    'regularisation.manipulability_threshold': Parameter(
        'double', 0.03, 'below this sqrt(det(J J^T)) the two terms rise to their maxima'),
    'regularisation.task_weights': Parameter('double[]', [1.0] * 6, 'W of eq. (31), 6 values'),
    'trajectory.linear_speed': Parameter('double', SplineParameters.linear_speed,
                                         'peak tool speed of a spline, m/s'),
    'trajectory.angular_speed': Parameter('double', SplineParameters.angular_speed,
                                          'peak tool angular speed, rad/s'),
    'trajectory.min_duration': Parameter('double', SplineParameters.min_duration,
                                         'shortest spline, s'),
    'goal.position_tolerance': Parameter('double', 1e-3, 'goal reached within this, m'),
    'goal.orientation_tolerance': Parameter('double', 1e-2, 'goal reached within this, rad'),
    'state.resync_threshold': Parameter(
        'double', 0.05, 'max |q_measured - q_command|, rad, before re-synchronising'),
    'state.timeout': Parameter('double', 0.1, 'joint states older than this stop the arm, s'),
    'payload.mass': Parameter('double', 0.0, 'payload on the tool frame, kg'),
    'payload.center_of_mass': Parameter('double[]', [0.0, 0.0, 0.0],
                                        "payload's centre of mass in the tool frame, m"),
    'payload.inertia': Parameter('double[]', [], 'Ixx Iyy Izz Ixy Ixz Iyz about the centre of '
                                 'mass, kg m^2; empty: a point mass'),
    'torque_limits.enabled': Parameter('bool', False,
                                       'tau_min <= M ddq + h <= tau_max as rows of the QP'),
    'torque_limits.scale': Parameter('double', 1.0, "share of the URDF's effort limits, (0, 1]"),
    'collision.enabled': Parameter('bool', False, 'collision distances d >= d_min as QP rows'),
    'collision.model': Parameter('string', '', "collision model (YAML); empty: the package's "
                                 'urdf/ur5e_collision.yaml'),
    'collision.obstacles': Parameter('string[]', ['table', 'pedestal', 'box'],
                                     "the model's obstacles in use"),
    'collision.min_distance': Parameter('double', 0.02, 'd_min, m'),
    'collision.detection_distance': Parameter('double', 0.25, 'pairs farther cost nothing, m'),
    'collision.braking': Parameter('double', 1.0, 'relative deceleration along d, m/s^2'),
    'collision.method': Parameter('string', 'viability', 'viability or invariance along d'),
    'collision.margin': Parameter('double', 0.0, 'm added to d_min by the rows'),
    'command_interface': Parameter(
        'string', 'position', 'position: each step a position on '
        '/forward_position_controller/commands (held by the driver when late); trajectory: '
        'each step a plan with its braking continuation for joint_trajectory_controller '
        '(played on when late)'),
    'command.latency_margin': Parameter(
        'double', 0.004, 'trajectory interface: s a plan may reach the controller after its '
        'publication and change nothing already played; each command is that much later '
        "than the position interface's"),
}

#: Doubles whose 0 means "not set" (a ROS double always has a value).
_ZERO_IS_UNSET = frozenset(('cbf.alpha1', 'cbf.alpha2', 'cbf.alpha3'))

#: Lengths that are not one per joint.
_FIXED_LENGTHS = {'gains.stiffness': 6, 'gains.damping': 6, 'regularisation.task_weights': 6,
                  'payload.center_of_mass': 3, 'payload.inertia': 6}

FAKE_HARDWARE_PARAMETERS: Dict[str, Parameter] = {
    'joint_names': Parameter('string[]', list(CONTROLLER_PARAMETERS['joint_names'].default),
                             'joints, command order'),
    'initial_positions': Parameter('double[]', None, 'start configuration, rad'),
    'rate': Parameter('double', 500.0, 'integration and publishing rate, Hz'),
    'noise_std': Parameter('double', 0.0, 'Gaussian noise on measured positions, rad'),
    'latency_steps': Parameter('integer', 0, 'measurement latency, whole steps'),
    'seed': Parameter('integer', 0, 'noise seed'),
}

TASK_PARAMETERS: Dict[str, Parameter] = {
    'frame_id': Parameter('string', 'base_link', 'frame of the goal poses'),
    'waypoints': Parameter('string[]', ['pick', 'intermediate', 'place', 'home'],
                           'goal names in order; each has NAME.position and NAME.orientation'),
    'goal_timeout': Parameter('double', 30.0, 'longest wait for one goal, s'),
    'settle_time': Parameter('double', 0.2, 'time a goal must stay reached, s'),
}


def default_config_path() -> Path:
    """``config/ur5e.yaml``: next to the package in a source tree, else in its ament share."""
    return package_file('config', 'ur5e.yaml')


@dataclass(frozen=True)
class ControllerConfig:
    """The validated controller section. Arrays are in ``joint_names`` order.

    ``parameters`` keeps every key's value (defaults filled in) as plain Python values.
    """

    joint_names: Tuple[str, ...]
    urdf: str
    base_frame: str
    tool_frame: str
    rate: float
    method: str
    method_parameters: Dict[str, Dict[str, float]]
    limits: JointLimits
    robot_q_min: np.ndarray
    robot_q_max: np.ndarray
    gains: CartesianGains
    regularisation: Regularisation
    spline: SplineParameters
    position_tolerance: float
    orientation_tolerance: float
    resync_threshold: float
    joint_state_timeout: float
    parameters: Dict[str, Any] = field(repr=False)
    #: The :class:`~joint_limits_qp.motion.model.RobotModel` the configuration was validated
    #: against (its joint names and frames with ``tf_prefix``); reused by a change of parameters.
    model: Any = field(default=None, repr=False, compare=False)
    #: Virtual walls (:class:`~joint_limits_qp.constraints.WallSpec`), from ``walls``.
    walls: Tuple = ()
    #: The payload (:class:`~joint_limits_qp.motion.model.Payload`), ``None`` without one.
    payload: Any = None
    #: The share of the effort limits the torque rows keep, ``None`` when they are off.
    torque_limits: Optional[float] = None
    #: Collision distances (:class:`~joint_limits_qp.constraints.CollisionSpec`), ``None`` off.
    collision: Any = None
    #: ``position`` or ``trajectory`` (:mod:`joint_limits_qp.streaming`).
    command_interface: str = 'position'
    #: The trajectory interface's latency margin, s.
    latency_margin: float = 0.004

    @property
    def dt(self) -> float:
        """The control period ``1 / rate``, s."""
        return 1.0 / self.rate

    def params_for(self, method: Optional[str] = None) -> Dict[str, float]:
        """Keyword parameters of ``method`` (default: the configured one) for ``limits.make``."""
        return dict(self.method_parameters[method or self.method])

    def with_limits(self, q_min=None, q_max=None) -> 'ControllerConfig':
        """A copy enforcing other position limits (e.g. the robot's own, to measure excursions)."""
        limits = JointLimits(
            q_min=self.limits.q_min if q_min is None else q_min,
            q_max=self.limits.q_max if q_max is None else q_max,
            dq_max=self.limits.dq_max, ddq_max=self.limits.ddq_max,
            dq_min=self.limits.dq_min, ddq_min=self.limits.ddq_min, names=self.joint_names,
            dddq_max=self.limits.dddq_max)
        values = dict(self.__dict__)
        values['limits'] = limits
        return ControllerConfig(**values)


@dataclass(frozen=True)
class FakeHardwareConfig:
    joint_names: Tuple[str, ...]
    initial_positions: np.ndarray
    rate: float
    noise_std: float
    latency_steps: int
    seed: int

    @property
    def dt(self) -> float:
        return 1.0 / self.rate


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


def _robot_model(node, v, names, model=None):
    """The robot: ``model`` (a description already parsed), else the ``urdf`` file's.

    Either way its joints and frames (``tf_prefix`` applied) must exist.
    """
    from .motion.model import RobotModel
    try:
        if model is not None:   # a RobotModel, or the pin.Model of a parsed description
            return RobotModel(getattr(model, 'model', model), joint_names=names,
                              base_frame=v['base_frame'], tool_frame=v['tool_frame'])
        return RobotModel.from_urdf(v['urdf'] or None, joint_names=names,
                                    base_frame=v['base_frame'], tool_frame=v['tool_frame'])
    except JointLimitsQPError as error:
        text = str(error)
        key = 'urdf' if 'URDF' in text else 'joint_names' if 'frame' not in text else (
            'base_frame' if f"frame {v['base_frame']!r}" in text else 'tool_frame')
        if key == 'joint_names' and v['tf_prefix']:
            text += f" (tf_prefix {v['tf_prefix']!r})"
        raise ConfigError(f'{node}: {key}: {text}') from None


def _urdf_defaults(node, v, names, model):
    """``robot_limits.q_min/q_max`` and ``limits.dq_max`` from the URDF where not given."""
    for key, values, what in (('robot_limits.q_min', model.q_min, 'lower position limit'),
                              ('robot_limits.q_max', model.q_max, 'upper position limit'),
                              ('limits.dq_max', model.dq_max, 'velocity limit')):
        if v[key]:
            continue
        bad = [name for name, value in zip(names, values, strict=True) if not (
            math.isfinite(float(value)) and (key != 'limits.dq_max' or value > 0.0))]
        if bad or (key.startswith('robot_limits') and np.any(model.q_min >= model.q_max)):
            raise ConfigError(
                f'{node}: {key}: the URDF gives no usable {what} for {bad or list(names)}; '
                'set the key')
        v[key] = [float(value) for value in values]


def _check_against_urdf(node, v, names, robot: JointLimits, limits: JointLimits, model):
    """The URDF's limits bound the configured ones.

    Limits in degrees (or deg/s) where radians are meant exceed the URDF's by a factor of 57.
    """
    def hint(value, bound):
        return ' (in degrees? limits are in rad and rad/s)' if abs(value) > 10.0 * abs(
            bound) else ''
    for i, name in enumerate(names):
        low, high = float(model.q_min[i]), float(model.q_max[i])
        if math.isfinite(low) and math.isfinite(high) and low < high:
            for key, value, bound, outside in (
                    ('robot_limits.q_min', robot.q_min[i], low, robot.q_min[i] < low - 1e-9),
                    ('robot_limits.q_max', robot.q_max[i], high, robot.q_max[i] > high + 1e-9)):
                if outside:
                    raise ConfigError(
                        f"{node}: {key} of {name!r} is {value:g} rad, beyond the URDF's "
                        f'position limits [{low:g}, {high:g}]{hint(value, bound)}')
        speed = float(model.dq_max[i])
        if math.isfinite(speed) and speed > 0.0 and limits.dq_max[i] > speed * (1.0 + 1e-9):
            raise ConfigError(
                f'{node}: limits.dq_max of {name!r} is {limits.dq_max[i]:g} rad/s, above the '
                f"URDF's velocity limit {speed:g}{hint(limits.dq_max[i], speed)}")
    return model


def _limit_keys(error, section):
    """The keys a :class:`JointLimits` error is about (its fields, as the file spells them)."""
    text = str(error)
    fields = [f for f in ('q_min', 'q_max', 'dq_max', 'ddq_max', 'dq_min', 'ddq_min', 'dddq_max')
              if f' {f} ' in f' {text.replace(":", " ").replace(",", " ")} ']
    keys = []
    for f in fields:
        key = f'{section}.{f}' if f.startswith('q_') else f'limits.{f.replace("_min", "_max")}'
        if key not in keys:
            keys.append(key)
    return '/'.join(keys) or section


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


def max_rate(limits: JointLimits) -> float:
    r"""The highest control rate at which the bounds still resolve the limits, Hz.

    The position bounds (26) and (36), ``2 / dt^2 (q_M - q - dt dq)``, carry the rounding of
    the position, ``eps |q|``, amplified by ``2 / dt^2``. Once that rounding reaches the
    smallest acceleration limit the bounds are noise: ``2 eps max|q| / dt^2 <= min |ddq|``, i.e.
    ``rate <= sqrt(min |ddq| / (2 eps max|q|))`` (4.2e7 Hz for the UR5e's limits).
    """
    largest_q = float(max(np.max(np.abs(limits.q_min)), np.max(np.abs(limits.q_max)), 1.0))
    smallest_ddq = float(min(np.min(limits.ddq_max), np.min(-limits.ddq_min)))
    return math.sqrt(smallest_ddq / (2.0 * EPS * largest_q))


def _check_numerics(node, rate, limits: JointLimits, model, gains: CartesianGains,
                    regularisation: Regularisation, spline: SplineParameters):
    """Refuse the values that overflow the step's arithmetic or make it meaningless.

    Every bound is derived in docs/faults.md ("Values that break the control step"); each
    message names the key, the value, the bound and the reason.
    """
    import inspect

    from .checks.reach import ReachCheck
    from .motion.qp import BoxQP

    dt = 1.0 / rate
    where = f'at {rate:g} Hz'
    # Eq. (32) closed through (1)-(2): per task direction e_{k+1} = A e_k with
    # A = [[1 - K dt^2 / 2, dt - D dt^2 / 2], [-K dt, 1 - D dt]]; det A = 1 - D dt + K dt^2 / 2,
    # tr A = 2 - D dt - K dt^2 / 2. Jury's conditions: D dt < 2 and K dt < 2 D (K dt^2 > 0
    # holds); with the paper's D = 2 sqrt(K) the first is K dt^2 < 1.
    stiffness, damping = gains.stiffness, gains.damping
    for i in range(stiffness.shape[0]):
        _above(node, 'gains.stiffness', stiffness[i], 1.0 / (dt * dt),
               f'K dt^2 must stay below 1 {where} for the discrete loop to be stable', i,
               strict=True)
        _above(node, 'gains.damping', damping[i], 2.0 / dt,
               f'D dt must stay below 2 {where} for the discrete loop to be stable', i,
               strict=True)
        if stiffness[i] > 0.0 and not damping[i] > 0.5 * stiffness[i] * dt:
            raise ConfigError(
                f'{node}: gains.damping[{i}] {damping[i]:g} is below '
                f'{0.5 * stiffness[i] * dt:.3g} '
                f'(K dt / 2 with K = {stiffness[i]:g} {where}: with less damping the discrete '
                'loop is unstable, its error growing by K dt^2 / 2 a step)')
    # The joint damping task ddq_p = -D_p dq: one step gives dq (1 - D_p dt); beyond D_p dt = 1
    # it reverses the velocity instead of damping it (and diverges beyond 2).
    _above(node, 'regularisation.posture_damping', regularisation.posture_damping, 1.0 / dt,
           f'1/dt {where}: ddq_p = -D_p dq would reverse the velocity within one step')

    reach = ReachCheck(model).radius
    weights = regularisation.task_weights
    # The regularisation is the small part of H = J^T W J + (lambda^2 + w) I: heavier than the
    # lightest task weight it outweighs the task wherever sigma <= 1 (bias (lambda^2 + w) /
    # (sigma^2 W), cartesian.py), and the arm hardly tracks.
    extra = regularisation.damping + regularisation.posture_weight   # lambda^2 + w, at most
    lightest = float(np.min(weights))
    if extra > lightest:
        raise ConfigError(
            f'{node}: regularisation.damping + regularisation.posture_weight {extra:g} is '
            'above the '
            f'lightest of regularisation.task_weights, {lightest:g} (the regularisation would '
            'outweigh the task)')
    # The QP stops at an absolute residual eps_abs on H x + g (infinity norm). A component of
    # H per unit acceleration sums n products of at most W_max (1 + 4 R^2) (the columns of J
    # are [z x (p - o); z] with |p - o| <= 2 R): its rounding must stay below eps_abs or the
    # solves stop converging (measured with the regularisation scaled alike: W = 1e4 solves
    # every step, 1e5 hits the iteration cap in 408 of 2500 steps, 1e6 in all: 3.8 ms steps).
    if math.isfinite(reach):
        eps_abs = inspect.signature(BoxQP.__init__).parameters['eps_abs'].default
        bound = eps_abs / (EPS * model.n * (1.0 + 4.0 * reach * reach))
        for i in range(weights.shape[0]):
            _above(node, 'regularisation.task_weights', weights[i], bound,
                   f"the rounding of H would exceed the QP's tolerance {eps_abs:g}; the "
                   'weights are relative: scale them, with regularisation.damping and '
                   'posture_weight, down', i)

    # Splines: the loop's time t = k dt must resolve a step until the spline ends, eps T < dt.
    longest = dt / EPS
    _above(node, 'trajectory.min_duration', spline.min_duration, longest,
           f'dt / eps {where}: past it t + dt rounds to t and the spline never ends')
    _below(node, 'trajectory.min_duration', spline.min_duration, dt,
           f'one control period {where}: a shorter spline is a step of the reference')
    if math.isfinite(reach):
        _below(node, 'trajectory.linear_speed', spline.linear_speed,
               QUINTIC_PEAK * 2.0 * reach / longest,
               f'the speed at which a move across the workspace ({2.0 * reach:.3g} m) would '
               f'take longer than dt / eps = {longest:.3g} s {where}')
    _below(node, 'trajectory.angular_speed', spline.angular_speed,
           QUINTIC_PEAK * math.pi / longest,
           f'the speed at which a half turn would take longer than dt / eps = {longest:.3g} s '
           f'{where}')


def _method_parameters(node, v, limits: JointLimits, rate: float, methods):
    """``{method: {name: value}}`` of ``methods``, each built once to validate it.

    ``cbf.alpha1..3`` of 0 stand for ``cbf.alpha``.
    """
    dt = 1.0 / rate
    method_parameters = {}
    for method in methods:
        params = {}
        for name in accepted_parameters(method):
            key = f'{method}.{name}'
            if key in v and not (key in _ZERO_IS_UNSET and v[key] == 0.0):
                params[name] = v[key]
        if params.get('p', 1.0) > 1.0 / EPS:
            # A horizon of more than 2^52 steps: the loop's time does not resolve p dt, and
            # the squares (ddq p dt)^2 of the bounds overflow from 1e154 on.
            raise ConfigError(f'{node}: {method}.p {params["p"]:g} is above {1.0 / EPS:.3g} '
                              '(1 / eps: a horizon of p dt is no longer resolved by the time)')
        try:
            # Limits refused below (an acceleration limit that never binds) may overflow the
            # constants of a method built here only to validate it.
            with np.errstate(over='ignore'):
                make(method, limits, dt, **params)
        except PreconditionError as error:
            # Only the configured method must fit the rate; switching to another one at run
            # time (set_method, ros2 param set) is refused then, by its constructor.
            if method == v['method']:
                raise ConfigError(
                    f'{node}: rate {rate:g} Hz is too low for method {method!r} with these '
                    f'limits (limits.ddq_max, limits.dq_max, limits.q_min/q_max): {error}'
                ) from None
        except JointLimitsQPError as error:
            named = [f'{method}.{name}' for name in params if str(error).startswith(f'{name} ')]
            key = f' ({named[0]})' if named else ''
            raise ConfigError(f'{node}: {method}.*: {error}{key}') from None
        method_parameters[method] = params
    return method_parameters


def _task_parts(node, v):
    """The gains, the regularisation and the spline parameters of the values ``v``."""
    try:
        gains = CartesianGains(v['gains.stiffness'], v['gains.damping'] or None)
        regularisation = Regularisation(
            v['regularisation.damping'], v['regularisation.posture_weight'],
            v['regularisation.posture_damping'], v['regularisation.task_weights'],
            v['regularisation.damping_min'], v['regularisation.posture_weight_min'],
            v['regularisation.manipulability_threshold'])
        spline = SplineParameters(v['trajectory.linear_speed'], v['trajectory.angular_speed'],
                                  v['trajectory.min_duration'])
    except JointLimitsQPError as error:
        text = str(error)
        if text.startswith(('linear_speed', 'angular_speed', 'min_duration')):
            text = 'trajectory.' + text
        raise ConfigError(f'{node}: {text}') from None
    return gains, regularisation, spline


def _controller(document, overrides, model=None) -> ControllerConfig:
    from .motion.model import prefixed

    node = 'controller'
    raw = _section(document, node, CONTROLLER_PARAMETERS, overrides, _wall_parameters)
    names = raw.get('joint_names', CONTROLLER_PARAMETERS['joint_names'].default)
    names = _check_type(node, 'joint_names', names, CONTROLLER_PARAMETERS['joint_names'])
    if not names or len(set(names)) != len(names):
        raise ConfigError(f'{node}: joint_names must be distinct and non-empty, got {names}')
    n = len(names)
    given = _fill(node, raw, CONTROLLER_PARAMETERS, n)
    wall_values = _fill(node, raw, _wall_parameters(node, raw), None)
    # The driver's tf_prefix on every joint and frame name, once, here; the URDF's limits where
    # the file has none. ``parameters`` keeps the values as given.
    v = dict(given)
    names = list(prefixed(v['tf_prefix'], names))
    v['base_frame'], v['tool_frame'] = prefixed(v['tf_prefix'], (v['base_frame'],
                                                                 v['tool_frame']))
    model = _robot_model(node, v, names, model)
    _urdf_defaults(node, v, names, model)
    rate = _positive(node, 'rate', v['rate'])
    if rate < 1.0:
        raise ConfigError(f'{node}: rate must be >= 1 Hz, got {rate!r} (the rate is in Hz, '
                          'not the period in s)')
    if v['method'] not in METHODS:
        raise ConfigError(
            f'{node}: method {v["method"]!r} is not one of {", ".join(METHODS)}'
            f'{_suggest(v["method"], METHODS)}')
    try:
        robot = JointLimits(q_min=v['robot_limits.q_min'], q_max=v['robot_limits.q_max'],
                            dq_max=v['limits.dq_max'], ddq_max=v['limits.ddq_max'], names=names)
    except JointLimitsQPError as error:
        raise ConfigError(f'{node}: {_limit_keys(error, "robot_limits")}: {error}') from None
    try:
        limits = JointLimits(q_min=v['limits.q_min'], q_max=v['limits.q_max'],
                             dq_max=v['limits.dq_max'], ddq_max=v['limits.ddq_max'], names=names,
                             dddq_max=v['limits.dddq_max'] or None)
    except JointLimitsQPError as error:
        raise ConfigError(f'{node}: {_limit_keys(error, "limits")}: {error}') from None
    if v['method'] == 'viability_jerk' and limits.dddq_max is None:
        raise ConfigError(f'{node}: method viability_jerk needs limits.dddq_max (the jerk '
                          'limits, rad/s^3, one per joint), which is empty')
    for i, name in enumerate(names):
        if limits.q_min[i] < robot.q_min[i] or limits.q_max[i] > robot.q_max[i]:
            raise ConfigError(
                f'{node}: limits.q_min/limits.q_max of {name!r} '
                f'[{limits.q_min[i]:g}, {limits.q_max[i]:g}] must lie within '
                f'robot_limits.q_min/robot_limits.q_max [{robot.q_min[i]:g}, {robot.q_max[i]:g}]')
    _check_against_urdf(node, v, names, robot, limits, model)
    highest = max_rate(limits)
    if rate > highest:
        raise ConfigError(
            f'{node}: rate {rate:g} is above {highest:.3g} Hz, the highest at which the '
            'position bounds (26)/(36) resolve limits.ddq_max (smallest '
            f'{min(np.min(limits.ddq_max), np.min(-limits.ddq_min)):g} rad/s^2): beyond it the '
            'rounding of the positions, amplified by 2 / dt^2, exceeds it')
    dt = 1.0 / rate
    method_parameters = _method_parameters(node, v, limits, rate, METHODS)
    # An acceleration limit above (dq_max - dq_min) / dt never binds (one step of it crosses
    # the whole velocity range, and (3) is tighter), and its square overflows the constants
    # of (25)/(27) at 1e300.
    never_binds = (limits.dq_max - limits.dq_min) / dt
    for i, name in enumerate(names):
        for value in (limits.ddq_max[i], -limits.ddq_min[i]):
            if value > never_binds[i]:
                raise ConfigError(
                    f'{node}: limits.ddq_max of {name!r} {value:g} is above '
                    f'{never_binds[i]:.4g} rad/s^2 ((limits.dq_max - dq_min) / dt at {rate:g} '
                    'Hz: one step of it would cross the whole velocity range, so it never '
                    'binds)')
    if limits.dddq_max is not None:
        # One step's change of acceleration, dddq_max dt, must be resolved next to ddq_max
        # (a larger jerk limit than (ddq_max - ddq_min) / dt merely never binds).
        for i, name in enumerate(names):
            _below(node, 'limits.dddq_max', limits.dddq_max[i],
                   EPS * max(limits.ddq_max[i], -limits.ddq_min[i]) / dt,
                   f'eps ddq_max / dt at {rate:g} Hz: one step of it would not change the '
                   'acceleration', index=name)
    gains, regularisation, spline = _task_parts(node, v)
    _check_numerics(node, rate, limits, model, gains, regularisation, spline)
    for key in ('goal.position_tolerance', 'goal.orientation_tolerance',
                'state.resync_threshold', 'state.timeout'):
        _positive(node, key, v[key])
    payload, model = _payload(node, v, model)
    scale = v['torque_limits.scale']
    if not (0.0 < scale <= 1.0):
        raise ConfigError(f'{node}: torque_limits.scale must be in (0, 1], got {scale!r}')
    if payload is not None or v['torque_limits.enabled']:
        # Without either, limits.ddq_max is checked against the bare arm's effort limits by
        # the tests (its range alone is bounded above, by _check_numerics' reasoning).
        _check_acceleration_torques(node, model, limits,
                                    scale if v['torque_limits.enabled'] else 1.0)
    walls = _walls(node, wall_values, model, limits, dt, v['tf_prefix'])
    collision = _collision(node, v, model, dt)
    interface = v['command_interface']
    if interface not in COMMAND_INTERFACES:
        raise ConfigError(f'{node}: command_interface must be one of '
                          f'{", ".join(COMMAND_INTERFACES)}, got {interface!r}'
                          f'{_suggest(interface, COMMAND_INTERFACES)}')
    margin = v['command.latency_margin']
    if not 0.0 <= margin <= 1.0:
        raise ConfigError(f'{node}: command.latency_margin must be in [0, 1] s, got {margin!r}')
    return ControllerConfig(
        joint_names=tuple(names), urdf=v['urdf'], base_frame=v['base_frame'],
        tool_frame=v['tool_frame'], rate=rate, method=v['method'],
        method_parameters=method_parameters, limits=limits, robot_q_min=robot.q_min,
        robot_q_max=robot.q_max, gains=gains, regularisation=regularisation, spline=spline,
        position_tolerance=v['goal.position_tolerance'],
        orientation_tolerance=v['goal.orientation_tolerance'],
        resync_threshold=v['state.resync_threshold'], joint_state_timeout=v['state.timeout'],
        parameters={**given, **wall_values}, model=model, walls=walls, payload=payload,
        torque_limits=scale if v['torque_limits.enabled'] else None, collision=collision,
        command_interface=interface, latency_margin=margin)


def _collision(node, v, model, dt):
    """The configured collision distances (``None`` when off), built once to validate them.

    The collision model's links are named without ``tf_prefix``, like ``joint_names``.
    """
    if not v['collision.enabled']:
        return None
    from .constraints import CollisionSpec
    spec = CollisionSpec(model=v['collision.model'], obstacles=tuple(v['collision.obstacles']),
                         min_distance=v['collision.min_distance'],
                         detection=v['collision.detection_distance'],
                         braking=v['collision.braking'], method=v['collision.method'],
                         margin=v['collision.margin'], tf_prefix=v['tf_prefix'])
    try:
        spec.build(model, dt)
    except JointLimitsQPError as error:
        hint = f" (tf_prefix {v['tf_prefix']!r})" if 'not a frame' in str(error) else ''
        raise ConfigError(f'{node}: collision.*: {error}{hint}') from None
    return spec


def _payload(node, v, model):
    """The configured payload (``None`` for 0 kg) and the model carrying it."""
    from .motion.model import Payload, RobotModel
    inertia = v['payload.inertia'] if any(v['payload.inertia']) else None   # zeros: a point
    if v['payload.mass'] == 0.0 and inertia is None:
        return None, model
    try:
        payload = Payload(v['payload.mass'], v['payload.center_of_mass'], inertia).validated()
        return payload, RobotModel(model.model, model.joint_names, model.base_frame,
                                   model.tool_frame, payload)
    except JointLimitsQPError as error:
        raise ConfigError(f'{node}: {error}') from None


#: Configurations the acceleration limits are checked over (seeded), besides the zero and the
#: stretched ones: the torque each joint needs with every joint at an acceleration limit.
ACCELERATION_CHECK_SAMPLES = 300
_checked_accelerations: Dict[tuple, Optional[str]] = {}


def _check_acceleration_torques(node, model, limits: JointLimits, scale):
    """The joints can deliver the acceleration limits with the payload (at rest, every sign).

    The configuration's check of ``limits.ddq_max`` against the URDF's effort limits
    (:func:`~joint_limits_qp.constraints.check_acceleration_limits`), cached by its inputs.
    """
    from .constraints import check_acceleration_limits
    payload = model.payload
    key = (str(model.model.name), model.joint_names, model.tool_frame,
           tuple(limits.ddq_min), tuple(limits.ddq_max), tuple(limits.q_min),
           tuple(limits.q_max), tuple(model.effort_max), scale,
           None if payload is None else (payload.mass, tuple(payload.center_of_mass),
                                         None if payload.inertia is None
                                         else tuple(payload.inertia)))
    if key not in _checked_accelerations:
        try:
            check_acceleration_limits(model, limits.ddq_min, limits.ddq_max, limits.q_min,
                                      limits.q_max, scale, samples=ACCELERATION_CHECK_SAMPLES)
            _checked_accelerations[key] = None
        except JointLimitsQPError as error:
            _checked_accelerations[key] = str(error)
    message = _checked_accelerations[key]
    if message is not None:
        raise ConfigError(f'{node}: limits.ddq_max with payload.mass, payload.center_of_mass, '
                          f'payload.inertia and torque_limits.scale: {message}')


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


#: Configurations the braking of a wall is checked over (seeded, like the RNEA check).
WALL_CHECK_SAMPLES = 1500


def _walls(node, v, model, limits: JointLimits, dt, tf_prefix='', checked=None) -> Tuple:
    """The configured walls, built for the model and checked: the joints can brake them.

    The points' frames are given without ``tf_prefix``, like ``tool_frame``. ``checked``: the
    names whose braking is checked (default all; a run-time change checks the walls it
    changed, the others were checked when they were set).
    """
    from .constraints import check_braking, WallSpec
    from .errors import InvalidParameterError
    from .motion.model import prefixed
    if len(set(v['walls'])) != len(v['walls']):
        raise ConfigError(f'{node}: walls must be distinct names, got {v["walls"]}')
    walls = []
    for name in v['walls']:
        key = f'wall.{name}.'
        normal = v[key + 'normal']
        if len(normal) != 3:
            raise ConfigError(f'{node}: {key}normal needs 3 values, got {len(normal)}')
        points = list(prefixed(tf_prefix, v[key + 'points'])) or [model.tool_frame]
        offsets = v[key + 'point_offsets']
        if offsets and len(offsets) != 3 * len(points):
            raise ConfigError(f'{node}: {key}point_offsets needs 3 values per point '
                              f'({3 * len(points)}), got {len(offsets)}')
        if offsets:
            points = [(frame, offsets[3 * i:3 * i + 3]) for i, frame in enumerate(points)]
        spec = WallSpec(name, tuple(normal), v[key + 'offset'], tuple(points),
                        v[key + 'braking'], v[key + 'method'], v[key + 'margin'])
        try:
            wall = spec.build(model, dt)
            if checked is None or name in checked:
                check_braking(wall, limits.ddq_min, limits.ddq_max, limits.q_min, limits.q_max,
                              samples=WALL_CHECK_SAMPLES)
        except InvalidParameterError as error:
            raise ConfigError(f'{node}: {key}*: {error}') from None
        walls.append(spec)
    return tuple(walls)


def config_from_parameters(parameters: Dict[str, Any], model=None) -> ControllerConfig:
    """Validate a ``controller`` parameter dictionary (the keys of the file's section).

    What the ROS node uses to check a whole parameter set without a file.

    Args:
        parameters: the section's keys and values.
        model: a :class:`~joint_limits_qp.motion.model.RobotModel` or ``pin.Model`` of the robot's
            description (the ``robot_description`` topic's, or a previous configuration's
            ``model``): used
            instead of parsing ``urdf`` (its joints and frames are looked up again, with
            ``tf_prefix``).

    Raises:
        ConfigError: as :func:`load_config`, naming the key.
    """
    return _controller({'controller': {'ros__parameters': dict(parameters)}}, {}, model)


#: Sections whose keys a running controller changes in place (:func:`update_config`);
#: ``walls`` with the ``wall.NAME.*`` keys (:func:`is_wall_key`) too.
RUNTIME_SECTIONS = frozenset(set(METHODS) | {'gains', 'regularisation', 'trajectory', 'goal',
                                             'state', 'walls', 'wall'})
#: Keys fixed once configured: the robot, its frames, the rate and the limits (the model, the
#: bounds and the timer are built for them).
FIXED_KEYS = frozenset(('joint_names', 'urdf', 'tf_prefix', 'base_frame', 'tool_frame', 'rate',
                        'limits.q_min', 'limits.q_max', 'limits.dq_max', 'limits.ddq_max',
                        'robot_limits.q_min', 'robot_limits.q_max', 'limits.dddq_max',
                        'payload.mass', 'payload.center_of_mass', 'payload.inertia',
                        'torque_limits.enabled', 'torque_limits.scale', 'collision.enabled',
                        'collision.model', 'collision.obstacles', 'collision.min_distance',
                        'collision.detection_distance', 'collision.braking', 'collision.method',
                        'collision.margin', 'command_interface', 'command.latency_margin'))


def is_wall_key(key: str) -> bool:
    """``walls`` or a ``wall.NAME.*`` key (the walls' keys are not in the fixed table)."""
    return key == 'walls' or key.startswith('wall.')


def wall_name(key: str) -> Optional[str]:
    """The ``NAME`` of a ``wall.NAME.KEY`` key (``None`` for another key)."""
    if not key.startswith('wall.') or key.count('.') < 2:
        return None
    return key[len('wall.'):key.rindex('.')]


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
    for key in ('goal.position_tolerance', 'goal.orientation_tolerance',
                'state.resync_threshold', 'state.timeout'):
        if key in changes:
            _positive(node, key, v[key])
    return dataclasses.replace(
        config, method=v['method'], method_parameters=method_parameters, gains=gains,
        regularisation=regularisation, spline=spline,
        position_tolerance=v['goal.position_tolerance'],
        orientation_tolerance=v['goal.orientation_tolerance'],
        resync_threshold=v['state.resync_threshold'], joint_state_timeout=v['state.timeout'],
        parameters=v, walls=walls)


def load_config(path=None, overrides: Optional[Sequence] = None) -> ControllerConfig:
    """Read and validate the ``controller`` section of a parameter file.

    Args:
        path: the YAML file (default ``config/ur5e.yaml``).
        overrides: ``'KEY=VALUE'`` strings (see :func:`parse_override`) or
            ``(section, key, value)`` tuples, applied over the file.

    Raises:
        ConfigError: the file cannot be read or a value is invalid; the message names the key.
    """
    return _controller(_read_file(path), _group_overrides(overrides))


def _urdf_model(**frames):
    """The package's robot model (the one the fake hardware simulates), or ``None``."""
    from .motion.model import RobotModel
    try:
        return RobotModel.from_urdf(None, **frames)
    except JointLimitsQPError:
        return None


def _check_fake_hardware_against_urdf(node, names, v):
    """The fake hardware's start, noise and rate within what the simulated arm can be.

    Against the package's URDF (skipped for joints it does not have): the initial positions
    within its position limits; the noise below the narrowest position range (noise as wide
    as a joint's range is no measurement of it, and 1e154 rad of it overflows the bounds);
    the rate below ``min dq_max / (eps max|q|)``: the reported velocity is one step's position
    change, ``(q_cmd - q) / dt``, whose rounding ``eps |q| / dt`` would reach the velocity limit
    (2.2e15 Hz for the UR5e).
    """
    model = _urdf_model(joint_names=names)
    if model is None:
        return
    low, high = np.asarray(model.q_min, dtype=float), np.asarray(model.q_max, dtype=float)
    limited = np.isfinite(low) & np.isfinite(high) & (low < high)
    q0 = np.asarray(v['initial_positions'], dtype=float)
    for i, name in enumerate(names):
        if limited[i] and not low[i] <= q0[i] <= high[i]:
            raise ConfigError(
                f"{node}: initial_positions of {name!r} is {q0[i]:g} rad, outside the URDF's "
                f'position limits [{low[i]:g}, {high[i]:g}]')
    if limited.any():
        narrowest = float(np.min((high - low)[limited]))
        _above(node, 'noise_std', v['noise_std'], narrowest,
               "the narrowest of the URDF's position ranges: such noise is no measurement")
        speed = np.asarray(model.dq_max, dtype=float)
        speed = speed[np.isfinite(speed) & (speed > 0.0)]
        largest_q = float(max(np.max(np.abs(low[limited])), np.max(np.abs(high[limited]))))
        if speed.size:
            highest = float(np.min(speed)) / (EPS * largest_q)
            _above(node, 'rate', v['rate'], highest,
                   'beyond it the velocity reported from one step, (q_cmd - q) / dt, '
                   'is rounding as large as the velocity limit')


def load_fake_hardware_config(path=None, overrides=None) -> FakeHardwareConfig:
    """Read and validate the ``fake_hardware`` section.

    Raises:
        ConfigError: as :func:`load_config`.
    """
    node = 'fake_hardware'
    grouped = _group_overrides(overrides)
    return _fake_hardware(_section(_read_file(path), node, FAKE_HARDWARE_PARAMETERS, grouped))


def fake_hardware_from_parameters(parameters: Mapping[str, Any]) -> FakeHardwareConfig:
    """Validate a ``fake_hardware`` parameter dictionary (the ROS node's), as the file's.

    Raises:
        ConfigError: as :func:`load_fake_hardware_config`, naming the key.
    """
    return _fake_hardware(_section({'fake_hardware': {'ros__parameters': dict(parameters)}},
                                   'fake_hardware', FAKE_HARDWARE_PARAMETERS, {}))


def _fake_hardware(raw) -> FakeHardwareConfig:
    node = 'fake_hardware'
    names = _check_type(node, 'joint_names',
                        raw.get('joint_names', FAKE_HARDWARE_PARAMETERS['joint_names'].default),
                        FAKE_HARDWARE_PARAMETERS['joint_names'])
    v = _fill(node, raw, FAKE_HARDWARE_PARAMETERS, len(names))
    _positive(node, 'rate', v['rate'])
    if v['rate'] < 1.0:
        raise ConfigError(f'{node}: rate must be >= 1 Hz, got {v["rate"]!r} (the rate is in '
                          'Hz, not the period in s)')
    _positive(node, 'noise_std', v['noise_std'], allow_zero=True)
    if v['latency_steps'] < 0:
        raise ConfigError(f'{node}: latency_steps must be >= 0, got {v["latency_steps"]}')
    _check_fake_hardware_against_urdf(node, names, v)
    return FakeHardwareConfig(tuple(names), np.array(v['initial_positions']), v['rate'],
                              v['noise_std'], v['latency_steps'], v['seed'])


def _check_task_reach(node, frame_id, waypoints):
    """Every goal position within the reach of the package's arm (in ``frame_id``).

    The sphere of :class:`~joint_limits_qp.checks.reach.ReachCheck` (1.04 m around the UR5e's
    shoulder): a goal beyond it can never be reached, and one at 1e300 m makes the spline's
    duration, and the command, overflow.
    """
    from .checks.reach import ReachCheck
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


def waypoint_parameters(names) -> Dict[str, Parameter]:
    """The table entries ``NAME.position`` and ``NAME.orientation`` of each waypoint."""
    table = {}
    for name in names:
        table[f'{name}.position'] = Parameter('double[]', None, f'{name}: x y z, m')
        table[f'{name}.orientation'] = Parameter(
            'double[]', None, f'{name}: unit quaternion x y z w')
    return table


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


__all__ = ['CONTROLLER_PARAMETERS', 'ControllerConfig', 'FIXED_KEYS', 'RUNTIME_SECTIONS',
           'update_config', 'is_wall_key', 'wall_name', 'wall_parameters', 'check_wall_value',
           'config_from_parameters', 'fake_hardware_from_parameters',
           'task_from_parameters', 'waypoint_parameters', 'FAKE_HARDWARE_PARAMETERS',
           'FakeHardwareConfig', 'Parameter', 'TASK_PARAMETERS', 'TaskConfig', 'Waypoint',
           'default_config_path', 'load_config', 'load_fake_hardware_config',
           'load_task_config', 'parse_override']
