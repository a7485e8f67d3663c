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

"""Message conversions, on objects shaped like messages and on messages decoded from an MCAP.

Two sources of message objects: ``SimpleNamespace`` trees with the fields of the ROS 2 types
(what the attribute access of rclpy messages looks like), and messages decoded by mcap_ros2
from a file written with mcap_ros2 and the Jazzy definitions (what a bag replay sees). The
bag tests skip where mcap is not installed (the numpy 1.26 run).
"""

from types import SimpleNamespace

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError, InvalidStateError
from joint_limits_qp.interfaces.messages import (
    bounds_from_msg,
    bounds_to_dict,
    command_from_msg,
    command_to_dict,
    diagnostics_from_msg,
    diagnostics_to_dict,
    joint_state_from_msg,
    joint_state_to_dict,
    pose_goal_from_msg,
    pose_goal_to_dict,
    stamp_to_dict,
)
from joint_limits_qp.interfaces.state import JointOrder, JointStateSample, PoseGoal
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

UR = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
      'wrist_2_joint', 'wrist_3_joint')
ALPHABETICAL = tuple(sorted(UR))


def to_namespace(value):
    """A message-shaped object (attribute access, lists for arrays) from a message dict."""
    if isinstance(value, dict):
        return SimpleNamespace(**{k: to_namespace(v) for k, v in value.items()})
    if isinstance(value, list):
        return [to_namespace(v) for v in value]
    return value


def joint_state_msg(names, position, velocity=(), sec=12, nanosec=345_000_000):
    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=''),
        name=list(names), position=list(position), velocity=list(velocity), effort=[])


# -- JointState --------------------------------------------------------------------------------

def test_joint_state_fields_become_a_sample():
    msg = joint_state_msg(ALPHABETICAL, range(6), [0.5] * 6)
    sample = joint_state_from_msg(msg)
    assert sample.stamp == pytest.approx(12.345, abs=1e-12)
    assert sample.names == ALPHABETICAL
    assert sample.position.dtype == float and sample.position.tolist() == list(range(6))
    assert sample.velocity.tolist() == [0.5] * 6
    msg.position[0] = 99.0  # a reused message must not change the sample
    assert sample.position[0] == 0.0


def test_empty_velocity_is_none_and_effort_is_ignored():
    msg = joint_state_msg(UR, np.zeros(6))
    msg.effort = [1.0]  # inconsistent effort is not our business
    assert joint_state_from_msg(msg).velocity is None


@pytest.mark.parametrize('position, velocity, needle', [
    ([0.0] * 5, [], '5 positions for 6 names'),
    ([0.0] * 6, [0.0] * 7, '7 velocities for 6 names'),
    ([], [], '0 positions for 6 names'),
    (['a'] * 6, [], 'not numbers'),
])
def test_joint_state_lengths_and_values_checked(position, velocity, needle):
    with pytest.raises(InvalidStateError, match=needle):
        joint_state_from_msg(joint_state_msg(UR, position, velocity))


def test_joint_state_without_names_or_fields_refused():
    with pytest.raises(InvalidStateError, match='without joint names'):
        joint_state_from_msg(joint_state_msg([], []))
    pose = to_namespace(pose_goal_to_dict(PoseGoal(0.0, 'base_link', np.zeros(3),
                                                   np.array([0, 0, 0, 1.0]))))
    with pytest.raises(InvalidStateError, match='not a sensor_msgs/msg/JointState'):
        joint_state_from_msg(pose)


def test_joint_state_round_trip_through_dict():
    sample = JointStateSample(3.25, ALPHABETICAL, np.linspace(-1, 1, 6), np.arange(6.0))
    back = joint_state_from_msg(to_namespace(joint_state_to_dict(sample, frame_id='base')))
    assert back.stamp == sample.stamp and back.names == sample.names
    np.testing.assert_array_equal(back.position, sample.position)
    np.testing.assert_array_equal(back.velocity, sample.velocity)
    assert joint_state_to_dict(JointStateSample(0.0, UR, np.zeros(6)))['velocity'] == []


