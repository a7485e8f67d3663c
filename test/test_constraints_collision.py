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

"""Collision distances: coal's d and witness points, dd and ddd, the rows in the QP."""

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
from joint_limits_qp.config import load_config
from joint_limits_qp.constraints import (
    CollisionDistance,
    load_collision_model,
    parse_collision_model,
    wall_acceleration_bound,
    wall_viable,
)
from joint_limits_qp.constraints.collision import default_collision_model_path
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import make
from joint_limits_qp.motion.cartesian import CartesianController
from joint_limits_qp.motion.model import RobotModel
from joint_limits_qp.motion.trajectory import TrajectoryPoint
import numpy as np
import pinocchio as pin
import pytest
import yaml

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
LINKS = ('forearm_link', 'wrist_1_link', 'wrist_2_link', 'wrist_3_link')
#: A bound on the neglected curvature term |e| of ddd (m/s^2) on smooth pairs at joint speeds
#: up to 1 rad/s: test_neglected_term_of_ddd_is_bounded measures it.
CURVATURE_BOUND = 4.0


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


@pytest.fixture(scope='module')
def config():
    return load_config()


def sphere_geometry(link, center, radius, link_radius=0.05, link_center=(0.0, 0.0, 0.0)):
    """A sphere on ``link`` and a sphere obstacle: the closed form is known."""
    return parse_collision_model({
        'links': {link: {'sphere': {'center': list(link_center), 'radius': link_radius}}},
        'obstacles': {'ball': {'sphere': {'center': list(center), 'radius': radius}}},
        'pairs': [[link, 'ball']]})


def link_point(model, link, offset=(0.0, 0.0, 0.0), q=None):
    """A point fixed on ``link`` in the base frame at ``q`` (pinocchio directly)."""
    return model.frame_pose(q, link).act(np.asarray(offset, dtype=float))


def drift_of(constraint, rows, dq):
    """``n^T (dJ_B - dJ_A) dq`` of the active rows: upper minus the bound ``U``."""
    gap = rows.margin - constraint.margin
    bound = wall_acceleration_bound(gap, rows.matrix @ dq, constraint.braking, constraint.dt,
                                    constraint.method, constraint.p)
    return rows.upper - bound


# -- distances and witness points ----------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2.5, 2.5), min_size=6, max_size=6),
       st.sampled_from(LINKS + ('upper_arm_link',)),
       st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8), st.floats(-0.6, 0.8)),
       st.floats(0.02, 0.2))
def test_sphere_sphere_distance_and_witnesses_are_the_closed_form(model, q, link, center, r):
    q = np.array(q)
    constraint = CollisionDistance(model, 0.002, sphere_geometry(link, center, r))
    (witness,) = constraint.witnesses(q)
    c1 = link_point(model, link, q=q)
    c2 = np.array(center)
    gap = np.linalg.norm(c2 - c1)
    assume(gap > 1e-3)
    u = (c2 - c1) / gap
    assert witness.distance == pytest.approx(gap - r - 0.05, abs=1e-9)
    np.testing.assert_allclose(witness.point_a, c1 + 0.05 * u, atol=1e-9)
    np.testing.assert_allclose(witness.point_b, c2 - r * u, atol=1e-9)
    np.testing.assert_allclose(witness.normal, u, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2.5, 2.5), min_size=6, max_size=6), st.sampled_from(LINKS))
def test_capsule_to_table_is_the_lower_end_minus_the_radius(model, q, link):
    # The table is the half-space z <= -0.55: the capsule's distance is its lower axis end's
    # height above it minus its radius (the ends from the YAML's numbers, placed by pinocchio).
    q = np.array(q)
    geometry = load_collision_model()
    constraint = CollisionDistance(model, 0.002, geometry, obstacles=['table'])
    (k,) = [i for i, pair in enumerate(constraint.pairs) if pair == (link, 'table')]
    capsule = _capsule(link)
    ends = [link_point(model, link, capsule[end], q) for end in ('a', 'b')]
    expected = min(end[2] for end in ends) + 0.55 - capsule['radius']
    assert constraint.distances(q)[k] == pytest.approx(expected, abs=1e-9)


def test_the_capsules_follow_the_links(model):
    # Each capsule's axis spans its link as the kinematics place it: the upper arm's from the
    # shoulder to the elbow (0.425 m), the forearm's to the wrist (0.3922 m), within the mesh.
    doc = load_collision_model()
    assert set(doc.links) == {'base_link_inertia', 'shoulder_link', 'upper_arm_link',
                              'forearm_link', 'wrist_1_link', 'wrist_2_link', 'wrist_3_link'}
    for link, length in (('upper_arm_link', 0.425), ('forearm_link', 0.3922)):
        a, b = (np.array(_capsule(link)[end]) for end in ('a', 'b'))
        assert length - 0.02 <= np.linalg.norm(b - a) <= length + 0.02
        assert min(a[0], b[0]) <= -length + 0.04      # reaches the next joint along -x


