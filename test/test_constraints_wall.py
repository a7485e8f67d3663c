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

"""Virtual walls: the bound along s against the paper's formulas, viability, the true arm."""

import math

from bound_oracle import invariance_position_bounds, position_bounds_within_step, viability_bounds
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from joint_limits_qp.config import load_config
from joint_limits_qp.constraints import (
    braking_capacity,
    check_braking,
    VirtualWall,
    wall_acceleration_bound,
    wall_viable,
)
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import make
from joint_limits_qp.motion.cartesian import CartesianController
from joint_limits_qp.motion.model import RobotModel
from joint_limits_qp.motion.trajectory import TrajectoryPoint
import numpy as np
import pinocchio as pin
import pytest

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
PERIODS = (0.001, 0.002, 0.008, 0.032)


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


@pytest.fixture(scope='module')
def config():
    return load_config()


# -- the bound along s, in one dimension ---------------------------------------------------

gaps = st.floats(-0.5, 2.0)
speeds = st.floats(-3.0, 3.0)
brakings = st.floats(0.05, 20.0)


@settings(max_examples=300, deadline=None)
@given(gaps, speeds, brakings, st.sampled_from(PERIODS))
def test_viability_bound_is_the_joint_construction_along_s(gap, v, a, dt):
    # Del Prete's construction for one joint with the upper limit d and braking a:
    # min(in-step (33)-(36), Algorithm 2 with stopping inside the step admissible).
    q, d = np.array([0.0]), np.array([gap])
    in_step = position_bounds_within_step(q, np.array([v]), np.array([-1e9]), d, dt)[1]
    viable = viability_bounds(q, np.array([v]), np.array([-1e9]), d, np.array([-a]),
                              np.array([a]), dt)[1]
    expected = float(np.minimum(in_step, viable)[0])
    got = float(wall_acceleration_bound(gap, v, a, dt))
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(gaps, speeds, brakings, st.sampled_from(PERIODS), st.sampled_from([1.0, 2.0, 5.0]))
def test_invariance_bound_is_algorithm_4_along_s(gap, v, a, dt, p):
    q, d = np.array([0.0]), np.array([gap])
    expected = invariance_position_bounds(q, np.array([v]), np.array([-1e9]), d,
                                          np.array([-a]), np.array([a]), p * dt)[1][0]
    if p != 1.0:
        expected = min(expected, 2.0 / dt ** 2 * (gap - dt * v))
    got = float(wall_acceleration_bound(gap, v, a, dt, 'invariance', p))
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(gaps, speeds, brakings, st.sampled_from(PERIODS),
       st.sampled_from(['viability', 'invariance']), st.sampled_from([1.0, 2.0]))
def test_the_scalar_hot_path_equals_the_vectorised_bound(model, gap, v, a, dt, method, p):
    wall = VirtualWall(model, dt, [0, 0, 1], 1.0, braking=a, method=method, p=p)
    assert wall.bound(gap, v) == pytest.approx(
        float(wall_acceleration_bound(gap, v, a, dt, method, p)), rel=1e-13, abs=1e-12)


def parabola_extremes(gap, v, dds, dt, instants=64):
    """The gap along the step with ``dds`` held, at ``instants`` and at the extreme."""
    times = list(np.linspace(0.0, dt, instants + 1)[1:])
    if dds < 0.0 and 0.0 < -v / dds < dt:
        times.append(-v / dds)
    return min(gap - (v * t + 0.5 * dds * t * t) for t in times)


@settings(max_examples=500, deadline=None)
@given(st.floats(0.0, 2.0), st.floats(-3.0, 3.0), brakings, st.sampled_from(PERIODS),
       st.floats(0.0, 1.0), st.floats(0.0, 200.0))
def test_from_viable_states_every_admissible_acceleration_keeps_the_wall(
        gap, v, a, dt, share, below):
    # Viable along s: in front of the wall and able to stop before it braking with a.
    assume(wall_viable(gap, v, a))
    bound = float(wall_acceleration_bound(gap, v, a, dt))
    assert bound >= -a - 1e-9 * (1.0 + a)        # braking with a is always admissible
    # Any acceleration in the bound: near it (share), or far below it (below).
    dds = bound - share * below
    assert parabola_extremes(gap, v, dds, dt) >= -1e-12 * (1.0 + gap)   # inside every step
    gap_next = gap - (v * dt + 0.5 * dds * dt * dt)
    v_next = v + dds * dt
    assert wall_viable(gap_next, v_next, a, tol=1e-9 * (1.0 + gap + v * v))


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 2.0), st.floats(-3.0, 3.0), brakings, st.sampled_from(PERIODS))
def test_invariance_keeps_the_wall_at_the_step_ends(gap, v, a, dt):
    assume(wall_viable(gap, v, a))
    dds = float(wall_acceleration_bound(gap, v, a, dt, 'invariance'))
    assert gap - (v * dt + 0.5 * dds * dt * dt) >= -1e-12 * (1.0 + gap)


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.5, 0.0, exclude_max=True), st.floats(0.0, 3.0), brakings,
       st.sampled_from(PERIODS))
