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

"""The ROS-free helpers of joint_limits_qp/ros (the reach check, the timing statistics).

They import no rclpy, so these tests run everywhere, unlike the other test_ros_* modules.
"""

import math

from joint_limits_qp.checks.reach import ReachCheck
from joint_limits_qp.errors import InvalidParameterError, InvalidStateError
from joint_limits_qp.harness.timing import TimingStats
from joint_limits_qp.motion.model import RobotModel, serial_chain
import numpy as np
import pytest


def test_ur5e_reach_is_the_sum_of_its_link_offsets():
    check = ReachCheck(RobotModel.from_urdf())
    # ur_description: a2 = 0.425, (a3, d4) = (0.3922, 0.1333), d5 = 0.0997, d6 = 0.0996.
    expected = 0.425 + math.hypot(0.3922, 0.1333) + 0.0997 + 0.0996
    assert check.radius == pytest.approx(expected, abs=1e-9)
    np.testing.assert_allclose(check.center, [0.0, 0.0, 0.1625], atol=1e-12)
    assert check.first_joint == 'shoulder_pan_joint'


def test_no_configuration_leaves_the_sphere():
    model = RobotModel.from_urdf()
    check = ReachCheck(model)
    rng = np.random.default_rng(3)
    distances = [check.distance(model.pose(q).translation)
                 for q in rng.uniform(-math.pi, math.pi, (3000, 6))]
    assert max(distances) <= check.radius
    assert max(distances) > 0.8 * check.radius      # and the bound is not loose by much


def test_a_stretched_chain_reaches_exactly_the_radius():
    model = serial_chain(4, link_length=0.3)
    check = ReachCheck(model)
    assert check.radius == pytest.approx(1.2)
    tip = model.pose(np.zeros(4)).translation
    assert check.distance(tip) == pytest.approx(check.radius)
    check.check(tip)
    direction = (tip - check.center) / np.linalg.norm(tip - check.center)
    with pytest.raises(InvalidStateError, match='out of reach'):
        check.check(tip + 1e-3 * direction)


def test_goals_out_of_reach_are_refused_with_the_numbers():
    check = ReachCheck(RobotModel.from_urdf())
    check.check([0.4919, 0.1333, 0.4879])            # home
    with pytest.raises(InvalidStateError, match=r'\[3.0, 0.0, 0.3\] is out of reach: 3.0'):
        check.check([3.0, 0.0, 0.3])
    with pytest.raises(InvalidStateError):
        check.check([math.nan, 0.0, 0.3])


def test_timing_statistics():
    stats = TimingStats(0.002, window=100)
    start = 0.0
    for k in range(150):
        period = 0.005 if k == 120 else 0.002              # one late tick
        duration = 0.003 if k in (130, 140) else 0.0005    # two deadline misses
        start += period
        stats.record(start, start + duration, 0.0001)
    summary = stats.summary()
    assert (summary.steps, summary.deadline_misses, summary.late_ticks) == (150, 2, 1)
    assert summary.period_p50_us == pytest.approx(2000.0)
    assert summary.period_max_us == pytest.approx(5000.0)
    assert summary.duration_max_us == pytest.approx(3000.0)
    assert summary.duration_p50_us == pytest.approx(500.0)
    assert summary.cpu_p50_us == pytest.approx(100.0)
    assert set(summary.as_dict()) >= {'steps', 'deadline_misses', 'jitter_p99_us'}


def test_timing_statistics_window_and_validation():
    stats = TimingStats(0.002, window=10)
    for k in range(30):
        stats.record(0.002 * k, 0.002 * k + (0.001 if k < 20 else 0.0002))
    assert stats.summary().duration_max_us == pytest.approx(200.0)   # the last 10 only
    assert math.isnan(TimingStats(0.002).summary().period_p50_us)
    with pytest.raises(InvalidParameterError):
        TimingStats(0.0)
    with pytest.raises(InvalidParameterError):
        TimingStats(0.002, window=1)
