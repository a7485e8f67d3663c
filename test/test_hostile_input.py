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

"""The control step under hostile input: bounded, finite, inside the limits, never jumping.

One regression test per way the step used to fail, with the input that made it fail, and a
property test that throws everything at it at once. Timing is not asserted here (benchmarks
print it: ``python -m joint_limits_qp bench``); what makes the time bounded is (iteration
caps, refused inputs, fixed-cost planning).
"""

import math

from command_support import assert_continuous
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from joint_limits_qp.config import load_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
from joint_limits_qp.motion.cartesian import CartesianController
from joint_limits_qp.motion.model import RobotModel
from joint_limits_qp.motion.qp import BoxQP
from joint_limits_qp.motion.trajectory import CartesianReference, GoalSpline, TrajectoryPoint
import numpy as np
import pinocchio as pin
import pytest

CONFIG = load_config()
DT = CONFIG.dt
LIMITS = CONFIG.limits
NAMES = CONFIG.joint_names
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def state(t, q, dq=None):
    return JointStateSample(t, tuple(NAMES), np.array(q, dtype=float),
                            None if dq is None else np.array(dq, dtype=float))


def goal_at(model, position, q=HOME):
    rotation = model.pose(q).rotation
    return PoseGoal(0.0, 'base_link', np.array(position, dtype=float),
                    np.array(pin.Quaternion(rotation).coeffs()))


class Arm:
    """The loop on a perfect position-controlled arm; the measurement can be replaced."""

    def __init__(self, loop):
        self.loop = loop
        self.q, self.dq, self.t = HOME.copy(), np.zeros(6), 0.0
        self.results = []

    def step(self, goal=None, measured='auto'):
        if measured == 'auto':
            measured = state(self.t, self.q, self.dq)
        result = self.loop.step(self.t, measured, goal)
        if result.command is not None:
            self.q, self.dq = result.command.copy(), result.velocity.copy()
        self.results.append(result)
        self.t += DT
        return result

    def commands(self):
        return np.array([r.command for r in self.results if r.command is not None])


def assert_safe(arm, model):
    """Every command finite, continuous and inside the robot's position limits."""
    commands = arm.commands()
    assert_continuous(commands, LIMITS.dq_max, LIMITS.ddq_max, DT)
    assert np.all(commands >= model.q_min - 1e-9) and np.all(commands <= model.q_max + 1e-9)


# -- 1. one step could take seconds -----------------------------------------------------------

def test_box_qp_caps_both_of_proxsuites_loops():
    """A badly scaled finite problem ends within the iteration budget, and the next is cold."""
    qp = BoxQP(6, max_iter=20, max_iter_in=10)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    H = A @ A.T * 1e-12 + np.diag([1e12, 1e-12, 1, 1, 1, 1])
    hard = qp.solve(H, rng.normal(size=6) * 1e150, -np.ones(6), np.ones(6))
    assert hard.iterations <= 20 * (10 + 1)
    easy = qp.solve(np.eye(6), np.full(6, 0.5), -np.ones(6), np.ones(6))
    assert easy.solved and easy.iterations <= 20
    assert np.allclose(easy.x, -0.5, atol=1e-9)


def test_box_qp_refuses_non_finite_input_without_calling_the_solver():
    qp = BoxQP(3)
    for H, g in ((np.eye(3), np.array([np.nan, 0.0, 0.0])),
                 (np.eye(3), np.array([1e200, 1e200, 0.0])),     # its square overflows
                 (np.diag([np.inf, 1.0, 1.0]), np.zeros(3))):
        solution = qp.solve(H, g, -np.ones(3), np.ones(3))
        assert solution.status == 'NON_FINITE_INPUT' and not solution.solved
    assert qp.solve(np.eye(3), np.zeros(3), -np.ones(3), np.ones(3)).solved


def test_cartesian_solve_at_absurd_states_is_capped(model):
    """At |q|, |dq| ~ 1e6 the QP took 1.2 M iterations; now at most the Cartesian budget."""
    controller = CartesianController(model)
    reference = TrajectoryPoint(model.pose(HOME), np.zeros(6), np.zeros(6))
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, dq = rng.normal(size=6) * 1e6, rng.normal(size=6) * 1e6
        solution = controller.solve(q, dq, reference, LIMITS.ddq_min, LIMITS.ddq_max)
        assert solution.qp.iterations <= controller.max_iterations
    # ... and an ordinary step afterwards is solved warm-free in a few iterations.
    solution = controller.solve(HOME, np.zeros(6), reference, LIMITS.ddq_min, LIMITS.ddq_max)
    assert solution.qp.solved and solution.qp.iterations <= 20