def test_beyond_the_wall_the_bound_brings_it_back(gap, v, a, dt):
    # Outside (a wall added in front of the tool): the bound asks for the acceleration that
    # ends the step moving away from the wall, or closer to it than braking with a would.
    bound = float(wall_acceleration_bound(gap, v, a, dt))
    assert bound <= -v / dt + 1e-9
    assert not wall_viable(gap, v, a)


# -- the rows on the UR5e ---------------------------------------------------------------------


def test_rows_are_n_dot_the_point_kinematics(model):
    rng = np.random.default_rng(3)
    wall = VirtualWall(model, 0.002, [1.0, 2.0, -0.5], 0.4,
                       points=['tool0', ('forearm_link', [0.0, 0.0, 0.1]), 'wrist_2_link'],
                       braking=2.0, name='w')
    assert wall.n_rows == 3 and np.isclose(np.linalg.norm(wall.normal), 1.0)
    assert wall.labels == ('w/tool0', 'w/forearm_link+0,0,0.1', 'w/wrist_2_link')
    for _ in range(20):
        q, dq = HOME + rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
        kinematics = model.kinematics(q, dq)
        rows = wall.rows(q, dq, kinematics)
        assert rows.matrix.shape == (3, 6) and np.all(rows.lower == -np.inf)
        distances = wall.distances(q)
        np.testing.assert_allclose(rows.margin, distances, atol=1e-12)
        # dds = C ddq + n.drift: check C and the drift by differentiating s along a motion.
        ddq = rng.uniform(-1, 1, 6)
        h = 1e-4

        def s(t, q=q, dq=dq, ddq=ddq):
            return -wall.distances(q + dq * t + 0.5 * ddq * t * t)
        dds = (s(h) - 2 * s(0.0) + s(-h)) / h ** 2
        rows = wall.rows(q, dq, model.kinematics(q, dq))
        drift = np.array([wall.bound(m, float(c @ dq))         # the gap is the margin here
                          for m, c in zip(rows.margin, rows.matrix, strict=True)]) - rows.upper
        np.testing.assert_allclose(rows.matrix @ ddq + drift, dds, atol=1e-5)
        np.testing.assert_allclose(rows.matrix @ dq, (s(h) - s(-h)) / (2 * h), atol=1e-7)


@pytest.mark.parametrize('dt', [0.002, 0.008, 0.032])
@pytest.mark.parametrize('method', ['viability', 'invariance'])
def test_pushed_into_a_wall_the_arm_keeps_it(model, config, dt, method):
    # The closed loop on the true kinematics: the tool is sent 0.5 m beyond a wall 2-10 cm
    # away, in random directions, for 2 s; the joint bounds are viability's. The rows hold
    # for the parabola of s (exact); the arm's s(t) departs from it by O(dt^3), which the
    # tolerance allows for (1e-9 m at 2 ms, measured 4e-12 m; 3.3e-7 m at 32 ms).
    bounds = make('viability', config.limits, dt)
    rng = np.random.default_rng(11)
    tolerance = 1e-9 * (dt / 0.002) ** 3
    points = ['tool0', 'wrist_2_link']
    for _ in range(4):
        q = np.clip(HOME + rng.uniform(-0.3, 0.3, 6), config.limits.q_min + 0.1,
                    config.limits.q_max - 0.1)
        dq = np.zeros(6)
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        probe = VirtualWall(model, dt, normal, 0.0, points=points)
        offset = float(-probe.distances(q).min()) + rng.uniform(0.02, 0.1)
        wall = VirtualWall(model, dt, normal, offset, points=points, method=method)
        controller = CartesianController(model, constraints=[wall])
        pose = model.pose(q)
        goal = TrajectoryPoint(pin.SE3(pose.rotation, pose.translation + 0.5 * normal),
                               np.zeros(6), np.zeros(6))
        least_end = least_inside = np.inf
        for _ in range(int(2.0 / dt)):
            lower, upper = bounds.bounds(q, dq)
            solution = controller.solve(q, dq, goal, lower, upper)
            assert solution.qp.solved and solution.slack_used == 0
            ddq = solution.ddq
            if method == 'viability':
                for t in np.linspace(0.0, dt, 9)[1:-1]:
                    least_inside = min(least_inside, wall.distances(
                        q + dq * t + 0.5 * ddq * t * t).min())
            q, dq = q + dq * dt + 0.5 * ddq * dt * dt, dq + ddq * dt
            least_end = min(least_end, wall.distances(q).min())
        assert least_end >= -tolerance
        if method == 'viability':
            assert least_inside >= -tolerance
        assert least_end < 0.01        # it did push up to the wall


