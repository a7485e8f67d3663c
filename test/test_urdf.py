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

"""urdf/ur5e.urdf against Universal Robots' published kinematics, limits and masses.

pinocchio parses the URDF; the reference written here is only UR's standard-DH forward
kinematics (the parameters of UR's "parameters for calculations of kinematics and dynamics").
"""

import math
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

URDF = Path(__file__).resolve().parents[1] / 'urdf' / 'ur5e.urdf'

JOINTS = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
          'wrist_2_joint', 'wrist_3_joint')
LINKS = ('base_link', 'base_link_inertia', 'shoulder_link', 'upper_arm_link', 'forearm_link',
         'wrist_1_link', 'wrist_2_link', 'wrist_3_link', 'base', 'flange', 'tool0', 'ft_frame')

# UR5e standard DH parameters (UR's published table).
DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

# physical_parameters.yaml: mass and centre of mass of each moving link.
MASSES = {
    'shoulder_link': (3.761, (0.0, -0.00193, -0.02561)),
    'upper_arm_link': (8.058, (-0.2125, 0.0, 0.11336)),
    'forearm_link': (2.846, (-0.2422, 0.0, 0.0265)),
    'wrist_1_link': (1.37, (0.0, -0.01634, -0.0018)),
    'wrist_2_link': (1.3, (0.0, 0.01634, -0.0018)),
    'wrist_3_link': (0.365, (0.0, 0.0, -0.001159)),
}


def dh_forward_kinematics(q, a_values=DH_A):
    """Standard DH: T = prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), base to tool0."""
    T = np.eye(4)
    for theta, d, a, alpha in zip(q, DH_D, a_values, DH_ALPHA, strict=True):
        ct, st = math.cos(theta), math.sin(theta)
        ca, sa = math.cos(alpha), math.sin(alpha)
        T = T @ np.array([
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ])
    return T


@pytest.fixture(scope='module')
def model():
    return pin.buildModelFromUrdf(str(URDF))


def test_joint_names_and_order(model):
    assert tuple(model.names)[1:] == JOINTS
    assert model.nq == model.nv == 6


def test_links_and_frames_exist(model):
    for name in LINKS:
        assert model.existFrame(name), name


def test_tool0_in_base_matches_dh_at_random_configurations(model):
    data = model.createData()
    base = model.getFrameId('base')
    tool0 = model.getFrameId('tool0')
    rng = np.random.default_rng(7)
    configurations = [np.zeros(6)] + list(
        rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(500, 6)))
    worst = 0.0
    for q in configurations:
        pin.framesForwardKinematics(model, data, q)
        urdf_pose = (data.oMf[base].actInv(data.oMf[tool0])).homogeneous
        dh_pose = dh_forward_kinematics(q)
        worst = max(worst, float(np.max(np.abs(urdf_pose - dh_pose))))
    # The URDF's rpy are rounded to 1e-9 rad: the poses agree to about a nanometre.
    assert worst < 1e-8


def test_dh_reference_is_not_trivially_equal(model):
    """The comparison above would catch a wrong link length: perturb one and it fails."""
    q = np.array([0.3, -1.1, 1.4, -0.7, 0.9, 0.2])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    pose = data.oMf[model.getFrameId('base')].actInv(data.oMf[model.getFrameId('tool0')])
    assert np.allclose(pose.homogeneous, dh_forward_kinematics(q), atol=1e-8)
    wrong = (0.0, -0.425, -0.3932, 0.0, 0.0, 0.0)
    assert not np.allclose(pose.homogeneous, dh_forward_kinematics(q, wrong), atol=1e-4)


def test_fixed_frames(model):
    data = model.createData()
    q = np.array([0.1, -0.5, 0.7, 0.2, -0.3, 0.4])
    pin.framesForwardKinematics(model, data, q)
    frame = {name: data.oMf[model.getFrameId(name)] for name in LINKS}
    # wrist_3_link -> tool0 is the identity (flange, then tool0 undo each other's rotation).
    assert np.allclose(frame['wrist_3_link'].actInv(frame['tool0']).homogeneous, np.eye(4),
                       atol=1e-12)
    # base and base_link_inertia are base_link turned by pi about z.
    turn = pin.SE3(pin.utils.rotate('z', math.pi), np.zeros(3))
    for name in ('base', 'base_link_inertia'):
        assert np.allclose(frame['base_link'].actInv(frame[name]).homogeneous,
                           turn.homogeneous, atol=1e-12)
    ft = frame['wrist_3_link'].actInv(frame['ft_frame'])
    assert np.allclose(ft.rotation, pin.utils.rotate('x', math.pi), atol=1e-12)


def test_limits(model):
    two_pi = 2.0 * math.pi
    expected_q = np.array([two_pi, two_pi, math.pi, two_pi, two_pi, two_pi])
    assert np.allclose(model.upperPositionLimit, expected_q)
    assert np.allclose(model.lowerPositionLimit, -expected_q)
    assert np.allclose(model.velocityLimit, math.pi)
    assert np.allclose(model.effortLimit, [150.0, 150.0, 150.0, 28.0, 28.0, 28.0])


def test_masses_and_centres_of_mass(model):
    for name, (mass, com) in MASSES.items():
        joint = model.frames[model.getFrameId(name)].parentJoint
        inertia = model.inertias[joint]
        assert inertia.mass == pytest.approx(mass)
        assert np.allclose(inertia.lever, com, atol=1e-12), name
    # The base's 4 kg sits on the fixed base_link_inertia, which pinocchio merges into the root.
    assert model.inertias[0].mass == pytest.approx(4.0)
    assert pin.computeTotalMass(model) == pytest.approx(sum(m for m, _ in MASSES.values()))


def test_inertias_positive_definite_and_rotated(model):
    """The inertial-origin rpy is applied: shoulder's inertia is its tensor turned about x."""
    root = ET.parse(URDF).getroot()
    for name in MASSES:
        joint = model.frames[model.getFrameId(name)].parentJoint
        inertia = model.inertias[joint].inertia
        assert np.all(np.linalg.eigvalsh(inertia) > 0.0), name
        element = root.find(f"./link[@name='{name}']/inertial")
        rpy = [float(v) for v in element.find('origin').get('rpy').split()]
        i = element.find('inertia').attrib
        tensor = np.array([
            [float(i['ixx']), float(i['ixy']), float(i['ixz'])],
            [float(i['ixy']), float(i['iyy']), float(i['iyz'])],
            [float(i['ixz']), float(i['iyz']), float(i['izz'])],
        ])
        R = pin.rpy.rpyToMatrix(*rpy)
        assert np.allclose(inertia, R @ tensor @ R.T, atol=1e-12), name
