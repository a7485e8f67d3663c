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

"""``bag info`` and ``bag recover``: what a bag holds, and a valid file of what can be read.

rosbags (an independent reader, the one ``ros2 bag`` users have in Python) is the judge of
"valid": it refuses a killed recording, and must open the recovered file with exactly the
messages the project's reader read in the damaged one.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from joint_limits_qp.bag import bag_info, BagReader, recover
from joint_limits_qp.cli import main
from joint_limits_qp.errors import BagError
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.highlevel.anyreader import AnyReaderError
from rosbags.typesys import get_typestore, Stores
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import hostile_bags  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STORE = get_typestore(Stores.ROS2_JAZZY)

#: A recorder at 500 Hz of wall time: joint states, commands and bounds every 2 ms.
RECORDER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from joint_limits_qp.bag import McapRecorder
    from joint_limits_qp.interfaces.state import JointStateSample
    NAMES = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
             'wrist_2_joint', 'wrist_3_joint')
    with McapRecorder(sys.argv[1], metadata={'recording': {'run': 'killed'}}) as bag:
        start = time.monotonic()
        k = 0
        while True:
            t = k * 0.002
            q = np.full(6, float(k))
            bag.write_joint_state(t, JointStateSample(t, NAMES, q, np.zeros(6)))
            bag.write_command(t, q)
            bag.write_bounds(t, -np.ones(6), np.ones(6))
            if k == 0:
                print('recording', flush=True)
            k += 1
            time.sleep(max(0.0, start + k * 0.002 - time.monotonic()))
""")


def rosbags_messages(path):
    """``(topic, log_time_ns, bytes)`` of every message, as rosbags reads them."""
    with AnyReader([Path(path)], default_typestore=STORE) as reader:
        return [(connection.topic, timestamp, bytes(data))
                for connection, timestamp, data in reader.messages()]


def project_messages(path):
    """The same, as the project's reader reads them, and its report."""
    reader = BagReader(path)
    raw = [(m.topic, m.record.log_time, bytes(m.record.data)) for m in reader.raw()]
    return raw, reader.report


