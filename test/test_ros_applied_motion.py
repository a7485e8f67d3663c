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

"""The driver's-view helper of joint_limits_qp/harness/timing.py (no rclpy: runs everywhere)."""

from joint_limits_qp.harness.timing import applied_motion
import numpy as np

DT = 0.002
DQ = np.array([3.0, 3.0])
DDQ = np.array([5.0, 10.0])


def test_a_motion_at_the_limits_is_not_over():
    t = np.arange(200) * DT
    q = np.stack([0.5 * 5.0 * t**2, 0.5 * 10.0 * t**2], axis=1)   # ddq = ddq_max exactly
    view = applied_motion(q[:100], DQ, DDQ, DT)
    assert view['samples'] == 100 and view['second_differences'] == 98
    assert view['steps_over'] == 0 and view['second_differences_over'] == 0
    assert abs(view['worst_second_difference_ratio'] - 1.0) < 1e-9
    assert view['held_while_moving'] == 0


def test_a_held_update_and_a_double_step_are_counted():
    q = np.outer(np.arange(50) * 0.004, [1.0, 1.0])           # 2 rad/s, no acceleration
    q[20] = q[19]                                             # update 20 got no new command
    view = applied_motion(q, DQ, DDQ, DT)
    assert view['held_while_moving'] == 1
    assert view['steps_over'] == 1                             # 21 steps twice: 4 rad/s > 3
    assert abs(view['worst_step_ratio'] - 4.0 / 3.0) < 1e-9
    # Second differences at 20, 21, 22: -0.004, +0.008, -0.004 rad.
    assert view['second_differences_over'] == 3
    assert abs(view['worst_second_difference_ratio'] - 0.008 / (5.0 * DT**2)) < 1e-9
    assert abs(view['share_second_differences_over'] - 100.0 * 3 / 48) < 1e-9


def test_gaps_in_the_stamps_are_left_out():
    q = np.outer(np.arange(10) * 0.004, [1.0, 1.0])
    q[5:] += 1.0                                              # a jump across a lost message
    stamps = np.arange(10) * DT
    stamps[5:] += DT
    view = applied_motion(q, DQ, DDQ, DT, stamps=stamps)
    assert view['gaps'] == 1 and view['steps'] == 8 and view['steps_over'] == 0
    assert view['second_differences'] == 6
