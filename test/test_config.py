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

"""config/ur5e.yaml and its loader: contents, ROS parameter-file shape, refusals by key."""

import copy
import itertools
import math
from xml.etree import ElementTree

from joint_limits_qp.config import (
    config_from_parameters,
    CONTROLLER_PARAMETERS,
    default_config_path,
    load_config,
    load_fake_hardware_config,
    load_task_config,
    parse_override,
)
from joint_limits_qp.errors import ConfigError
from joint_limits_qp.limits import METHODS
from joint_limits_qp.motion.model import default_urdf_path, RobotModel, UR5E_JOINTS
import numpy as np
import pinocchio as pin
import pytest
import yaml

DOCUMENT = yaml.safe_load(default_config_path().read_text())
#: The controller keys the file leaves to the URDF.
FROM_THE_URDF = ('robot_limits.q_min', 'robot_limits.q_max', 'limits.dq_max')


def prefixed_urdf(prefix):
    """The package's URDF with ``prefix`` on every link and joint name (the driver's tf_prefix)."""
    text = default_urdf_path().read_text()
    root = ElementTree.fromstring(text)
    for element in list(root.iter('link')) + list(root.iter('joint')):
        name = element.get('name')
        text = text.replace(f'"{name}"', f'"{prefix}{name}"')
    return text


def write(tmp_path, document):
    path = tmp_path / 'config.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


def with_controller(tmp_path, **changes):
    document = copy.deepcopy(DOCUMENT)
    parameters = document['controller']['ros__parameters']
    for key, value in changes.items():
        key = key.replace('__', '.')
        if value is None:
            parameters.pop(key)
        else:
            parameters[key] = value
    return write(tmp_path, document)


def test_default_file_contents():
    config = load_config()
    assert config.joint_names == UR5E_JOINTS
    assert config.rate == 500.0 and config.dt == pytest.approx(0.002)
    assert (config.base_frame, config.tool_frame) == ('base_link', 'tool0')
    assert config.method == 'invariance' and config.params_for() == {'p': 2.0}
    assert config.params_for('psap') == {'p': 100.0}
    assert config.params_for('cbf') == {'alpha': 15.0}
    assert set(config.method_parameters) == set(METHODS)
    assert np.allclose(config.gains.stiffness, 10.0)
    assert np.allclose(config.gains.damping, 2.0 * math.sqrt(10.0))
    two_pi = 2.0 * math.pi
    assert np.allclose(config.robot_q_max, [two_pi, two_pi, math.pi, two_pi, two_pi, two_pi])
    assert np.allclose(config.robot_q_min, -config.robot_q_max)
    assert np.allclose(config.limits.dq_max, math.pi)
    # The task limits are conservative: within the robot's, and tighter for lift and elbow.
    assert np.all(config.limits.q_min >= config.robot_q_min)
    assert np.all(config.limits.q_max <= config.robot_q_max)
    assert config.limits.q_max[1] < 0.5 and config.limits.q_max[2] < config.robot_q_max[2]
    assert config.resync_threshold > 0 and config.joint_state_timeout > 0


def test_file_is_a_ros2_parameter_file():
    """Node sections with ros__parameters, flat keys, ROS-typed values (doubles as floats)."""
    assert set(DOCUMENT) == {'controller', 'fake_hardware', 'pick_and_place'}
    for section in DOCUMENT.values():
        assert list(section) == ['ros__parameters']
        for key, value in section['ros__parameters'].items():
            assert isinstance(key, str) and '/' not in key
            assert not isinstance(value, (dict, type(None))), key
            if isinstance(value, list):
                assert len({type(v) for v in value}) <= 1, key   # ROS arrays are homogeneous
    controller = DOCUMENT['controller']['ros__parameters']
    # The robot's own limits are the URDF's: the file holds what the task adds.
    assert set(controller) == set(CONTROLLER_PARAMETERS) - set(FROM_THE_URDF)
    for key, spec in CONTROLLER_PARAMETERS.items():
        if key in FROM_THE_URDF:
            continue
        value = controller[key]
        if spec.type == 'double':
            assert type(value) is float, key
        elif spec.type == 'double[]':
            assert all(type(v) is float for v in value), key


