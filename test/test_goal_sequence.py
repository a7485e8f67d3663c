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

"""GoalSequence: the goal sender's logic (the pick_and_place node's), driven by statuses."""

import math

from joint_limits_qp.config import load_task_config
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.harness.goal_sequence import GoalSequence, RESENDS
import pytest

TASK = load_task_config()


def sequence(**times):
    values = {'accept_timeout': 2.0, 'goal_timeout': 30.0, 'settle_time': 0.2}
    values.update(times)
    return GoalSequence(TASK.waypoints, TASK.frame_id, **values)


def run_to_goal(seq, now, goal_index):
    """Accept and reach the current goal; returns the time and the next goal sent."""
    seq.on_status('tracking', now)
    assert seq.tick(now + 0.1)[0] is None
    seq.on_status('reached', now + 1.0)
    assert seq.tick(now + 1.1)[0] is None            # not settled yet
    goal, messages = seq.tick(now + 1.3)
    assert seq.outcomes[goal_index].reached
    return now + 1.3, goal, messages


def test_it_waits_for_a_ready_controller_then_sends_every_goal_in_order():
    seq = sequence()
    assert seq.tick(0.0) == (None, [])                # no status yet
    for status in ('unconfigured', 'inactive', 'waiting'):
        seq.on_status(status, 0.0)
        assert seq.tick(0.1)[0] is None
    seq.on_status('holding', 0.2)
    assert seq.tick(0.3, ready=False)[0] is None      # nobody subscribes to the goals yet
    goal, messages = seq.tick(0.4)
    assert goal.frame_id == TASK.frame_id and (goal.position == TASK.waypoints[0].position).all()
    assert goal.stamp == 0.4 and 'goal 1/4' in messages[0][1]
    now = 0.4
    for index in range(len(TASK.waypoints)):
        now, goal, messages = run_to_goal(seq, now, index)
        if index + 1 < len(TASK.waypoints):
            assert (goal.position == TASK.waypoints[index + 1].position).all()
    assert goal is None and seq.done and seq.all_reached
    assert messages[-1] == ('info', '4/4 goals reached')
    assert [o.name for o in seq.outcomes] == [w.name for w in TASK.waypoints]
    assert all(o.accepted is not None and o.reached_at > o.sent for o in seq.outcomes)


def test_a_goal_not_accepted_stops_the_sequence():
    seq = sequence(accept_timeout=2.0)
    seq.on_status('holding', 0.0)
    seq.tick(0.0)
    assert seq.tick(1.9)[0] is None and not seq.done
    goal, messages = seq.tick(2.1)
    assert goal is None and seq.done and not seq.all_reached
    assert 'not accepted within 2 s' in seq.outcomes[0].failure
    assert messages[0][0] == 'error'


@pytest.mark.parametrize('status', ['stopping', 'error'])
def test_a_dropped_goal_is_sent_again_once_the_controller_holds_again(status):
    # A stall of the joint states makes the controller drop its goal and hold: the same goal
    # is sent again, with its timeouts anew, where the sender used to give up.
    seq = sequence(accept_timeout=2.0)
    seq.on_status('holding', 0.0)
    first, _ = seq.tick(0.0)
    seq.on_status('tracking', 0.5)
    seq.on_status(status, 1.0)
    goal, messages = seq.tick(1.1)
    assert goal is None and not seq.done and messages[0][0] == 'warning'
    assert seq.tick(5.0)[0] is None          # no accept timeout while dropped
    seq.on_status('holding', 5.5)
    goal, messages = seq.tick(5.6)
    assert goal is not None and (goal.position == first.position).all() and goal.stamp == 5.6
    assert seq.outcomes[0].resent == 1 and len(seq.outcomes) == 1
    assert seq.tick(7.0)[0] is None and not seq.done     # 1.4 s: within the accept timeout
    seq.on_status('tracking', 7.1)
    seq.on_status('reached', 8.0)
    goal, _ = seq.tick(8.5)
    assert seq.outcomes[0].reached and goal is not None          # the next waypoint


def test_holding_after_the_goal_was_accepted_is_a_drop_even_when_the_stopping_was_missed():
    # A status subscriber on a loaded machine may see tracking -> holding only (the latched
    # status's 'stopping' in between overwritten): the goal is gone all the same, sent again.
    seq = sequence(accept_timeout=2.0)
    seq.on_status('holding', 0.0)
    first, _ = seq.tick(0.0)
    seq.on_status('tracking', 0.5)
    assert seq.tick(0.6)[0] is None
    seq.on_status('holding', 1.0)
    goal, messages = seq.tick(1.1)
    assert goal is None and messages[0][0] == 'warning' and 'dropped' in messages[0][1]
    goal, messages = seq.tick(1.2)
    assert goal is not None and (goal.position == first.position).all()
    assert seq.outcomes[0].resent == 1
    # Holding right after the re-send (before the controller took it) is no drop.
    assert seq.tick(1.3)[0] is None and seq.outcomes[0].resent == 1


