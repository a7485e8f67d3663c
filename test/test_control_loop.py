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

"""ControlLoop: joint order by name, goals, switching without jumps, state handling, safety."""

import dataclasses
import math

from command_support import assert_continuous
from joint_limits_qp.config import load_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
from joint_limits_qp.motion.model import RobotModel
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


def make_loop(model, **changes):
    loop = ControlLoop.from_config(CONFIG, model=model)
    for name, value in changes.items():
        setattr(loop, name, value)
    return loop


def sample(t, q, dq=None, order=None, extra=False):
    """A joint state of positions ``q`` (controller order) in the given name order."""
    order = list(order) if order is not None else sorted(NAMES)
    index = [NAMES.index(name) for name in order]
    names, position = list(order), list(np.asarray(q)[index])
    velocity = None if dq is None else list(np.asarray(dq)[index])
    if extra:
        names.insert(2, 'gripper_finger_joint')
        position.insert(2, 0.7)
        if velocity is not None:
            velocity.insert(2, 0.0)
    return JointStateSample(t, tuple(names), np.array(position),
                            None if velocity is None else np.array(velocity))


def goal_at(model, q, t=0.0, frame='base_link'):
    pose = model.pose(q)
    quaternion = pin.Quaternion(pose.rotation).coeffs()
    return PoseGoal(t, frame, pose.translation.copy(), np.array(quaternion))


def offset_goal(model, dp, t=0.0):
    pose = model.pose(HOME)
    return PoseGoal(t, 'base_link', pose.translation + np.asarray(dp),
                    np.array(pin.Quaternion(pose.rotation).coeffs()))


class Run:
    """The loop closed on a perfect position-controlled arm (measurement = last command)."""

    def __init__(self, loop, q0=HOME):
        self.loop = loop
        self.q = np.array(q0, dtype=float)
        self.dq = np.zeros(len(q0))
        self.t = 0.0
        self.results = []

    def step(self, goal=None, measured='auto', **sample_options):
        if measured == 'auto':
            measured = sample(self.t, self.q, self.dq, **sample_options)
        result = self.loop.step(self.t, measured, goal)
        if result.command is not None:
            self.q, self.dq = result.command.copy(), result.velocity.copy()
        self.results.append(result)
        self.t += DT
        return result

    def until_reached(self, limit=20.0):
        while self.t < limit:
            if self.step().goal_reached:
                return True
        return False

    def commands(self):
        return np.array([r.command for r in self.results if r.command is not None])


def second_difference_ok(commands, ddq_max, tolerance=1e-9):
    """|q_{k+1} - 2 q_k + q_{k-1}| <= dt^2 ddq_max: no jump beyond the acceleration limits."""
    second = np.abs(np.diff(commands, n=2, axis=0))
    return np.all(second <= DT * DT * ddq_max * (1.0 + 1e-6) + tolerance), second.max()


def test_waits_for_a_joint_state(model):
    loop = make_loop(model)
    result = loop.step(0.0, None, offset_goal(model, [0.0, 0.0, -0.1]))
    assert result.status == 'waiting' and result.command is None
    assert any('no valid joint state' in w for w in result.warnings)
    assert not loop.initialised


def test_holds_position_until_the_first_goal(model):
    run = Run(make_loop(model))
    for _ in range(200):
        result = run.step()
        assert result.status == 'holding' and not result.goal_active
    assert np.allclose(run.commands(), HOME, atol=1e-9)


def test_joint_states_in_any_order_with_extra_joints(model):
    """Alphabetical (the UR driver), reversed, shuffled with an extra joint: same commands."""
    rng = np.random.default_rng(3)
    orders = [sorted(NAMES), list(reversed(NAMES)), list(rng.permutation(NAMES))]
    goal = offset_goal(model, [0.05, -0.05, -0.1])
    runs = [Run(make_loop(model)) for _ in orders]
    for k in range(300):
        for run, order in zip(runs, orders, strict=True):
            run.step(goal if k == 0 else None, order=order, extra=order is orders[2])
    reference = runs[0].commands()
    assert np.ptp(reference[:, 1]) > 1e-3    # it moved
    for run in runs[1:]:
        assert np.array_equal(run.commands(), reference)


def test_reaches_a_goal_and_reports_it(model):
    run = Run(make_loop(model))
    first = run.step(offset_goal(model, [0.1, 0.0, -0.1]))
    assert first.goal_active and first.status == 'tracking'
    assert run.until_reached()
    result = run.results[-1]
    assert result.status == 'reached' and not result.goal_active
    position_error, rotation_error = run.loop.goal_error(run.q)
    assert position_error <= CONFIG.position_tolerance
    assert rotation_error <= CONFIG.orientation_tolerance
    assert result.solution.solved and result.solve_time_us > 0 and result.step_time_us > 0
    assert result.lower.shape == result.upper.shape == (6,)


