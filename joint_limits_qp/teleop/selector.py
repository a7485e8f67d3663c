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

"""The reference the Cartesian QP tracks: a pose goal's spline or a twist stream, one at a time.

:class:`ReferenceSelector` holds the pose reference
(:class:`~joint_limits_qp.motion.trajectory.CartesianReference`: a pose held, or the latest
goal's spline) and the twist reference (:class:`~joint_limits_qp.teleop.twist.TwistReference`),
and hands the control loop the active one. Each input takes over from the active reference's
state at the time it is accepted, so a switch is continuous in pose, twist and acceleration:

- a twist command accepted while the pose reference is active: the twist reference takes over
  from the pose reference's sample at that time (a goal being tracked is dropped);
- a goal accepted while the twist reference is active: the goal's spline starts from the twist
  reference's sample (its pose, twist and acceleration), as from a spline of its own.

A refused input changes nothing. :meth:`ReferenceSelector.hold` (an error, a stop) holds a
pose at rest with the pose reference active.
"""

from typing import Optional

import pinocchio as pin

from .twist import TwistCommand, TwistParameters, TwistReference
from ..motion.trajectory import CartesianReference, SplineParameters, TrajectoryPoint

#: The values of :attr:`ReferenceSelector.source`.
POSE = 'pose'
TWIST = 'twist'


class ReferenceSelector:
    """The active reference of the control loop (see the module).

    Args:
        pose: the pose to hold until the first input.
        spline: the goal splines' speed parameters.
        twist: the twist stream's limits.
        t: the current time, s.
    """

    def __init__(self, pose: pin.SE3, spline: Optional[SplineParameters] = None,
                 twist: Optional[TwistParameters] = None, t: float = 0.0):
        self.pose_reference = CartesianReference(pose, spline, t)
        self.twist_reference = TwistReference(pose, twist, t)
        #: ``pose`` or ``twist``: the reference :meth:`sample` follows.
        self.source = POSE

    @property
    def active(self):
        """The active reference."""
        return self.twist_reference if self.source == TWIST else self.pose_reference

    @property
    def goal(self) -> Optional[pin.SE3]:
        """The latest goal's pose while the pose reference is active, else ``None``."""
        return self.pose_reference.goal if self.source == POSE else None

    def set_goal(self, t, goal: pin.SE3):
        """A goal's spline from the active reference's state at ``t``; the pose reference."""
        start = self.twist_reference.sample(t) if self.source == TWIST else None
        spline = self.pose_reference.set_goal(t, goal, start=start)
        if self.source == TWIST:
            self.twist_reference.stop(t)
        self.source = POSE
        return spline

    def command_twist(self, t, command: TwistCommand):
        """Take a twist command at ``t``; the twist reference, from the active one's state.

        Raises:
            CommandRefused: the command's stamp or speeds (nothing changed).
        """
        if self.source == TWIST:
            self.twist_reference.command(t, command)
            return
        point = self.pose_reference.sample(t)
        reference = self.twist_reference
        reference.command(t, command)        # refused: the pose reference stays active
        reference.take_over(t, point)
        self.pose_reference.hold(point.pose)
        self.source = TWIST

    def hold(self, pose: pin.SE3):
        """Drop every input and hold ``pose`` at rest (the pose reference)."""
        self.pose_reference.hold(pose)
        self.twist_reference.hold(pose)
        self.source = POSE

    def restart(self, t, pose: pin.SE3, twist=None):
        """The active reference restarts from ``pose`` moving at ``twist`` (a re-sync)."""
        self.active.restart(t, pose, twist)

    def set_parameters(self, spline: SplineParameters):
        """New speed parameters of the goal splines (from the next goal on)."""
        self.pose_reference.set_parameters(spline)

    def set_twist_parameters(self, twist: TwistParameters):
        """New limits of the twist stream (from the next sample on)."""
        self.twist_reference.set_parameters(twist)

    def finished(self, t) -> bool:
        """Whether the active reference is at rest with no motion commanded."""
        return self.active.finished(t)

    def sample(self, t) -> TrajectoryPoint:
        """The active reference at ``t``."""
        return self.active.sample(t)


__all__ = ['POSE', 'ReferenceSelector', 'TWIST']
