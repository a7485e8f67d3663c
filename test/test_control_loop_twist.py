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

"""ControlLoop with twist commands: one input at a time, switched without a jump."""

import math

from command_support import assert_continuous
from joint_limits_qp.config import load_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
from joint_limits_qp.motion.model import RobotModel
from joint_limits_qp.teleop.twist import TwistCommand, TwistParameters
import numpy as np
import pinocchio as pin
import pytest

CONFIG = load_config()
DT = CONFIG.dt
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
NAMES = CONFIG.joint_names


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


class Run:
    """The loop closed on a perfect position-controlled arm (measurement = last command)."""

    def __init__(self, loop, q0=HOME):
        self.loop = loop
        self.q = np.array(q0, dtype=float)
        self.dq = np.zeros(len(q0))
        self.t = 0.0
        self.results = []

    def step(self, goal=None, twist=None):
        measured = JointStateSample(self.t, tuple(NAMES), self.q.copy(), self.dq.copy())
        result = self.loop.step(self.t, measured, goal, twist)
        if result.command is not None:
            self.q, self.dq = result.command.copy(), result.velocity.copy()
        self.results.append(result)
        self.t += DT
        return result

    def stream(self, seconds, linear=(0.0, 0.0, 0.0), angular=(0.0, 0.0, 0.0), frame='base'):
        """A command every step for ``seconds``, stamped now."""
        for _ in range(int(round(seconds / DT))):
            self.step(twist=TwistCommand(self.t, linear, angular, frame))

    def idle(self, seconds):
        for _ in range(int(round(seconds / DT))):
            self.step()

    def tool_speed(self, model):
        kinematics = model.kinematics(self.q, self.dq)
        return kinematics.jacobian.dot(self.dq)

    def commands(self):
        return np.array([r.command for r in self.results if r.command is not None])


def goal_pose(model, q, dp=(0.0, 0.0, 0.0)):
    pose = model.pose(q)
    return PoseGoal(0.0, 'base_link', pose.translation + np.asarray(dp),
                    np.array(pin.Quaternion(pose.rotation).coeffs()))


def assert_inside_limits(run):
    limits = run.loop.limits
    commands = run.commands()
    assert np.all(commands >= limits.q_min - 1e-9) and np.all(commands <= limits.q_max + 1e-9)
    velocities = np.array([r.velocity for r in run.results if r.velocity is not None])
    assert np.all(np.abs(velocities) <= limits.dq_max + 1e-9)
    accelerations = np.array([r.acceleration for r in run.results if r.acceleration is not None])
    assert np.all(accelerations >= limits.ddq_min - 1e-9)
    assert np.all(accelerations <= limits.ddq_max + 1e-9)


def test_a_twist_step_moves_the_tool_along_it_and_reaches_its_speed(model):
    run = Run(ControlLoop.from_config(CONFIG, model=model))
    run.idle(0.1)
    start = model.pose(run.q).translation.copy()
    parameters = run.loop.twist
    ramp = 0.1 / parameters.max_linear_acceleration
    reached_at = None
    t0 = run.t
    for _ in range(int(0.6 / DT)):
        run.step(twist=TwistCommand(run.t, (0.0, 0.1, 0.0), (0.0, 0.0, 0.0)))
        assert run.results[-1].status == 'teleop_twist'
        if reached_at is None and run.tool_speed(model)[1] >= 0.095:
            reached_at = run.t - t0
    assert reached_at is not None and reached_at <= ramp + 0.02, (reached_at, ramp)
    moved = model.pose(run.q).translation - start
    assert moved[1] > 0.03 and abs(moved[0]) < 1e-3 and abs(moved[2]) < 1e-3, moved
    assert_continuous(run.commands(), run.loop.limits.dq_max, run.loop.limits.ddq_max, DT)
    assert_inside_limits(run)
    assert run.loop.twists_accepted == int(0.6 / DT) and run.loop.twists_refused == 0


def test_a_stream_that_stops_comes_to_rest_within_the_timeout_and_the_ramp(model):
    run = Run(ControlLoop.from_config(CONFIG, model=model))
    run.idle(0.05)
    run.stream(0.5, linear=(0.1, 0.0, 0.0))
    stopped = run.t
    parameters = run.loop.twist
    budget = parameters.timeout + 0.1 / parameters.max_linear_acceleration + 0.3
    while run.t < stopped + budget and run.results[-1].status == 'teleop_twist':
        run.step()
    assert run.results[-1].status == 'holding', run.results[-1].status
    run.idle(0.5)
    assert float(np.abs(run.dq).max()) < 1e-3
    assert_continuous(run.commands(), run.loop.limits.dq_max, run.loop.limits.ddq_max, DT)
    assert_inside_limits(run)