# -- dd and ddd ----------------------------------------------------------------------------

states = st.tuples(st.integers(0, 2 ** 32 - 1), st.floats(0.1, 1.0))


@settings(max_examples=60, deadline=None)
@given(states)
def test_dd_is_the_derivative_of_d(model, state):
    # -C dq against central differences of coal's d along q + dq t, every pair of the model.
    seed, speed = state
    rng = np.random.default_rng(seed)
    q = HOME + rng.uniform(-1.0, 1.0, 6)
    dq = rng.uniform(-speed, speed, 6)
    constraint = CollisionDistance(model, 0.002, detection=10.0)
    rows = constraint.rows(q, dq, model.kinematics(q, dq))
    assert constraint.active == constraint.n_rows
    h = 1e-6
    fd = (constraint.distances(q + h * dq) - constraint.distances(q - h * dq)) / (2 * h)
    # Where a witness switches features (a capsule parallel to a face) d has a kink: one-sided
    # slopes differ there, and the central difference is their mean; skip those pairs.
    left = (constraint.distances(q) - constraint.distances(q - h * dq)) / h
    right = (constraint.distances(q + h * dq) - constraint.distances(q)) / h
    smooth = np.abs(left - right) < 1e-5
    assert smooth.sum() >= constraint.n_rows - 3
    np.testing.assert_allclose((-rows.matrix @ dq)[smooth], fd[smooth], atol=2e-6)


@settings(max_examples=60, deadline=None)
@given(states, st.sampled_from(LINKS), st.floats(-0.7, 0.7), st.floats(-0.7, 0.7))
def test_rows_are_the_kinematics_of_the_witness_points(model, state, link, x, y):
    # With the witness points held on their bodies and n held, n . (p_B - p_A) has the
    # derivatives C dq and C ddq - drift exactly: central differences of pinocchio's
    # positions of the body points along q + dq t + ddq t^2 / 2.
    seed, speed = state
    rng = np.random.default_rng(seed)
    q = HOME + rng.uniform(-1.0, 1.0, 6)
    dq = rng.uniform(-speed, speed, 6)
    ddq = rng.uniform(-3.0, 3.0, 6)
    constraint = CollisionDistance(model, 0.002, sphere_geometry(
        link, (x, y, 0.2), 0.1, link_center=(0.0, 0.03, -0.02)), detection=10.0)
    rows = constraint.rows(q, dq, model.kinematics(q, dq))
    (witness,) = constraint.witnesses(q)
    local = model.frame_pose(q, link).actInv(witness.point_a)

    def distance(t):
        return witness.normal.dot(witness.point_b - model.frame_pose(
            q + dq * t + 0.5 * ddq * t * t, link).act(local))

    h = 1e-4
    first = (distance(h) - distance(-h)) / (2 * h)
    second = (distance(h) - 2 * distance(0.0) + distance(-h)) / (h * h)
    assert -float(rows.matrix[0] @ dq) == pytest.approx(first, abs=1e-7)
    expected = -float(rows.matrix[0] @ ddq) + float(drift_of(constraint, rows, dq)[0])
    assert expected == pytest.approx(second, abs=1e-4)


def test_neglected_term_of_ddd_is_bounded(model):
    # e = d'' - (-C ddq + drift) on the model's smooth pairs (a sphere obstacle against each
    # capsule: the distance is C^1 and piecewise smooth), random states with |dq| <= 1 rad/s:
    # the bound CURVATURE_BOUND the QP tests allow for (it costs e dt^2 / 2 per step).
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(150):
        link = LINKS[rng.integers(len(LINKS))]
        q = HOME + rng.uniform(-1.0, 1.0, 6)
        dq = rng.uniform(-1.0, 1.0, 6)
        ddq = rng.uniform(-3.0, 3.0, 6)
        constraint = CollisionDistance(model, 0.002, ball_geometry(
            link, rng.uniform(-0.6, 0.6, 3)), detection=10.0)
        rows = constraint.rows(q, dq, model.kinematics(q, dq))
        h = 1e-4
        d = [constraint.distances(q + dq * t + 0.5 * ddq * t * t)[0] for t in (-h, 0.0, h)]
        second = (d[2] - 2 * d[1] + d[0]) / (h * h)
        model_ddd = -float(rows.matrix[0] @ ddq) + float(drift_of(constraint, rows, dq)[0])
        worst = max(worst, abs(second - model_ddd))
    assert 0.0 < worst <= CURVATURE_BOUND


