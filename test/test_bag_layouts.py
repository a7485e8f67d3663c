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

"""The CDR layouts of the controller's hot path, against the generic encoder.

JointStateDecoder (the CDR bytes of a JointState to the sample joint_state_from_msg makes) and
TrajectoryLayout (a plan to the CDR bytes of its JointTrajectory). The generic encoder is
byte-identical to mcap_ros2's writer (test_recording_layouts.py); test_ros_conversions.py checks
both layouts against rclpy's own serialisation too.
"""

import struct
from types import SimpleNamespace

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.bag.layouts import encoder, JointStateDecoder, TrajectoryLayout
from joint_limits_qp.errors import InvalidStateError
from joint_limits_qp.interfaces.messages import joint_state_from_msg, trajectory_to_dict
from joint_limits_qp.streaming import JointPlan
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

ENCODE = encoder('sensor_msgs/msg/JointState')
UR = ['elbow_joint', 'shoulder_lift_joint', 'shoulder_pan_joint', 'wrist_1_joint',
      'wrist_2_joint', 'wrist_3_joint']


def message(names=UR, position=None, velocity=None, effort=(), sec=1766650000,
            nanosec=123456789, frame_id=''):
    n = len(names)
    position = np.linspace(-1.0, 1.0, n) if position is None else position
    velocity = np.linspace(0.5, -0.5, n) if velocity is None else velocity
    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec),
                               frame_id=frame_id),
        name=list(names), position=list(position), velocity=list(velocity),
        effort=list(effort))


def assert_same(sample, expected):
    assert sample.stamp == expected.stamp
    assert sample.names == expected.names
    np.testing.assert_array_equal(sample.position, expected.position)
    if expected.velocity is None:
        assert sample.velocity is None
    else:
        np.testing.assert_array_equal(sample.velocity, expected.velocity)


@pytest.mark.parametrize('kwargs', [
    {},
    {'velocity': []},
    {'effort': [1.0] * 6, 'frame_id': 'base'},
    {'names': ['a'], 'position': [0.25], 'velocity': [], 'frame_id': 'xyz'},
    {'names': ['joint_with_a_long_name_' + str(i) for i in range(9)], 'frame_id': 'ab'},
    {'sec': 0, 'nanosec': 0, 'position': [np.nan, np.inf, -np.inf, 1e308, -0.0, 5e-324]},
])
def test_decodes_what_the_message_object_gives(kwargs):
    msg = message(**kwargs)
    assert_same(JointStateDecoder().decode(ENCODE(msg)), joint_state_from_msg(msg))


def test_names_are_decoded_again_when_they_change():
    decoder = JointStateDecoder()
    first = decoder.decode(ENCODE(message()))
    again = decoder.decode(ENCODE(message(position=np.zeros(6))))
    assert again.names is first.names                  # the same bytes: not decoded again
    other = list(reversed(UR))
    changed = decoder.decode(ENCODE(message(names=other)))
    assert changed.names == tuple(other)


def test_the_sample_owns_its_arrays():
    data = bytearray(ENCODE(message()))
    sample = JointStateDecoder().decode(data)
    data[-60:] = b'\xff' * 60
    np.testing.assert_array_equal(sample.position, np.linspace(-1.0, 1.0, 6))
    sample.position[0] = 7.0                            # writable, like the message's copy


@pytest.mark.parametrize('kwargs, needle', [
    ({'names': []}, 'without joint names'),
    ({'position': [0.0] * 5}, '5 positions for 6 names'),
    ({'position': []}, '0 positions for 6 names'),
    ({'velocity': [0.0] * 7}, '7 velocities for 6 names'),
])
def test_refuses_as_the_message_path_refuses(kwargs, needle):
    msg = message(**kwargs)
    with pytest.raises(InvalidStateError, match=needle):
        joint_state_from_msg(msg)
    with pytest.raises(InvalidStateError, match=needle):
        JointStateDecoder().decode(ENCODE(msg))


def test_crafted_lengths_are_refused_without_allocating():
    data = bytearray(ENCODE(message()))
    # The name count (after the 4-byte header, the stamp and the empty frame id) set to 2^32-1.
    at = 4 + 8 + 4 + 1
    at += -(at - 4) % 4
    assert struct.unpack_from('<I', data, at)[0] == 6
    huge = bytearray(data)
    struct.pack_into('<I', huge, at, 2**32 - 1)
    with pytest.raises(InvalidStateError, match='more than 1024'):
        JointStateDecoder().decode(bytes(huge))
    # The frame id's length past the end.
    long_frame = bytearray(data)
    struct.pack_into('<I', long_frame, 12, 2**31)
    with pytest.raises(InvalidStateError, match='ends in header.frame_id'):
        JointStateDecoder().decode(bytes(long_frame))
    # Big-endian CDR, and a few bytes.
    with pytest.raises(InvalidStateError, match='little-endian'):
        JointStateDecoder().decode(b'\x00\x00\x00\x00' + bytes(data[4:]))
    with pytest.raises(InvalidStateError, match='too short'):
        JointStateDecoder().decode(b'\x00\x01\x00\x00')


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 400), st.binary(min_size=0, max_size=16), st.integers(0, 400))
def test_truncated_or_mutated_bytes_give_a_sample_or_a_refusal(cut, junk, where):
    # Whatever the bytes: a sample, or InvalidStateError, nothing else (no struct.error, no
    # IndexError, no huge allocation).
    data = bytearray(ENCODE(message(frame_id='base_link')))
    where = min(where, len(data))
    data[where:where + len(junk)] = junk
    data = bytes(data[:max(0, len(data) - cut)])
    try:
        sample = JointStateDecoder().decode(data)
    except InvalidStateError:
        return
    assert len(sample.names) == sample.position.shape[0] >= 1


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 7), st.integers(2, 12), st.integers(0, 2**40), st.integers(0, 2**31 - 1),
       st.sampled_from(['', 'base_link']))
def test_trajectory_layout_is_the_generic_encoding(n, m, origin_ns, seed, frame_id):
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(1e-4, 0.5, m)) + rng.uniform(0.0, 100.0)
    plan = JointPlan(times, rng.normal(0.0, 2.0, (m, n)), rng.normal(0.0, 1.0, (m, n)))
    names = [f'joint_{i}' for i in range(n)]
    layout = TrajectoryLayout(names, frame_id)
    expected = encoder('trajectory_msgs/msg/JointTrajectory')(
        trajectory_to_dict(plan, names, origin_ns, frame_id))
    assert layout.encode_plan(plan, origin_ns) == expected
