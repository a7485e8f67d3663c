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

"""Payload and joint torque limits: the dynamics, the configuration's check, the rows."""

import math

from joint_limits_qp.config import load_config
from joint_limits_qp.constraints import (
    acceleration_torques,
    check_acceleration_limits,
    joint_space_dynamics,
    TorqueLimits,
)
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import ConfigError, InvalidParameterError
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
from joint_limits_qp.limits import make
from joint_limits_qp.motion.cartesian import CartesianController
from joint_limits_qp.motion.model import Payload, RobotModel, UR5E_JOINTS
from joint_limits_qp.motion.trajectory import TrajectoryPoint
import numpy as np
import pinocchio as pin
import pytest

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
PAYLOAD = Payload(3.0, (0.0, 0.0, 0.05), (0.01, 0.01, 0.005, 0.0, 0.0, 0.0))


@pytest.fixture(scope='module')
def config():
    return load_config()


def test_the_payload_is_added_to_a_copy_of_the_model():
    bare = RobotModel.from_urdf()
    loaded = RobotModel.from_urdf(payload=PAYLOAD)
    before = sum(inertia.mass for inertia in bare.model.inertias)
    assert sum(i.mass for i in loaded.model.inertias) == pytest.approx(before + 3.0)
    assert sum(i.mass for i in bare.model.inertias) == pytest.approx(before)
    q = HOME + 0.2
    assert loaded.pose(q).isApprox(bare.pose(q), 1e-14)      # kinematics unchanged
    # Gravity: the payload's weight acts at its centre of mass, 5 cm along tool0's z.
    pose = loaded.pose(q)
    com = pose.translation + pose.rotation @ np.array(PAYLOAD.center_of_mass)
    J = loaded.kinematics(q, np.zeros(6)).jacobian
    lever = com - pose.translation
    J_com = J[:3] - np.array([[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]],
                              [-lever[1], lever[0], 0]]) @ J[3:]
    extra = (pin.computeGeneralizedGravity(loaded.model, loaded.data, q)
             - pin.computeGeneralizedGravity(bare.model, bare.data, q))
    np.testing.assert_allclose(extra, J_com.T @ np.array([0.0, 0.0, 3.0 * 9.81]), atol=1e-9)


@pytest.mark.parametrize('order', [UR5E_JOINTS, ('elbow_joint', 'shoulder_lift_joint',
                                                 'shoulder_pan_joint', 'wrist_1_joint',
                                                 'wrist_2_joint', 'wrist_3_joint')])
def test_m_ddq_plus_h_is_rnea(order):
    model = RobotModel.from_urdf(joint_names=order, payload=PAYLOAD)
    index = [UR5E_JOINTS.index(name) for name in order]
    rng = np.random.default_rng(2)
    for _ in range(20):
        q, dq, ddq = (rng.uniform(-3, 3, 6) for _ in range(3))
        M, h = joint_space_dynamics(model, q, dq)
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        tau = np.empty(6)
        qm, dqm, ddqm = np.empty(6), np.empty(6), np.empty(6)
        for values, out in ((q, qm), (dq, dqm), (ddq, ddqm)):
            out[index] = values
        tau = pin.rnea(model.model, model.data, qm, dqm, ddqm)[index]
        np.testing.assert_allclose(M @ ddq + h, tau, atol=1e-9)


def test_the_acceleration_check_is_the_rnea_of_every_corner(config):
    limits = config.limits
    model = RobotModel.from_urdf(payload=PAYLOAD)
    worst = acceleration_torques(model, limits.ddq_min, limits.ddq_max, limits.q_min,
                                 limits.q_max, samples=20, seed=4)
    # At each joint's worst configuration, RNEA over the 64 corners gives the same torque.
    import itertools
    for i in range(6):
        q = worst.q[i]
        best = max(abs(pin.rnea(model.model, model.data, q, np.zeros(6), np.where(
            np.array(signs), limits.ddq_max, limits.ddq_min))[i])
            for signs in itertools.product((False, True), repeat=6))
        assert best == pytest.approx(worst.torque[i], rel=1e-12)


def test_limits_the_joints_cannot_deliver_with_the_payload_are_refused(config):
    limits = config.limits
    args = (limits.ddq_min, limits.ddq_max, limits.q_min, limits.q_max)
    check_acceleration_limits(RobotModel.from_urdf(), *args, samples=100)
    check_acceleration_limits(RobotModel.from_urdf(payload=PAYLOAD), *args, samples=100)
    heavy = RobotModel.from_urdf(payload=Payload(5.0, (0.0, 0.0, 0.05)))
    with pytest.raises(InvalidParameterError,
                       match=r"joint 'shoulder_lift_joint' needs 1\d\d\.?\d* N m.*5 kg.*150 N m"):
        check_acceleration_limits(heavy, *args, samples=100)
    with pytest.raises(InvalidParameterError, match=r'0.5 x the URDF'):
        check_acceleration_limits(RobotModel.from_urdf(payload=PAYLOAD), *args, scale=0.5,
                                  samples=100)