def test_goal_replaced_mid_motion(model):
    run = Run(make_loop(model))
    run.step(offset_goal(model, [0.15, 0.1, -0.15]))
    for _ in range(600):
        run.step()
    assert run.results[-1].goal_active and np.max(np.abs(run.dq)) > 0.05   # mid-motion
    second = offset_goal(model, [-0.1, 0.05, 0.05])
    run.step(second)
    assert run.until_reached()
    ok, worst = second_difference_ok(run.commands(), CONFIG.limits.ddq_max)
    assert ok, worst
    pose = model.pose(run.q)
    assert np.linalg.norm(pose.translation - second.position) < CONFIG.position_tolerance


@pytest.mark.parametrize('method, params', [
    ('naive', {}), ('psap', {'p': 100.0}), ('cbf', {'alpha': 15.0}), ('viability', {}),
    ('invariance', {'p': 1.0})])
def test_method_switched_mid_motion_without_a_jump(model, method, params):
    run = Run(make_loop(model))
    run.step(offset_goal(model, [0.15, 0.1, -0.2]))
    for _ in range(500):
        run.step()
    run.loop.set_method(method, **params)
    assert run.step().method == method
    for _ in range(300):
        run.step()
    run.loop.set_method('invariance', p=2.0)
    assert run.until_reached()
    ok, worst = second_difference_ok(run.commands(), CONFIG.limits.ddq_max)
    assert ok, worst


def test_switching_near_a_limit_without_a_jump(model):
    """Switched while a joint brakes at its limit: still within the acceleration limits."""
    limits = CONFIG.limits
    q0 = HOME.copy()
    q0[1] = limits.q_max[1] - 0.05          # shoulder_lift near its upper limit
    run = Run(make_loop(model), q0=q0)
    run.q, run.dq = q0, np.zeros(6)
    # A goal that pushes shoulder_lift past its limit.
    q_goal = q0.copy()
    q_goal[1] += 0.3
    run.step(goal_at(model, q_goal))
    for k in range(1500):
        if k == 200:
            run.loop.set_method('viability')
        if k == 400:
            run.loop.set_method('cbf', alpha=15.0)
        if k == 600:
            run.loop.set_method('invariance', p=2.0)
        run.step()
    commands = run.commands()
    ok, worst = second_difference_ok(commands, limits.ddq_max)
    assert ok, worst
    assert commands[:, 1].max() <= limits.q_max[1] + 2.5e-6


def test_bad_method_keeps_the_old_one(model):
    loop = make_loop(model)
    with pytest.raises(InvalidParameterError, match='unknown method'):
        loop.set_method('magic')
    with pytest.raises(InvalidParameterError, match='p'):
        loop.set_method('invariance', p=0.1)
    assert loop.method == 'invariance' and loop.method_params == {'p': 2.0}


def test_gains_switched_mid_motion(model):
    run = Run(make_loop(model))
    run.step(offset_goal(model, [0.1, 0.1, -0.1]))
    for _ in range(400):
        run.step()
    run.loop.set_gains(stiffness=40.0)
    assert np.allclose(run.loop.gains.damping, 2.0 * math.sqrt(40.0))
    run.loop.set_gains(damping=5.0)
    assert np.allclose(run.loop.gains.stiffness, 40.0) and np.allclose(
        run.loop.gains.damping, 5.0)
    assert run.until_reached()
    ok, worst = second_difference_ok(run.commands(), CONFIG.limits.ddq_max)
    assert ok, worst
    with pytest.raises(InvalidParameterError, match='stiffness'):
        run.loop.set_gains(stiffness=-1.0)


def test_goal_in_another_frame_is_refused(model):
    run = Run(make_loop(model))
    run.step()
    result = run.step(dataclasses.replace(offset_goal(model, [0.1, 0.0, 0.0]), frame_id='world'))
    assert not result.goal_active and result.status == 'holding'
    assert any("frame 'world'" in w and "'base_link'" in w for w in result.warnings)
    for _ in range(100):
        run.step()
    assert np.allclose(run.commands(), HOME, atol=1e-9)


@pytest.mark.parametrize('position, quaternion, message', [
    ([math.nan, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0], 'non-finite position'),
    ([0.3, 0.0, 0.3], [0.0, math.inf, 0.0, 0.0], 'non-finite orientation'),
    ([0.3, 0.0], [0.0, 1.0, 0.0, 0.0], 'position has shape (2,)'),
    (['x', 0.0, 0.3], [0.0, 1.0, 0.0, 0.0], 'must be numbers'),
    ([0.3, 0.0, 0.3], [0.0, 0.0, 0.0, 0.0], 'zero norm'),
])
def test_non_finite_goal_is_refused(model, position, quaternion, message):
    run = Run(make_loop(model))
    run.step()
    result = run.step(PoseGoal(0.0, 'base_link', np.array(position), np.array(quaternion)))
    assert not result.goal_active
    assert any(message in w for w in result.warnings), result.warnings
    assert np.allclose(run.commands(), HOME, atol=1e-9)


