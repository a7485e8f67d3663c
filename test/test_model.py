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

"""RobotModel: J and dJ*dq against finite differences, frames, joint order, shapes."""

import math

from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.motion.model import RobotModel, serial_chain, UR5E_JOINTS
import numpy as np
import pinocchio as pin
import pytest


@pytest.fixture(scope='module')
def ur5e():
    return RobotModel.from_urdf()


def random_states(model, count, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, size=(count, model.n))
    dq = rng.uniform(-math.pi, math.pi, size=(count, model.n))
    return zip(q, dq, strict=True)


def numeric_twist(model, q, dq, h=1e-6):
    """World-aligned ``[dp/dt; omega]`` of the tool by central differences of the pose."""
    before = model.pose(q - 0.5 * h * dq)
    after = model.pose(q + 0.5 * h * dq)
    linear = (after.translation - before.translation) / h
    angular = pin.log3(after.rotation @ before.rotation.T) / h
    return np.concatenate((linear, angular))


def test_joint_order_and_limits(ur5e):
    assert ur5e.joint_names == UR5E_JOINTS
    assert ur5e.n == 6
    assert np.allclose(ur5e.q_max, [2 * math.pi] * 2 + [math.pi] + [2 * math.pi] * 3)
    assert np.allclose(ur5e.dq_max, math.pi)


@pytest.mark.parametrize('base', ['base_link', 'base'])
def test_jacobian_matches_finite_differences(ur5e, base):
    model = RobotModel.from_urdf(base_frame=base) if base != 'base_link' else ur5e
    for q, dq in random_states(model, 30, seed=1):
        kin = model.kinematics(q, dq)
        assert kin.jacobian.shape == (6, 6)
        assert np.allclose(kin.jacobian @ dq, numeric_twist(model, q, dq), atol=1e-6)
        assert np.allclose(kin.pose.homogeneous, model.pose(q).homogeneous, atol=1e-14)


@pytest.mark.parametrize('base', ['base_link', 'base'])
def test_drift_is_time_derivative_of_twist(ur5e, base):
    """dJ*dq = d/dt (J dq) along q(t) = q + t dq (ddq = 0), for linear and angular parts."""
    model = RobotModel.from_urdf(base_frame=base) if base != 'base_link' else ur5e
    h = 1e-6
    for q, dq in random_states(model, 30, seed=2):
        drift = model.kinematics(q, dq).drift.copy()
        ahead = model.kinematics(q + 0.5 * h * dq, dq)
        ahead_twist = ahead.jacobian @ dq
        behind = model.kinematics(q - 0.5 * h * dq, dq)
        numeric = (ahead_twist - behind.jacobian @ dq) / h
        assert np.allclose(drift, numeric, atol=1e-5), (drift, numeric)


def test_spatial_acceleration_would_be_wrong(ur5e):
    """Why the classical acceleration: pinocchio's spatial one misses omega x v."""
    q = np.array([0.2, -1.0, 1.2, -0.5, 0.8, 0.1])
    dq = np.array([1.0, -0.5, 0.7, 1.2, -0.9, 0.4])
    ur5e.kinematics(q, dq)
    spatial = pin.getFrameAcceleration(ur5e.model, ur5e.data, ur5e.tool_id,
                                       pin.LOCAL_WORLD_ALIGNED).vector
    classical = ur5e.kinematics(q, dq).drift
    twist = ur5e.kinematics(q, dq).jacobian @ dq
    assert not np.allclose(spatial[:3], classical[:3], atol=1e-3)
    assert np.allclose(classical[:3] - spatial[:3], np.cross(twist[3:], twist[:3]), atol=1e-9)


def test_results_are_not_overwritten_by_the_next_call(ur5e):
    q1 = np.zeros(6)
    q2 = np.array([0.5, -1.0, 1.0, 0.0, 0.5, 0.0])
    first = ur5e.kinematics(q1, np.ones(6))
    saved = (first.pose.homogeneous.copy(), first.jacobian.copy(), first.drift.copy())
    ur5e.kinematics(q2, -np.ones(6))
    assert np.array_equal(first.pose.homogeneous, saved[0])
    assert np.array_equal(first.jacobian, saved[1])
    assert np.array_equal(first.drift, saved[2])


def test_base_frame_is_turned_base_link(ur5e):
    turned = RobotModel.from_urdf(base_frame='base')
    q = np.array([0.3, -1.2, 1.1, -0.4, 0.6, 0.2])
    in_base_link = ur5e.pose(q)
    in_base = turned.pose(q)
    assert np.allclose(in_base.translation * [-1, -1, 1], in_base_link.translation)
    assert ur5e.frame_pose(q, 'base_link').isIdentity(1e-12)


def test_joint_order_permutation():
    """A controller order different from the model's: q, J columns and limits follow it."""
    shuffled = ('elbow_joint', 'shoulder_lift_joint', 'shoulder_pan_joint', 'wrist_1_joint',
                'wrist_2_joint', 'wrist_3_joint')
    reference = RobotModel.from_urdf()
    permuted = RobotModel.from_urdf(joint_names=shuffled)
    order = [UR5E_JOINTS.index(name) for name in shuffled]
    q = np.array([0.1, -0.9, 1.3, -0.6, 0.7, 0.3])
    dq = np.array([0.4, -0.2, 0.9, 0.1, -0.5, 0.6])
    a = reference.kinematics(q, dq)
    b = permuted.kinematics(q[order], dq[order])
    assert np.allclose(a.pose.homogeneous, b.pose.homogeneous)
    assert np.allclose(a.jacobian[:, order], b.jacobian)
    assert np.allclose(a.drift, b.drift)
    assert np.allclose(permuted.q_max, reference.q_max[order])


@pytest.mark.parametrize('n', [7, 12])
def test_serial_chain(n):
    chain = serial_chain(n)
    assert chain.n == n
    assert chain.joint_names == tuple(f'joint_{i + 1}' for i in range(n))
    assert np.allclose(chain.q_max, 2 * math.pi)
    assert np.allclose(chain.dq_max, math.pi)
    h = 1e-6
    for q, dq in random_states(chain, 10, seed=n):
        kin = chain.kinematics(q, dq)
        assert kin.jacobian.shape == (6, n)
        assert np.linalg.matrix_rank(kin.jacobian) == 6
        assert np.allclose(kin.jacobian @ dq, numeric_twist(chain, q, dq), atol=1e-6)
        ahead = chain.kinematics(q + 0.5 * h * dq, dq).jacobian @ dq
        behind = chain.kinematics(q - 0.5 * h * dq, dq).jacobian @ dq
        assert np.allclose(kin.drift, (ahead - behind) / h, atol=1e-5)
    # Straight up at q = 0: the tool is at the top of the chain.
    assert np.allclose(chain.pose(np.zeros(n)).translation, [0, 0, 0.1 + 0.3 * n])


def test_bad_arguments():
    with pytest.raises(InvalidParameterError, match='no_such_frame'):
        RobotModel.from_urdf(tool_frame='no_such_frame')
    with pytest.raises(InvalidParameterError, match='forearm_link'):
        RobotModel.from_urdf(base_frame='forearm_link')
    with pytest.raises(InvalidParameterError, match='bogus_joint'):
        RobotModel.from_urdf(joint_names=UR5E_JOINTS[:5] + ('bogus_joint',))
    with pytest.raises(InvalidParameterError, match='does not exist'):
        RobotModel.from_urdf('/nonexistent/robot.urdf')
    with pytest.raises(InvalidParameterError, match='n >= 1'):
        serial_chain(0)
