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

"""twist_command_from_msg: a TwistStamped's fields to a TwistCommand, by field only."""

import math
from types import SimpleNamespace as Msg

from joint_limits_qp.interfaces.messages import twist_command_from_msg
from joint_limits_qp.teleop import CommandRefused
import pytest


def twist(frame, linear=(0.1, 0.0, -0.2), angular=(0.0, 0.3, 0.0), sec=5, nanosec=250_000_000):
    vector = lambda v: Msg(x=v[0], y=v[1], z=v[2])   # noqa: E731
    return Msg(header=Msg(stamp=Msg(sec=sec, nanosec=nanosec), frame_id=frame),
               twist=Msg(linear=vector(linear), angular=vector(angular)))


@pytest.mark.parametrize('frame, expected', [('base_link', 'base'), ('', 'base'),
                                             ('tool0', 'tool')])
def test_the_frame_and_the_values_come_from_the_fields(frame, expected):
    command = twist_command_from_msg(twist(frame), 'base_link', 'tool0')
    assert command.frame == expected and command.stamp == 5.25
    assert list(command.linear) == [0.1, 0.0, -0.2] and list(command.angular) == [0.0, 0.3, 0.0]


@pytest.mark.parametrize('msg, reason', [
    (twist('world'), 'frame'),
    (twist('base_link', linear=(math.nan, 0.0, 0.0)), 'not_finite'),
    (Msg(header=Msg(stamp=Msg(sec=1, nanosec=0), frame_id='base_link')), 'type'),
])
def test_what_is_no_twist_of_this_robot_is_refused_with_its_reason(msg, reason):
    with pytest.raises(CommandRefused) as refused:
        twist_command_from_msg(msg, 'base_link', 'tool0')
    assert refused.value.reason == reason
