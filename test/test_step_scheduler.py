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

"""StepScheduler: when the controller steps.

No ROS needed; the node's wiring is tested in test_ros_controller.py.
"""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.supervision.step_scheduler import StepScheduler, WATCHDOG_PERIODS
import pytest

pytestmark = pytest.mark.numpy_only

DT = 0.002


def drive(scheduler, events):
    """``events``: ``(time, 'state' | 'tick')``; the times that stepped, and on what."""
    steps = []
    for t, kind in sorted(events):
        step = (scheduler.on_joint_state(t) if kind == 'state' else scheduler.on_timer(t))
        if step:
            scheduler.stepped(t)
            steps.append((t, kind))
    return steps


def test_each_joint_state_steps_and_the_timer_does_not():
    scheduler = StepScheduler('joint_state', DT)
    states = [(DT * k + 0.0004, 'state') for k in range(100)]
    ticks = [(DT * k + 0.0011, 'tick') for k in range(100)]
    steps = drive(scheduler, states + ticks)
    assert [kind for _, kind in steps] == ['state'] * 100
    assert scheduler.watchdog_steps == 0 and scheduler.deferred == 0


def test_the_watchdog_steps_when_no_joint_state_came_for_one_and_a_half_periods():
    scheduler = StepScheduler('joint_state', DT)
    states = [(DT * k, 'state') for k in range(10)]            # then they stop
    ticks = [(DT * k + 0.001, 'tick') for k in range(30)]
    steps = drive(scheduler, states + ticks)
    watchdog = [t for t, kind in steps if kind == 'tick']
    last_state = DT * 9
    assert watchdog and all(t - last_state > WATCHDOG_PERIODS * DT for t in watchdog)
    # Every tick from the first one past 1.5 periods on steps: the stream never stops.
    assert len(watchdog) == len([t for t, _ in ticks if t - last_state > WATCHDOG_PERIODS * DT])
    assert scheduler.watchdog_steps == len(watchdog)


def test_a_joint_state_right_after_a_step_is_kept_for_the_next():
    scheduler = StepScheduler('joint_state', DT, min_interval=0.5)
    steps = drive(scheduler, [(0.0, 'state'), (0.0009, 'state'), (0.0011, 'state'),
                              (0.002, 'state')])
    # 0.9 ms after a step: deferred; 1.1 ms: steps; 0.9 ms after that: deferred.
    assert [t for t, _ in steps] == [0.0, 0.0011]
    assert scheduler.deferred == 2
    every = StepScheduler('joint_state', DT, min_interval=0.0)
    assert len(drive(every, [(0.0, 'state'), (0.0001, 'state')])) == 2


def test_the_timer_trigger_steps_on_every_tick_only():
    scheduler = StepScheduler('timer', DT)
    steps = drive(scheduler, [(DT * k, 'tick') for k in range(5)]
                  + [(DT * k + 0.0005, 'state') for k in range(5)])
    assert [kind for _, kind in steps] == ['tick'] * 5
    assert scheduler.watchdog_steps == 0


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.sampled_from(['state', 'tick'])),
                max_size=200))
def test_no_two_joint_state_steps_closer_than_the_interval(events):
    # Whatever the arrival pattern: joint-state steps keep the half period between them and
    # the previous step, and the watchdog never steps within 1.5 periods of a joint state.
    scheduler = StepScheduler('joint_state', DT, min_interval=0.5)
    last_step = last_state = -1.0
    for t, kind in sorted(events):
        if kind == 'state':
            step = scheduler.on_joint_state(t)
            if step:
                assert t - last_step >= 0.5 * DT
            last_state = t
        else:
            step = scheduler.on_timer(t)
            if step:
                assert t - last_state > WATCHDOG_PERIODS * DT
        if step:
            scheduler.stepped(t)
            last_step = t


@pytest.mark.parametrize('kwargs, needle', [
    ({'trigger': 'sometimes'}, 'step_trigger must be one of joint_state, timer'),
    ({'period': 0.0}, 'period'),
    ({'period': float('nan')}, 'period'),
    ({'min_interval': -1.0}, 'min_step_interval'),
    ({'min_interval': float('inf')}, 'min_step_interval'),
])
def test_constructor_validates(kwargs, needle):
    arguments = {'trigger': 'joint_state', 'period': DT, 'min_interval': 0.5}
    arguments.update(kwargs)
    with pytest.raises(InvalidParameterError, match=needle):
        StepScheduler(**arguments)


def test_reset_forgets_the_history_and_the_counters():
    scheduler = StepScheduler('joint_state', DT)
    drive(scheduler, [(0.0, 'state'), (0.0001, 'state'), (0.01, 'tick')])
    assert scheduler.deferred == 1 and scheduler.watchdog_steps == 1
    scheduler.reset()
    assert scheduler.deferred == 0 and scheduler.watchdog_steps == 0
    assert scheduler.on_joint_state(0.0102)        # no step remembered: steps at once