def ball_geometry(link, center, radius=0.1):
    """The link's capsule of the model and a ball obstacle."""
    return parse_collision_model({
        'links': {link: {'capsule': _capsule(link)}},
        'obstacles': {'ball': {'sphere': {'center': list(center), 'radius': radius}}},
        'pairs': [[link, 'ball']]})


def _capsule(link):
    return yaml.safe_load(default_collision_model_path().read_text())['links'][link]['capsule']


# -- rows ----------------------------------------------------------------------------------

def test_far_pairs_are_inactive_and_near_ones_are_not(model):
    constraint = CollisionDistance(model, 0.002, detection=0.45, min_distance=0.02)
    dq = np.full(6, 0.3)
    rows = constraint.rows(HOME, dq, model.kinematics(HOME, dq))
    distance = rows.margin + 0.02
    far = distance > 0.45
    assert far.any() and (~far).any()
    assert constraint.active == int((~far).sum())
    np.testing.assert_array_equal(rows.active, ~far)      # the row QP leaves them out
    assert np.all(rows.matrix[far] == 0.0) and np.all(rows.upper[far] == 0.0)
    assert np.all(np.abs(rows.matrix[~far]).sum(axis=1) > 0.0)
    assert np.all(rows.lower == -np.inf) and rows.matrix.shape == (constraint.n_rows, 6)
    assert not constraint.two_sided


def test_without_a_pair_within_detection_no_row_is_active(model):
    constraint = CollisionDistance(model, 0.002, detection=0.03, min_distance=0.0)
    dq = np.full(6, 0.3)
    rows = constraint.rows(HOME, dq, model.kinematics(HOME, dq))
    assert constraint.active == 0 and not rows.active.any()
    assert np.all(rows.matrix == 0.0) and np.all(rows.upper == 0.0) and rows.viable.all()
    np.testing.assert_allclose(rows.margin, constraint.distances(HOME), atol=1e-12)
    with pytest.raises(ValueError):       # shared between steps: read-only
        rows.matrix[0, 0] = 1.0


# -- the QP --------------------------------------------------------------------------------

def test_the_controller_stacks_the_rows_of_every_step(model, config):
    # Steps alternating between pairs within detection and none (shared read-only rows, copied
    # once), next to a wall: the QP's C, sides and active mask are this step's rows.
    from joint_limits_qp.constraints import VirtualWall
    wall = VirtualWall(model, 0.002, (1.0, 0.0, 0.0), 0.6)
    near = CollisionDistance(model, 0.002, detection=0.45, min_distance=0.02)
    controller = CartesianController(model, constraints=[wall, near])
    # The soft QP's budget and a first attempt with hard rows (6 outer iterations).
    assert controller.max_iterations == 10 * 11 + 6 * 11
    assert CartesianController(model).max_iterations == 10 * 11
    rng = np.random.default_rng(5)
    goal = TrajectoryPoint(model.pose(HOME), np.zeros(6), np.zeros(6))
    seen = set()
    for k in range(40):
        near.detection = 0.45 if k % 3 else 0.03        # every third step: no pair within it
        q = HOME + rng.uniform(-0.2, 0.2, 6)
        dq = rng.uniform(-0.3, 0.3, 6)
        lower, upper = make('viability', config.limits, 0.002).bounds(q, dq)
        solution = controller.solve(q, dq, goal, lower, upper)
        assert solution.qp.solved
        stacked = solution.rows
        np.testing.assert_array_equal(controller._C, np.vstack([r.matrix for r in stacked]))
        np.testing.assert_array_equal(controller._row_upper,
                                      np.concatenate([r.upper for r in stacked]))
        np.testing.assert_array_equal(controller._row_lower,
                                      np.concatenate([r.lower for r in stacked]))
        np.testing.assert_array_equal(controller._row_active, np.concatenate(
            [np.ones(1, bool), stacked[1].active]))
        seen.add(int(stacked[1].active.sum()) > 0)
    assert seen == {True, False}


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([0.002, 0.008, 0.032]),
       st.sampled_from(LINKS))
