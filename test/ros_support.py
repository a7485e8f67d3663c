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

"""What the node and launch tests share (no rclpy here: the modules import it after a skip)."""

import os
import random


def domain_id() -> int:
    """The run's DDS domain: ``ROS_DOMAIN_ID`` when set (one per test process), else random.

    The random one is in 0-101, the IDs whose ports Linux allows for every participant.
    """
    given = os.environ.get('ROS_DOMAIN_ID', '')
    return int(given) if given.isdigit() else random.randint(0, 101)