def test_a_goal_at_2e153_m_is_refused_and_the_arm_holds(model):
    arm = Arm(ControlLoop.from_config(CONFIG, model=model))
    arm.step()
    result = arm.step(goal_at(model, [2e153, 0.0, 0.0]))
    assert any('out of reach' in w for w in result.warnings)
    assert not result.goal_active
    for _ in range(50):
        result = arm.step()
        assert result.status == 'holding' and not result.fallback
    assert_safe(arm, model)
    assert np.allclose(arm.q, HOME, atol=1e-9)


# -- 2. a goal blew the budget -------------------------------------------------------------------

def test_splines_from_motion_respect_the_speeds_at_fine_samples(model):
    """The fixed-cost duration search, checked at 1000 samples of each spline.

    Started moving without acceleration, the speeds stay within their limits (to the 1 % that
    checking 64 samples can miss between them). A goal replacing
    another mid-motion (start acceleration up to ~1 m/s^2) cannot always be met by a quintic of
    any of the candidate durations; the least fast candidate is then taken: at most 1.35 times
    the limit here, where lengthening to the last candidate gave 27 times (a start
    acceleration makes long quintics overshoot).
    """
    rng = np.random.default_rng(2)
    parameters = CONFIG.spline
    home = model.pose(HOME)
    worst = 0.0
    for k in range(60):
        target = pin.SE3(pin.exp3(rng.normal(size=3) * 0.3) @ home.rotation,
                         home.translation + rng.normal(size=3) * 0.2)
        if k % 2:
            # A start within the limits (80 %), in a random direction.
            linear, angular = rng.normal(size=3), rng.normal(size=3)
            twist = 0.8 * np.r_[parameters.linear_speed * linear / np.linalg.norm(linear),
                                parameters.angular_speed * angular / np.linalg.norm(angular)]
            spline = GoalSpline(0.0, home, twist, np.zeros(6), target, parameters)
            t_switch, bound = 0.0, 1.01     # 64 samples checked, 1000 here
        else:
            reference = CartesianReference(home, parameters, 0.0)
            reference.set_goal(0.0, pin.SE3(home.rotation,
                                            home.translation + rng.normal(size=3) * 0.1))
            t_switch = rng.uniform(0.05, 0.3)
            spline, bound = reference.set_goal(t_switch, target), 1.35
        for s in np.linspace(0.0, spline.duration, 1000):
            twist = spline.evaluate(t_switch + s).twist
            ratio = max(np.linalg.norm(twist[:3]) / parameters.linear_speed,
                        np.linalg.norm(twist[3:]) / parameters.angular_speed)
            assert ratio <= bound, (k, ratio)
            worst = max(worst, ratio)
    assert worst > 1.0    # the mid-motion case does exceed: the bound above is what holds


def test_a_goal_every_third_step_keeps_the_stream_continuous(model):
    arm = Arm(ControlLoop.from_config(CONFIG, model=model))
    center = model.pose(HOME).translation
    for k in range(1500):
        goal = None
        if k % 3 == 0:
            goal = goal_at(model, center + [0.1 * math.sin(k / 50), 0.05 * math.cos(k / 70),
                                            -0.1])
        result = arm.step(goal)
        assert not result.fallback
    assert arm.loop.fallback_count == 0
    assert np.abs(np.array([r.velocity for r in arm.results])).max() > 0.05   # it moved
    assert_safe(arm, model)


# -- 3. non-finite commands got out and the loop never recovered --------------------------------

@pytest.mark.parametrize('failure', ['nan', 'exception', 'capped'])
def test_a_failed_qp_brakes_within_the_bounds_and_the_loop_recovers(model, failure,
                                                                   monkeypatch):
    loop = ControlLoop.from_config(CONFIG, model=model)
    arm = Arm(loop)
    arm.step(goal_at(model, model.pose(HOME).translation + [0.15, 0.1, -0.2]))
    for _ in range(300):
        arm.step()
    assert np.abs(arm.dq).max() > 0.05
    controller = loop._controller
    solve = controller.solve

    def broken(*args, **kwargs):
        solution = solve(*args, **kwargs)
        if failure == 'exception':
            raise RuntimeError('solver crashed')
        if failure == 'nan':
            return solution._replace(ddq=np.full(6, np.nan))
        qp = solution.qp
        return solution._replace(qp=type(qp)(qp.x, qp.z_box, 'PROXQP_MAX_ITER_REACHED',
                                             qp.iterations, qp.solve_time_us))
    monkeypatch.setattr(controller, 'solve', broken)
    for _ in range(5):
        result = arm.step()
        assert result.fallback and np.isfinite(result.command).all()
        assert np.all(result.acceleration >= result.lower - 1e-12)
        assert np.all(result.acceleration <= result.upper + 1e-12)
        # Braking: no joint speeds up.
        assert np.all(np.abs(result.velocity) <= np.abs(arm.results[-2].velocity) + 1e-12)
    assert loop.fallback_count == 5
    monkeypatch.setattr(controller, 'solve', solve)
    for _ in range(2000):
        result = arm.step()
        if result.goal_reached:
            break
    assert result.goal_reached and not result.fallback
    assert_safe(arm, model)