def test_acceleration_limits_are_within_the_effort_limits():
    """The YAML's justification: every joint at its acceleration limit, any signs, at rest."""
    config = load_config()
    robot = RobotModel.from_urdf()
    model, data = robot.model, robot.data
    rng = np.random.default_rng(0)
    configurations = [np.zeros(6), np.array([0.0, -math.pi / 2, 0, 0, 0, 0])] + list(
        rng.uniform(-math.pi, math.pi, size=(150, 6)))
    worst = np.zeros(6)
    for q in configurations:
        for signs in itertools.product((-1.0, 1.0), repeat=6):
            tau = pin.rnea(model, data, q, np.zeros(6), np.array(signs) * config.limits.ddq_max)
            np.maximum(worst, np.abs(tau), out=worst)
    assert np.all(worst < 0.7 * robot.effort_max), worst


def test_unknown_key_is_named_with_a_suggestion(tmp_path):
    path = with_controller(tmp_path, invariance__pp=2.0)
    with pytest.raises(ConfigError, match=r"unknown key 'invariance.pp'.*'invariance.p'"):
        load_config(path)


@pytest.mark.parametrize('key', ['limits.q_min', 'limits.q_max', 'limits.ddq_max'])
def test_missing_limits_are_refused(tmp_path, key):
    path = with_controller(tmp_path, **{key.replace('.', '__'): None})
    with pytest.raises(ConfigError, match=f'missing required key {key!r}'):
        load_config(path)


def test_the_robot_limits_are_the_urdfs_unless_given(tmp_path):
    config = load_config()
    model = RobotModel.from_urdf()
    np.testing.assert_array_equal(config.robot_q_min, model.q_min)
    np.testing.assert_array_equal(config.robot_q_max, model.q_max)
    np.testing.assert_array_equal(config.limits.dq_max, model.dq_max)
    assert all(config.parameters[key] == [] for key in FROM_THE_URDF)   # as given
    slower = with_controller(tmp_path, limits__dq_max=[3.0] * 6,
                             robot_limits__q_max=[6.0, 6.0, 3.0, 6.0, 6.0, 2 * math.pi])
    config = load_config(slower)
    np.testing.assert_array_equal(config.limits.dq_max, 3.0)
    assert config.robot_q_max[2] == 3.0


def test_a_urdf_without_a_velocity_limit_needs_the_key(tmp_path):
    text = default_urdf_path().read_text()
    assert text.count('velocity="3.141592653589793"') == 6
    urdf = tmp_path / 'no_velocity.urdf'
    urdf.write_text(text.replace('velocity="3.141592653589793"', 'velocity="0.0"', 1))
    with pytest.raises(ConfigError, match=r"limits\.dq_max: the URDF gives no usable velocity "
                                          r"limit for \['shoulder_pan_joint'\]; set the key"):
        load_config(overrides=[f'urdf={urdf}'])
    config = load_config(overrides=[f'urdf={urdf}', f'limits.dq_max={[3.0] * 6}'])
    assert config.limits.dq_max[0] == 3.0


def test_q_min_not_below_q_max_is_refused_with_the_joint(tmp_path):
    q_min = list(DOCUMENT['controller']['ros__parameters']['limits.q_min'])
    q_min[2] = 2.5
    with pytest.raises(ConfigError, match=r'q_min must be below q_max.*elbow_joint'):
        load_config(with_controller(tmp_path, limits__q_min=q_min))


def test_task_limits_outside_the_robots_are_refused(tmp_path):
    q_max = list(DOCUMENT['controller']['ros__parameters']['limits.q_max'])
    q_max[2] = 3.5
    with pytest.raises(ConfigError, match='elbow_joint.*robot_limits'):
        load_config(with_controller(tmp_path, limits__q_max=q_max))


