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

r"""Goals the arm cannot reach: refused by the control loop before they become a spline.

A finite goal out of reach would be tracked as far as the limits allow and never reached; one
at 1e153 m made the spline and the QP overflow. :class:`ReachCheck` refuses the goals that are
certainly out of reach, before they become a spline. For a serial chain of
revolute joints the origin :math:`o_1` of the first joint does not move, and the tool's position
is :math:`o_1` plus the offsets between consecutive joint origins (and to the tool), each only
rotated, so by the triangle inequality

.. math::

    \|p_{tool} - o_1\| \le R = \sum_{k \ge 2} \|t_k\| + \|t_{tool}\|,

with :math:`t_k` the translation of joint :math:`k`'s placement in its parent joint's frame
(pinocchio's ``jointPlacements``, fixed joints merged) and :math:`t_{tool}` that of the tool
frame in its joint's frame. A goal farther than :math:`R` from :math:`o_1` is refused. For the
UR5e, :math:`R = 0.425 + 0.4142 + 0.0997 + 0.0996 = 1.0385` m around the shoulder (its
specified reach is 0.85 m): an upper bound, so goals between 0.85 m and :math:`R`, or within
reach but only outside the enforced limits, are still accepted, tracked as far as the limits
allow and never reported reached.
"""

import math

import numpy as np
import pinocchio as pin

from ..errors import InvalidStateError
from ..motion.model import RobotModel


class ReachCheck:
    """The sphere around the first joint that the tool frame cannot leave.

    Args:
        model: the robot. With a prismatic joint on the way to the tool there is no such
            sphere: every goal passes (``radius`` is infinite).
    """

    def __init__(self, model: RobotModel):
        pin_model = model.model
        frame = pin_model.frames[model.tool_id]
        chain = []
        joint = frame.parentJoint
        while joint != 0:
            chain.append(joint)
            joint = pin_model.parents[joint]
        chain.reverse()
        revolute = all('JointModelR' in pin_model.joints[j].shortname() for j in chain)
        if not chain or not revolute:
            self.radius = math.inf
            self.center = np.zeros(3)
            self.first_joint = ''
            return
        self.radius = float(sum(np.linalg.norm(pin_model.jointPlacements[j].translation)
                                for j in chain[1:])
                            + np.linalg.norm(frame.placement.translation))
        self.first_joint = pin_model.names[chain[0]]
        data = pin_model.createData()
        pin.framesForwardKinematics(pin_model, data, pin.neutral(pin_model))
        # The first joint's origin, fixed whatever q, in the base frame.
        self.center = np.array(data.oMf[model.base_id].actInv(data.oMi[chain[0]].translation))

    def distance(self, position) -> float:
        """Distance (m) of a position in the base frame from the first joint's origin."""
        with np.errstate(over='ignore', invalid='ignore'):   # 1e200 m is inf m away: refused
            return float(np.linalg.norm(np.asarray(position, dtype=float) - self.center))

    def check(self, position):
        """Refuse a goal position (base frame) out of reach.

        Raises:
            InvalidStateError: the position is farther than ``radius`` from the first joint.
        """
        distance = self.distance(position)
        if not distance <= self.radius:
            raise InvalidStateError(
                f'goal position {np.asarray(position, dtype=float).tolist()} is out of reach: '
                f'{distance:.4g} m from {self.first_joint}, farther than the {self.radius:.4g} m '
                'the arm can extend')


__all__ = ['ReachCheck']
