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

r"""What every constraint of the Cartesian QP shares: the interface and the typed result.

A constraint turns the state of one step into rows ``l <= C \ddot q <= u`` of the QP (31)
(:class:`~joint_limits_qp.motion.qp.RowQP`): each row gets its own slack, so the QP stays feasible
and the joint bounds (the box) always win; a row whose slack is used is reported by the step. A
constraint may mark rows inactive for the step (:attr:`ConstraintRows.active`): they are left
out of the QP.
"""

from abc import ABC, abstractmethod
from typing import NamedTuple, Optional, Tuple

import numpy as np


class ConstraintRows(NamedTuple):
    r"""The rows of one constraint at one state.

    Attributes:
        name: the constraint's name.
        labels: one label per row (e.g. ``'ceiling/tool0'``).
        matrix: ``C`` (m x n).
        lower: ``l`` (m), ``-inf`` where a row has no lower side.
        upper: ``u`` (m), ``+inf`` where a row has no upper side.
        margin: per row, how far the state is inside the constraint (a wall: ``d - n.p`` in m;
            negative: outside).
        viable: per row, whether the state is in the constraint's viable set (it can still be
            kept with the configured braking).
        active: per row, whether it can bind at this state (``None``: every row); an inactive
            row (a collision pair beyond its detection distance) is not sent to the QP, its
            slack is 0. Its ``matrix`` row and sides are still valid (``0 <= 0``).
    """

    name: str
    labels: Tuple[str, ...]
    matrix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    margin: np.ndarray
    viable: np.ndarray
    active: Optional[np.ndarray] = None


class Constraint(ABC):
    """A constraint of the Cartesian QP: a fixed number of rows, evaluated once per step.

    Subclasses validate every argument in their constructor (raising
    :class:`~joint_limits_qp.errors.InvalidParameterError`) and implement :meth:`rows`, which
    runs at 500 Hz and must not raise on a finite state.

    Attributes:
        name: the constraint's name (in reports).
        n_rows: the number of rows :meth:`rows` returns.
        two_sided: whether its rows have a lower side (else ``lower`` is ``-inf``: one
            proxsuite row each instead of two).
    """

    name: str = ''
    n_rows: int = 0
    two_sided: bool = False

    @abstractmethod
    def rows(self, q, dq, kinematics) -> ConstraintRows:
        """The rows at ``(q, dq)``; ``kinematics`` is this step's forward pass of the model.

        Args:
            q: the commanded positions, controller joint order.
            dq: the commanded velocities.
            kinematics: :meth:`RobotModel.kinematics` at ``(q, dq)``, called this step (its
                pinocchio data is what :meth:`RobotModel.point_kinematics` reads).
        """


__all__ = ['Constraint', 'ConstraintRows']
