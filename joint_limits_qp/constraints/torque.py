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

r"""Joint torque limits as rows of the Cartesian QP, and the check of the acceleration limits.

The joint torques of an acceleration ``\ddot q`` at the state ``(q, \dot q)`` are

.. math::

    \tau = M(q)\,\ddot q + h(q, \dot q)

(pinocchio's ``crba`` for the joint-space inertia ``M`` and ``nonLinearEffects`` for the
Coriolis, centrifugal and gravity terms ``h``, of the model with its payload,
:class:`~joint_limits_qp.motion.model.Payload`). :class:`TorqueLimits` keeps
``\tau_{min} \le \tau \le \tau_{max}`` as ``n`` two-sided rows
``\tau_{min} - h \le M \ddot q \le \tau_{max} - h``, with ``\tau_{max} = -\tau_{min}`` the URDF's
effort limits times ``scale`` (<= 1 tightens them). The rows are soft like every row
(:class:`~joint_limits_qp.motion.qp.RowQP`): where the torques the joint bounds need (braking
before a position limit) exceed the limits, the joint bounds win and the overrun is the row's
slack, reported in N m.

:func:`acceleration_torques` is the configuration's check of the acceleration limits: at rest,
every joint at its acceleration limit at once with every sign combination, over sampled
configurations and the stretched arm, the torque each joint needs;
:func:`check_acceleration_limits` refuses limits that need more than a joint's (tightened)
effort limit, naming the joint, the torque and the configuration. With the payload in the
model this is the check the payload must pass; it is what keeps the torque rows' slack unused
on a task at moderate speed (the Coriolis terms at speed are not in it: those are what the
slack reports).
"""

import itertools
import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .base import Constraint, ConstraintRows
from ..errors import InvalidParameterError


def joint_space_dynamics(robot, q, dq, data=None):
    """``(M, h)`` at ``(q, dq)`` in the controller's joint order.

    Its own pinocchio pass, on ``data`` (default the model's: then the step's kinematics in it
    are overwritten, which :meth:`RobotModel.point_kinematics` reads).
    """
    data = robot.data if data is None else data
    qm, dqm = robot._to_model(q), robot._to_model(dq)
    M = pin.crba(robot.model, data, qm)
    # crba fills the upper triangle (the bindings may mirror it; this does not rely on it).
    M = np.triu(M)
    M += np.triu(M, 1).T
    h = np.array(pin.nonLinearEffects(robot.model, data, qm, dqm))
    if not robot._identity_order:
        index = robot._index
        M = M[np.ix_(index, index)]
        h = h[index]
    return M, h


class TorqueLimits(Constraint):
    r"""``\tau_{min} \le M(q) \ddot q + h(q, \dot q) \le \tau_{max}``, one row per joint.

    Args:
        model: the :class:`~joint_limits_qp.motion.model.RobotModel` (with its payload).
        scale: the share of the URDF's effort limits enforced, in (0, 1].
        name: the constraint's name in reports.

    Raises:
        InvalidParameterError: a scale outside (0, 1], or a model without finite positive
            effort limits.
    """

    #: Two-sided rows (a lower and an upper torque).
    two_sided = True

    def __init__(self, model, scale=1.0, name='torque'):
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (
                math.isfinite(scale) and 0.0 < scale <= 1.0):
            raise InvalidParameterError(f'torque limit scale must be in (0, 1], got {scale!r}')
        effort = np.asarray(model.effort_max, dtype=float)
        bad = np.flatnonzero(~(np.isfinite(effort) & (effort > 0.0)))
        if bad.size:
            raise InvalidParameterError(
                f'joint {model.joint_names[bad[0]]!r} has effort limit {effort[bad[0]]!r} in '
                'the URDF: torque limits need finite positive ones')
        self.model = model
        self.name = name
        self.scale = float(scale)
        self.n_rows = model.n
        self.tau_max = self.scale * effort
        self.tau_max.setflags(write=False)
        self.labels = tuple(f'{name}/{joint}' for joint in model.joint_names)
        self._viable = np.ones(model.n, dtype=bool)
        # Its own pinocchio data: the step's forward pass stays intact for the other rows.
        self._data = model.model.createData()

    def rows(self, q, dq, kinematics) -> ConstraintRows:
        """``tau_min - h <= M ddq <= tau_max - h``; the margin is the torque left at rest."""
        M, h = joint_space_dynamics(self.model, q, dq, self._data)
        upper = self.tau_max - h
        lower = -self.tau_max - h
        return ConstraintRows(self.name, self.labels, M, lower, upper,
                              np.minimum(upper, -lower), self._viable)


