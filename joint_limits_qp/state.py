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

"""The plain data that flows between the parts: measured joint states and pose goals.

These are what the message conversions (:mod:`joint_limits_qp.messages`) produce from ROS 2
messages, live or read from a bag, and what :class:`~joint_limits_qp.control_loop.ControlLoop`
consumes; the simulator builds them directly. Times are seconds (float) on one clock.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np


@dataclass(frozen=True)
class JointStateSample:
    """A measured joint state, with joints identified by name in whatever order they came.

    Attributes:
        stamp: measurement time in seconds (``header.stamp``).
        names: joint names, any order (the UR driver publishes them alphabetically).
        position: positions in rad, one per name.
        velocity: velocities in rad/s, one per name, or ``None`` when not measured.
    """

    stamp: float
    names: Tuple[str, ...]
    position: np.ndarray
    velocity: Optional[np.ndarray] = None


@dataclass(frozen=True)
class PoseGoal:
    """A Cartesian goal for the tool frame.

    Attributes:
        stamp: time the goal was sent, in seconds.
        frame_id: the frame the pose is expressed in (must be the controller's base frame).
        position: ``(x, y, z)`` in metres.
        quaternion_xyzw: orientation as a unit quaternion ``(x, y, z, w)`` (ROS order).
    """

    stamp: float
    frame_id: str
    position: np.ndarray
    quaternion_xyzw: np.ndarray