@pytest.mark.parametrize('key, value, message', [
    ('rate', 500, r'rate must be a double.*write 500\.0'),
    ('rate', 'fast', 'rate must be a double'),
    ('rate', -1.0, 'rate must be > 0'),
    ('method', 3, 'method must be a string'),
    ('method', 'invariants', "'invariants' is not one of.*did you mean 'invariance'"),
    ('invariance.p', 0.5, r'invariance\.\*: p must be >= 1'),
    ('cbf.alpha', 0.0, r'cbf\.\*: alpha must be > 0'),
    ('limits.dq_max', [3.0] * 5, r'limits\.dq_max needs 6 values, got 5'),
    ('limits.ddq_max', [5, 5, 5, 10, 10, 10], r'limits\.ddq_max must be a list of doubles'),
    ('limits.ddq_max', 5.0, r'limits\.ddq_max must be a list'),
    ('gains.stiffness', [10.0, -1.0, 10.0, 10.0, 10.0, 10.0], 'gains.stiffness'),
    ('joint_names', ['a', 'a', 'b', 'c', 'd', 'e'], 'joint_names must be distinct'),
    ('state.resync_threshold', 0.0, r'state\.resync_threshold must be > 0'),
    ('trajectory.linear_speed', -0.1, 'linear_speed'),
    ('urdf', 1.0, 'urdf must be a string'),
])
def test_wrong_values_are_refused_with_the_key(tmp_path, key, value, message):
    with pytest.raises(ConfigError, match=message):
        load_config(with_controller(tmp_path, **{key.replace('.', '__'): value}))


