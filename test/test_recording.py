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

"""The MCAP recording: read back by rosbags (independent of the writer), and the robust reader.

rosbags (AnyReader, the ROS2_JAZZY type store, deserialize_cdr) checks that what the recorder
writes is what a ROS 2 tool reads: topics, types, counts and values equal to what was sent, and
the schema names, encodings and profile rosbag2_storage_mcap expects. The reader is checked on
complete files, rosbag2 folders, files cut at many offsets, corrupt chunks, killed and
interrupted recorders, and files that are no bag at all.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap

from joint_limits_qp.bag import BagReader, BagReadReport, McapRecorder, read_messages
from joint_limits_qp.bag.msg_definitions import full_text, MSG_DEFINITIONS
from joint_limits_qp.bag.writer import _sigint_held_back
from joint_limits_qp.errors import BagError, InvalidStateError
from joint_limits_qp.harness.fake_hardware import FakeHardware
from joint_limits_qp.interfaces.messages import (
    bounds_from_msg,
    command_from_msg,
    diagnostics_from_msg,
    joint_state_from_msg,
    pose_goal_from_msg,
)
from joint_limits_qp.interfaces.state import PoseGoal
from joint_limits_qp.interfaces.topics import (
    BOUNDS_TOPIC,
    COMMAND_TOPIC,
    DIAGNOSTICS_TOPIC,
    GOAL_TOPIC,
    JOINT_STATES_TOPIC,
)
from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

ROOT = Path(__file__).resolve().parents[1]
UR = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
      'wrist_2_joint', 'wrist_3_joint')
HOME = np.array([0.0, -1.57, 1.2, -1.57, -1.57, 0.0])
DT = 0.002
TYPES = {
    JOINT_STATES_TOPIC: 'sensor_msgs/msg/JointState',
    COMMAND_TOPIC: 'std_msgs/msg/Float64MultiArray',
    GOAL_TOPIC: 'geometry_msgs/msg/PoseStamped',
    DIAGNOSTICS_TOPIC: 'diagnostic_msgs/msg/DiagnosticArray',
    BOUNDS_TOPIC: 'std_msgs/msg/Float64MultiArray',
}


def key(message):
    """A comparable form of a yielded message (mcap_ros2's classes differ between reads)."""
    return message.topic, message.msgtype, message.log_time_ns, repr(message.message)


def record_session(path, steps=400, seed=1, **recorder_args):
    """A fake-hardware session; returns what was sent, per topic, in order."""
    rng = np.random.default_rng(seed)
    hw = FakeHardware(UR, HOME, DT, noise_std=1e-4, seed=seed)
    sent = {topic: [] for topic in TYPES}
    with McapRecorder(path, **recorder_args) as bag:
        for k in range(steps):
            t = k * DT
            if k % 100 == 0:
                goal = PoseGoal(t, 'base_link', rng.normal(0, 0.3, 3),
                                (lambda q: q / np.linalg.norm(q))(rng.normal(size=4)))
                bag.write_goal(t, goal)
                sent[GOAL_TOPIC].append(goal)
            sample = hw.joint_state(t)
            bag.write_joint_state(t, sample)
            sent[JOINT_STATES_TOPIC].append(sample)
            command = hw.position + rng.normal(0, 1e-4, 6)
            hw.command(command)
            hw.step()
            bag.write_command(t, command)
            sent[COMMAND_TOPIC].append(command)
            lower, upper = -rng.uniform(1, 20, 6), rng.uniform(1, 20, 6)
            solve = float(rng.uniform(5, 50))
            bag.write_diagnostics(t, 'invariance', solve, lower, upper, deadline_misses=k // 97,
                                  extra={'iterations': k % 7})
            sent[DIAGNOSTICS_TOPIC].append((solve, k // 97, k % 7))
            sent[BOUNDS_TOPIC].append((lower, upper))
    return sent


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp('session') / 'session.mcap'
    return path, record_session(path)


# -- an independent reader: rosbags -------------------------------------------------------------

def test_rosbags_reads_topics_types_counts(session):
    path, sent = session
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        found = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    assert found == {topic: (TYPES[topic], len(sent[topic])) for topic in TYPES}


def test_rosbags_reads_the_values_sent(session):
    path, sent = session
    received = {topic: [] for topic in TYPES}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, timestamp, raw in reader.messages():
            message = reader.typestore.deserialize_cdr(raw, connection.msgtype)
            received[connection.topic].append((timestamp, message))
    for (timestamp, msg), sample in zip(received[JOINT_STATES_TOPIC], sent[JOINT_STATES_TOPIC],
                                        strict=True):
        assert timestamp == round(sample.stamp * 1e9)
        assert msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec == pytest.approx(
            sample.stamp, abs=1e-9)
        assert tuple(msg.name) == sample.names == tuple(sorted(UR))
        assert msg.position.tolist() == sample.position.tolist()
        assert msg.velocity.tolist() == sample.velocity.tolist()
    for (_, msg), command in zip(received[COMMAND_TOPIC], sent[COMMAND_TOPIC], strict=True):
        assert msg.data.tolist() == command.tolist() and msg.layout.dim == []
    for (_, msg), goal in zip(received[GOAL_TOPIC], sent[GOAL_TOPIC], strict=True):
        p, o = msg.pose.position, msg.pose.orientation
        assert msg.header.frame_id == 'base_link'
        assert [p.x, p.y, p.z] == goal.position.tolist()
        assert [o.x, o.y, o.z, o.w] == goal.quaternion_xyzw.tolist()
    for (_, msg), (lower, upper) in zip(received[BOUNDS_TOPIC], sent[BOUNDS_TOPIC], strict=True):
        assert msg.data.tolist() == lower.tolist() + upper.tolist()
        assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [
            ('bound', 2, 12), ('joint', 6, 6)]
    for (_, msg), (solve, misses, iterations) in zip(received[DIAGNOSTICS_TOPIC],
                                                     sent[DIAGNOSTICS_TOPIC], strict=True):
        (status,) = msg.status
        assert status.level == 0 and status.message == 'OK'
        assert status.name == 'joint_limits_qp: controller'
        assert {kv.key: kv.value for kv in status.values} == {
            'method': 'invariance', 'solve_time_us': repr(solve), 'status': 'OK',
            'deadline_misses': str(misses), 'iterations': str(iterations)}


def test_file_has_what_rosbag2_storage_mcap_expects(session):
    path, sent = session
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
    assert summary.statistics.message_count == sum(len(v) for v in sent.values())
    typestore = get_typestore(Stores.ROS2_JAZZY)
    for schema in summary.schemas.values():
        assert schema.encoding == 'ros2msg' and schema.name in TYPES.values()
        text = schema.data.decode()
        assert text == full_text(schema.name)
        assert text.startswith(MSG_DEFINITIONS[schema.name])
        # The concatenated text defines exactly Jazzy's types (fields, constants, defaults).
        for name, definition in get_types_from_msg(text, schema.name).items():
            assert definition == typestore.fielddefs[name], name
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
    assert sorted(c.topic for c in summary.channels.values()) == sorted(TYPES)


def test_full_text_concatenates_dependencies_as_rosbag2_does():
    separator = '\n' + '=' * 80 + '\nMSG: '
    assert full_text('sensor_msgs/msg/JointState') == (
        MSG_DEFINITIONS['sensor_msgs/msg/JointState']
        + separator + 'std_msgs/Header\n' + MSG_DEFINITIONS['std_msgs/msg/Header']
        + separator + 'builtin_interfaces/Time\n' + MSG_DEFINITIONS['builtin_interfaces/msg/Time'])
    # Dependencies sorted, depth first, each once; a type named without package is the
    # package's own (Pose -> geometry_msgs/Pose).
    headers = [line for line in full_text('geometry_msgs/msg/PoseStamped').splitlines()
               if line.startswith('MSG: ')]
    assert headers == ['MSG: geometry_msgs/Pose', 'MSG: geometry_msgs/Point',
                       'MSG: geometry_msgs/Quaternion', 'MSG: std_msgs/Header',
                       'MSG: builtin_interfaces/Time']
    with pytest.raises(KeyError, match='std_msgs/msg/Bool'):
        full_text('std_msgs/msg/Bool')


# -- our reader -------------------------------------------------------------------------------

def test_reader_yields_everything_sent_with_a_complete_report(session):
    path, sent = session
    report = BagReadReport()
    messages = list(read_messages(path, report=report))
    assert report.complete and report.messages_lost == 0, report.describe()
    assert report.messages_read == report.messages_expected == len(messages)
    assert report.topics == {topic: (TYPES[topic], len(sent[topic])) for topic in TYPES}
    assert 'bag complete' in report.describe()
    states = [m for m in messages if m.topic == JOINT_STATES_TOPIC]
    for (_, msgtype, log_time_ns, msg), sample in zip(states, sent[JOINT_STATES_TOPIC],
                                                      strict=True):
        assert msgtype == 'sensor_msgs/msg/JointState'
        assert log_time_ns == round(sample.stamp * 1e9)
        back = joint_state_from_msg(msg)
        assert back.position.tolist() == sample.position.tolist()
    goals = [pose_goal_from_msg(m.message) for m in messages if m.topic == GOAL_TOPIC]
    assert [g.position.tolist() for g in goals] == [g.position.tolist() for g in sent[GOAL_TOPIC]]
    commands = [command_from_msg(m.message) for m in messages if m.topic == COMMAND_TOPIC]
    assert np.array_equal(commands, sent[COMMAND_TOPIC])
    bounds = [bounds_from_msg(m.message) for m in messages if m.topic == BOUNDS_TOPIC]
    assert np.array_equal(bounds, sent[BOUNDS_TOPIC])
    diagnostics = [diagnostics_from_msg(m.message) for m in messages
                   if m.topic == DIAGNOSTICS_TOPIC]
    assert [float(d['joint_limits_qp: controller']['solve_time_us']) for d in diagnostics] == [
        solve for solve, _, _ in sent[DIAGNOSTICS_TOPIC]]


def test_reader_selects_topics_and_names_missing_ones(session):
    path, sent = session
    reader = BagReader(path, topics=[GOAL_TOPIC, '/not_recorded'])
    messages = reader.read_all()
    assert {m.topic for m in messages} == {GOAL_TOPIC}
    assert reader.report.messages_expected == len(sent[GOAL_TOPIC]) == len(messages)
    assert reader.report.missing_topics == ['/not_recorded']
    again = reader.read_all()  # a second pass starts a fresh report
    assert len(again) == len(messages) and reader.report.messages_read == len(messages)


def test_metadata_records_are_reported(tmp_path):
    path = tmp_path / 'meta.mcap'
    with McapRecorder(path, metadata={'joint_limits_qp': {'method': 'viability', 'p': 2}}) as bag:
        bag.write_command(0.0, HOME)
    reader = BagReader(path)
    reader.read_all()
    metadata = reader.report.metadata
    assert sorted(metadata) == ['joint_limits_qp', 'rosbag2']   # rosbag2's own record too
    assert metadata['joint_limits_qp'] == {'method': 'viability', 'p': '2'}


# -- losing nothing ---------------------------------------------------------------------------

def test_finalised_when_an_exception_ends_the_run(tmp_path):
    path = tmp_path / 'crash.mcap'
    with pytest.raises(ZeroDivisionError):
        with McapRecorder(path) as bag:
            for k in range(300):
                bag.write_command(k * DT, HOME + k)
            raise ZeroDivisionError('the run fails')
    assert bag.closed
    report = BagReadReport()
    commands = [command_from_msg(m.message) for m in read_messages(path, report=report)]
    assert report.complete and len(commands) == 300
    assert commands[-1].tolist() == (HOME + 299).tolist()
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert reader.message_count == 300
    bag.close()  # twice is fine
    with pytest.raises(BagError, match='recorder closed'):
        bag.write_command(1.0, HOME)


CHILD = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from joint_limits_qp.bag import McapRecorder
    count = 0
    try:
        with McapRecorder(sys.argv[1]) as bag:
            for k in range(int(sys.argv[2])):
                bag.write_command(k * 0.002, np.full(6, float(k)))
                count += 1
            print(count, flush=True)
            while True:
                time.sleep(0.01)
    except KeyboardInterrupt:
        print(json.dumps(bag.counts), flush=True)
        sys.exit(130)
""")


def run_child(path, messages):
    child = subprocess.Popen([sys.executable, '-c', CHILD, str(path), str(messages)],
                             cwd=ROOT, stdout=subprocess.PIPE, text=True,
                             env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert int(child.stdout.readline()) == messages
    return child


def test_ctrl_c_finalises_the_file(tmp_path):
    path = tmp_path / 'interrupted.mcap'
    child = run_child(path, 1000)
    child.send_signal(signal.SIGINT)
    counts = json.loads(child.stdout.readline())
    assert child.wait(timeout=30) == 130
    assert counts == {COMMAND_TOPIC: 1000}
    report = BagReadReport()
    data = [command_from_msg(m.message)[0] for m in read_messages(path, report=report)]
    assert report.complete and data == list(range(1000))


def test_sigkill_loses_at_most_the_unfinished_chunk(tmp_path):
    path = tmp_path / 'killed.mcap'
    child = run_child(path, 3000)
    child.kill()
    child.wait(timeout=30)
    report = BagReadReport()
    data = [command_from_msg(m.message)[0] for m in read_messages(path, report=report)]
    assert report.truncated and report.summary_missing and not report.complete
    assert 'ends early' in report.describe()
    # What is there is exactly the beginning of what was sent...
    assert data == list(range(len(data)))
    # ... and what is missing fits in one 32 KiB chunk of ~100-byte command records.
    assert 0 < 3000 - len(data) <= 32 * 1024 // 100


SLOW_CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from joint_limits_qp.bag import McapRecorder
    period = None if sys.argv[4] == 'none' else float(sys.argv[4])
    with McapRecorder(sys.argv[1], flush_period=period) as bag:
        for k in range(int(sys.argv[2])):
            bag.write_command(k * float(sys.argv[3]), np.full(6, float(k)))
        print('written', flush=True)
        while True:
            time.sleep(0.01)
""")


@pytest.mark.parametrize('dt, flush_period', [(0.1, 'none'), (0.1, '0.05'), (0.002, '0.05'),
                                              (0.0005, '0.05')])
def test_sigkill_loses_less_than_the_flush_period_of_recorded_time(tmp_path, dt, flush_period):
    path = tmp_path / 'killed.mcap'
    count = 200 if dt > 0.01 else 3000
    child = subprocess.Popen([sys.executable, '-c', SLOW_CHILD, str(path), str(count), str(dt),
                              flush_period], cwd=ROOT, stdout=subprocess.PIPE, text=True,
                             env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert child.stdout.readline().strip() == 'written'
    child.kill()
    child.wait(timeout=30)
    report = BagReadReport()
    data = [command_from_msg(m.message)[0] for m in read_messages(path, report=report)]
    assert data == list(range(len(data))) and report.needs_recovery
    lost_s = (count - 1) * dt - (len(data) - 1) * dt if data else (count - 1) * dt
    if flush_period == 'none':  # 200 commands of 10 Hz fit one 32 KiB chunk: all 20 s lost
        assert data == [] and lost_s > 19.0
    else:
        assert lost_s < float(flush_period), (len(data), count)


def test_ctrl_c_while_finalising_waits_for_the_file():
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        pytest.skip('a custom SIGINT handler is installed: nothing is held back then')
    reached_end = False
    with pytest.raises(KeyboardInterrupt):
        with _sigint_held_back():
            os.kill(os.getpid(), signal.SIGINT)
            reached_end = True
    assert reached_end


# -- damaged files ------------------------------------------------------------------------------

def test_cut_files_yield_their_prefix_and_report_the_loss(session, tmp_path):
    path, sent = session
    full = list(read_messages(path))
    data = path.read_bytes()
    total = len(full)
    seen_partial = False
    for fraction in (0.001, 0.01, 0.1, 0.33, 0.5, 0.77, 0.9, 0.99, 0.999):
        cut = int(len(data) * fraction)
        cut_path = tmp_path / f'cut_{cut}.mcap'
        cut_path.write_bytes(data[:cut])
        report = BagReadReport()
        got = list(read_messages(cut_path, report=report))
        assert not report.complete and report.bytes_total == cut
        assert [key(m) for m in got] == [key(m) for m in full[:len(got)]]
        line = report.describe()
        assert '\n' not in line and f'{len(got)} messages' in line
        if report.truncated:  # cut inside the data: said so, and the cut record is named
            assert 'ends early' in line
            assert report.bytes_unread == 0 or any('ends inside a record' in e
                                                   for e in report.errors)
            seen_partial |= 0 < len(got) < total
        else:  # cut inside the summary: every message is there, the summary is not
            assert len(got) == total and report.summary_missing
    assert seen_partial


def test_cut_chunk_reports_the_lost_time_span(session, tmp_path):
    path, _ = session
    with open(path, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    victim = chunks[3]
    cut_path = tmp_path / 'cut_chunk.mcap'
    cut_path.write_bytes(path.read_bytes()[:victim.chunk_start_offset + victim.chunk_length // 2])
    report = BagReadReport()
    got = list(read_messages(cut_path, report=report))
    assert report.lost_time_range_ns == (victim.message_start_time, victim.message_end_time)
    assert max(m.log_time_ns for m in got) <= victim.message_start_time  # one step may span two
    assert 'lost log times' in report.describe()


def test_corrupt_chunk_is_skipped_and_counted(session, tmp_path):
    path, _ = session
    full = list(read_messages(path))
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    victim = summary.chunk_indexes[2]
    data = bytearray(path.read_bytes())
    data[victim.chunk_start_offset + victim.chunk_length - 10] ^= 0xFF  # inside its data
    bad = tmp_path / 'corrupt.mcap'
    bad.write_bytes(bytes(data))
    report = BagReadReport()
    got = list(read_messages(bad, report=report))
    kept = {key(m) for m in got}
    lost = [m for m in full if victim.message_start_time <= m.log_time_ns
            <= victim.message_end_time and key(m) not in kept]
    assert lost and report.messages_lost == len(full) - len(got) == len(lost)
    assert not report.truncated and any('chunk unreadable' in e for e in report.errors)
    assert key(got[-1]) == key(full[-1])  # the chunks after the corrupt one are read


@pytest.mark.parametrize('content, needle', [
    (b'', 'empty file'),
    (b'\x89MCA', 'cut within the MCAP magic'),
    (b'SQLite format 3\x00' + bytes(100), 'SQLite'),
    (b'not a bag at all\n', 'not an MCAP file'),
])
def test_files_that_are_no_bag_raise_one_line(tmp_path, content, needle):
    path = tmp_path / 'bad.mcap'
    path.write_bytes(content)
    with pytest.raises(BagError, match=needle) as info:
        read_messages(path)
    assert '\n' not in str(info.value) and str(path) in str(info.value)


def test_missing_paths_and_empty_folders_raise(tmp_path):
    with pytest.raises(BagError, match='no such file'):
        read_messages(tmp_path / 'nothing.mcap')
    with pytest.raises(BagError, match='without metadata.yaml or .mcap'):
        read_messages(tmp_path)


def test_undecodable_channels_are_skipped_and_reported(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / 'mixed.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2')
        good = writer.register_schema('std_msgs/msg/Float64MultiArray', 'ros2msg',
                                      full_text('std_msgs/msg/Float64MultiArray').encode())
        json_schema = writer.register_schema('Thing', 'jsonschema', b'{}')
        good_channel = writer.register_channel(COMMAND_TOPIC, 'cdr', good)
        json_channel = writer.register_channel('/json', 'json', json_schema)
        writer.add_message(json_channel, 1, b'{}', 1)
        writer.add_message(good_channel, 2, b'\x00\x01\x00\x00garbage', 2)
        writer.finish()
    report = BagReadReport()
    assert list(read_messages(path, report=report)) == []
    assert report.undecodable == 2 and len(report.errors) == 2
    assert any("encoding 'json'" in e for e in report.errors)
    assert any('does not decode' in e for e in report.errors)


# -- rosbag2 folders ----------------------------------------------------------------------------

def test_rosbag2_folder_written_by_rosbags(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    typestore = get_typestore(Stores.ROS2_JAZZY)
    Float64MultiArray = typestore.types['std_msgs/msg/Float64MultiArray']
    MultiArrayLayout = typestore.types['std_msgs/msg/MultiArrayLayout']
    folder = tmp_path / 'rosbag2_bag'
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(COMMAND_TOPIC, 'std_msgs/msg/Float64MultiArray',
                                           typestore=typestore)
        for k in range(50):
            msg = Float64MultiArray(layout=MultiArrayLayout(dim=[], data_offset=0),
                                    data=np.full(6, k, dtype=float))
            writer.write(connection, k * 2_000_000,
                         typestore.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray'))
    for path in (folder, folder / 'metadata.yaml'):
        report = BagReadReport()
        messages = list(read_messages(path, report=report))
        assert [command_from_msg(m.message)[0] for m in messages] == list(range(50))
        assert [m.log_time_ns for m in messages] == [k * 2_000_000 for k in range(50)]
        assert report.complete and report.messages_expected == 50, report.describe()


def test_split_rosbag2_folder_read_in_metadata_order(tmp_path):
    folder = tmp_path / 'split'
    for part, start in (('b_0.mcap', 0), ('a_1.mcap', 100)):  # metadata order, not name order
        with McapRecorder(folder / part) as bag:
            for k in range(start, start + 100):
                bag.write_command(k * DT, np.full(6, float(k)))
    (folder / 'metadata.yaml').write_text(textwrap.dedent("""\
        rosbag2_bagfile_information:
          version: 9
          storage_identifier: mcap
          relative_file_paths: [b_0.mcap, a_1.mcap]
          compression_mode: ''
        """))
    report = BagReadReport()
    values = [command_from_msg(m.message)[0] for m in read_messages(folder, report=report)]
    assert values == list(range(200)) and report.out_of_order == 0
    assert report.complete and len(report.files) == 2

    (folder / 'a_1.mcap').write_bytes(b'')  # a split cut at the very start of its file
    report = BagReadReport()
    assert len(list(read_messages(folder, report=report))) == 100
    assert any('empty file' in e for e in report.errors) and not report.complete


@pytest.mark.parametrize('metadata, needle', [
    ('rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n'
     '  relative_file_paths: [x.db3]\n', "storage 'sqlite3' is not MCAP"),
    ('rosbag2_bagfile_information:\n  storage_identifier: mcap\n  compression_mode: FILE\n'
     '  compression_format: zstd\n  relative_file_paths: [x.mcap.zstd]\n', 'compressed'),
    ('something: else\n', 'not rosbag2 metadata'),
    ('rosbag2_bagfile_information:\n  storage_identifier: mcap\n', 'lists no bag files'),
    ('rosbag2_bagfile_information:\n  storage_identifier: mcap\n'
     '  relative_file_paths: [gone.mcap]\n', 'listed in metadata.yaml but missing'),
])
def test_bad_rosbag2_folders_raise_one_line(tmp_path, metadata, needle):
    (tmp_path / 'metadata.yaml').write_text(metadata)
    with pytest.raises(BagError, match=needle) as info:
        read_messages(tmp_path)
    assert '\n' not in str(info.value)


def test_folder_without_metadata_reads_its_mcap_files(tmp_path):
    with McapRecorder(tmp_path / 'only.mcap') as bag:
        bag.write_command(0.0, HOME)
    reader = BagReader(tmp_path)
    assert len(reader.read_all()) == 1
    assert any('no metadata.yaml' in n for n in reader.report.notes) and reader.report.complete


# -- the recorder's checks ----------------------------------------------------------------------

def test_recorder_refuses_what_it_cannot_write_and_stays_usable(tmp_path):
    path = tmp_path / 'checks.mcap'
    with McapRecorder(path, goal_topic='/my/goal') as bag:
        bag.write_command(0.0, HOME)
        with pytest.raises(BagError, match='is std_msgs/msg/Float64MultiArray'):
            bag.write(COMMAND_TOPIC, 'sensor_msgs/msg/JointState', {}, 0.1)
        with pytest.raises(BagError, match="no message definition for 'std_msgs/msg/Bool'"):
            bag.write('/flag', 'std_msgs/msg/Bool', {'data': True}, 0.1)
        bag.register_type('std_msgs/msg/Bool', 'bool data\n')
        bag.write('/flag', 'std_msgs/Bool', {'data': True}, 0.15)
        bag.write('/text', 'std_msgs/String', {'data': 'hello'}, 0.2)
        with pytest.raises(BagError, match='does not fit'):
            bag.write('/other', 'std_msgs/msg/Float64MultiArray', {'data': 'abc'}, 0.3)
        with pytest.raises(InvalidStateError, match='log time -1'):
            bag.write_command(-1.0, HOME)
        with pytest.raises(BagError, match='absolute ROS name'):
            bag.write('joint_states', 'std_msgs/msg/String', {'data': ''}, 0.0)
        with pytest.raises(InvalidStateError, match='5 lower and 6 upper'):
            bag.write_diagnostics(0.4, 'naive', 1.0, np.zeros(5), np.zeros(6))
        bag.write_goal(0.5, PoseGoal(0.5, 'base_link', np.zeros(3), np.array([0, 0, 0, 1.0])))
        bag.write_diagnostics(0.6, 'naive', 1.0, np.zeros(6), np.zeros(6), status='WARN')
        bag.write_bounds(0.7, np.zeros(6), np.ones(6))
    report = BagReadReport()
    messages = list(read_messages(path, report=report))
    assert report.complete, report.describe()
    assert [m.topic for m in messages] == [
        COMMAND_TOPIC, '/flag', '/text', '/my/goal', DIAGNOSTICS_TOPIC, BOUNDS_TOPIC,
        BOUNDS_TOPIC]
    assert messages[1].message.data is True and messages[1].msgtype == 'std_msgs/msg/Bool'
    assert messages[2].message.data == 'hello' and messages[2].msgtype == 'std_msgs/msg/String'
    assert messages[4].message.status[0].level == 1  # WARN
    assert bag.counts == {COMMAND_TOPIC: 1, '/flag': 1, '/text': 1, '/my/goal': 1,
                          DIAGNOSTICS_TOPIC: 1, BOUNDS_TOPIC: 2}


def test_recorder_arguments_checked(tmp_path):
    with pytest.raises(BagError, match='compression'):
        McapRecorder(tmp_path / 'x.mcap', compression='gzip')
    with pytest.raises(BagError, match='chunk_size'):
        McapRecorder(tmp_path / 'x.mcap', chunk_size=10)
    with pytest.raises(BagError, match='exists; a bag folder is never overwritten'):
        McapRecorder(tmp_path)  # an existing folder
    (tmp_path / 'file.mcap').write_text('')
    with pytest.raises(BagError, match='cannot create'):
        McapRecorder(tmp_path / 'file.mcap' / 'x.mcap')
    for compression in ('lz4', 'none'):
        with McapRecorder(tmp_path / f'{compression}.mcap', compression=compression) as bag:
            bag.write_command(0.0, HOME)
        with AnyReader([tmp_path / f'{compression}.mcap']) as reader:
            assert reader.message_count == 1


def test_recursive_and_unparsable_definitions_are_refused(tmp_path):
    with McapRecorder(tmp_path / 'types.mcap') as bag:
        with pytest.raises(BagError, match=r'contains itself \(my_msgs/msg/A -> my_msgs/msg/A\)'):
            bag.register_type('my_msgs/msg/A', 'A child\n')
        with pytest.raises(BagError, match='my_msgs/msg/B -> my_msgs/msg/A'):
            bag.register_type('my_msgs/msg/A', 'B b\n' + '=' * 80 + '\nMSG: my_msgs/B\nA[] a\n')
        with pytest.raises(BagError, match='definition unusable'):
            bag.register_type('my_msgs/msg/C', 'not a field line !\n')
        with pytest.raises(BagError, match='definition unusable'):
            bag.register_type('my_msgs/msg/D', 'my_msgs/Missing m\n')
        bag.write_command(0.0, HOME)    # still usable
    assert BagReader(tmp_path / 'types.mcap').read_all()[0].topic == COMMAND_TOPIC
