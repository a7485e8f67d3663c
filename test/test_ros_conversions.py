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

"""The preallocated messages of the 500 Hz path: what rclpy serialises is what was filled."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402, I100 (after the importorskip)
from joint_limits_qp.bag.layouts import JointStateDecoder, TrajectoryLayout  # noqa: E402
from joint_limits_qp.errors import InvalidStateError  # noqa: E402
from joint_limits_qp.interfaces.messages import (  # noqa: E402
    diagnostics_to_dict,
    joint_state_from_msg,
    trajectory_to_dict,
)
from joint_limits_qp.ros.conversions import (  # noqa: E402
    bounds_message,
    bounds_msg,
    diagnostics_msg,
    Float64Message,
    msg_from_dict,
    msg_to_dict,
)
from joint_limits_qp.streaming import JointPlan  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

pytestmark = pytest.mark.ros

FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)


def wire(msg):
    """The message as a subscriber gets it (CDR, as rmw publishes it)."""
    return deserialize_message(serialize_message(msg), Float64MultiArray)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.lists(FLOATS, min_size=6, max_size=6), min_size=1, max_size=5))
def test_the_serialised_command_is_each_fill_exactly_in_order(commands):
    message = Float64Message(6)
    for command in commands:
        values = np.array(command)
        msg = message.fill(values)
        assert msg is message.msg                      # the same message every step
        sent = np.array(wire(msg).data)
        assert sent.shape == (6,)
        assert sent.tobytes() == values.tobytes()      # bit for bit (-0.0, subnormals too)


def test_a_fill_is_not_affected_by_a_later_change_of_the_source_array():
    message = Float64Message(6)
    values = np.arange(6.0)
    message.fill(values)
    values[:] = -1.0
    assert list(wire(message.msg).data) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


@pytest.mark.parametrize('values', [np.ones(5), np.ones(7), np.ones(1), np.ones((6, 1)),
                                    np.ones((2, 3)), [1.0] * 5, 'abcdef', np.array(2.0)])
def test_a_fill_of_another_shape_is_refused_and_changes_nothing(values):
    message = Float64Message(6)
    message.fill(np.arange(6.0))
    with pytest.raises(InvalidStateError):
        message.fill(values)                           # never broadcast, never truncated
    assert list(wire(message.msg).data) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_the_array_cannot_be_resized_or_replaced_under_the_view():
    message = Float64Message(6)
    with pytest.raises(BufferError):
        message.msg.data.append(1.0)
    with pytest.raises(BufferError):
        message.msg.data.pop()
    assert len(message.msg.data) == 6 and not message.filled
    message.fill([1, 2, 3, 4, 5, 6])                   # any six numbers, as floats
    assert message.filled and list(message.msg.data) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    with pytest.raises(ValueError):
        message.values[0] = 9.0                        # the view it hands out is read-only


@settings(max_examples=30, deadline=None)
@given(st.lists(FLOATS, min_size=6, max_size=6), st.lists(FLOATS, min_size=6, max_size=6))
def test_the_bounds_message_is_lower_then_upper_with_the_layout(lower, upper):
    message = bounds_message(6)
    sent = wire(message.fill(np.array(lower), np.array(upper)))
    assert np.array(sent.data).tobytes() == np.array(lower + upper).tobytes()
    reference = bounds_msg(6)
    assert sent.layout == reference.layout
    assert [d.label for d in sent.layout.dim] == ['bound', 'joint']


def test_bounds_halves_of_another_shape_are_refused():
    message = bounds_message(6)
    with pytest.raises(InvalidStateError, match='two halves'):
        message.fill(np.ones(6), np.ones(5))
    with pytest.raises(InvalidStateError):
        message.fill(np.ones(12), np.ones(0))
    with pytest.raises(InvalidStateError):
        Float64Message(0)


def test_the_fill_is_the_same_with_the_field_checks_on():
    # ROS_PYTHON_CHECK_FIELDS=1 (the node tests) checks what the setter gets; the fill never
    # goes through the setter, so what is published is the same with and without it.
    checked = Float64MultiArray(check_fields=True)
    values = np.array([0.1, -0.2, math.pi, -0.0, 1e-300, 6.0])
    checked.data = values.tolist()
    message = Float64Message(6)
    assert wire(message.fill(values)) == wire(checked)


def test_the_diagnostics_message_is_the_generic_conversion():
    data = diagnostics_to_dict(1234.5678, 'joint_limits_qp: controller', 'tracking',
                               [('steps', 12), ('period_p50_us', 2000.0), ('method', 'cbf')],
                               level=1, hardware_id='ur5e')
    fast = diagnostics_msg(data)
    assert fast == msg_from_dict(DiagnosticArray, data)
    assert msg_to_dict(fast) == msg_to_dict(msg_from_dict(DiagnosticArray, data))


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 8), st.booleans(), st.sampled_from(['', 'base_link']),
       st.integers(0, 2**31 - 1), st.integers(0, 999_999_999), st.integers(0, 2**31 - 1))
def test_the_joint_state_decoder_reads_what_rclpy_serialises(n, with_velocity, frame_id, sec,
                                                              nanosec, seed):
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(seed)
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    msg.name = [f'joint_{i}_{"x" * (i % 3)}' for i in range(n)]
    msg.position = rng.normal(0.0, 3.0, n).tolist()
    msg.velocity = rng.normal(0.0, 1.0, n).tolist() if with_velocity else []
    msg.effort = rng.normal(0.0, 1.0, n).tolist()
    sample = JointStateDecoder().decode(serialize_message(msg))
    expected = joint_state_from_msg(deserialize_message(serialize_message(msg), JointState))
    assert sample.stamp == expected.stamp and sample.names == expected.names
    assert sample.position.tobytes() == expected.position.tobytes()
    assert (sample.velocity is None if expected.velocity is None
            else sample.velocity.tobytes() == expected.velocity.tobytes())


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 7), st.integers(2, 12), st.integers(0, 2**40), st.integers(0, 2**31 - 1))
def test_the_trajectory_layout_is_what_rclpy_serialises(n, m, origin_ns, seed):
    from trajectory_msgs.msg import JointTrajectory

    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(1e-4, 0.5, m)) + rng.uniform(0.0, 100.0)
    plan = JointPlan(times, rng.normal(0.0, 2.0, (m, n)), rng.normal(0.0, 1.0, (m, n)))
    names = [f'joint_{i}' for i in range(n)]
    msg = msg_from_dict(JointTrajectory, trajectory_to_dict(plan, names, origin_ns))
    assert TrajectoryLayout(names).encode_plan(plan, origin_ns) == serialize_message(msg)


def test_every_publisher_offers_what_the_recorder_writes():
    # One table (topics.OFFERED_QOS) for both: the nodes' rclpy profiles and a bag's metadata.
    from joint_limits_qp.interfaces.topics import (
        BOUNDS_TOPIC,
        COMMAND_TOPIC,
        DIAGNOSTICS_TOPIC,
        GOAL_TOPIC,
        JOINT_STATES_TOPIC,
        OFFERED_QOS,
        STATUS_TOPIC,
        TRAJECTORY_TOPIC,
    )
    from joint_limits_qp.ros import conversions
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    used = {JOINT_STATES_TOPIC: conversions.JOINT_STATE_PUBLISHER_QOS,
            COMMAND_TOPIC: conversions.COMMAND_QOS,
            TRAJECTORY_TOPIC: conversions.TRAJECTORY_QOS, GOAL_TOPIC: conversions.GOAL_QOS,
            DIAGNOSTICS_TOPIC: conversions.DIAGNOSTICS_QOS,
            BOUNDS_TOPIC: conversions.BOUNDS_QOS, STATUS_TOPIC: conversions.STATUS_QOS}
    assert set(used) == set(OFFERED_QOS)
    for topic, profile in used.items():
        offered = OFFERED_QOS[topic]
        assert profile.depth == offered.depth, topic
        assert profile.reliability == ReliabilityPolicy.RELIABLE, topic
        assert (profile.durability == DurabilityPolicy.TRANSIENT_LOCAL) == (
            offered.durability == 'transient_local'), topic
    assert conversions.TRAJECTORY_QOS.depth == 1 and conversions.STATUS_QOS.depth == 1
    assert conversions.JOINT_STATE_SUBSCRIPTION_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
