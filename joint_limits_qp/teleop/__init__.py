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

"""Teleoperation inputs (ROS-free): streamed twists and joint jogs, and the references they drive.

:mod:`.twist` (:class:`TwistCommand` and :class:`TwistReference`: a Cartesian reference with
the interface of :class:`~joint_limits_qp.motion.trajectory.CartesianReference`), :mod:`.jog`
(:class:`JointJogCommand` and :class:`JointJogReference`: a joint-space reference that stops
before the position limits), :mod:`.commands` (the refusals with their reasons, their counts
and the stamp rules both share). Like MoveIt Servo's inputs: each command replaces the
previous one, and a stream that stops ramps the reference to rest.

Jogging needs only numpy; the twist names are imported from :mod:`.twist` (pinocchio) on
first use, so that ``joint_limits_qp.teleop.jog`` imports without pinocchio.
"""

import importlib

from .commands import CommandCounts, CommandRefused, REASONS
from .jog import JogParameters, JointJogCommand, JointJogReference, JointReference

_TWIST_NAMES = ('BASE', 'FRAMES', 'TOOL', 'TwistCommand', 'TwistParameters', 'TwistReference')


def __getattr__(name):
    if name in _TWIST_NAMES:
        return getattr(importlib.import_module('.twist', __name__), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


__all__ = ['BASE', 'CommandCounts', 'CommandRefused', 'FRAMES', 'JogParameters',
           'JointJogCommand', 'JointJogReference', 'JointReference', 'REASONS', 'TOOL',
           'TwistCommand', 'TwistParameters', 'TwistReference']
