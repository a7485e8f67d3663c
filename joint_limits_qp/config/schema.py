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

"""Every parameter of the configuration: its type, default and meaning, by section."""

from typing import Any, Dict, NamedTuple, Optional

import numpy as np

from ..limits import METHODS
from ..motion.trajectory import SplineParameters
from ..teleop.twist import TwistParameters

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
    'twist.max_linear_speed': Parameter('double', TwistParameters.max_linear_speed,
                                        'fastest twist command, m/s (faster: refused)'),
    'twist.max_angular_speed': Parameter('double', TwistParameters.max_angular_speed,
                                         'fastest twist command, rad/s (faster: refused)'),
    'twist.max_linear_acceleration': Parameter(
        'double', TwistParameters.max_linear_acceleration,
        "the twist reference's linear acceleration bound, m/s^2 (a step becomes a ramp)"),
    'twist.max_angular_acceleration': Parameter(
        'double', TwistParameters.max_angular_acceleration,
        "the twist reference's angular acceleration bound, rad/s^2"),
    'twist.timeout': Parameter('double', TwistParameters.timeout,
                               's after which a twist command is stale: the reference ramps to '
                               'rest'),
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


#: Sections whose keys a running controller changes in place (:func:`update_config`);
#: ``walls`` with the ``wall.NAME.*`` keys (:func:`is_wall_key`) too.
RUNTIME_SECTIONS = frozenset(set(METHODS) | {'gains', 'regularisation', 'trajectory', 'twist',
                                             'goal', 'state', 'walls', 'wall'})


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


def waypoint_parameters(names) -> Dict[str, Parameter]:
    """The table entries ``NAME.position`` and ``NAME.orientation`` of each waypoint."""
    table = {}
    for name in names:
        table[f'{name}.position'] = Parameter('double[]', None, f'{name}: x y z, m')
        table[f'{name}.orientation'] = Parameter(
            'double[]', None, f'{name}: unit quaternion x y z w')
    return table


__all__ = ['CONTROLLER_PARAMETERS', 'EPS', 'FAKE_HARDWARE_PARAMETERS', 'FIXED_KEYS', 'Parameter',
           'RUNTIME_SECTIONS', 'TASK_PARAMETERS', 'is_wall_key', 'wall_name',
           'waypoint_parameters']
