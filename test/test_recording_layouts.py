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

"""The recorder's CDR encoding writes exactly the bytes mcap_ros2's writer writes.

``McapRecorder`` encodes messages itself (:mod:`joint_limits_qp.bag.layouts`): the joint
states, commands and bounds of a known layout by patching the layout's encoding (``Template``),
every other message with the package's definition-driven encoder. The same messages written
three ways must give the same message records, byte for byte, whatever the values (NaN,
infinities, -0.0, subnormals), names, frame ids, lengths and stamps, also when the layout
changes during the run: with the fixed layouts, with them switched off (the generic encoder),
and by mcap_ros2's public ``Writer.write_message`` given the same message dicts.
"""

import copy

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from joint_limits_qp.bag import McapRecorder
from joint_limits_qp.bag.msg_definitions import full_text
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
from mcap.reader import make_reader
from mcap_ros2.writer import Writer as Ros2Writer
import numpy as np

FLOATS = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)
NAMES = st.lists(st.text(min_size=1, max_size=12), min_size=1, max_size=8, unique=True)
STAMPS = st.floats(min_value=0.0, max_value=2.0e9, allow_nan=False)


def _raw(path):
    with open(path, 'rb') as stream:
        return [(channel.topic, message.log_time, message.publish_time, message.sequence,
                 bytes(message.data))
                for _, channel, message in make_reader(stream).iter_messages(log_time_order=False)]


def _write_both(tmp_path, write):
    """``write(bag)`` three ways; the raw message lists (equal when the encodings are)."""
    fast, generic, reference = (tmp_path / 'fast.mcap', tmp_path / 'generic.mcap',
                                tmp_path / 'mcap_ros2.mcap')
    with McapRecorder(fast) as bag:
        write(bag)
        used = [template for template in bag._templates.values() if template is not None]
    calls = []
    with McapRecorder(generic) as bag:
        bag.fixed_layouts = False   # every message through the generic encoder
        write_generic = bag.write

        def capture(topic, msgtype, message, t, publish_time=None):
            calls.append((topic, msgtype, copy.deepcopy(message), t))
            write_generic(topic, msgtype, message, t, publish_time)

        bag.write = capture
        write(bag)
        assert not bag._templates
    with open(reference, 'wb') as stream:
        writer = Ros2Writer(stream)
        schemas = {}
        for topic, msgtype, message, t in calls:
            if msgtype not in schemas:
                schemas[msgtype] = writer.register_msgdef(msgtype, full_text(msgtype))
            writer.write_message(topic, schemas[msgtype], message, log_time=round(t * 1e9))
        writer.finish()
    ours = _raw(fast)
    assert _raw(generic) == ours
    return ours, _raw(reference), used


@st.composite
def joint_states(draw):
    names = draw(NAMES)
    n = len(names)
    samples = []
    for _ in range(draw(st.integers(2, 4))):
        position = draw(st.lists(FLOATS, min_size=n, max_size=n))
        velocity = draw(st.none() | st.lists(FLOATS, min_size=n, max_size=n))
        samples.append(JointStateSample(draw(STAMPS), tuple(names), np.array(position),
                                        None if velocity is None else np.array(velocity)))
    return draw(st.text(max_size=10)), samples


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=joint_states())
def test_joint_states_byte_for_byte(tmp_path, case):
    frame_id, samples = case

    def write(bag):
        for k, sample in enumerate(samples):
            bag.write_joint_state(0.002 * k, sample, frame_id)

    fast, generic, used = _write_both(tmp_path, write)
    assert fast == generic
    # The layout path was taken (the first message of a topic always goes the generic way).
    assert used


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(n=st.integers(1, 13), data=st.data())
def test_commands_and_bounds_byte_for_byte(tmp_path, n, data):
    vectors = st.lists(FLOATS, min_size=n, max_size=n).map(np.array)
    steps = [(data.draw(vectors), data.draw(vectors), data.draw(vectors)) for _ in range(3)]

    def write(bag):
        for k, (command, lower, upper) in enumerate(steps):
            bag.write_command(0.002 * k, command)
            bag.write_bounds(0.002 * k, lower, upper)

    fast, generic, used = _write_both(tmp_path, write)
    assert fast == generic
    assert len(used) == 2


def test_layout_changes_during_a_run_byte_for_byte(tmp_path):
    layouts = [(('b', 'a', 'c'), True, ''), (('b', 'a', 'c'), False, ''),
               (('b', 'a', 'c'), True, 'base_link'), (('x', 'yy', 'zzz', 'w'), True, 'world')]

    def write(bag):
        rng = np.random.default_rng(3)   # the same messages for both recorders
        for k in range(40):
            names, with_velocity, frame_id = layouts[k % len(layouts)]
            n = len(names)
            velocity = rng.normal(size=n) if with_velocity else None
            bag.write_joint_state(0.002 * k, JointStateSample(0.002 * k, names,
                                                              rng.normal(size=n), velocity),
                                  frame_id)
            size = 6 if k % 3 else 7
            bag.write_command(0.002 * k, rng.normal(size=size))
            bag.write_bounds(0.002 * k, -rng.uniform(1, 9, size), rng.uniform(1, 9, size))
            bag.write_diagnostics(0.002 * k, 'naive', 1.0, -np.ones(size), np.ones(size))

    fast, generic, used = _write_both(tmp_path, write)
    assert fast == generic
    assert len(used) == 8   # 4 joint-state layouts, 2 commands, 2 bounds


TEXT = st.text(max_size=20)   # any unicode: the CDR length counts UTF-8 bytes and the NUL


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(name=TEXT, message=TEXT, hardware=TEXT, frame=TEXT, status=TEXT,
       values=st.lists(st.tuples(TEXT, st.one_of(TEXT, FLOATS, st.integers(-2**40, 2**40))),
                       max_size=5),
       level=st.integers(0, 3), position=st.lists(FLOATS, min_size=3, max_size=3))
def test_strings_goals_and_diagnostics_byte_for_byte(tmp_path, name, message, hardware, frame,
                                                    status, values, level, position):
    def write(bag):
        bag.diagnostics_name, bag.hardware_id = name, hardware
        bag.write_diagnostics(0.0, message, 1.5, -np.ones(3), np.ones(3), status=status,
                              extra=dict(values), level=level)
        bag.write_goal(0.002, PoseGoal(0.002, frame, np.array(position),
                                       np.array([0.0, 0.0, 0.0, 1.0])))
        bag.write('/text', 'std_msgs/msg/String', {'data': status}, 0.004)

    ours, reference, _ = _write_both(tmp_path, write)
    assert ours == reference
