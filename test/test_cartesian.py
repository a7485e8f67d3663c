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

"""The Cartesian QP (31)-(32): reaching goals, feed-forward, singular configurations."""

import math

from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import JointLimits, make
from joint_limits_qp.motion.cartesian import (
    CartesianController,
    CartesianGains,
    pose_error,
    Regularisation,
)
from joint_limits_qp.motion.integration import integrate
from joint_limits_qp.motion.model import RobotModel
from joint_limits_qp.motion.trajectory import CartesianReference, SplineParameters, TrajectoryPoint
import numpy as np
import pinocchio as pin
import pytest

DT = 0.002
HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
STRETCHED = np.zeros(6)                       # elbow straight and wrist_2 = 0: both singular
WRIST_SINGULAR = np.array([0.0, -1.57, 1.57, -1.57, 0.0, 0.0])


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def limits_for(model, ddq_max=(5.0, 5.0, 5.0, 10.0, 10.0, 10.0)):
    return JointLimits(model.q_min, model.q_max, model.dq_max, np.broadcast_to(ddq_max, 6),
                       names=model.joint_names)


def at_rest(pose):
    return TrajectoryPoint(pose, np.zeros(6), np.zeros(6))


def simulate(model, q0, reference, seconds, limits, regularisation=None, method='invariance',
             **params):
    """Closed loop on the integrated state; returns final (q, dq) and per-step records."""
    controller = CartesianController(model, regularisation=regularisation)
    bounds = make(method, limits, DT, **params)
    q, dq = q0.copy(), np.zeros(6)
    records = []
    for k in range(round(seconds / DT)):
        point = reference(k * DT) if callable(reference) else reference
        lower, upper = bounds.bounds(q, dq)
        solution = controller.solve(q, dq, point, lower, upper)
        records.append((solution, lower, upper))
        q, dq = integrate(q, dq, solution.ddq, DT)
    return q, dq, records


def test_pose_error_is_translation_and_world_rotation():
    a = pin.SE3(pin.utils.rotate('z', 0.3), np.array([0.1, 0.2, 0.3]))
    b = pin.SE3(pin.utils.rotate('z', 0.3) @ pin.utils.rotate('x', 0.2), np.zeros(3))
    error = pose_error(a, b)
    assert np.allclose(error[:3], [0.1, 0.2, 0.3])
    # R_d R^T maps b onto a in base axes: the world-frame rotation error.
    assert np.allclose(pin.exp3(error[3:]) @ b.rotation, a.rotation)
    assert np.allclose(pose_error(a, a), 0.0)


def test_gains_default_to_the_paper():
    gains = CartesianGains()
    assert np.allclose(gains.stiffness, 10.0)
    assert np.allclose(gains.damping, 2.0 * math.sqrt(10.0))
    with pytest.raises(InvalidParameterError, match='gains.stiffness'):
        CartesianGains(stiffness=-1.0)
    with pytest.raises(InvalidParameterError, match='gains.damping'):
        CartesianGains(damping=[1.0, 2.0])
    with pytest.raises(InvalidParameterError, match='regularisation.damping'):
        Regularisation(damping=math.inf)


def test_unconstrained_solution_tracks_the_reference(model):
    """Away from limits and singularities, J ddq + dJ dq equals ddx_r of (32)."""
    limits = limits_for(model, 1e3)
    controller = CartesianController(model, regularisation=Regularisation(0.0, 0.0))
    q = HOME + 0.1
    dq = np.array([0.1, -0.2, 0.3, 0.1, -0.1, 0.2])
    goal = pin.SE3(model.pose(q).rotation, model.pose(q).translation + [0.05, 0.0, -0.02])
    bounds = make('naive', limits, DT).bounds(q, dq)
    solution = controller.solve(q, dq, at_rest(goal), *bounds)
    kin = solution.kinematics
    assert np.allclose(kin.jacobian @ solution.ddq + kin.drift, solution.reference, atol=1e-7)
    # (32) for a fixed goal: K e - D J dq.
    expected = 10.0 * solution.error - 2.0 * math.sqrt(10.0) * (kin.jacobian @ dq)
    assert np.allclose(solution.reference, expected)


def test_reaches_a_static_goal(model):
    start = model.pose(HOME)
    goal = pin.SE3(start.rotation @ pin.utils.rotate('x', 0.3),
                   start.translation + np.array([0.1, -0.05, -0.1]))
    q, dq, records = simulate(model, HOME, at_rest(goal), 5.0, limits_for(model), p=2)
    error = pose_error(goal, model.pose(q))
    assert np.linalg.norm(error[:3]) < 1e-4 and np.linalg.norm(error[3:]) < 1e-4
    assert np.max(np.abs(dq)) < 1e-3
    assert all(s.qp.solved for s, _, _ in records)


