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

"""The trajectory command interface: plans with their braking continuation (ROS-free).

:mod:`.plan` (the plan and joint_trajectory_controller's cubic Hermite sampling),
:mod:`.braking` (the continuation to rest inside the limits), :mod:`.stream` (one plan a step,
joined without a jump whatever the lateness).
"""

from .braking import braking_plan
from .plan import hermite, JointPlan
from .stream import PlanStep, PlanStream, Takeover

#: The values of the ``command_interface`` parameter.
POSITION = 'position'
TRAJECTORY = 'trajectory'
COMMAND_INTERFACES = (POSITION, TRAJECTORY)

__all__ = ['braking_plan', 'COMMAND_INTERFACES', 'hermite', 'JointPlan', 'PlanStream',
           'PlanStep', 'POSITION', 'Takeover', 'TRAJECTORY']