def test_missing_joint_stops_without_moving_towards_a_limit(model):
    run = Run(make_loop(model))
    run.step(offset_goal(model, [0.15, 0.1, -0.2]))
    for _ in range(600):
        run.step()
    moving = np.abs(run.dq)
    assert moving.max() > 0.05
    partial = [n for n in sorted(NAMES) if n != 'elbow_joint']
    result = run.step(order=partial)
    assert result.status == 'error' and not result.goal_active
    assert any('elbow_joint' in w for w in result.warnings), result.warnings
    speeds = [np.abs(run.dq)]
    for _ in range(300):
        result = run.step(order=partial)
        assert result.status == 'error'
        speeds.append(np.abs(run.dq))
    speeds = np.array(speeds)
    # Each joint only slows down, and comes to rest.
    assert np.all(np.diff(speeds, axis=0) <= 1e-12)
    assert np.allclose(speeds[-1], 0.0)
    at_rest = run.commands()[-1].copy()
    for _ in range(50):
        run.step(order=partial)
    assert np.array_equal(run.commands()[-1], at_rest)
    # The state comes back: the loop holds there until a new goal.
    for _ in range(50):
        assert run.step().status == 'holding'
    assert np.allclose(run.commands()[-1], at_rest, atol=1e-9)


def test_missing_joint_before_any_state_gives_no_command(model):
    loop = make_loop(model)
    result = loop.step(0.0, sample(0.0, HOME, order=sorted(NAMES)[1:]))
    assert result.status == 'error' and result.command is None
    assert 'elbow_joint' in result.warnings[0]


def test_non_finite_measurement_is_an_error(model):
    run = Run(make_loop(model))
    run.step()
    q = run.q.copy()
    q[3] = math.nan
    result = run.step(measured=sample(run.t, q))
    assert result.status == 'error' and 'wrist_1_joint' in ' '.join(result.warnings)
    assert np.all(np.isfinite(result.command))


def test_small_drift_is_ignored_large_drift_converges_without_a_jump(model):
    """The bounds use the integrated command; a real disagreement makes it converge, smoothly."""
    run = Run(make_loop(model))
    run.step()
    # 0.01 rad off in wrist_1, within the 0.05 rad threshold: the command ignores it.
    measured = run.q.copy()
    measured[3] += 0.01
    result = run.step(measured=sample(run.t, measured, np.zeros(6)))
    assert not result.resynchronised
    assert np.allclose(result.command, HOME, atol=1e-9)
    # 0.08 rad off (e.g. the arm was pushed) and staying there: after resync_samples joint
    # states in a row the command converges to it, within the limits, and says so.
    measured = run.q.copy()
    measured[3] += 0.08
    statuses = []
    for _ in range(2000):
        result = run.step(measured=sample(run.t, measured, np.zeros(6)))
        statuses.append(result.status)
        if result.resynchronised:
            break
    assert result.resynchronised and run.loop.resync_count == 1
    assert 'resynchronising' in statuses and statuses[-1] == 'holding'
    assert any('converged' in w for w in result.warnings)
    assert np.abs(result.command - measured).max() <= 0.1 * run.loop.resync_threshold
    assert_continuous(run.commands(), CONFIG.limits.dq_max, CONFIG.limits.ddq_max, DT)
    # Then it holds there: the arm is not pulled back.
    for _ in range(200):
        run.step()
    assert np.abs(run.q - measured).max() <= 0.1 * run.loop.resync_threshold
    assert_continuous(run.commands(), CONFIG.limits.dq_max, CONFIG.limits.ddq_max, DT)


def test_resynchronisation_keeps_the_goal_and_the_command_continuous(model):
    run = Run(make_loop(model))
    goal = offset_goal(model, [0.1, 0.05, -0.1])
    run.step(goal)
    for _ in range(300):
        run.step()
    measured = run.q.copy()
    measured[0] -= 0.1
    for _ in range(2000):
        result = run.step(measured=sample(run.t, measured, np.zeros(6)))
        if result.resynchronised:
            break
    assert result.resynchronised and result.goal_active
    assert run.until_reached()
    assert np.linalg.norm(model.pose(run.q).translation - goal.position) < 1e-3
    # Not only from the re-synchronised state on: the whole stream is continuous.
    assert_continuous(run.commands(), CONFIG.limits.dq_max, CONFIG.limits.ddq_max, DT)