def killed_recording(path, seconds):
    child = subprocess.Popen([sys.executable, '-c', RECORDER, str(path)], cwd=ROOT,
                             stdout=subprocess.PIPE, text=True,
                             env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert child.stdout.readline().strip() == 'recording'
    time.sleep(seconds)
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    return path


def test_killed_recordings_recover_to_files_rosbags_opens(tmp_path):
    rng = np.random.default_rng(2026)
    for run, seconds in enumerate(rng.uniform(0.3, 1.5, 5)):
        damaged = killed_recording(tmp_path / f'killed_{run}.mcap', seconds)
        seen, report = project_messages(damaged)
        assert report.needs_recovery and report.truncated, report.describe()
        assert len(seen) > 3 * 100, (seconds, len(seen))   # at least 0.2 s of 500 Hz
        with pytest.raises(AnyReaderError, match='end magic is invalid'):  # why recover
            rosbags_messages(damaged)
        fixed = tmp_path / f'fixed_{run}.mcap'
        result = recover(damaged, fixed)
        assert result.messages == len(seen)
        assert rosbags_messages(fixed) == seen, (run, seconds)
        again, fixed_report = project_messages(fixed)
        assert again == seen and fixed_report.complete and not fixed_report.needs_recovery
        assert sorted(fixed_report.metadata) == ['recording', 'rosbag2']
        assert fixed_report.metadata['recording'] == {'run': 'killed'}
        # rosbag2's record is the recovered file's: the killed one's said 0 messages.
        rosbag2 = yaml.safe_load(fixed_report.metadata['rosbag2']['serialized_metadata'])
        assert rosbag2['message_count'] == len(seen) and rosbag2['ros_distro'] == 'jazzy'
        assert {t['topic_metadata']['name']: t['message_count']
                for t in rosbag2['topics_with_message_count']} == result.topics
        with AnyReader([fixed], default_typestore=STORE) as reader:   # and it decodes
            connection = next(c for c in reader.connections if c.topic == '/joint_states')
            last = list(reader.messages(connections=[connection]))[-1]
            state = reader.deserialize(last[2], connection.msgtype)
            states = sum(topic == '/joint_states' for topic, _, _ in seen)
            assert len(state.name) == 6 and state.position[0] == states - 1
        assert not fixed.with_name(fixed.name + '.partial').exists()


def test_recovery_keeps_what_follows_damage(tmp_path):
    path = hostile_bags.record_commands(tmp_path / 'c.mcap', 3000)
    data = path.read_bytes()
    chunks = hostile_bags.chunk_offsets(data)
    start, end = chunks[2][0], chunks[4][0]
    bad = tmp_path / 'holes.mcap'
    bad.write_bytes(data[:start] + bytes(end - start) + data[end:])
    seen, report = project_messages(bad)
    assert report.needs_recovery and 0 < len(seen) < 3000
    fixed = recover(bad, tmp_path / 'out' / 'fixed.mcap').out
    assert rosbags_messages(fixed) == seen


def test_recover_refuses_to_overwrite_the_bag(tmp_path):
    path = hostile_bags.record_commands(tmp_path / 'c.mcap', 10)
    with pytest.raises(BagError, match='the bag itself'):
        recover(path, path)
    assert main(['bag', 'recover', str(path), '--out', str(path)]) == 2


def test_recover_command_says_what_it_wrote(tmp_path, capsys):
    damaged = killed_recording(tmp_path / 'killed.mcap', 0.5)
    fixed = tmp_path / 'fixed.mcap'
    assert main(['bag', 'recover', str(damaged), '--out', str(fixed)]) == 0
    out = capsys.readouterr().out.splitlines()
    count = len(project_messages(damaged)[0])
    assert out[0] == (f'{fixed}: {count} messages on 3 topics written (summary, chunk index, '
                      'statistics and footer)')
    assert 'a file ends early' in out[1]


def test_info_of_a_complete_bag(tmp_path, capsys):
    path = hostile_bags.record_commands(tmp_path / 'c.mcap', 3000)
    assert main(['bag', 'info', str(path)]) == 0
    text = capsys.readouterr().out
    assert 'Messages:          3000 (the summary announces 3000)' in text
    assert ('Topic: /forward_position_controller/commands | Type: std_msgs/msg/Float64MultiArray'
            ' | Count: 3000 | Rate: 500.0 Hz | Serialization Format: cdr') in text
    assert 'Duration:          5.998000 s' in text
    assert 'State:             complete: 3000 messages on 1 topics, bag complete' in text
    assert text.rstrip().endswith('Recovery:          not needed')


def test_info_of_a_killed_bag_says_it_needs_recovery(tmp_path, capsys):
    damaged = killed_recording(tmp_path / 'killed.mcap', 0.5)
    assert main(['bag', 'info', str(damaged)]) == 0
    text = capsys.readouterr().out
    assert 'State:             damaged: ' in text and 'a file ends early' in text
    assert (f'Recovery:          needed (ros2 bag, rosbags and Foxglove need a summary and whole '
            f'records): python -m joint_limits_qp bag recover {damaged} --out FIXED.mcap') in text
    info = bag_info(damaged)
    assert info['needs_recovery'] and set(info['topics']) == {
        '/joint_states', '/forward_position_controller/commands', '/controller/bounds'}
    for entry in info['topics'].values():
        assert 400 < entry['rate_hz'] < 600      # paced at 500 Hz of wall time


def test_info_of_hostile_files_is_quick(tmp_path, capsys):
    zeros = hostile_bags.zeros(tmp_path / 'zeros.mcap', 1 << 30)
    bomb = hostile_bags.zstd_bomb(tmp_path / 'bomb.mcap', 1_500_000_000)
    for path, needle in ((zeros, 'zeros: 1.1 GB up to the end of the file'),
                         (bomb, 'above the limit of 67.1 MB')):
        start = time.perf_counter()
        assert main(['bag', 'info', str(path), '--json']) == 0
        assert time.perf_counter() - start < 3.0
        info = json.loads(capsys.readouterr().out)
        assert info['messages'] == 0 and info['needs_recovery']
        assert any(needle in e for e in info['errors']), info['errors']


def test_info_of_no_bag_is_one_line(tmp_path, capsys):
    (tmp_path / 'x.mcap').write_bytes(b'not a bag')
    assert main(['bag', 'info', str(tmp_path / 'x.mcap')]) == 2
    assert capsys.readouterr().err.strip().endswith("not an MCAP file (starts with b'not a ba')")


def test_the_bag_commands_import_nothing_heavy_for_the_parser():
    code = ('import sys; import joint_limits_qp.bag.info_command; '
            'import joint_limits_qp.bag.recover_command; '
            "print(sorted(m for m in ('mcap', 'numpy', 'mcap_ros2', 'zstandard') "
            'if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                         text=True, env={**os.environ, 'PYTHONPATH': str(ROOT)}, check=True)
    assert out.stdout.strip() == '[]'


def test_replay_says_when_a_bag_needs_recovery(tmp_path, capsys):
    from replay_support import record_bag

    bag = tmp_path / 'sim.mcap'
    record_bag(bag, duration=1.0)
    assert main(['replay', str(bag), '--out', str(tmp_path / 'a'), '--no-figure']) == 0
    assert 'needs recovery' not in capsys.readouterr().out
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(bag.read_bytes()[:bag.stat().st_size * 2 // 3])
    assert main(['replay', str(cut), '--out', str(tmp_path / 'b'), '--no-figure',
                 '--allow-damaged']) == 0
    printed = capsys.readouterr()
    assert (f'note: {cut} needs recovery to open in ros2 bag, rosbags or Foxglove: python -m '
            f'joint_limits_qp bag recover {cut} --out FIXED.mcap') in printed.out
    assert printed.err.count('\n') == 1 and 'is damaged' in printed.err  # still one line
    report = json.loads((tmp_path / 'b' / 'replay.json').read_text())
    assert report['bag_read']['needs_recovery'] is True


def test_recover_merges_the_files_of_a_folder(tmp_path):
    folder = tmp_path / 'split'
    folder.mkdir()
    hostile_bags.record_commands(folder / 'a_0.mcap', 300)
    hostile_bags.record_commands(folder / 'a_1.mcap', 200)
    fixed = recover(folder, tmp_path / 'merged.mcap').out
    seen = rosbags_messages(fixed)
    assert len(seen) == 500 and {topic for topic, _, _ in seen} == {
        '/forward_position_controller/commands'}
    with AnyReader([fixed], default_typestore=STORE) as reader:
        assert len(reader.connections) == 1      # one channel: the same topic, type, schema
