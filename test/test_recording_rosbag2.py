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

"""What rosbag2 expects of a bag, checked without ROS: channel metadata, metadata, folders.

``ros2 bag record -s mcap`` (rosbag2 0.26.5) writes, besides the messages, each channel's
``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` metadata record and, for a bag
folder, ``metadata.yaml`` next to ``NAME_0.mcap``. The recorder writes the same; here they are
read back with the mcap library, PyYAML and rosbags (which reads a folder through its
``metadata.yaml``). The real ``ros2 bag info`` and ``ros2 bag play`` are in
``test_ros_rosbag2.py``.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from joint_limits_qp.bag import (
    BagReader,
    LATCHED,
    McapRecorder,
    OFFERED_QOS,
    QosProfile,
    recover,
    RELIABLE,
)
from joint_limits_qp.bag.msg_definitions import (
    definitions_from_text,
    full_text,
    MSG_DEFINITIONS,
    type_hash,
)
from joint_limits_qp.bag.rosbag2 import dump, parse_qos_profiles, qos_profiles_yaml
from joint_limits_qp.errors import BagError
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
from joint_limits_qp.interfaces.topics import (
    BOUNDS_TOPIC,
    COMMAND_TOPIC,
    DIAGNOSTICS_TOPIC,
    GOAL_TOPIC,
    JOINT_STATES_TOPIC,
    STATUS_TOPIC,
    TOPIC_TYPES,
)
from joint_limits_qp.streaming import JointPlan
from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
import yaml

ROOT = Path(__file__).resolve().parents[1]
NAMES = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
         'wrist_2_joint', 'wrist_3_joint')
STEPS = 300


def record(path, steps=STEPS, **recorder_args):
    """A session on every topic of :data:`TOPIC_TYPES` (the status latched); its counts."""
    with McapRecorder(path, **recorder_args) as bag:
        for k in range(steps):
            t = 0.002 * k
            if k % 100 == 0:
                bag.write_goal(t, PoseGoal(t, 'base_link', np.array([0.4, 0.1, 0.3]),
                                           np.array([0.0, 0.0, 0.0, 1.0])))
                bag.write(STATUS_TOPIC, 'std_msgs/msg/String', {'data': f'goal {k}'}, t)
            bag.write_joint_state(t, JointStateSample(t, NAMES, np.full(6, 0.01 * k),
                                                      np.zeros(6)))
            bag.write_command(t, np.full(6, 0.01 * k))
            if k % 50 == 0:
                bag.write_trajectory(t, JointPlan(t + np.array([0.0, 0.002, 1.0]),
                                                  np.full((3, 6), 0.01 * k), np.zeros((3, 6))),
                                     NAMES)
            if k % 10 == 0:
                bag.write_diagnostics(t, 'invariance', 12.5, -np.ones(6), np.ones(6))
            else:
                bag.write_bounds(t, -np.ones(6), np.ones(6))
        return bag.counts


def summary(path):
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        found = reader.get_summary()
        metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
    return found, metadata


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp('rosbag2') / 'session.mcap'
    return path, record(path)


def test_channels_carry_the_publishers_qos_and_the_type_hash(session):
    path, counts = session
    found, _ = summary(path)
    channels = {c.topic: c for c in found.channels.values()}
    assert set(channels) == set(TOPIC_TYPES) == set(counts)
    for topic, channel in channels.items():
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        (profile,) = parse_qos_profiles(channel.metadata['offered_qos_profiles'])
        assert profile == OFFERED_QOS[topic]
        schema = found.schemas[channel.schema_id]
        assert channel.metadata['topic_type_hash'] == type_hash(schema.name)
    (status,) = parse_qos_profiles(channels[STATUS_TOPIC].metadata['offered_qos_profiles'])
    assert (status.reliability, status.durability) == ('reliable', 'transient_local')
    for topic in (JOINT_STATES_TOPIC, COMMAND_TOPIC, GOAL_TOPIC, DIAGNOSTICS_TOPIC,
                  BOUNDS_TOPIC):
        (profile,) = parse_qos_profiles(channels[topic].metadata['offered_qos_profiles'])
        assert (profile.reliability, profile.durability) == ('reliable', 'volatile')


def test_qos_profiles_serialise_as_rosbag2_does():
    # What rosbag2 0.26.5 recorded for an rclpy publisher of the latched status (reliable,
    # transient local, keep last 1) over rmw_cyclonedds (the channel's offered_qos_profiles).
    assert qos_profiles_yaml([LATCHED]) == textwrap.dedent("""\
        - history: keep_last
          depth: 1
          reliability: reliable
          durability: transient_local
          deadline:
            sec: 9223372036
            nsec: 854775807
          lifespan:
            sec: 9223372036
            nsec: 854775807
          liveliness: automatic
          liveliness_lease_duration:
            sec: 9223372036
            nsec: 854775807
          avoid_ros_namespace_conventions: false""")
    assert qos_profiles_yaml([]) == '[]' and parse_qos_profiles('') == []
    two = [RELIABLE, QosProfile(reliability='best_effort', depth=0, history='unknown')]
    assert parse_qos_profiles(qos_profiles_yaml(two)) == two
    with pytest.raises(ValueError, match='durability'):
        QosProfile(durability='latched')


def test_yaml_dump_reads_back_with_pyyaml():
    value = {'a': '', 'b': None, 'c': [], 'd': {'e': [1, {'f': 'x: y', 'g': [True]}]},
             'h': 'RIHS01_00', 'i': 'yes', 'j': ['/joint_states', '#x', "it's"]}
    assert yaml.safe_load(dump(value)) == value


def test_the_rosbag2_record_is_written_at_the_start_and_holds_the_counts_at_the_end(session):
    path, counts = session
    with open(path, 'rb') as stream:
        records = [r for r in make_reader(stream).iter_metadata() if r.name == 'rosbag2']
    first, last = (yaml.safe_load(r.metadata['serialized_metadata']) for r in records)
    assert first['message_count'] == 0 and first['topics_with_message_count'] == []
    assert last['version'] == 9 and last['storage_identifier'] == 'mcap'
    assert last['ros_distro'] == 'jazzy'
    assert last['message_count'] == sum(counts.values())
    topics = {t['topic_metadata']['name']: t for t in last['topics_with_message_count']}
    assert {name: t['message_count'] for name, t in topics.items()} == counts
    assert topics[STATUS_TOPIC]['topic_metadata']['offered_qos_profiles'][0]['durability'] == (
        'transient_local')
    assert last['starting_time']['nanoseconds_since_epoch'] == 0
    assert last['duration']['nanoseconds'] == round(0.002 * (STEPS - 1) * 1e9)
    assert last['relative_file_paths'] == ['session.mcap']


def test_a_bag_folder_is_what_ros2_bag_record_makes(tmp_path):
    folder = tmp_path / 'run'
    counts = record(folder, qos={'/custom': [RELIABLE, LATCHED]}, custom_data={'rig': 'A'})
    assert sorted(p.name for p in folder.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    info = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    _, metadata = summary(folder / 'run_0.mcap')
    assert info == yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert info['relative_file_paths'] == ['run_0.mcap']
    assert info['files'][0]['path'] == 'run_0.mcap'
    assert info['files'][0]['message_count'] == sum(counts.values())
    assert info['custom_data'] == {'rig': 'A'}
    # rosbags reads a folder through its metadata.yaml (and checks the counts there).
    with AnyReader([folder], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
        assert reader.message_count == sum(counts.values())
    reader = BagReader(folder)
    assert len(reader.read_all()) == sum(counts.values()) and reader.report.complete
    with pytest.raises(BagError, match='exists; a bag folder is never overwritten'):
        McapRecorder(folder)


def test_qos_given_per_topic(tmp_path):
    path = tmp_path / 'qos.mcap'
    with McapRecorder(path, qos={'/mine': [RELIABLE, LATCHED], STATUS_TOPIC: RELIABLE}) as bag:
        bag.write('/mine', 'std_msgs/msg/String', {'data': 'a'}, 0.0)
        bag.write('/unknown', 'std_msgs/msg/String', {'data': 'b'}, 0.0)
        bag.write(STATUS_TOPIC, 'std_msgs/msg/String', {'data': 'c'}, 0.0)
    found, _ = summary(path)
    qos = {c.topic: parse_qos_profiles(c.metadata['offered_qos_profiles'])
           for c in found.channels.values()}
    assert qos == {'/mine': [RELIABLE, LATCHED], '/unknown': [], STATUS_TOPIC: [RELIABLE]}
    with pytest.raises(BagError, match='QosProfile'):
        McapRecorder(tmp_path / 'bad.mcap', qos={'/x': 'latched'})


def test_type_hashes_of_registered_types(tmp_path):
    text = 'std_msgs/Header header\nbool flag\n'
    path = tmp_path / 'registered.mcap'
    with McapRecorder(path) as bag:
        bag.register_type('my_msgs/msg/Flag', text)
        bag.write('/flag', 'my_msgs/msg/Flag', {'flag': True}, 0.0)
    found, _ = summary(path)
    (channel,) = found.channels.values()
    definitions = {**MSG_DEFINITIONS, **definitions_from_text('my_msgs/msg/Flag', text)}
    assert channel.metadata['topic_type_hash'] == type_hash('my_msgs/msg/Flag', definitions)
    assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    # The full text of a known type splits back into the definitions it was made of.
    for name in MSG_DEFINITIONS:
        split = definitions_from_text(name, full_text(name))
        assert all(split[k] == MSG_DEFINITIONS[k] for k in split)
        assert type_hash(name, split) == type_hash(name)


def _share_folders():
    """The ``share`` folders of a sourced ROS 2 (``AMENT_PREFIX_PATH``), if any."""
    return [Path(p) / 'share' for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
            if p]


@pytest.mark.parametrize('msgtype', sorted(MSG_DEFINITIONS))
def test_type_hashes_and_texts_equal_the_ros_build(msgtype):
    package, _, name = msgtype.split('/')
    found = [share / package / 'msg' for share in _share_folders()
             if (share / package / 'msg' / f'{name}.json').is_file()]
    if not found:
        pytest.skip('no sourced ROS 2 with the interface (AMENT_PREFIX_PATH)')
    generated = json.loads((found[0] / f'{name}.json').read_text())
    assert generated['type_hashes'][0] == {'type_name': msgtype,
                                           'hash_string': type_hash(msgtype)}
    assert (found[0] / f'{name}.msg').read_text() == MSG_DEFINITIONS[msgtype]


#: A recorder into a bag folder, killed at random moments by the test.
KILLED = textwrap.dedent("""
    import sys, time
    import numpy as np
    from joint_limits_qp.bag import McapRecorder
    from joint_limits_qp.interfaces.state import JointStateSample
    with McapRecorder(sys.argv[1]) as bag:
        start = time.monotonic()
        k = 0
        while True:
            t = k * 0.002
            bag.write_joint_state(t, JointStateSample(t, ('a', 'b'), np.full(2, k * 1.0)))
            bag.write_command(t, np.full(2, k * 1.0))
            if k == 0:
                print('recording', flush=True)
            k += 1
            time.sleep(max(0.0, start + k * 0.002 - time.monotonic()))
""")


def test_a_killed_folder_recording_reads_and_recovers_with_fresh_metadata(tmp_path):
    folder = tmp_path / 'killed'
    child = subprocess.Popen([sys.executable, '-c', KILLED, str(folder)], cwd=ROOT,
                             stdout=subprocess.PIPE, text=True,
                             env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert child.stdout.readline().strip() == 'recording'
    time.sleep(0.6)
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    assert sorted(p.name for p in folder.iterdir()) == ['killed_0.mcap']   # no metadata.yaml
    reader = BagReader(folder)
    seen = len(reader.read_all())
    assert seen > 100 and reader.report.needs_recovery
    fixed = recover(folder, tmp_path / 'fixed.mcap')
    assert fixed.messages == seen
    _, metadata = summary(tmp_path / 'fixed.mcap')
    rosbag2 = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert rosbag2['message_count'] == seen and rosbag2['relative_file_paths'] == ['fixed.mcap']