def test_a_wall_the_joints_cannot_keep_uses_the_slack_and_brakes(model, config):
    # The tool moving at 0.5 m/s straight at a wall 5 mm away (not viable with 1 m/s^2):
    # the row asks for more than the joint bounds allow, its slack is used, the joint bounds
    # win, and the QP brakes along the normal as hard as they allow.
    dt = 0.002
    bounds = make('viability', config.limits, dt)
    q = HOME.copy()
    kinematics = model.kinematics(q, np.zeros(6))
    direction = np.array([1.0, 0.0, 0.0])
    dq = np.linalg.lstsq(kinematics.jacobian, np.r_[0.5 * direction, 0, 0, 0], rcond=None)[0]
    wall = VirtualWall(model, dt, direction, kinematics.pose.translation[0] + 0.005)
    controller = CartesianController(model, constraints=[wall])
    goal = TrajectoryPoint(model.pose(q), np.r_[0.5 * direction, 0, 0, 0], np.zeros(6))
    lower, upper = bounds.bounds(q, dq)
    solution = controller.solve(q, dq, goal, lower, upper)
    rows = solution.rows[0]
    assert not rows.viable[0]
    assert solution.qp.solved and solution.slack_used == 1
    assert solution.used_slacks()[0][0] == 'wall/tool0'
    assert np.all(solution.ddq >= lower) and np.all(solution.ddq <= upper)
    # As hard as the box allows: the least n.(J ddq) over the box, to the QP's tolerance
    # (the slack's quadratic term trades a little of it against the task: 1 / slack weight).
    c = rows.matrix[0]
    hardest = float(np.minimum(c * lower, c * upper).sum())
    assert float(c @ solution.ddq) <= hardest + 1e-3 * abs(hardest)


# -- configuration -------------------------------------------------------------------------


def test_braking_capacity_is_the_box_linear_program(model, config):
    wall = VirtualWall(model, 0.002, [0.3, -1.0, 0.2], 0.3, points=['tool0', 'wrist_1_link'])
    limits = config.limits
    worst = braking_capacity(wall, limits.ddq_min, limits.ddq_max, limits.q_min, limits.q_max,
                             samples=50, seed=2, reach=math.inf)
    # At the worst configuration, no vertex of the acceleration box brakes harder.
    kinematics = model.kinematics(worst.q, np.zeros(6))
    index = wall.labels.index(worst.point)
    c = wall.rows(worst.q, np.zeros(6), kinematics).matrix[index]
    vertices = np.array(np.meshgrid(*[[lo, hi] for lo, hi in zip(
        limits.ddq_min, limits.ddq_max, strict=True)])).reshape(6, -1).T
    assert float(np.max(-(vertices @ c))) == pytest.approx(worst.deceleration, rel=1e-12)


def test_check_braking_refuses_what_the_joints_cannot_deliver(model, config):
    limits = config.limits
    args = (limits.ddq_min, limits.ddq_max, limits.q_min, limits.q_max)
    wall = VirtualWall(model, 0.002, [1, 0, 0], 0.5, braking=50.0, name='side')
    with pytest.raises(InvalidParameterError, match=r"wall 'side'.*50.*side/tool0"):
        check_braking(wall, *args, samples=200)
    check_braking(VirtualWall(model, 0.002, [1, 0, 0], 0.5, braking=0.5), *args, samples=200)


@pytest.mark.parametrize('kwargs, match', [
    ({'normal': [0, 0, 0]}, 'not all zero'), ({'normal': [1, 0]}, 'normal'),
    ({'normal': [np.nan, 0, 1]}, 'normal'), ({'offset': np.inf}, 'offset'),
    ({'braking': 0.0}, 'braking'), ({'braking': -1.0}, 'braking'),
    ({'method': 'cbf'}, 'method'), ({'p': 0.5}, 'p'), ({'margin': -0.1}, 'margin'),
    ({'points': ['nope']}, "frame 'nope'"), ({'points': [('tool0', [0, 1])]}, 'offset'),
    ({'points': []}, 'at least one'), ({'name': ''}, 'name'), ({'dt': 0.0}, 'dt'),
    ({'braking': True}, 'braking')])