def test_every_qp_solution_from_a_viable_state_keeps_the_distance(model, config, seed, dt,
                                                                  link):
    # A random state near home, a sphere obstacle placed so that the pair is viable along d
    # with a random approach speed; a random goal; the QP with viability's joint bounds.
    rng = np.random.default_rng(seed)
    q = np.clip(HOME + rng.uniform(-0.5, 0.5, 6), config.limits.q_min + 0.05,
                config.limits.q_max - 0.05)
    braking, d_min = 1.0, 0.02
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    far = link_point(model, link, (0.0, 0.0, 0.0), q) + 0.6 * direction
    (witness,) = CollisionDistance(model, dt, ball_geometry(link, far)).witnesses(q)
    speed = rng.uniform(-0.5, 0.5)
    gap = max(speed, 0.0) ** 2 / (2.0 * braking) * rng.uniform(1.0, 3.0) + rng.uniform(0.0,
                                                                                         0.05)
    # Moved along its normal towards the capsule, the ball keeps its witness: d = d_min + gap.
    center = far - witness.normal * (witness.distance - d_min - gap)
    constraint = CollisionDistance(model, dt, ball_geometry(link, center), min_distance=d_min,
                                   detection=10.0, braking=braking)
    assert constraint.distances(q)[0] == pytest.approx(d_min + gap, abs=1e-7)
    # dq: the approach speed along the pair's row (C dq = speed towards d_min).
    c = constraint.rows(q, np.zeros(6), model.kinematics(q, np.zeros(6))).matrix[0]
    assume(np.linalg.norm(c) > 0.05)
    dq = np.clip(c * (speed / c.dot(c)), -0.5 * config.limits.dq_max,
                 0.5 * config.limits.dq_max)
    controller = CartesianController(model, constraints=[constraint])
    pose = model.pose(q)
    goal = TrajectoryPoint(pin.SE3(pose.rotation, pose.translation + rng.uniform(-0.5, 0.5, 3)),
                           np.zeros(6), np.zeros(6))
    lower, upper = make('viability', config.limits, dt).bounds(q, dq)
    solution = controller.solve(q, dq, goal, lower, upper)
    rows = solution.rows[0]
    assume(rows.viable[0])
    assert solution.qp.solved
    c = rows.matrix[0]
    v = float(c @ dq)
    capacity = float(np.minimum(c * lower, c * upper).sum())
    if capacity > rows.upper[0] + 1e-6:
        assert solution.slack_used == 1           # the row asks for more than the box allows
        return
    assert solution.slack_used == 0
    ddq = solution.ddq
    gap = float(rows.margin[0])
    # Along d as planned (the parabola of the construction): inside the step, then viable.
    dds = float(c @ ddq) - float(drift_of(constraint, rows, dq)[0])      # -d'' planned
    ts = np.linspace(0.0, dt, 33)[1:]
    assert np.min(gap - v * ts - 0.5 * dds * ts * ts) >= -1e-9
    assert wall_viable(gap - v * dt - 0.5 * dds * dt * dt, v + dds * dt, braking, tol=1e-9)
    # The arm's own d(t): the parabola's minus at most the neglected term's e t^2 / 2.
    inside = min(constraint.distances(q + dq * t + 0.5 * ddq * t * t)[0] for t in ts)
    assert inside >= d_min - 0.5 * CURVATURE_BOUND * dt * dt - 1e-9


@pytest.mark.parametrize('dt', [0.002, 0.008])
def test_driven_into_the_box_the_arm_keeps_the_minimum_distance(model, config, dt):
    # The closed loop on the true kinematics: the tool's reference goes down at 0.2 m/s from
    # 0.6 m above the task's box to 0.15 m into it, with viability's joint bounds; every pair
    # of the model holds d >= d_min at the step ends and inside the steps (8 instants), minus
    # the neglected term's share, without the slack.
    bounds = make('viability', config.limits, dt)
    constraint = CollisionDistance(model, dt, min_distance=0.02, detection=0.25, braking=1.0)
    controller = CartesianController(model, constraints=[constraint])
    # Above the box (its top at z -0.40), tool down.
    q = np.array([-1.1, -1.2, 1.9, -2.27, -1.57, 0.0])
    pose = model.pose(q)
    assert pose.translation[2] > -0.2
    dq = np.zeros(6)
    start = pose.translation.copy()
    least = np.inf
    used = 0
    for step in range(int(4.0 / dt)):
        lower, upper = bounds.bounds(q, dq)
        z = max(start[2] - 0.2 * step * dt, -0.55)
        speed = 0.2 if z > -0.55 else 0.0
        goal = TrajectoryPoint(pin.SE3(pose.rotation, np.array([start[0], start[1], z])),
                               np.array([0.0, 0.0, -speed, 0.0, 0.0, 0.0]), np.zeros(6))
        solution = controller.solve(q, dq, goal, lower, upper)
        assert solution.qp.solved
        used += solution.slack_used
        ddq = solution.ddq
        for t in np.linspace(0.0, dt, 9)[1:]:
            least = min(least, constraint.distances(q + dq * t + 0.5 * ddq * t * t).min())
        q, dq = q + dq * dt + 0.5 * ddq * dt * dt, dq + ddq * dt
    assert used == 0
    assert least >= 0.02 - 0.5 * CURVATURE_BOUND * dt * dt
    assert least < 0.03                  # it did push up to the minimum distance


