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

r"""The Cartesian QP of Section 4 of Testa et al. (HFR 2023): eq. (31) with the reference (32).

.. math::

    \min_{\ddot q}\ \|J\ddot q + \dot J\dot q - \ddot x_r\|_W^2
        + \lambda^2\|\ddot q\|^2 + w\,\|\ddot q - \ddot q_p\|^2
    \quad\text{s.t.}\quad b_l \le \ddot q \le b_u \qquad (31)

with the bounds ``b_l, b_u`` of the selected method (:func:`joint_limits_qp.limits.make`) and

.. math::

    \ddot x_r = \ddot x_{traj} + K (x_d \ominus x) + D (\dot x_{traj} - \dot x),
    \qquad \dot x = J\dot q \qquad (32)

which for a fixed goal (``\dot x_{traj} = \ddot x_{traj} = 0``) is the paper's
``K (x_d - x) - D \dot x``. ``x_d \ominus x`` is the translation difference ``p_d - p`` and the
rotation error ``\log_3(R_d R^T)`` (pinocchio), the axis-angle of the quaternion difference
``\xi_d \xi^*`` in base-frame axes, like the rows of ``J`` (LOCAL_WORLD_ALIGNED). The paper
writes (31) with ``+\dot J\dot q`` inside the norm: ``\ddot x = J\ddot q + \dot J\dot q`` is
asked to equal ``\ddot x_r``. Default gains are the paper's, ``K = 10 I``, ``D = 2\sqrt{K}``.

As a box QP (:class:`~joint_limits_qp.motion.qp.BoxQP`, proxsuite, warm-started):

.. math::

    H = J^T W J + (\lambda^2 + w) I, \qquad
    g = -J^T W (\ddot x_r - \dot J\dot q) - w\,\ddot q_p, \qquad
    \ddot q_p = -D_p \dot q

Regularisation. (31) alone is only positive semi-definite when ``J`` loses rank (the
stretched arm, ``wrist_2 = 0``) and, for a redundant arm, leaves the null space free. Two small
terms make ``H`` positive definite everywhere: a damping ``\lambda^2 \|\ddot q\|^2`` (damped
least squares: near a singularity the accelerations stay bounded by roughly
``\|\ddot x_r\| / (2\lambda)`` in the lost direction instead of growing without bound) and a
low-weight joint damping task ``\ddot q_p = -D_p \dot q`` that brings any motion the task does not
ask for (the null space, the lost direction at a singularity) to rest instead of letting it
drift. Both bias the solution away from exact tracking, by about ``(\lambda^2 + w) / \sigma^2``
relative on a direction of singular value ``\sigma``, so both are kept at small floors away
from singularities and raised only as the manipulability falls (:class:`Regularisation`);
docs/ur5e.md reports the measured cost.

Rows. With constraints (:mod:`joint_limits_qp.constraints`: virtual walls, ...) the QP gains
their rows ``l \le C \ddot q \le u``, each softened by one slack (:class:`~.qp.RowQP`): the
joint bounds stay the hard box and win wherever the rows conflict with them, and every slack
used is counted in :attr:`CartesianSolution.slack_used`. Only the rows that can bind reach
proxsuite (those their constraint marks active and the box does not already imply), and with
none left the step solves the box QP. Without constraints the QP is the :class:`~.qp.BoxQP`
above, unchanged.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Sequence, Tuple

import numpy as np
import pinocchio as pin

from .model import RobotModel, TaskKinematics
from .qp import BoxQP, QPSolution, RowQP, SLACK_TOLERANCE
from .trajectory import TrajectoryPoint
from ..constraints import Constraint
from ..errors import InvalidParameterError

try:
    # np.linalg.det's own LAPACK kernel without its ~2 us of argument checks and type
    # dispatch (the manipulability is one 6x6 determinant per step): the same result, bit for
    # bit (tested). numpy 1.26 and 2.x both have it; otherwise np.linalg.det.
    from numpy.linalg import _umath_linalg

    def _det(matrix):
        return _umath_linalg.det(matrix, signature='d->d')
except (ImportError, AttributeError):  # pragma: no cover
    _det = np.linalg.det


def _vector(name, value, n, positive=False):
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(f'{name} must be numbers, got {value!r}') from None
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise InvalidParameterError(f'{name} must be a scalar or {n} values, got {value!r}')
    if not np.all(np.isfinite(array)) or np.any(array < 0.0) or (
            positive and np.any(array <= 0.0)):
        relation = 'positive' if positive else 'non-negative'
        raise InvalidParameterError(f'{name} must be finite and {relation}, got {value!r}')
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class CartesianGains:
    """Gains of eq. (32): ``K`` and ``D`` (scalars or 6 values, ``[linear; angular]``).

    ``damping=None`` is the critical damping of the paper, ``D = 2 sqrt(K)``.
    """

    stiffness: object = 10.0
    damping: object = None

    def __post_init__(self):
        stiffness = _vector('gains.stiffness', self.stiffness, 6)
        damping = 2.0 * np.sqrt(stiffness) if self.damping is None else self.damping
        object.__setattr__(self, 'stiffness', stiffness)
        object.__setattr__(self, 'damping', _vector('gains.damping', damping, 6))


@dataclass(frozen=True)
class Regularisation:
    r"""The terms that keep (31) well-posed at singularities and for redundant arms.

    The damping and the weight of the joint damping task vary with the manipulability
    :math:`\mu = \sqrt{\det(J J^T)}` (:math:`|\det J|` for six joints), as in the variable
    damping of Nakamura and Hanafusa (1986): at their floors away from singularities, rising
    to their maxima as :math:`\mu` falls below ``manipulability_threshold``:

    .. math::

        \lambda^2 = \lambda^2_{min} + (\lambda^2_{max} - \lambda^2_{min}) f, \quad
        w = w_{min} + (w_{max} - w_{min}) f, \quad
        f = \max(0, 1 - \mu / \mu_0)^2

    Attributes:
        damping: ``\lambda^2_{max}``, the weight of ``\|\ddot q\|^2`` at a singularity
            (relative to a task weight of 1).
        posture_weight: ``w_{max}``, the weight of the joint damping task at a singularity.
        posture_damping: ``D_p`` (1/s) of the joint damping task ``\ddot q_p = -D_p \dot q``.
        task_weights: ``W``, the diagonal task weights ``[linear (3); angular (3)]``.
        damping_min: ``\lambda^2_{min}``, the floor (at most ``damping``).
        posture_weight_min: ``w_{min}``, the floor (at most ``posture_weight``); it damps the
            null-space motion of a redundant arm at the rate ``D_p w / (\lambda^2 + w)``.
        manipulability_threshold: ``\mu_0``; 0 keeps both terms at their maxima.
    """

    damping: float = 1e-4
    posture_weight: float = 3e-4
    posture_damping: float = 10.0
    task_weights: object = 1.0
    damping_min: float = 1e-6
    posture_weight_min: float = 1e-5
    manipulability_threshold: float = 0.03

    def __post_init__(self):
        for name in ('damping', 'posture_weight', 'posture_damping', 'damping_min',
                     'posture_weight_min', 'manipulability_threshold'):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise InvalidParameterError(
                    f'regularisation.{name} must be a number, got {value!r}') from None
            if not (math.isfinite(number) and number >= 0.0):
                raise InvalidParameterError(
                    f'regularisation.{name} must be finite and >= 0, got {value!r}')
            object.__setattr__(self, name, number)
        # A floor above its maximum means the maximum everywhere.
        object.__setattr__(self, 'damping_min', min(self.damping_min, self.damping))
        object.__setattr__(self, 'posture_weight_min',
                           min(self.posture_weight_min, self.posture_weight))
        weights = _vector('regularisation.task_weights', self.task_weights, 6, positive=True)
        object.__setattr__(self, 'task_weights', weights)

    def weights(self, manipulability):
        """``(lambda^2, w)`` at manipulability ``mu``."""
        threshold = self.manipulability_threshold
        if threshold <= 0.0:
            return self.damping, self.posture_weight
        if manipulability >= threshold:
            return self.damping_min, self.posture_weight_min
        f = (1.0 - manipulability / threshold) ** 2
        return (self.damping_min + (self.damping - self.damping_min) * f,
                self.posture_weight_min + (self.posture_weight - self.posture_weight_min) * f)


class CartesianSolution(NamedTuple):
    r"""One solve of (31): the accelerations and what went into them (for diagnostics).

    Attributes:
        ddq: the joint accelerations, clipped into the bounds (proxsuite meets the box to its
            tolerance; the clip makes it exact).
        qp: proxsuite's result (status, iterations, solve time).
        error: ``x_d \ominus x`` (6), translation then rotation.
        reference: ``\ddot x_r`` of (32).
        kinematics: the tool's pose, ``J`` and drift at this state.
        manipulability: ``\mu`` at this state.
        damping: the ``\lambda^2`` used.
        posture_weight: the ``w`` used.
        rows: each constraint's :class:`~.constraints.ConstraintRows` (empty without).
        slack_used: the rows whose slack was used (they were not met: the joint bounds won).
    """

    ddq: np.ndarray
    qp: QPSolution
    error: np.ndarray
    reference: np.ndarray
    kinematics: TaskKinematics
    manipulability: float
    damping: float
    posture_weight: float
    rows: Tuple = ()
    slack_used: int = 0

    def used_slacks(self):
        """``[(label, slack)]`` of the rows whose slack was used this solve."""
        slack = self.qp.slack
        if not self.slack_used or slack is None:
            return []
        labels = [label for rows in self.rows for label in rows.labels]
        return [(label, float(value)) for label, value in zip(labels, slack, strict=True)
                if value > SLACK_TOLERANCE]


def pose_error(desired: pin.SE3, actual: pin.SE3) -> np.ndarray:
    r"""``x_d \ominus x`` of (32): ``[p_d - p; log3(R_d R^T)]``, in base-frame axes."""
    return np.concatenate((desired.translation - actual.translation,
                           pin.log3(desired.rotation.dot(actual.rotation.T))))


class CartesianController:
    r"""Eq. (31) with the reference (32) for a :class:`~joint_limits_qp.motion.model.RobotModel`.

    Args:
        model: the robot.
        gains: ``K`` and ``D`` of (32).
        regularisation: ``\lambda^2``, the joint damping task and the task weights.
        constraints: :class:`~joint_limits_qp.constraints.Constraint` objects whose rows join
            the QP (:class:`~joint_limits_qp.motion.qp.RowQP`); none: the box QP.
        **solver_options: :class:`~joint_limits_qp.motion.qp.BoxQP`'s options (``eps_abs``, ...).
            The iteration caps default to :data:`MAX_ITER` outer and :data:`MAX_ITER_IN` inner
            iterations: at most 110 per solve, ~0.5 ms at worst, where the UR5e's solves take
            1-7 (``sim pick-and-place``, every method); with rows, a first attempt with hard
            rows adds at most 66 (:attr:`max_iterations`).
    """

    #: proxsuite's outer and inner iteration caps for the 500 Hz path.
    MAX_ITER = 10
    MAX_ITER_IN = 10

    def __init__(self, model: RobotModel, gains: CartesianGains = None,
                 regularisation: Regularisation = None, constraints: Sequence = (),
                 **solver_options):
        self.model = model
        self.n = model.n
        solver_options.setdefault('max_iter', self.MAX_ITER)
        solver_options.setdefault('max_iter_in', self.MAX_ITER_IN)
        # The box QP's most iterations per solve (max_iterations: with the rows).
        self._box_iterations = solver_options['max_iter'] * (solver_options['max_iter_in'] + 1)
        self._solver_options = solver_options
        self._qp = BoxQP(self.n, **solver_options)
        self.set_constraints(constraints)
        # H is built in place each solve (BoxQP keeps its own copy of what it was sent, nothing
        # else keeps H), with its diagonal as a view: one add for the regularisation.
        self._H = np.empty((self.n, self.n))
        self._H_diagonal = self._H.reshape(-1)[::self.n + 1]
        self.set_gains(gains if gains is not None else CartesianGains())
        self.set_regularisation(regularisation if regularisation is not None
                                else Regularisation())

    def set_gains(self, gains: CartesianGains):
        """New ``K`` and ``D``; they take effect at the next solve (no state to reset)."""
        if not isinstance(gains, CartesianGains):
            raise InvalidParameterError(f'gains must be CartesianGains, got {gains!r}')
        self.gains = gains
        self._K = gains.stiffness
        self._D = gains.damping

    def set_constraints(self, constraints: Sequence):
        """The constraints whose rows join the QP from the next solve on.

        The row QP is sized here, once per set of constraints (a new set starts it cold).

        Raises:
            InvalidParameterError: an object that is not a constraint, or one for another
                number of joints.
        """
        constraints = tuple(constraints)
        for constraint in constraints:
            if not isinstance(constraint, Constraint):
                raise InvalidParameterError(f'not a constraint: {constraint!r}')
            if getattr(constraint, 'model', self.model).n != self.n:
                raise InvalidParameterError(
                    f'constraint {constraint.name!r} is for another number of joints')
        self.constraints: Tuple = constraints
        m = sum(constraint.n_rows for constraint in constraints)
        self.n_rows = m
        two_sided = [constraint.two_sided for constraint in constraints
                     for _ in range(constraint.n_rows)]
        self._row_qp = RowQP(self.n, m, two_sided=two_sided, **self._solver_options) if (
            m) else None
        self._C = np.empty((m, self.n))
        self._row_lower = np.empty(m)
        self._row_upper = np.empty(m)
        self._row_active = np.ones(m, dtype=bool)
        #: The most iterations one solve can take (the row QP's, with rows).
        self.max_iterations = self._row_qp.max_iterations if m else self._box_iterations

    def set_regularisation(self, regularisation: Regularisation):
        if not isinstance(regularisation, Regularisation):
            raise InvalidParameterError(
                f'regularisation must be Regularisation, got {regularisation!r}')
        self.regularisation = regularisation
        self._W = regularisation.task_weights
        # None for W = I (the default), which saves two products per step.
        self._W_column = None if np.all(self._W == 1.0) else self._W[:, None]
        self._posture_damping = regularisation.posture_damping

    def reference_acceleration(self, kinematics: TaskKinematics, dq, reference: TrajectoryPoint):
        r"""``\ddot x_r`` of (32) and the pose error, at the state of ``kinematics``."""
        error = pose_error(reference.pose, kinematics.pose)
        velocity = kinematics.jacobian.dot(dq)
        ddx_r = reference.acceleration + self._K * error + self._D * (reference.twist - velocity)
        return ddx_r, error

    def solve(self, q, dq, reference: TrajectoryPoint, lower, upper) -> CartesianSolution:
        """Accelerations of (31) at ``(q, dq)`` for ``reference``, within ``[lower, upper]``.

        ``q, dq`` are float arrays in the controller's joint order (validated by the caller).
        """
        kinematics = self.model.kinematics(q, dq)
        ddx_r, error = self.reference_acceleration(kinematics, dq, reference)
        J = kinematics.jacobian
        manipulability = self.manipulability(J)
        damping, posture_weight = self.regularisation.weights(manipulability)
        WJ = J if self._W_column is None else self._W_column * J
        # np.dot / ndarray.dot throughout: the same BLAS calls as @, bit for bit, without the
        # matmul ufunc's ~0.3-0.5 us of dispatch each.
        H = np.dot(J.T, WJ, out=self._H)
        self._H_diagonal += damping + posture_weight
        # -(A b) = A (-b) exactly (rounding is symmetric): one negation less.
        g = WJ.T.dot(kinematics.drift - ddx_r)
        if posture_weight:
            g += (posture_weight * self._posture_damping) * dq   # -w ddq_p, ddq_p = -D_p dq
        if self._row_qp is None:
            qp = self._qp.solve(H, g, lower, upper)
            rows = ()
        else:
            rows = self._rows(q, dq, kinematics)
            qp = self._row_qp.solve(H, g, lower, upper, self._C, self._row_lower,
                                    self._row_upper, self._row_active)
        ddq = np.minimum(np.maximum(qp.x, lower), upper)   # np.clip's result, in ~40 % of its time
        return CartesianSolution(ddq, qp, error, ddx_r, kinematics, manipulability, damping,
                                 posture_weight, rows, qp.slack_used)

    def _rows(self, q, dq, kinematics):
        """Every constraint's rows, stacked into the preallocated ``C``, ``l``, ``u``, active."""
        out = []
        start = 0
        for constraint in self.constraints:
            rows = constraint.rows(q, dq, kinematics)
            stop = start + constraint.n_rows
            self._C[start:stop] = rows.matrix
            self._row_lower[start:stop] = rows.lower
            self._row_upper[start:stop] = rows.upper
            self._row_active[start:stop] = True if rows.active is None else rows.active
            start = stop
            out.append(rows)
        return tuple(out)

    def manipulability(self, J) -> float:
        """Yoshikawa's ``sqrt(det(J J^T))`` (``|det J|`` when ``J`` is square)."""
        if J.shape[1] == J.shape[0]:
            return abs(float(_det(J)))
        return math.sqrt(max(float(_det(J @ J.T)), 0.0))


__all__ = ['CartesianController', 'CartesianGains', 'CartesianSolution', 'Regularisation',
           'pose_error']