@pytest.mark.parametrize('overrides, match', [
    (['payload.mass=5.0'], r"shoulder_lift_joint' needs .* N m .*payload of 5 kg"),
    (['payload.mass=-1.0'], 'payload.mass'),
    (['payload.center_of_mass=[0.0, 0.1]'], 'payload.center_of_mass needs 3'),
    (['payload.mass=1.0', 'payload.inertia=[1.0, 1.0, 1.0, 5.0, 0.0, 0.0]'],
     'not positive semi-definite'),
    (['torque_limits.enabled=true', 'torque_limits.scale=0.2'], r'0.2 x the URDF'),
    (['torque_limits.scale=1.5'], r'torque_limits.scale must be in \(0, 1\]'),
])
def test_bad_payloads_and_torque_limits_are_refused_by_key(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(None, overrides)


def test_the_configuration_builds_the_torque_rows_with_the_payload():
    config = load_config(None, ['payload.mass=2.0', 'payload.center_of_mass=[0.0, 0.0, 0.05]',
                                'torque_limits.enabled=true', 'torque_limits.scale=0.9'])
    assert config.payload == Payload(2.0, (0.0, 0.0, 0.05), None)
    loop = ControlLoop.from_config(config)
    (torque,) = loop.constraints
    assert isinstance(torque, TorqueLimits) and torque.model.payload == config.payload
    np.testing.assert_allclose(torque.tau_max, 0.9 * np.array([150, 150, 150, 28, 28, 28]))
    assert loop.model.payload == config.payload
    assert ControlLoop.from_config(load_config()).model.payload is None


def test_within_the_limits_the_rows_cost_nothing_and_hold(config):
    model = RobotModel.from_urdf(payload=PAYLOAD)
    torque = TorqueLimits(model)
    plain = CartesianController(model)
    rows = CartesianController(model, constraints=[torque])
    bounds = make('viability', config.limits, 0.002)
    rng = np.random.default_rng(8)
    for _ in range(50):
        q = np.clip(HOME + rng.uniform(-0.5, 0.5, 6), config.limits.q_min, config.limits.q_max)
        dq = rng.uniform(-0.5, 0.5, 6)
        pose = model.pose(q)
        goal = TrajectoryPoint(pin.SE3(pose.rotation, pose.translation + rng.uniform(
            -0.1, 0.1, 3)), np.zeros(6), np.zeros(6))
        lower, upper = bounds.bounds(q, dq)
        a = plain.solve(q, dq, goal, lower, upper)
        b = rows.solve(q, dq, goal, lower, upper)
        assert b.qp.solved and b.slack_used == 0
        M, h = joint_space_dynamics(model, q, dq)
        tau = M @ b.ddq + h
        assert np.all(np.abs(tau) <= torque.tau_max + 1e-6)
        if np.all(np.abs(M @ a.ddq + h) < torque.tau_max - 1e-3):
            np.testing.assert_allclose(b.ddq, a.ddq, atol=1e-6)     # inactive: the same


def test_joint_bounds_win_over_torque_limits_and_the_overrun_is_reported(config):
    # A payload and torque limits the configuration would refuse (15 kg, half the effort
    # limits), the rows built by hand: the shoulder moving at 2 rad/s towards its limit must
    # brake with more torque than it has. The joint bounds win (the limit is kept), the
    # overrun is the rows' slack, reported. (With the URDF's full limits the QP finds the
    # torque by moving the other joints: the slack stays unused.)
    model = RobotModel.from_urdf(payload=Payload(15.0, (0.0, 0.0, 0.05)))
    loop = ControlLoop(model, config.limits, config.dt, method='viability',
                       constraints=[TorqueLimits(model, 0.5)])
    q = HOME.copy()
    q[1] = config.limits.q_max[1] - 0.45
    dq = np.zeros(6)
    dq[1] = 2.0
    sample = JointStateSample(0.0, model.joint_names, q, dq)
    first = loop.step(0.0, sample)
    beyond = q.copy()
    beyond[1] += 1.0
    goal_pose = model.pose(beyond)
    quaternion = pin.Quaternion(goal_pose.rotation).coeffs()
    goal = PoseGoal(0.0, 'base_link', tuple(goal_pose.translation), tuple(quaternion))
    used, overruns, highest = int(first.slack_used > 0), [], -np.inf
    for k in range(1, 600):
        t = k * loop.dt
        state = loop.commanded_state
        result = loop.step(t, JointStateSample(t, model.joint_names, state[0], state[1]),
                           goal if k == 1 else None)
        highest = max(highest, result.command[1])
        if result.slack_used:
            used += 1
            overruns += [w for w in result.warnings if 'torque/' in w]
    assert used > 0 and loop.slack_steps == used and overruns
    assert all('joint bounds win' in w for w in overruns)
    assert any('torque/shoulder_lift_joint (slack' in w for w in overruns)
    assert highest <= config.limits.q_max[1] + 1e-9          # the joint limit held


def test_bad_torque_limits_are_refused():
    model = RobotModel.from_urdf()
    for scale in (0.0, 1.5, float('nan'), True, '1'):
        with pytest.raises(InvalidParameterError, match='scale'):
            TorqueLimits(model, scale)


def test_torque_rows_leave_the_steps_kinematics_to_the_walls():
    # The torque rows run their own pinocchio pass: a wall after them reads the same
    # kinematics as a wall alone.
    from joint_limits_qp.constraints import VirtualWall
    model = RobotModel.from_urdf(payload=PAYLOAD)
    wall = VirtualWall(model, 0.002, [0.2, 1.0, 0.3], 0.4, points=['forearm_link'])
    torque = TorqueLimits(model)
    q, dq = HOME + 0.3, np.full(6, 0.4)
    alone = wall.rows(q, dq, model.kinematics(q, dq))
    kinematics = model.kinematics(q, dq)
    torque.rows(q, dq, kinematics)
    after = wall.rows(q, dq, kinematics)
    np.testing.assert_array_equal(alone.matrix, after.matrix)
    np.testing.assert_array_equal(alone.upper, after.upper)