class AccelerationTorques(NamedTuple):
    """The worst case of :func:`acceleration_torques` per joint.

    Attributes:
        torque: the largest ``|tau|`` (N m) per joint.
        q: the configuration where each joint's largest torque occurs.
    """

    torque: np.ndarray
    q: np.ndarray


def acceleration_torques(model, ddq_min, ddq_max, q_min, q_max, samples=1500,
                         seed=0) -> AccelerationTorques:
    r"""The largest torque each joint needs at rest with every joint at an acceleration limit.

    ``\tau = M(q) \ddot q + g(q)`` over every ``\ddot q`` with ``\ddot q_i \in \{ddq_{m,i},
    ddq_{M,i}\}`` (the extremes of the box, where ``|\tau_i|`` is largest: it is linear in
    ``\ddot q``), at ``samples`` uniform configurations within ``[q_min, q_max]`` (seeded),
    the zero configuration and the stretched arm (``q_2 = -pi / 2``, the rest 0; clipped into the
    limits).
    """
    robot = model
    n = robot.n
    rng = np.random.default_rng(seed)
    q_min = np.asarray(q_min, dtype=float)
    q_max = np.asarray(q_max, dtype=float)
    stretched = np.zeros(n)
    if n > 1:
        stretched[1] = -math.pi / 2
    configurations = np.vstack([np.clip(np.zeros(n), q_min, q_max),
                                np.clip(stretched, q_min, q_max),
                                rng.uniform(q_min, q_max, size=(int(samples), n))])
    corners = np.array(list(itertools.product((0, 1), repeat=n)), dtype=bool).T   # (n, 2^n)
    accelerations = np.where(corners, np.asarray(ddq_max, float)[:, None],
                             np.asarray(ddq_min, float)[:, None])
    worst = np.zeros(n)
    where = np.zeros((n, n))
    zero = np.zeros(n)
    for q in configurations:
        M, g = joint_space_dynamics(robot, q, zero)
        tau = np.abs(M.dot(accelerations) + g[:, None]).max(axis=1)
        larger = tau > worst
        worst = np.where(larger, tau, worst)
        where[larger] = q
    return AccelerationTorques(worst, where)


def check_acceleration_limits(model, ddq_min, ddq_max, q_min, q_max, scale=1.0, samples=1500,
                              seed=0) -> AccelerationTorques:
    """:func:`acceleration_torques`, refusing what a joint cannot deliver.

    Raises:
        InvalidParameterError: the first joint whose torque exceeds ``scale`` times its
            effort limit, with the torque, the limit and the configuration.
    """
    worst = acceleration_torques(model, ddq_min, ddq_max, q_min, q_max, samples, seed)
    limit = scale * np.asarray(model.effort_max, dtype=float)
    payload = getattr(model, 'payload', None)
    for i, joint in enumerate(model.joint_names):
        if worst.torque[i] > limit[i]:
            tightened = f" ({scale:g} x the URDF's)" if scale != 1.0 else ''
            carrying = f' with a payload of {payload.mass:g} kg' if payload is not None else ''
            raise InvalidParameterError(
                f'joint {joint!r} needs {worst.torque[i]:.4g} N m at its acceleration limits '
                f'(every joint at ddq_min or ddq_max, at rest{carrying}) at q = '
                f'{np.round(worst.q[i], 4).tolist()}, above its effort limit '
                f'{limit[i]:.4g} N m{tightened}')
    return worst


__all__ = ['AccelerationTorques', 'TorqueLimits', 'acceleration_torques',
           'check_acceleration_limits', 'joint_space_dynamics']