# -- bad input -----------------------------------------------------------------------------

@pytest.mark.parametrize('kwargs, match', [
    ({'obstacles': ['shelf']}, "obstacle 'shelf' is not in the collision model"),
    ({'detection': 0.01, 'min_distance': 0.02}, 'detection 0.01 m must exceed'),
    ({'braking': 0.0}, 'braking must be finite and > 0'),
    ({'min_distance': float('nan')}, 'min_distance must be finite'),
    ({'method': 'cbf'}, 'method must be one of'),
])
def test_bad_parameters_are_refused_by_name(model, kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        CollisionDistance(model, 0.002, **kwargs)


@pytest.mark.parametrize('document, match', [
    ({'links': {'forearm_link': {'capsule': {'a': [0, 0, 0], 'b': [0, 0, 1]}}}},
     "capsule needs 'radius'"),
    ({'links': {'forearm_link': {'cone': {}}}}, 'one of capsule, sphere, box, plane'),
    ({'links': {'forearm_link': {'sphere': {'center': [0, 0], 'radius': 0.1}}}},
     'sphere.center must be 3'),
    ({'links': {'forearm_link': {'sphere': {'center': [0, 0, 0], 'radius': 0.1}}},
      'pairs': [['forearm_link', 'shelf']]}, "'shelf' is neither a link nor an obstacle"),
    ({'obstacles': {'b': {'box': {'center': [0, 0, 0], 'size': [0.1, 0.0, 0.1]}}}},
     'box.size must be > 0'),
])
def test_bad_collision_models_are_refused_by_name(document, match):
    with pytest.raises(InvalidParameterError, match=match):
        parse_collision_model(document)


def test_adjacent_links_are_refused(model):
    capsule = {'capsule': {'a': [0, 0, 0], 'b': [0.1, 0, 0], 'radius': 0.03}}
    geometry = parse_collision_model({
        'links': {'forearm_link': capsule, 'wrist_1_link': capsule},
        'pairs': [['wrist_1_link', 'forearm_link']]})
    with pytest.raises(InvalidParameterError, match='adjacent links'):
        CollisionDistance(model, 0.002, geometry)


# -- configuration and the sim's measurement -----------------------------------------------

def test_the_configuration_builds_the_rows_and_names_bad_keys():
    from joint_limits_qp.control_loop import ControlLoop
    from joint_limits_qp.errors import ConfigError
    assert load_config().collision is None                 # off by default
    config = load_config(None, [('controller', 'collision.enabled', True),
                                ('controller', 'collision.obstacles', ['box'])])
    loop = ControlLoop.from_config(config)
    (constraint,) = [c for c in loop.constraints if isinstance(c, CollisionDistance)]
    assert constraint.obstacles == ('box',)
    assert all(b in constraint.geometry.links or b == 'box' for _, b in constraint.pairs)
    with pytest.raises(ConfigError, match=r'collision\.\*: .*detection 0\.01 m must exceed'):
        load_config(None, [('controller', 'collision.enabled', True),
                           ('controller', 'collision.detection_distance', 0.01)])
    with pytest.raises(ConfigError, match="obstacle 'shelf'"):
        load_config(None, [('controller', 'collision.enabled', True),
                           ('controller', 'collision.obstacles', ['shelf'])])


def test_the_sims_measurement_samples_inside_the_steps(model):
    # The least distance inside a step is the least over its 16 instants of the held motion;
    # at rest it is the start's.
    from joint_limits_qp.sim.collision import collision_distances
    dt = 0.002
    constraint = CollisionDistance(model, dt, obstacles=['box'])
    q = np.array([[-1.1, -1.2, 1.9, -2.27, -1.57, 0.0]] * 2)
    dq = np.array([[0.0, 0.5, -0.5, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    ddq = np.zeros((2, 6))
    ends, inside = collision_distances(constraint, q, dq, ddq, dt)
    assert ends.shape == inside.shape == (2, constraint.n_rows)
    np.testing.assert_allclose(inside[1], ends[1])             # at rest: the same
    instants = np.array([constraint.distances(q[0] + dq[0] * t) for t in
                         dt * np.arange(1, 17) / 16])
    np.testing.assert_allclose(inside[0], instants.min(axis=0))
    assert np.any(inside[0] < ends[0] - 1e-4)                  # it moved towards the box
