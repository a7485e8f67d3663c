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

"""QP-based resolved-acceleration control within joint position, velocity, acceleration limits.

The ROS-free core (everything but :mod:`joint_limits_qp.ros`) imports without ROS 2:

- :mod:`joint_limits_qp.limits`: the bound methods of Testa et al. (HFR 2023) and Del Prete
  (RA-L 2018), one module each, behind :func:`joint_limits_qp.limits.make`;
- :mod:`joint_limits_qp.motion.qp`: the proxsuite box QP of eqs. (28) and (31);
- :mod:`joint_limits_qp.motion.integration`: eqs. (1)-(2).
"""

__version__ = '0.1.0'