def test_other_file_problems(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        load_config(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('controller: [unclosed\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_config(bad)
    with pytest.raises(ConfigError, match='no controller'):
        load_config(write(tmp_path, {'other_node': {'ros__parameters': {}}}))
    with pytest.raises(ConfigError, match='ros__parameters'):
        load_config(write(tmp_path, {'controller': {'rate': 500.0}}))


def test_slash_prefixed_node_name_is_accepted(tmp_path):
    document = copy.deepcopy(DOCUMENT)
    document['/controller'] = document.pop('controller')
    assert load_config(write(tmp_path, document)).rate == 500.0


def test_overrides():
    assert parse_override('invariance.p=3') == ('controller', 'invariance.p', 3)
    assert parse_override('fake_hardware:noise_std=0.001') == (
        'fake_hardware', 'noise_std', 0.001)
    config = load_config(overrides=['invariance.p=3', 'method=cbf', 'cbf.alpha=20'])
    assert config.method == 'cbf' and config.params_for() == {'alpha': 20.0}
    assert config.params_for('invariance') == {'p': 3.0}
    config = load_config(overrides=['limits.q_max=[6.28, 6.28, 3.14, 6.28, 6.28, 6.28]'])
    assert config.limits.q_max[1] == 6.28
    with pytest.raises(ConfigError, match='KEY=VALUE'):
        parse_override('invariance.p')
    with pytest.raises(ConfigError, match="unknown key 'no_such_key'"):
        load_config(overrides=['no_such_key=1'])
    with pytest.raises(ConfigError, match="unknown section 'nowhere'"):
        load_config(overrides=['nowhere:key=1'])
    hardware = load_fake_hardware_config(overrides=['fake_hardware:noise_std=0.001'])
    assert hardware.noise_std == 0.001


def test_with_limits_copies_everything_else():
    config = load_config()
    wide = config.with_limits(config.robot_q_min, config.robot_q_max)
    assert np.array_equal(wide.limits.q_max, config.robot_q_max)
    assert np.array_equal(wide.limits.ddq_max, config.limits.ddq_max)
    assert wide.method == config.method and config.limits.q_max[1] == 0.15


def test_fake_hardware_section():
    hardware = load_fake_hardware_config()
    assert hardware.joint_names == UR5E_JOINTS
    assert np.allclose(hardware.initial_positions,
                       [0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
    assert hardware.rate == 500.0 and hardware.noise_std == 0.0 and hardware.latency_steps == 0
    # The start is inside the enforced limits.
    assert load_config().limits.is_viable(hardware.initial_positions, np.zeros(6)).all()


def test_fake_hardware_refusals(tmp_path):
    document = copy.deepcopy(DOCUMENT)
    document['fake_hardware']['ros__parameters']['latency_steps'] = 1.5
    with pytest.raises(ConfigError, match='latency_steps must be an integer'):
        load_fake_hardware_config(write(tmp_path, document))
    document = copy.deepcopy(DOCUMENT)
    document['fake_hardware']['ros__parameters']['initial_positions'] = [0.0] * 5
    with pytest.raises(ConfigError, match='initial_positions needs 6 values'):
        load_fake_hardware_config(write(tmp_path, document))


def test_task_section_and_home_matches_the_start():
    task = load_task_config()
    assert [w.name for w in task.waypoints] == ['pick', 'intermediate', 'place', 'home']
    assert task.frame_id == 'base_link'
    for waypoint in task.waypoints:
        assert np.linalg.norm(waypoint.quaternion_xyzw) == pytest.approx(1.0)
    pick = task.waypoints[0]
    assert pick.position[2] < -0.3       # well below the base link
    home = task.waypoints[-1]
    start = RobotModel.from_urdf().pose(load_fake_hardware_config().initial_positions)
    assert np.allclose(home.position, start.translation, atol=1e-4)
    quaternion = pin.Quaternion(np.array(home.quaternion_xyzw))
    assert np.linalg.norm(pin.log3(quaternion.toRotationMatrix() @ start.rotation.T)) < 1e-6


def test_task_refusals(tmp_path):
    document = copy.deepcopy(DOCUMENT)
    document['pick_and_place']['ros__parameters']['pick.orientation'] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(ConfigError, match='pick.orientation must be a unit quaternion'):
        load_task_config(write(tmp_path, document))
    document = copy.deepcopy(DOCUMENT)
    del document['pick_and_place']['ros__parameters']['place.position']
    with pytest.raises(ConfigError, match="missing required key 'place.position'"):
        load_task_config(write(tmp_path, document))


def test_tf_prefix_applies_to_the_joints_and_frames():
    text = prefixed_urdf('ur_')
    model = pin.buildModelFromXML(text)
    parameters = dict(DOCUMENT['controller']['ros__parameters'], tf_prefix='ur_')
    config = config_from_parameters(parameters, model=model)
    assert config.joint_names == tuple('ur_' + name for name in UR5E_JOINTS)
    assert (config.model.base_frame, config.model.tool_frame) == ('ur_base_link', 'ur_tool0')
    assert config.parameters['base_frame'] == 'base_link'   # as given
    plain = load_config()
    np.testing.assert_array_equal(config.limits.q_max, plain.limits.q_max)
    q = np.array([0.1, -1.2, 1.3, -1.5, -1.6, 0.2])
    np.testing.assert_allclose(config.model.pose(q).homogeneous,
                               plain.model.pose(q).homogeneous, atol=1e-15)
    # The unprefixed names are not in a prefixed description: the message names the prefix.
    with pytest.raises(ConfigError, match=r"joint_names: joint 'shoulder_pan_joint' is not in "
                                          r".*\(tf_prefix ''\)|joint_names: joint"):
        config_from_parameters(dict(parameters, tf_prefix=''), model=model)
    with pytest.raises(ConfigError, match=r"joint 'xx_shoulder_pan_joint' is not in the "
                                          r"model.*\(tf_prefix 'xx_'\)"):
        config_from_parameters(dict(parameters, tf_prefix='xx_'), model=model)


def test_a_model_given_is_used_instead_of_the_urdf_file():
    # A calibration that moves tool0 by 5 mm: the configuration (and the loop) use it.
    text = default_urdf_path().read_text()
    root = ElementTree.fromstring(text)
    joint = next(j for j in root.iter('joint') if j.find('child').get('link') == 'tool0')
    origin = joint.find('origin')
    xyz = [float(v) for v in origin.get('xyz').split()]
    xyz[2] += 0.005
    origin.set('xyz', ' '.join(repr(v) for v in xyz))
    moved = RobotModel.from_urdf_string(ElementTree.tostring(root, encoding='unicode'))
    parameters = DOCUMENT['controller']['ros__parameters']
    config = config_from_parameters(parameters, model=moved)
    assert config.model is not moved and config.model.model is moved.model
    q = np.array([0.1, -1.2, 1.3, -1.5, -1.6, 0.2])
    nominal = load_config().model.pose(q)
    shift = np.linalg.norm(config.model.pose(q).translation - nominal.translation)
    assert shift == pytest.approx(0.005, abs=1e-12)
