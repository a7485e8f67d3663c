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

"""The controller section: validated against the URDF and the rate, into a ControllerConfig."""

from dataclasses import dataclass, field
import math
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from .reading import (
    _above,
    _below,
    _check_type,
    _fill,
    _group_overrides,
    _positive,
    _read_file,
    _section,
    _suggest,
    _wall_parameters,
)
from .schema import _ZERO_IS_UNSET, CONTROLLER_PARAMETERS, EPS
from ..errors import ConfigError, JointLimitsQPError, PreconditionError
from ..limits import accepted_parameters, JointLimits, make, METHODS
from ..motion.cartesian import CartesianGains, Regularisation
from ..motion.trajectory import QUINTIC_PEAK, SplineParameters
from ..streaming import COMMAND_INTERFACES
from ..teleop.twist import TwistParameters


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
    twist: TwistParameters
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


def _robot_model(node, v, names, model=None):
    """The robot: ``model`` (a description already parsed), else the ``urdf`` file's.

    Either way its joints and frames (``tf_prefix`` applied) must exist.
    """
    from ..motion.model import RobotModel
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

    from ..checks.reach import ReachCheck
    from ..motion.qp import BoxQP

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


def _twist(node, v) -> TwistParameters:
    """The twist stream's limits of the values ``v`` (``twist.*``)."""
    try:
        return TwistParameters(v['twist.max_linear_speed'], v['twist.max_angular_speed'],
                               v['twist.max_linear_acceleration'],
                               v['twist.max_angular_acceleration'], v['twist.timeout'])
    except JointLimitsQPError as error:
        raise ConfigError(f'{node}: {error}') from None


def _controller(document, overrides, model=None) -> ControllerConfig:
    from ..motion.model import prefixed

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
        twist=_twist(node, v),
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
    from ..constraints import CollisionSpec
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
    from ..motion.model import Payload, RobotModel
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
    from ..constraints import check_acceleration_limits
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


#: Configurations the braking of a wall is checked over (seeded, like the RNEA check).
WALL_CHECK_SAMPLES = 1500


def _walls(node, v, model, limits: JointLimits, dt, tf_prefix='', checked=None) -> Tuple:
    """The configured walls, built for the model and checked: the joints can brake them.

    The points' frames are given without ``tf_prefix``, like ``tool_frame``. ``checked``: the
    names whose braking is checked (default all; a run-time change checks the walls it
    changed, the others were checked when they were set).
    """
    from ..constraints import check_braking, WallSpec
    from ..errors import InvalidParameterError
    from ..motion.model import prefixed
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


__all__ = ['ACCELERATION_CHECK_SAMPLES', 'ControllerConfig', 'WALL_CHECK_SAMPLES',
           'config_from_parameters', 'load_config', 'max_rate']