@pytest.mark.parametrize('restamped', [False, True])
def test_a_late_measurement_is_judged_at_its_stamp(model, restamped):
    """Joint states 200 ms late: stamped when taken they are lag, not drift.

    The same states stamped on arrival (as if the stamp were ignored) disagree with the newest
    command by more than the threshold while the arm moves: that is what re-synchronised on
    lag before, and it shows the test can tell.
    """
    run = Run(make_loop(model))
    run.step(offset_goal(model, [0.2, 0.2, -0.25]))
    history = []
    lag = round(0.2 / DT)
    for _ in range(1500):
        history.append(sample(run.t, run.q, run.dq))
        old = history[-1 - lag] if len(history) > lag else history[0]
        if restamped:
            old = dataclasses.replace(old, stamp=run.t)
        run.step(measured=old)
    assert np.abs(np.array([r.velocity for r in run.results])).max() > 0.3   # it moved fast
    assert_continuous(run.commands(), CONFIG.limits.dq_max, CONFIG.limits.ddq_max, DT)
    if restamped:
        assert run.loop.resync_count > 0
    else:
        assert run.loop.resync_count == 0
        assert 'resynchronising' not in {r.status for r in run.results}


def test_joint_state_timeout_stops_the_arm(model):
    run = Run(make_loop(model))
    run.step(offset_goal(model, [0.15, 0.1, -0.2]))
    for _ in range(500):
        run.step()
    assert np.abs(run.dq).max() > 0.05
    statuses = [run.step(measured=None).status for _ in range(400)]
    timeout_steps = round(CONFIG.joint_state_timeout / DT)
    assert set(statuses[:timeout_steps - 1]) == {'tracking'}
    assert statuses[-1] == 'stopping' and not run.results[-1].goal_active
    assert np.allclose(run.dq, 0.0)
    assert any('no valid joint state' in w for w in run.results[-1].warnings)


def test_commands_stay_within_the_limits_near_them(model):
    """A goal beyond shoulder_lift's conservative limit: the command stops at the limit."""
    run = Run(make_loop(model))
    q_goal = HOME.copy()
    q_goal[1] = CONFIG.limits.q_max[1] + 0.3
    q_goal[2] = 1.0
    run.step(goal_at(model, q_goal))
    for _ in range(4000):
        result = run.step()
        assert np.all(result.acceleration >= result.lower - 1e-12)
        assert np.all(result.acceleration <= result.upper + 1e-12)
    commands = run.commands()
    assert commands[:, 1].max() > CONFIG.limits.q_max[1] - 1e-3      # it got there
    assert commands[:, 1].max() <= CONFIG.limits.q_max[1] + 2.5e-6   # see docs/ur5e.md
    assert np.all(np.abs(np.array([r.velocity for r in run.results])) <= math.pi + 1e-9)


@pytest.mark.parametrize('method', ['invariance', 'viability', 'cbf'])
def test_brake_to_rest_from_mid_motion_ends_at_rest_inside_the_limits(model, method):
    # A deactivation mid-motion (the node's smoothHalt): one command a period, each joint
    # decelerating within the bounds, the iterator ending at the first command at rest.
    loop = make_loop(model)
    loop.set_method(method)
    run = Run(loop)
    run.step(offset_goal(model, [0.15, 0.1, -0.15]))
    for _ in range(400):
        run.step()
    assert float(np.abs(run.dq).max()) > 0.1                  # moving
    commands = [r.command for r in run.results[-2:]]
    velocities = []
    for result in loop.brake_to_rest(run.t, 'deactivating'):
        commands.append(result.command)
        velocities.append(result.velocity)
        assert result.status == 'error' and 'braking: deactivating' in result.warnings
    limits = loop.limits
    assert np.abs(velocities[-1]).max() == 0.0                # ends at rest ...
    assert np.abs(velocities[-2]).max() > 0.0                 # ... at the first command there
    speeds = np.abs(np.array(velocities)).max(axis=1)
    assert np.all(np.diff(speeds) <= 1e-12)                   # slows down, never speeds up
    ok, worst = second_difference_ok(np.array(commands), np.maximum(limits.ddq_max,
                                                                    -limits.ddq_min))
    assert ok, worst
    q = np.array(commands)
    assert np.all(q >= limits.q_min - 1e-12) and np.all(q <= limits.q_max + 1e-12)
    slowest = min(limits.ddq_max.min(), (-limits.ddq_min).min())
    assert len(velocities) <= math.ceil(float(np.abs(run.dq).max()) / (slowest * DT)) + 10


def test_brake_to_rest_before_any_joint_state_sends_nothing(model):
    assert list(make_loop(model).brake_to_rest(0.0, 'deactivating')) == []
