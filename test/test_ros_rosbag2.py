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

"""The package's bags in the real rosbag2 (``ros2 bag info``, ``ros2 bag play``, rosbag2_py).

Runs where ROS 2 Jazzy with rosbag2 is sourced (``ros2 bag`` on the PATH); skipped elsewhere.
A session is recorded by :class:`~joint_limits_qp.bag.McapRecorder`, as a bare ``.mcap`` and as
a bag folder (``NAME/NAME_0.mcap`` and ``metadata.yaml``), and then:

- ``ros2 bag info`` of both says ``ROS Distro: jazzy`` and counts, per topic, the messages
  recorded;
- rosbag2_py's metadata gives every topic the QoS it was recorded with (the status
  transient-local, the others volatile, all reliable) and the type hashes;
- ``ros2 bag play`` offers each topic with that QoS (the status latched: a subscriber that
  joins after the status was played still gets it) and plays every message;
- ``ros2 bag record -s mcap`` of publishers made as the package's nodes make them writes the
  channel metadata, schemas, ``rosbag2`` record and ``metadata.yaml`` the recorder writes, byte
  for byte.
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402, I100 (after the importorskip)
from geometry_msgs.msg import PoseStamped  # noqa: E402
from joint_limits_qp.bag import LATCHED, McapRecorder, OFFERED_QOS, RELIABLE  # noqa: E402
from joint_limits_qp.bag.msg_definitions import full_text, type_hash  # noqa: E402
from joint_limits_qp.bag.rosbag2 import (  # noqa: E402
    bag_metadata,
    dump,
    metadata_yaml,
    qos_profiles_yaml,
    TopicRecord,
)
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal  # noqa: E402
from joint_limits_qp.interfaces.topics import (  # noqa: E402
    BOUNDS_TOPIC,
    COMMAND_TOPIC,
    DIAGNOSTICS_TOPIC,
    GOAL_TOPIC,
    JOINT_STATES_TOPIC,
    STATUS_TOPIC,
    TOPIC_TYPES,
    TRAJECTORY_TOPIC,
)
from mcap.reader import make_reader  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
import yaml  # noqa: E402

pytestmark = pytest.mark.ros

NAMES = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
         'wrist_2_joint', 'wrist_3_joint')
#: 0.6 s at 100 Hz on five topics, the status at the start: short enough to play slowly.
STEPS = 60
DT = 0.01


def _ros2_bag() -> bool:
    if shutil.which('ros2') is None:
        return False
    done = subprocess.run(['ros2', 'bag', '--help'], capture_output=True, text=True,
                          timeout=60)
    return done.returncode == 0


if not _ros2_bag():
    pytest.skip('ros2 bag (rosbag2) is not available', allow_module_level=True)


def record(path):
    with McapRecorder(path) as bag:
        bag.write(STATUS_TOPIC, 'std_msgs/msg/String', {'data': 'tracking'}, 0.0)
        bag.write_goal(0.0, PoseGoal(0.0, 'base_link', np.array([0.4, 0.1, 0.3]),
                                     np.array([0.0, 0.0, 0.0, 1.0])))
        for k in range(STEPS):
            t = DT * k
            bag.write_joint_state(t, JointStateSample(t, NAMES, np.full(6, 0.01 * k),
                                                      np.zeros(6)))
            bag.write_command(t, np.full(6, 0.01 * k))
            bag.write_diagnostics(t, 'invariance', 12.5, -np.ones(6), np.ones(6))
        return bag.counts


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp('rosbag2')
    file, bag_folder = folder / 'session.mcap', folder / 'session_bag'
    counts = record(file)
    assert record(bag_folder) == counts
    return file, bag_folder, counts


def bag_info(path) -> str:
    done = subprocess.run(['ros2', 'bag', 'info', str(path)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout


@pytest.mark.parametrize('which', ['file', 'folder'])
def test_ros2_bag_info_reads_distro_and_counts(bags, which):
    file, folder, counts = bags
    text = bag_info(file if which == 'file' else folder)
    print(text)
    assert re.search(r'ROS Distro:\s+jazzy', text)
    assert re.search(rf'Messages:\s+{sum(counts.values())}\b', text)
    found = dict(re.findall(r'Topic: (\S+) \| Type: \S+ \| Count: (\d+)', text))
    assert {topic: int(count) for topic, count in found.items()} == counts
    assert set(counts) == set(TOPIC_TYPES) - {TRAJECTORY_TOPIC}    # the position interface


def test_rosbag2_metadata_has_the_recorded_qos_and_hashes(bags):
    rosbag2_py = pytest.importorskip('rosbag2_py')
    file, folder, counts = bags
    for path in (file, folder):
        metadata = rosbag2_py.Info().read_metadata(str(path), 'mcap')
        assert metadata.ros_distro == 'jazzy'
        assert metadata.message_count == sum(counts.values())
        topics = {t.topic_metadata.name: t for t in metadata.topics_with_message_count}
        assert {name: t.message_count for name, t in topics.items()} == counts
        for name, entry in topics.items():
            meta = entry.topic_metadata
            assert meta.type_description_hash == type_hash(meta.type)
            (recorded,) = meta.offered_qos_profiles
            profile = rosbag2_py.convert_rclcpp_qos_to_rclpy_qos(recorded)
            expected = OFFERED_QOS[name]
            assert profile.reliability == ReliabilityPolicy.RELIABLE, name
            assert profile.durability == (DurabilityPolicy.TRANSIENT_LOCAL
                                          if name == STATUS_TOPIC
                                          else DurabilityPolicy.VOLATILE), name
            assert profile.history == HistoryPolicy.KEEP_LAST, name
            assert profile.depth == expected.depth == (1 if name == STATUS_TOPIC else 10), name


def _wait(executor, condition, timeout):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return condition()


def test_ros2_bag_play_offers_the_recorded_qos_and_plays_every_message(bags):
    file, _, counts = bags
    classes = {JOINT_STATES_TOPIC: JointState, COMMAND_TOPIC: Float64MultiArray,
               GOAL_TOPIC: PoseStamped, DIAGNOSTICS_TOPIC: DiagnosticArray,
               BOUNDS_TOPIC: Float64MultiArray}
    rclpy.init()
    node = rclpy.create_node('bag_play_check')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    received = dict.fromkeys(counts, 0)
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)

    def counter(topic):
        def count(_):
            received[topic] += 1
        return count

    for topic, cls in classes.items():
        node.create_subscription(cls, topic, counter(topic), keep_all)
    player = subprocess.Popen(['ros2', 'bag', 'play', str(file), '--rate', '0.25', '--delay',
                               '3'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, env=os.environ)
    late = []
    try:
        # The player's publishers appear during the delay: their QoS is the recorded one.
        assert _wait(executor, lambda: all(node.get_publishers_info_by_topic(t)
                                           for t in counts), 60), 'no publishers'
        offered = {t: node.get_publishers_info_by_topic(t)[0].qos_profile for t in counts}
        for topic, profile in offered.items():
            assert profile.reliability == ReliabilityPolicy.RELIABLE, topic
            assert profile.durability == (DurabilityPolicy.TRANSIENT_LOCAL
                                          if topic == STATUS_TOPIC
                                          else DurabilityPolicy.VOLATILE), topic
        # Wait until the playback is past the status (joint states arrive), then join late.
        assert _wait(executor, lambda: received[JOINT_STATES_TOPIC] > 5, 60)
        node.create_subscription(
            String, STATUS_TOPIC, lambda msg: late.append(msg.data),
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert _wait(executor, lambda: late, 30), 'the status was not replayed latched'
        assert _wait(executor, lambda: player.poll() is not None, 120)
        _wait(executor, lambda: all(received[t] == counts[t] for t in classes), 10)
    finally:
        if player.poll() is None:
            player.terminate()
            player.wait(timeout=30)
        output = player.stdout.read()
        node.destroy_node()
        rclpy.shutdown()
    assert late == ['tracking']
    assert {t: received[t] for t in classes} == {t: counts[t] for t in classes}, output


#: Publishers as the package's nodes make them: the latched status and the joint states.
PUBLISHERS = textwrap.dedent("""
    import sys, time
    import rclpy
    from joint_limits_qp.ros.conversions import JOINT_STATE_PUBLISHER_QOS, STATUS_QOS
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('controller')
    status = node.create_publisher(String, '~/status', STATUS_QOS)
    states = node.create_publisher(JointState, '/joint_states', JOINT_STATE_PUBLISHER_QOS)
    status.publish(String(data='tracking'))
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end:
        states.publish(JointState(name=['a'], position=[0.0]))
        rclpy.spin_once(node, timeout_sec=0.01)
