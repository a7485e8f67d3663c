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

"""Faults between the controller and the hardware: limits held, recovery, what the user sees."""

import math

from joint_limits_qp.config import load_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.fake_hardware import FakeHardware
from joint_limits_qp.model import RobotModel
from joint_limits_qp.state import JointStateSample, PoseGoal
import numpy as np
import pinocchio as pin
import pytest

CONFIG = load_config(overrides=['trajectory.linear_speed=1.0', 'trajectory.angular_speed=2.0',
                                'trajectory.min_duration=0.3', 'method=viability'])
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
LIFT = 1


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def drive_goal(model):
    """A pose whose joint solution is 0.3 rad beyond shoulder_lift's upper limit."""
    q = HOME.copy()
    q[LIFT] = CONFIG.limits.q_max[LIFT] + 0.3
    q[2] = 1.0
    pose = model.pose(q)
    return PoseGoal(0.0, 'base_link', pose.translation.copy(),
                    np.array(pin.Quaternion(pose.rotation).coeffs()))


def closed_loop(model, steps, corrupt=None):
    """The loop on the fake hardware; ``corrupt(k, sample)`` may replace a joint state."""
    loop = ControlLoop.from_config(CONFIG, model=model)
    hardware = FakeHardware(CONFIG.joint_names, HOME, CONFIG.dt)
    goal = drive_goal(model)
    commands, results = [], []
    for k in range(steps):
        t = k * CONFIG.dt
        sample = hardware.joint_state(t)
        if corrupt is not None:
            sample = corrupt(k, sample)
        result = loop.step(t, sample, goal if k == 0 else None)
        hardware.command(result.command)
        hardware.step()
        commands.append(result.command.copy())
        results.append(result)
    return loop, np.array(commands), results


def glitched(at, count, value):
    """Joint states ``at`` .. ``at + count - 1`` read shoulder_lift as ``value``."""
    def corrupt(k, sample):
        if not at <= k < at + count:
            return sample
        position = sample.position.copy()
        position[sample.names.index('shoulder_lift_joint')] = value
        return JointStateSample(sample.stamp, sample.names, position, sample.velocity)
    return corrupt


def test_an_encoder_glitch_past_the_limit_is_ignored(model):
    """One joint state reading shoulder_lift 0.1 rad past its limit, at 2.3 rad/s.

    The loop used to re-synchronise to it: it commanded the arm to the glitch, 0.2 rad past the
    limit (sim faults, case jump). Now the glitch is ignored with a warning, and the commands
    are those of the run without it, to the bit.
    """
    _, clean, _ = closed_loop(model, 800)
    at = 700
    loop, commands, results = closed_loop(
        model, 800, glitched(at, 1, CONFIG.limits.q_max[LIFT] + 0.1))
    assert np.array_equal(commands, clean)
    assert loop.resync_count == 0
    assert any('ignored unless it persists (1/3)' in w for w in results[at].warnings)
    assert commands[:, LIFT].max() <= CONFIG.limits.q_max[LIFT] + 1e-9


def test_a_persistent_drift_resynchronises_at_rest(model):
    """Three joint states in a row 0.1 rad off: re-synchronised, at rest, with a warning."""
    at, value = 300, None
    loop, commands, results = closed_loop(model, 400, None)
    value = commands[at - 1, LIFT] - 0.1
    loop, commands, results = closed_loop(model, 400, glitched(at, 3, value))
    assert loop.resync_count == 1
    assert not results[at].resynchronised and not results[at + 1].resynchronised
    resync = results[at + 2]
    assert resync.resynchronised
    assert any('re-synchronised to the measurement at rest' in w for w in resync.warnings)
    # From the measurement at rest: the first command is within one step's acceleration of it.
    assert abs(resync.command[LIFT] - value) <= CONFIG.dt ** 2 * CONFIG.limits.ddq_max[LIFT]
    assert np.all(np.abs(resync.velocity) <= CONFIG.dt * CONFIG.limits.ddq_max + 1e-12)


def test_resync_samples_is_validated(model):
    for bad in (0, 1.5, True):
        with pytest.raises(InvalidParameterError, match='resync_samples'):
            ControlLoop(model, CONFIG.limits, CONFIG.dt, resync_samples=bad)


def test_the_initial_velocity_is_clipped_into_the_velocity_limits(model):
    loop = ControlLoop.from_config(CONFIG, model=model)
    names = CONFIG.joint_names
    velocity = np.zeros(6)
    velocity[3] = 40.0   # a glitch: 13 times wrist_1's limit
    result = loop.step(0.0, JointStateSample(0.0, names, HOME.copy(), velocity))
    assert np.all(np.abs(result.velocity) <= CONFIG.limits.dq_max + 1e-12)