@pytest.mark.parametrize('status', ['stopping', 'error'])
def test_a_goal_dropped_again_and_again_stops_the_sequence(status):
    seq = sequence()
    seq.on_status('holding', 0.0)
    seq.tick(0.0)
    t = 0.0
    for _ in range(RESENDS):
        seq.on_status('tracking', t + 0.1)
        seq.on_status(status, t + 0.2)
        seq.tick(t + 0.3)
        seq.on_status('holding', t + 0.4)
        assert seq.tick(t + 0.5)[0] is not None
        t += 1.0
    seq.on_status('tracking', t + 0.1)
    seq.on_status(status, t + 0.2)
    seq.tick(t + 0.3)
    assert seq.done and 'dropped by the controller' in seq.outcomes[0].failure


def test_a_goal_not_reached_in_time_is_given_up_for_the_next():
    seq = sequence(goal_timeout=5.0)
    seq.on_status('holding', 0.0)
    seq.tick(0.0)
    seq.on_status('tracking', 0.5)
    goal, messages = seq.tick(5.1)
    assert goal is not None and (goal.position == TASK.waypoints[1].position).all()
    assert seq.outcomes[0].failure == 'not reached within 5 s' and not seq.outcomes[0].reached
    assert messages[0][0] == 'warning'


def test_a_reached_status_that_flickers_does_not_settle():
    seq = sequence(settle_time=0.2)
    seq.on_status('holding', 0.0)
    seq.tick(0.0)
    seq.on_status('tracking', 0.1)
    seq.on_status('reached', 1.0)
    seq.on_status('tracking', 1.1)                    # a re-plan: not reached any more
    assert seq.tick(1.5)[0] is None and not seq.outcomes[0].reached


@pytest.mark.parametrize('times', [
    {'accept_timeout': -1.0}, {'goal_timeout': math.nan}, {'settle_time': math.inf}])
def test_bad_times_are_refused(times):
    with pytest.raises(InvalidParameterError):
        sequence(**times)


def test_no_waypoints_is_refused():
    with pytest.raises(InvalidParameterError, match='at least one waypoint'):
        GoalSequence((), 'base_link', 1.0, 1.0, 0.0)


def test_without_waiting_for_ready_the_first_goal_goes_at_the_first_tick():
    seq = sequence(wait_for_ready=False)
    goal, messages = seq.tick(0.0)                    # no status yet: the simulator's start
    assert goal is not None and goal.stamp == 0.0 and 'goal 1/4' in messages[0][1]
    assert seq.tick(0.0, ready=False)[0] is None      # handed out once only
    assert sequence(wait_for_ready=False).tick(0.0, ready=False)[0] is None


def test_send_at_stamps_the_goal_and_runs_the_goal_timeout_from_the_next_step():
    # The simulator decides after the step at t and sends with the next step, t + dt.
    dt = 0.002
    seq = sequence(wait_for_ready=False, goal_timeout=1.0, settle_time=0.0)
    first, _ = seq.tick(0.0, send_at=0.0)
    seq.on_status('tracking', 0.0)
    assert seq.tick(1.0 - 2 * dt, send_at=1.0 - dt)[0] is None
    goal, messages = seq.tick(1.0 - dt, send_at=1.0)  # 1 s after the send, at the next step
    assert goal is not None and goal.stamp == 1.0 and seq.outcomes[1].sent == 1.0
    assert seq.outcomes[0].failure == 'not reached within 1 s'
    seq.on_status('tracking', 1.0)                    # taken: the status published again
    seq.on_status('reached', 1.2)
    goal, _ = seq.tick(1.2, send_at=1.2 + dt)         # settle_time 0: at once
    assert seq.outcomes[1].reached_at == 1.2 and goal.stamp == 1.2 + dt


def test_a_goal_sent_while_the_previous_is_still_tracked_is_accepted_by_the_status_again():
    # The previous goal given up while tracking: the status stays 'tracking'; the controller
    # publishes it again for the goal it takes, and that is the acceptance.
    seq = sequence(goal_timeout=5.0, accept_timeout=2.0)
    seq.on_status('holding', 0.0)
    seq.tick(0.0)
    seq.on_status('tracking', 0.5)
    goal, _ = seq.tick(5.1)
    assert goal is not None and seq.outcomes[1].accepted is None
    seq.on_status('tracking', 5.2)
    assert seq.outcomes[1].accepted == pytest.approx(5.2)
    assert seq.tick(7.5)[0] is None and not seq.done      # past accept_timeout: still on
    seq.on_status('reached', 8.0)
    seq.tick(8.3)
    assert seq.outcomes[1].reached and not seq.outcomes[1].failure


def test_a_goal_refused_while_the_previous_is_still_tracked_is_not_reached_with_it():
    # The controller refuses the new goal and tracks on: no status is published again, so
    # the goal is not accepted, and the previous goal's 'reached' is not its.
    seq = sequence(goal_timeout=5.0, accept_timeout=2.0)
    seq.on_status('holding', 0.0)
    seq.tick(0.0)
    seq.on_status('tracking', 0.5)
    seq.tick(5.1)
    seq.on_status('reached', 6.0)                         # the previous goal, not this one
    seq.tick(6.5)
    assert not seq.outcomes[1].reached
    seq.tick(7.2)                                         # 2.1 s after the send
    assert seq.done and 'not accepted within 2 s' in seq.outcomes[1].failure