def test_bad_walls_are_refused_by_name(model, kwargs, match):
    arguments = {'dt': 0.002, 'normal': [0, 0, 1], 'offset': 0.5}
    arguments.update(kwargs)
    with pytest.raises(InvalidParameterError, match=match):
        VirtualWall(model, arguments.pop('dt'), arguments.pop('normal'),
                    arguments.pop('offset'), **arguments)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([0.002, 0.008, 0.032]),
       st.sampled_from(['tool0', 'wrist_2_link', ('forearm_link', (0.0, 0.0, 0.1))]))
def test_every_qp_solution_from_a_viable_state_keeps_the_wall(model, config, seed, dt, point):
    # A random state near home moving at up to 0.5 m/s along a random wall's normal, placed so
    # that the state is viable along s, close to its boundary; a goal 0.5 m beyond the wall;
    # the QP with viability's joint bounds. (The row binds in about a quarter of the cases.)
    rng = np.random.default_rng(seed)
    q = np.clip(HOME + rng.uniform(-0.5, 0.5, 6), config.limits.q_min + 0.05,
                config.limits.q_max - 0.05)
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    braking = 1.0
    probe = VirtualWall(model, dt, normal, 0.0, points=[point], braking=braking)
    kinematics = model.kinematics(q, np.zeros(6))
    c = probe.rows(q, np.zeros(6), kinematics).matrix[0]
    assume(np.linalg.norm(c) > 0.05)
    speed = rng.uniform(-0.5, 0.5)
    dq = c * (speed / c.dot(c))                       # n . J_p dq = speed
    dq = np.clip(dq, -0.5 * config.limits.dq_max, 0.5 * config.limits.dq_max)
    v = float(c @ dq)
    gap = max(v, 0.0) ** 2 / (2.0 * braking) * rng.uniform(1.0, 1.5) + rng.uniform(0.0, 0.002)
    offset = float(-probe.distances(q)[0]) + gap
    wall = VirtualWall(model, dt, normal, offset, points=[point], braking=braking)
    controller = CartesianController(model, constraints=[wall])
    pose = model.pose(q)
    goal = TrajectoryPoint(pin.SE3(pose.rotation, pose.translation + 0.5 * normal
                                   + rng.uniform(-0.1, 0.1, 3)), np.zeros(6), np.zeros(6))
    lower, upper = make('viability', config.limits, dt).bounds(q, dq)
    solution = controller.solve(q, dq, goal, lower, upper)
    rows = solution.rows[0]
    assert rows.viable[0] and solution.qp.solved
    # What the joints can give along s within the bounds, at this state.
    capacity = float(np.minimum(c * lower, c * upper).sum())
    if capacity > rows.upper[0] + 1e-6:
        assert solution.slack_used == 1           # the row asks for more than the box allows
        return
    assert solution.slack_used == 0
    ddq = solution.ddq
    dds = float(rows.matrix[0] @ ddq) + (float(wall.bound(rows.margin[0], v)) - rows.upper[0])
    # Along s (the parabola the construction plans with): inside the step, then viable.
    assert parabola_extremes(gap, v, dds, dt) >= -1e-9
    assert wall_viable(gap - v * dt - 0.5 * dds * dt * dt, v + dds * dt, braking, tol=1e-9)
    # The arm's own s(t): the parabola's plus O(dt^3).
    inside = min(wall.distances(q + dq * t + 0.5 * ddq * t * t)[0]
                 for t in np.linspace(0.0, dt, 17)[1:])
    assert inside >= -1e-9 * (dt / 0.002) ** 3 * 100


@pytest.mark.parametrize('gap', [0.0, 5e-324, 2.2250738585e-313, 1e-300, 1e-12])
def test_next_to_the_wall_at_speed_the_rows_stay_finite_and_the_qp_solves(model, config, gap):
    # (35) grows as -ds^2 / (2 gap): at a subnormal gap it overflowed to -inf, which the QP
    # refuses (a braking fallback that ignores the wall). The row is floored instead.
    q = HOME.copy()
    kinematics = model.kinematics(q, np.zeros(6))
    dq = np.linalg.lstsq(kinematics.jacobian, np.r_[1.0, 0, 0, 0, 0, 0], rcond=None)[0]
    x = kinematics.pose.translation[0]
    wall = VirtualWall(model, 0.001, [1.0, 0.0, 0.0], x + gap)
    rows = wall.rows(q, dq, model.kinematics(q, dq))
    assert np.isfinite(rows.upper).all() and rows.upper[0] >= -1e6
    controller = CartesianController(model, constraints=[wall])
    lower, upper = make('viability', config.limits, 0.001).bounds(q, dq)
    solution = controller.solve(q, dq, TrajectoryPoint(kinematics.pose, np.zeros(6),
                                                       np.zeros(6)), lower, upper)
    assert solution.qp.solved and solution.slack_used == 1
    assert np.isfinite(solution.ddq).all()