def test_brake_never_raises_and_brakes_within_the_bounds(model):
    loop = ControlLoop.from_config(CONFIG, model=model)
    assert loop.brake(0.0, 'before anything').command is None
    arm = Arm(loop)
    arm.step(goal_at(model, model.pose(HOME).translation + [0.15, 0.1, -0.2]))
    for _ in range(300):
        arm.step()
    speed = np.abs(arm.dq).max()
    for _ in range(400):
        result = loop.brake(arm.t, 'the caller failed')
        arm.results.append(result)
        arm.q, arm.dq, arm.t = result.command.copy(), result.velocity.copy(), arm.t + DT
        assert result.status == 'error' and result.fallback == 'the caller failed'
    assert speed > 0.05 and np.abs(arm.dq).max() == 0.0
    assert not loop.goal_active
    assert_safe(arm, model)


# -- 4. absurd joint states were believed -------------------------------------------------------

@pytest.mark.parametrize('value', [1e155, 1e20, 7.0, -1e300])
def test_absurd_joint_positions_are_refused_never_commanded(model, value):
    arm = Arm(ControlLoop.from_config(CONFIG, model=model))
    for _ in range(10):
        arm.step()
    for _ in range(60):   # persistent: more than resync_samples, longer than the timeout
        q = arm.q.copy()
        q[0] = value
        result = arm.step(measured=state(arm.t, q))
        assert any('joint state refused' in w and 'shoulder_pan_joint' in w
                   for w in result.warnings)
    assert arm.loop.states_refused == 60 and arm.loop.resync_count == 0
    assert result.status == 'stopping'      # a stream of them is no joint state at all
    assert_safe(arm, model)
    assert np.abs(arm.commands()).max() < 7.0
    # Real joint states again: it carries on.
    for _ in range(10):
        result = arm.step()
    assert result.status == 'holding'


def test_a_joint_state_with_more_positions_than_names_is_refused(model):
    loop = ControlLoop.from_config(CONFIG, model=model)
    sample = JointStateSample(0.0, tuple(NAMES), np.r_[HOME, 0.0, 0.0], None)
    result = loop.step(0.0, sample)
    assert result.status == 'error' and result.command is None
    assert any('8 positions for 6 names' in w for w in result.warnings)
    sample = JointStateSample(0.0, tuple(NAMES), HOME.copy(), np.zeros(5))
    assert any('5 velocities for 6 names' in w for w in loop.step(0.0, sample).warnings)


# -- everything at once -------------------------------------------------------------------------

huge = st.sampled_from([0.0, 1e-300, 1e3, 1e20, 1e155, 1e300, -1e300, math.nan, math.inf])
joint_states = st.one_of(
    st.none(),
    st.just('true'),
    st.tuples(st.integers(0, 5), huge),
    st.tuples(st.just('velocity'), st.integers(0, 5), huge),
    st.tuples(st.just('late'), st.integers(1, 100)),
)
goals = st.one_of(st.none(), st.none(), st.none(),
                  st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-1.0, 1.5)),
                  st.tuples(huge, huge, huge))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(events=st.lists(st.tuples(joint_states, goals), min_size=50, max_size=300))
def test_no_input_sequence_gets_a_bad_command_out(model, events):
    """Random floods of absurd states and goals: every command finite, continuous, inside."""
    arm = Arm(ControlLoop.from_config(CONFIG, model=model))
    arm.step()
    true_states = []
    for measurement, goal in events:
        true_states.append(state(arm.t, arm.q, arm.dq))
        if measurement == 'true':
            measured = true_states[-1]
        elif measurement is None:
            measured = None
        elif measurement[0] == 'late':
            measured = true_states[max(0, len(true_states) - 1 - measurement[1])]
        else:
            q, dq = arm.q.copy(), arm.dq.copy()
            if measurement[0] == 'velocity':
                dq[measurement[1]] = measurement[2]
            else:
                q[measurement[0]] = measurement[1]
            measured = state(arm.t, q, dq)
        pose_goal = None
        if goal is not None:
            pose_goal = goal_at(model, goal)
        result = arm.step(pose_goal, measured)
        if result.command is not None:
            assert np.isfinite(result.command).all()
    assert_safe(arm, model)