""")


def test_what_ros2_bag_record_writes_is_what_the_recorder_writes(tmp_path):
    """``ros2 bag record -s mcap`` of the package's publishers, compared byte for byte."""
    publishers = subprocess.Popen([sys.executable, '-c', PUBLISHERS, '60'], env=os.environ)
    folder = tmp_path / 'reference'
    try:
        recorder = subprocess.Popen(['ros2', 'bag', 'record', '-s', 'mcap', '-o', str(folder),
                                     STATUS_TOPIC, JOINT_STATES_TOPIC],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        lines = []
        reading = threading.Thread(target=lambda: lines.extend(recorder.stdout), daemon=True)
        reading.start()
        deadline = time.monotonic() + 60
        # rosbag2 logs "Subscribed to topic '...'" once it records a topic.
        while time.monotonic() < deadline and sum('Subscribed to topic' in line
                                                  for line in list(lines)) < 2:
            time.sleep(0.1)
        time.sleep(1.0)
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=60)
        reading.join(timeout=10)
        output = ''.join(lines)
    finally:
        publishers.terminate()
        publishers.wait(timeout=30)
    file = folder / 'reference_0.mcap'
    assert (folder / 'metadata.yaml').is_file(), output
    with open(file, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        serialized = [r.metadata['serialized_metadata'] for r in reader.iter_metadata()
                      if r.name == 'rosbag2'][-1]
    assert {c.topic for c in summary.channels.values()} == {STATUS_TOPIC, JOINT_STATES_TOPIC}
    for channel in summary.channels.values():
        expected = LATCHED if channel.topic == STATUS_TOPIC else RELIABLE
        assert channel.metadata['offered_qos_profiles'] == qos_profiles_yaml([expected])
        assert channel.metadata['topic_type_hash'] == type_hash(
            summary.schemas[channel.schema_id].name)
        assert summary.schemas[channel.schema_id].data.decode() == full_text(
            summary.schemas[channel.schema_id].name)
    # The recorder's metadata for the same topics, counts and times, byte for byte.
    known = yaml.safe_load(serialized)
    topics = [TopicRecord(t['topic_metadata']['name'], t['topic_metadata']['type'],
                          [LATCHED if t['topic_metadata']['name'] == STATUS_TOPIC else RELIABLE],
                          t['topic_metadata']['type_description_hash'], t['message_count'])
              for t in known['topics_with_message_count']]
    start = known['starting_time']['nanoseconds_since_epoch']
    ours = bag_metadata([file.name], topics, start, start + known['duration']['nanoseconds'])
    assert dump(ours) == serialized
    assert metadata_yaml(ours) == (folder / 'metadata.yaml').read_text()