# -- PoseStamped, commands, bounds, diagnostics, stamps ----------------------------------------

def test_pose_goal_round_trip_and_normalisation():
    goal = PoseGoal(1.5, 'base_link', np.array([0.3, -0.2, 0.1]),
                    np.array([0.0, 1.0, 0.0, 1.0]) / np.sqrt(2.0))
    back = pose_goal_from_msg(to_namespace(pose_goal_to_dict(goal)))
    assert back.stamp == 1.5 and back.frame_id == 'base_link'
    np.testing.assert_array_equal(back.position, goal.position)
    np.testing.assert_allclose(back.quaternion_xyzw, goal.quaternion_xyzw, atol=1e-15)
    unnormalised = pose_goal_to_dict(goal)
    unnormalised['pose']['orientation'] = {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0 + 1e-7}
    assert pose_goal_from_msg(to_namespace(unnormalised)).quaternion_xyzw.tolist() == [0, 0, 0, 1]


@pytest.mark.parametrize('field, value, needle', [
    ('position', {'x': np.nan, 'y': 0.0, 'z': 0.0}, 'non-finite position'),
    ('orientation', {'x': 0.0, 'y': np.inf, 'z': 0.0, 'w': 1.0}, 'non-finite orientation'),
    ('orientation', {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 0.0}, 'zero norm'),
])
def test_bad_pose_goals_refused(field, value, needle):
    msg = pose_goal_to_dict(PoseGoal(0.0, 'base_link', np.zeros(3), np.array([0, 0, 0, 1.0])))
    msg['pose'][field] = value
    with pytest.raises(InvalidStateError, match=needle):
        pose_goal_from_msg(to_namespace(msg))
    with pytest.raises(InvalidStateError, match='not a geometry_msgs/msg/PoseStamped'):
        pose_goal_from_msg(joint_state_msg(UR, np.zeros(6)))


def test_command_and_bounds_messages():
    command = command_to_dict(np.arange(6.0).reshape(2, 3))
    assert command == {'layout': {'dim': [], 'data_offset': 0}, 'data': [0, 1, 2, 3, 4, 5]}
    assert command_from_msg(to_namespace(command)).tolist() == list(range(6))
    lower, upper = -np.arange(1.0, 7.0), np.arange(1.0, 7.0) * 2
    msg = bounds_to_dict(lower, upper)
    assert msg['data'] == lower.tolist() + upper.tolist()
    assert [d['label'] for d in msg['layout']['dim']] == ['bound', 'joint']
    back_lower, back_upper = bounds_from_msg(to_namespace(msg))
    assert back_lower.tolist() == lower.tolist() and back_upper.tolist() == upper.tolist()
    with pytest.raises(InvalidStateError, match='5 lower and 6 upper'):
        bounds_to_dict(lower[:5], upper)
    with pytest.raises(InvalidStateError, match='not bound'):
        bounds_from_msg(to_namespace(command))
    msg['data'] = msg['data'][:-1]
    with pytest.raises(InvalidStateError, match='11 values'):
        bounds_from_msg(to_namespace(msg))


def test_diagnostics_key_values_round_trip_floats_exactly():
    solve = 0.1 + 0.2  # not a short decimal: written with repr, read back bit-exact
    msg = diagnostics_to_dict(2.0, 'controller', 'OK',
                              [('method', 'invariance'), ('solve_time_us', solve),
                               ('deadline_misses', 3)], level=1)
    assert msg['status'][0]['level'] == 1
    values = diagnostics_from_msg(to_namespace(msg))['controller']
    assert values == {'method': 'invariance', 'solve_time_us': repr(solve),
                      'deadline_misses': '3'}
    assert float(values['solve_time_us']) == solve
    with pytest.raises(InvalidParameterError, match='level 7'):
        diagnostics_to_dict(0.0, 'c', 'x', [], level=7)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 2.0e9, allow_nan=False))
def test_stamps_round_to_the_nanosecond(t):
    stamp = stamp_to_dict(t)
    assert 0 <= stamp['nanosec'] < 1_000_000_000
    assert stamp['sec'] * 1_000_000_000 + stamp['nanosec'] == round(t * 1e9)