def test_a_goal_takes_over_from_a_twist_and_a_twist_from_a_goal_without_a_jump(model):
    run = Run(ControlLoop.from_config(CONFIG, model=model))
    run.idle(0.05)
    run.stream(0.3, linear=(0.0, 0.0, 0.1))
    # A goal mid-stream: the spline starts from the twist reference's state.
    run.step(goal=goal_pose(model, HOME, (0.0, 0.05, 0.0)))
    assert run.results[-1].status == 'tracking'
    run.idle(0.4)
    # A twist mid-goal: the goal is dropped, the stream takes over.
    run.stream(0.2, linear=(-0.05, 0.0, 0.0))
    assert run.results[-1].status == 'teleop_twist' and not run.results[-1].goal_active
    run.step(goal=goal_pose(model, HOME))
    for _ in range(int(8.0 / DT)):
        if run.step().goal_reached:
            break
    assert run.results[-1].goal_reached
    assert_continuous(run.commands(), run.loop.limits.dq_max, run.loop.limits.ddq_max, DT)
    assert_inside_limits(run)


@pytest.mark.parametrize('linear, reason', [((1e300, 0.0, 0.0), 'too_fast'),
                                            ((0.0, 0.6, 0.0), 'too_fast')])
def test_a_twist_too_fast_is_refused_with_its_reason_and_changes_nothing(model, linear, reason):
    run = Run(ControlLoop.from_config(CONFIG, model=model))
    run.idle(0.05)
    result = run.step(twist=TwistCommand(run.t, linear, (0.0, 0.0, 0.0)))
    assert result.status == 'holding'
    assert any('twist refused' in w and 'speed' in w for w in result.warnings), result.warnings
    assert run.loop.twists_refused == 1 and run.loop.twists_accepted == 0
    run.idle(0.2)
    assert np.allclose(run.commands(), HOME, atol=1e-12)


def test_stamps_going_back_and_stale_stamps_are_refused(model):
    run = Run(ControlLoop.from_config(CONFIG, model=model))
    run.idle(0.05)
    run.stream(0.05, linear=(0.05, 0.0, 0.0))
    accepted = run.loop.twists_accepted
    back = run.step(twist=TwistCommand(run.t - 0.02, (0.05, 0.0, 0.0), (0.0, 0.0, 0.0)))
    stale = run.step(twist=TwistCommand(run.t - 1.0, (0.05, 0.0, 0.0), (0.0, 0.0, 0.0)))
    for result in (back, stale):
        assert any('twist refused' in w for w in result.warnings), result.warnings
    assert run.loop.twists_accepted == accepted and run.loop.twists_refused == 2


def test_a_twist_into_a_joint_limit_keeps_every_limit(model):
    # The elbow's task limits are close to HOME: a stream that bends it runs into them.
    run = Run(ControlLoop.from_config(CONFIG, model=model))
    run.idle(0.05)
    run.stream(3.0, linear=(0.0, 0.0, -0.25))
    run.stream(2.0, linear=(0.25, 0.0, 0.0), angular=(0.0, 0.0, 0.5), frame='tool')
    run.idle(1.0)
    assert_continuous(run.commands(), run.loop.limits.dq_max, run.loop.limits.ddq_max, DT)
    assert_inside_limits(run)


def test_twist_limits_can_be_changed_and_are_validated(model):
    loop = ControlLoop.from_config(CONFIG, model=model)
    loop.set_twist_parameters(TwistParameters(max_linear_speed=0.05))
    run = Run(loop)
    run.idle(0.02)
    result = run.step(twist=TwistCommand(run.t, (0.1, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert any('twist refused' in w for w in result.warnings)
    with pytest.raises(Exception, match='TwistParameters'):
        loop.set_twist_parameters({'max_linear_speed': 1.0})


def test_the_twist_limits_come_from_the_configuration_and_change_at_run_time(model):
    from joint_limits_qp.config import load_config, update_config
    from joint_limits_qp.config.apply import apply_to_loop
    from joint_limits_qp.errors import ConfigError

    config = load_config(overrides=['twist.max_linear_speed=0.05', 'twist.timeout=0.2'])
    assert config.twist.max_linear_speed == 0.05 and config.twist.timeout == 0.2
    loop = ControlLoop.from_config(config, model=model)
    run = Run(loop)
    run.idle(0.02)
    result = run.step(twist=TwistCommand(run.t, (0.08, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert any('0.05' in w for w in result.warnings), result.warnings
    new = update_config(config, {'twist.max_linear_speed': 0.1})
    assert 'twist.max_linear_speed' in apply_to_loop(loop, config, new)
    result = run.step(twist=TwistCommand(run.t, (0.08, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert not result.warnings and result.status == 'teleop_twist'
    with pytest.raises(ConfigError, match='twist.timeout'):
        load_config(overrides=['twist.timeout=0.0'])
