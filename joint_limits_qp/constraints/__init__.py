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

"""Constraints of the Cartesian QP beyond the joint bounds: one small class each.

Each :class:`~joint_limits_qp.constraints.base.Constraint` gives rows ``l <= C ddq <= u`` of the
QP (:class:`~joint_limits_qp.motion.qp.RowQP`) at each step, with a typed result
(:class:`~joint_limits_qp.constraints.base.ConstraintRows`); constructors validate and raise
:class:`~joint_limits_qp.errors.InvalidParameterError`.

- :class:`~joint_limits_qp.constraints.wall.VirtualWall`: a half-space ``n . p <= d`` kept by
  points on the robot, with the invariance or viability construction along ``n``;
- :class:`~joint_limits_qp.constraints.torque.TorqueLimits`: ``tau_min <= M ddq + h <= tau_max``;
- :class:`~joint_limits_qp.constraints.collision.CollisionDistance`: distances ``d >= d_min``
  between capsules on the links and obstacles (coal), the same construction along ``d``.
"""

from .base import Constraint, ConstraintRows
from .collision import (
    CollisionDistance,
    CollisionGeometry,
    CollisionSpec,
    load_collision_model,
    parse_collision_model,
)
from .torque import (
    acceleration_torques,
    AccelerationTorques,
    check_acceleration_limits,
    joint_space_dynamics,
    TorqueLimits,
)
from .wall import (
    braking_capacity,
    BrakingCapacity,
    check_braking,
    VirtualWall,
    wall_acceleration_bound,
    WALL_METHODS,
    wall_viable,
    WallPoint,
    WallSpec,
)

__all__ = ['CollisionDistance', 'CollisionGeometry', 'CollisionSpec', 'load_collision_model',
           'parse_collision_model',
           'AccelerationTorques', 'BrakingCapacity', 'Constraint', 'ConstraintRows',
           'TorqueLimits', 'VirtualWall', 'WALL_METHODS', 'acceleration_torques',
           'check_acceleration_limits', 'joint_space_dynamics',
           'WallPoint', 'WallSpec', 'braking_capacity', 'check_braking', 'wall_acceleration_bound',
           'wall_viable']