@pytest.mark.parametrize('t', [-1e-9, float('nan'), float('inf'), 2.0**31 + 1.0])
def test_unrepresentable_stamps_refused(t):
    with pytest.raises(InvalidStateError, match='time stamp'):
        stamp_to_dict(t)


# -- the same conversions on messages decoded from an MCAP file --------------------------------

@pytest.fixture
def decoded(tmp_path):
    """Write dicts with mcap_ros2 and the Jazzy definitions; return them decoded by mcap_ros2."""
    pytest.importorskip('mcap_ros2')
    from joint_limits_qp.bag.msg_definitions import full_text
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.writer import Writer

    def write_and_decode(msgtype, *messages):
        path = tmp_path / 'conversions.mcap'
        with open(path, 'wb') as stream:
            writer = Writer(stream)
            schema = writer.register_msgdef(msgtype, full_text(msgtype))
            for i, message in enumerate(messages):
                writer.write_message('/topic', schema, message, log_time=i, publish_time=i)
            writer.finish()
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            return [m for _, _, _, m in reader.iter_decoded_messages()]

    return write_and_decode


def test_joint_states_from_a_bag(decoded):
    sample = JointStateSample(7.000000001, ALPHABETICAL, np.linspace(-3, 3, 6), np.ones(6) / 3)
    no_velocity = JointStateSample(7.5, ALPHABETICAL, np.zeros(6))
    msgs = decoded('sensor_msgs/msg/JointState', joint_state_to_dict(sample),
                   joint_state_to_dict(no_velocity))
    back = joint_state_from_msg(msgs[0])
    assert back.names == ALPHABETICAL and back.stamp == pytest.approx(7.000000001, abs=1e-9)
    np.testing.assert_array_equal(back.position, sample.position)
    np.testing.assert_array_equal(back.velocity, sample.velocity)
    assert joint_state_from_msg(msgs[1]).velocity is None
    q, dq = JointOrder(UR).order(back)
    assert q.tolist() == [sample.position[ALPHABETICAL.index(n)] for n in UR]


def test_bad_joint_state_from_a_bag(decoded):
    short = joint_state_to_dict(JointStateSample(0.0, ALPHABETICAL, np.zeros(6)))
    short['position'] = short['position'][:4]
    with pytest.raises(InvalidStateError, match='4 positions for 6 names'):
        joint_state_from_msg(decoded('sensor_msgs/msg/JointState', short)[0])


def test_goals_commands_bounds_diagnostics_from_a_bag(decoded):
    goal = PoseGoal(4.0, 'base_link', np.array([0.4, 0.1, -0.3]), np.array([0.5, -0.5, 0.5, 0.5]))
    back = pose_goal_from_msg(decoded('geometry_msgs/msg/PoseStamped', pose_goal_to_dict(goal))[0])
    assert back.frame_id == 'base_link' and back.stamp == 4.0
    np.testing.assert_array_equal(back.position, goal.position)
    np.testing.assert_allclose(back.quaternion_xyzw, goal.quaternion_xyzw, atol=1e-15)

    positions = np.array([0.1, -1.2, 1.3, -1.4, 1.5, 0.06])
    lower, upper = -np.full(6, 5.0), np.linspace(1, 6, 6)
    command, bounds = decoded('std_msgs/msg/Float64MultiArray', command_to_dict(positions),
                              bounds_to_dict(lower, upper))
    assert command.layout.dim == [] and command_from_msg(command).tolist() == positions.tolist()
    back_lower, back_upper = bounds_from_msg(bounds)
    assert back_lower.tolist() == lower.tolist() and back_upper.tolist() == upper.tolist()

    diag = decoded('diagnostic_msgs/msg/DiagnosticArray', diagnostics_to_dict(
        1.0, 'joint_limits_qp', 'OK', [('method', 'viability'), ('solve_time_us', 12.5)]))[0]
    assert diagnostics_from_msg(diag) == {
        'joint_limits_qp': {'method': 'viability', 'solve_time_us': '12.5'}}
