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

"""RobotModel.point_kinematics: points on any link against finite differences and pinocchio."""

import math

from joint_limits_qp.motion.model import RobotModel, UR5E_JOINTS
import numpy as np
import pinocchio as pin
import pytest

POINTS = [('tool0', None), ('wrist_2_link', None), ('forearm_link', [0.1, -0.05, 0.2]),
          ('upper_arm_link', [0.0, 0.0, 0.3])]


def point_position(model, q, frame, offset):
    model.kinematics(q, np.zeros(model.n))
    return model.point_kinematics(model.frame_index(frame), offset).position


@pytest.mark.parametrize('base', ['base_link', 'base'])
@pytest.mark.parametrize('frame, offset', POINTS)
def test_point_jacobian_and_drift_match_finite_differences(base, frame, offset):
    model = RobotModel.from_urdf(base_frame=base)
    offset = None if offset is None else np.array(offset)
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(10):
        q = rng.uniform(-math.pi, math.pi, 6)
        dq = rng.uniform(-math.pi, math.pi, 6)
        model.kinematics(q, dq)
        point = model.point_kinematics(model.frame_index(frame), offset)
        velocity = (point_position(model, q + h * dq, frame, offset)
                    - point_position(model, q - h * dq, frame, offset)) / (2 * h)
        np.testing.assert_allclose(point.jacobian @ dq, velocity, atol=1e-7)

        def jacobian_velocity(t, q=q, dq=dq):
            model.kinematics(q + t * dq, dq)
            return model.point_kinematics(model.frame_index(frame), offset).jacobian @ dq
        acceleration = (jacobian_velocity(h) - jacobian_velocity(-h)) / (2 * h)
        np.testing.assert_allclose(point.drift, acceleration, atol=1e-6)


def test_a_point_is_the_frame_pinocchio_would_add():
    # The offset point against a frame added to a copy of the model at that placement.
    model = RobotModel.from_urdf()
    offset = np.array([0.1, -0.05, 0.2])
    frame_id = model.frame_index('forearm_link')
    pmodel = pin.Model(model.model)
    parent = pmodel.frames[frame_id]
    pmodel.addFrame(pin.Frame('probe', parent.parentJoint, frame_id,
                                      parent.placement * pin.SE3(np.eye(3), offset),
                                      pin.FrameType.OP_FRAME))
    probe = RobotModel(pmodel, UR5E_JOINTS, tool_frame='probe')
    q = np.array([0.3, -1.2, 1.1, -0.4, 0.6, 0.2])
    dq = np.array([0.5, -0.3, 0.8, 0.2, -0.6, 0.4])
    model.kinematics(q, dq)
    point = model.point_kinematics(frame_id, offset)
    reference = probe.kinematics(q, dq)
    np.testing.assert_allclose(point.position, reference.pose.translation, atol=1e-14)
    np.testing.assert_allclose(point.jacobian, reference.jacobian[:3], atol=1e-14)
    np.testing.assert_allclose(point.drift, reference.drift[:3], atol=1e-13)


def test_points_follow_the_controller_joint_order():
    shuffled = ('elbow_joint', 'shoulder_lift_joint', 'shoulder_pan_joint', 'wrist_1_joint',
                'wrist_2_joint', 'wrist_3_joint')
    reference = RobotModel.from_urdf()
    permuted = RobotModel.from_urdf(joint_names=shuffled)
    order = [UR5E_JOINTS.index(name) for name in shuffled]
    q = np.array([0.1, -0.9, 1.3, -0.6, 0.7, 0.3])
    dq = np.array([0.4, -0.2, 0.9, 0.1, -0.5, 0.6])
    offset = np.array([0.0, 0.02, 0.1])
    reference.kinematics(q, dq)
    permuted.kinematics(q[order], dq[order])
    a = reference.point_kinematics(reference.frame_index('wrist_1_link'), offset)
    b = permuted.point_kinematics(permuted.frame_index('wrist_1_link'), offset)
    np.testing.assert_allclose(a.jacobian[:, order], b.jacobian, atol=1e-14)
    np.testing.assert_allclose(a.drift, b.drift, atol=1e-14)
    np.testing.assert_allclose(a.position, b.position, atol=1e-14)
