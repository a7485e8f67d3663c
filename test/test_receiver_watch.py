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

"""ReceiverWatch: commands that go nowhere are named once, and the arm held (no ROS needed).

The node's wiring of it is tested against real rclpy in test_ros_command_interface.py.
"""

from joint_limits_qp.supervision.receiver_watch import (
    BACK,
    FOLLOW_RESYNCS,
    FOLLOW_WINDOW,
    MISSING,
    NO_RECEIVER_AFTER,
    NOT_FOLLOWING,
    ReceiverWatch,
)
import pytest

pytestmark = pytest.mark.numpy_only

TOPIC = '/forward_position_controller/commands'


def looks(watch, times, subscribers, resyncs=0):
    """The events of checks at ``times`` (``None`` dropped)."""
    events = [watch.check(t, subscribers, resyncs) for t in times]
    return [event for event in events if event is not None]


def test_no_subscriber_for_a_second_is_named_once_and_held():
    watch = ReceiverWatch(TOPIC, 'position')
    ticks = [0.1 * k for k in range(30)]
    assert looks(watch, [t for t in ticks if t < NO_RECEIVER_AFTER - 1e-9], 0) == []
    assert not watch.holding
    assert looks(watch, [t for t in ticks if t >= NO_RECEIVER_AFTER - 1e-9], 0) == [MISSING]
    assert watch.holding and watch.missing and not watch.not_following
    assert TOPIC in watch.reason and 'forward_position_controller' in watch.reason
    assert 'ros2 control list_controllers' in watch.advice
    assert 'command_interface:=trajectory' in watch.advice


def test_a_subscriber_that_comes_back_restarts_and_a_blip_says_nothing():
    watch = ReceiverWatch(TOPIC, 'trajectory')
    # A subscriber gone for less than the second: nothing said.
    assert looks(watch, [0.0, 0.5, 0.9], 0) == []
    assert looks(watch, [1.0, 1.5], 1) == []
    # Gone for longer: named, then back once a subscriber is there.
    assert looks(watch, [2.0, 2.5, 3.1, 3.5], 0) == [MISSING]
    assert 'joint_trajectory_controller' in watch.reason
    assert looks(watch, [4.0, 4.1], 1) == [BACK]
    assert not watch.holding


def test_an_arm_that_does_not_follow_is_named_and_held_until_reset():
    watch = ReceiverWatch(TOPIC, 'position')
    resyncs = 0
    events = []
    for k in range(FOLLOW_RESYNCS):
        resyncs += 1
        events += looks(watch, [2.0 * k], 1, resyncs)
    assert events == [NOT_FOLLOWING]
    assert watch.holding and watch.not_following
    assert f'{FOLLOW_RESYNCS} re-synchronisations' in watch.reason
    # Held: neither a lost subscriber nor a returning one changes it, until a new activation.
    assert looks(watch, [10.0, 12.0, 13.0], 0) == []
    assert looks(watch, [14.0], 1, resyncs + 5) == []
    watch.reset()
    assert not watch.holding and looks(watch, [15.0], 1, 0) == []


def test_re_synchronisations_spread_over_more_than_the_window_are_no_fault():
    watch = ReceiverWatch(TOPIC, 'position')
    spacing = FOLLOW_WINDOW / (FOLLOW_RESYNCS - 1) + 0.5
    events = []
    for k in range(10):
        events += looks(watch, [spacing * k], 1, k + 1)
    assert events == [] and not watch.holding


def test_a_fresh_loop_counts_its_own_re_synchronisations():
    # After BACK the caller makes a new loop, whose count starts again at 0: restart() takes
    # that as the baseline, so its first re-synchronisations count at once (a watch keeping
    # the old loop's count would wait until the new one passed it).
    watch = ReceiverWatch(TOPIC, 'position')
    old = FOLLOW_RESYNCS - 1                      # the old loop's, far apart: no fault
    events = []
    for k in range(old):
        events += looks(watch, [2.0 * FOLLOW_WINDOW * k], 1, k + 1)
    start = 2.0 * FOLLOW_WINDOW * old
    events += looks(watch, [start, start + 2.0], 0, old)
    events += looks(watch, [start + 3.0], 1, old)
    assert events == [MISSING, BACK]
    watch.restart(0)
    for k in range(FOLLOW_RESYNCS):
        events += looks(watch, [start + 4.0 + k], 1, k + 1)
    assert events == [MISSING, BACK, NOT_FOLLOWING]