def test_feed_forward_follows_a_spline_closely(model):
    start = model.pose(HOME)
    goal = pin.SE3(start.rotation @ pin.utils.rotate('y', 0.4),
                   start.translation + np.array([0.2, -0.1, -0.3]))
    reference = CartesianReference(start, SplineParameters(0.25, 0.5, 0.5))
    spline = reference.set_goal(0.0, goal)
    _, _, records = simulate(model, HOME, reference.sample, spline.duration + 2.0,
                             limits_for(model), p=2)
    path_error = max(np.linalg.norm(s.error[:3]) for s, _, _ in records)
    # Along a 0.37 m move at 0.25 m/s the tool stays within a millimetre of the spline.
    assert path_error < 1e-3
    assert np.linalg.norm(records[-1][0].error) < 2e-5


@pytest.mark.parametrize('q0', [STRETCHED, WRIST_SINGULAR], ids=['stretched', 'wrist'])
def test_regularisation_makes_singular_configurations_well_posed(model, q0):
    J = model.kinematics(q0, np.zeros(6)).jacobian
    assert np.linalg.matrix_rank(J, tol=1e-6) < 6      # genuinely singular
    controller = CartesianController(model)
    regularisation = controller.regularisation
    manipulability = controller.manipulability(J)
    assert manipulability < 1e-12
    damping, posture_weight = regularisation.weights(manipulability)
    assert (damping, posture_weight) == pytest.approx(
        (regularisation.damping, regularisation.posture_weight))
    H = J.T @ J + (damping + posture_weight) * np.eye(6)
    assert np.min(np.linalg.eigvalsh(H)) >= regularisation.damping


def test_regularisation_rises_only_near_singularities(model):
    regularisation = Regularisation()
    controller = CartesianController(model, regularisation=regularisation)
    floors = (regularisation.damping_min, regularisation.posture_weight_min)
    manipulability = controller.manipulability(model.kinematics(HOME, np.zeros(6)).jacobian)
    assert manipulability > regularisation.manipulability_threshold
    assert regularisation.weights(manipulability) == floors
    # Approaching the wrist singularity (wrist_2 -> 0) the weights rise monotonically.
    previous = floors
    for wrist_2 in (-0.3, -0.1, -0.03, -0.01, 0.0):
        q = WRIST_SINGULAR.copy()
        q[4] = wrist_2
        weights = regularisation.weights(
            controller.manipulability(model.kinematics(q, np.zeros(6)).jacobian))
        assert weights[0] >= previous[0] and weights[1] >= previous[1]
        previous = weights
    assert previous == pytest.approx((regularisation.damping, regularisation.posture_weight))
    # A floor above its maximum is the maximum; threshold 0 keeps the maxima everywhere.
    assert Regularisation(0.0, 0.0).weights(0.0) == (0.0, 0.0)
    assert Regularisation(manipulability_threshold=0.0).weights(1.0) == (1e-4, 3e-4)


def test_tracking_cost_of_the_regularisation(model):
    """Along a spline away from singularities the default terms cost < 0.2 mm of tracking."""
    start = model.pose(HOME)
    goal = pin.SE3(start.rotation @ pin.utils.rotate('y', 0.4),
                   start.translation + np.array([0.2, -0.1, -0.3]))
    errors = []
    for regularisation in (Regularisation(), Regularisation(0.0, 0.0)):
        reference = CartesianReference(start, SplineParameters(0.25, 0.5, 0.5))
        spline = reference.set_goal(0.0, goal)
        _, _, records = simulate(model, HOME, reference.sample, spline.duration,
                                 limits_for(model), regularisation=regularisation, p=2)
        errors.append(max(np.linalg.norm(s.error[:3]) for s, _, _ in records))
    regularised, exact = errors
    assert regularised - exact < 2e-4
    # The maxima everywhere would cost far more: the reason for the floors.
    reference = CartesianReference(start, SplineParameters(0.25, 0.5, 0.5))
    spline = reference.set_goal(0.0, goal)
    _, _, records = simulate(model, HOME, reference.sample, spline.duration, limits_for(model),
                             regularisation=Regularisation(manipulability_threshold=0.0), p=2)
    assert max(np.linalg.norm(s.error[:3]) for s, _, _ in records) > 5.0 * regularised


def singular_goals(model):
    stretched = model.pose(STRETCHED)
    outward = np.sign(stretched.translation[0]) * np.array([0.2, 0.0, 0.0])
    wrist = model.pose(WRIST_SINGULAR)
    return [
        ('unreachable beyond the stretched arm', STRETCHED,
         pin.SE3(stretched.rotation, stretched.translation + outward)),
        ('inward from the stretched arm', STRETCHED,
         pin.SE3(stretched.rotation, stretched.translation - 0.5 * outward)),
        ('turn about the lost wrist axis', WRIST_SINGULAR,
         pin.SE3(wrist.rotation @ pin.utils.rotate('y', 0.3), wrist.translation)),
        ('near-singular stretched', STRETCHED + 1e-4,
         pin.SE3(stretched.rotation, stretched.translation + 0.2 * outward)),
    ]


@pytest.mark.parametrize('case', range(4))
def test_singular_configurations_give_finite_commands_within_bounds(model, case):
    name, q0, goal = singular_goals(model)[case]
    q, dq, records = simulate(model, q0, at_rest(goal), 3.0, limits_for(model), p=2)
    for solution, lower, upper in records:
        assert np.all(np.isfinite(solution.ddq)), name
        assert np.all(solution.ddq >= lower) and np.all(solution.ddq <= upper), name
        assert solution.qp.solved, name
    assert np.all(np.isfinite(q)) and np.all(np.abs(dq) <= math.pi + 1e-9)


def test_damping_bounds_accelerations_even_without_acceleration_limits(model):
    """With 1000 rad/s^2 allowed, lambda^2 alone keeps the singular solution moderate."""
    _, _, goal = singular_goals(model)[0]
    wide = limits_for(model, 1e3)
    _, _, records = simulate(model, STRETCHED, at_rest(goal), 1.0, wide,
                             regularisation=Regularisation(), method='naive')
    damped = max(np.max(np.abs(s.ddq)) for s, _, _ in records)
    _, _, records = simulate(model, STRETCHED, at_rest(goal), 1.0, wide,
                             regularisation=Regularisation(0.0, 0.0), method='naive')
    undamped = max(np.max(np.abs(s.ddq)) for s, _, _ in records)
    assert damped < 100.0
    assert undamped > 5.0 * damped


def test_unreachable_goal_comes_to_rest(model):
    """Pulled beyond reach at the singularity, the arm settles instead of chattering."""
    _, _, goal = singular_goals(model)[0]
    _, dq, _ = simulate(model, STRETCHED, at_rest(goal), 10.0, limits_for(model), p=2)
    assert np.max(np.abs(dq)) < 1e-3
    _, dq, _ = simulate(model, STRETCHED, at_rest(goal), 10.0, limits_for(model),
                        regularisation=Regularisation(1e-6, 0.0), p=2)
    assert np.max(np.abs(dq)) > 0.1


def test_null_space_motion_is_damped(model):
    """The wrist's null-space spin is stopped by the damping task, not by lambda^2 alone.

    At the wrist singularity wrist_1 and wrist_3 can turn against each other unseen by the task.
    """
    goal = model.pose(STRETCHED)
    limits = limits_for(model)
    spin = np.array([0.0, 0.0, 0.0, 0.5, 0.0, -0.5])
    for regularisation, settles in ((Regularisation(), True),
                                    (Regularisation(1e-6, 0.0), False)):
        controller = CartesianController(model, regularisation=regularisation)
        bounds = make('invariance', limits, DT, p=2)
        q, dq = STRETCHED.copy(), spin.copy()
        for _ in range(1000):
            solution = controller.solve(q, dq, at_rest(goal), *bounds.bounds(q, dq))
            q, dq = integrate(q, dq, solution.ddq, DT)
        assert (np.max(np.abs(dq)) < 1e-2) == settles


def test_manipulability_determinant_is_numpys_bit_for_bit(model):
    from joint_limits_qp.motion.cartesian import _det
    rng = np.random.default_rng(7)
    matrices = [rng.normal(size=(6, 6)) * 10.0 ** rng.integers(-6, 6) for _ in range(300)]
    matrices += [np.asfortranarray(m) for m in matrices[:50]]
    matrices += [model.kinematics(q, np.zeros(6)).jacobian
                 for q in rng.uniform(-3, 3, size=(100, 6))]
    matrices.append(np.zeros((6, 6)))
    for matrix in matrices:
        assert np.asarray(_det(matrix)).tobytes() == np.linalg.det(matrix).tobytes()
    controller = CartesianController(model)
    wide = rng.normal(size=(6, 7))
    assert controller.manipulability(wide) == math.sqrt(np.linalg.det(wide @ wide.T))
