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

"""Bad input to ``replay`` : one line naming the problem, nothing lost.

Damaged bags (cut short, corrupt) are replayed with what can be read, the report says what was
lost, and the command exits 1; unusable input (no bag, not MCAP, no needed topic, messages of
the wrong type, joint states without the joints or non-finite, bad configuration) exits 2 with
one line and no traceback. Tested through ``cli.main`` and, for some, a real subprocess.
"""

import json
import math
import struct
import subprocess
import sys

from config_support import config_file, parameters
from joint_limits_qp.bag import McapRecorder
from joint_limits_qp.cli import main
from joint_limits_qp.interfaces.messages import joint_state_to_dict
from joint_limits_qp.interfaces.state import JointStateSample
from joint_limits_qp.replay import replay_bag
import numpy as np
import pytest
from replay_support import JOINTS, pick_goal, record_bag, write_bag

STATES = 600     # joint states of the recorded bag (1.2 s at 500 Hz)


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bad_input') / 'good.mcap'
    record_bag(path, 'invariance', duration=STATES * 0.002)
    return path


@pytest.fixture(scope='module')
def full(bag):
    return replay_bag(bag, 'invariance').runs['invariance']


def one_line_error(capsys, *words):
    """The command's stderr: one line, ``error: ...`` containing ``words``, no traceback."""
    err = capsys.readouterr().err
    assert err.startswith('error: ') and err.count('\n') == 1, err
    assert 'Traceback' not in err
    for word in words:
        assert word in err, (word, err)
    return err


def replay(path, out, *extra):
    return main(['replay', str(path), '--method', 'invariance', '--out', str(out),
                 '--no-figure', *extra])


def chunk_offsets(data):
    """File offsets of the top-level Chunk records of an MCAP file."""
    offsets, position = [], 8
    while position + 9 <= len(data):
        opcode, length = struct.unpack('<BQ', data[position:position + 9])
        if opcode == 0x06:
            offsets.append(position)
        if opcode == 0x0F:
            break
        position += 9 + length
    return offsets


# -- damaged bags: replayed with what can be read -------------------------------------------

@pytest.mark.parametrize('where, chunk', [
    ('inside', 1), ('inside', 5), ('inside', 9), ('between', 3)])
def test_truncated_bag_is_replayed_up_to_the_cut(bag, full, tmp_path, capsys, where, chunk):
    data = bag.read_bytes()
    offsets = chunk_offsets(data)
    assert len(offsets) > 10
    # Inside a chunk (its messages lost, their log times known from the chunk's header), or
    # in the message indexes before a chunk (nothing before it lost, the rest unknown).
    size = offsets[chunk] + 2000 if where == 'inside' else offsets[chunk] - 20
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:size])
    out = tmp_path / 'out'
    assert replay(cut, out) == 1
    err = one_line_error(capsys, str(cut), 'damaged', 'joint states that could be read')
    report = json.loads((out / 'replay.json').read_text())
    read = report['bag_read']
    assert read['truncated'] and read['damaged'] and not read['complete']
    assert read['bytes_total'] == size and read['bytes_unread'] > 0
    assert 0 < read['joint_states'] < STATES and f'{read["joint_states"]} joint states' in err
    last_read = (read['joint_states'] - 1) * 0.002
    if where == 'inside':
        first, last = read['lost_time_range_s']
        assert last_read <= first <= last     # a step's messages may straddle two chunks
    else:
        assert read['lost_time_range_s'] is None
    # What was read is used, and replayed exactly as in the whole bag.
    steps = report['steps']
    assert steps >= read['joint_states'] - 1
    run = replay_bag(cut, 'invariance').runs['invariance']
    assert np.array_equal(run.command, full.command[:steps])
    assert report['recorded_commands']['identical']
    capsys.readouterr()
    assert replay(cut, tmp_path / 'allowed', '--allow-damaged') == 0
    assert capsys.readouterr().err.startswith('warning: ')


def test_bag_cut_in_its_summary_has_all_its_data(bag, full, tmp_path, capsys):
    cut = tmp_path / 'no_summary.mcap'
    cut.write_bytes(bag.read_bytes()[:-40])
    assert replay(cut, tmp_path) == 0
    read = json.loads((tmp_path / 'replay.json').read_text())['bag_read']
    assert read['summary_missing'] and not read['damaged'] and read['joint_states'] == STATES
    assert capsys.readouterr().err == ''


@pytest.mark.parametrize('size, message', [
    (0, 'empty file'), (4, 'cut within the MCAP magic'), (30, 'no joint states on')])
def test_bag_cut_before_any_joint_state_is_refused(bag, tmp_path, capsys, size, message):
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(bag.read_bytes()[:size])
    assert replay(cut, tmp_path / 'out') == 2
    one_line_error(capsys, message, str(cut))
    assert not (tmp_path / 'out' / 'replay.json').exists()


def test_corrupt_chunk_is_skipped_and_reported(bag, full, tmp_path, capsys):
    data = bytearray(bag.read_bytes())
    # The recorder writes a chunk out every 50 ms of recorded time: three chunks in a row
    # (150 ms) make a gap longer than state.timeout (0.1 s).
    for chunk in chunk_offsets(data)[2:5]:
        for i in range(chunk + 200, chunk + 240):
            data[i] ^= 0xFF
    broken = tmp_path / 'corrupt.mcap'
    broken.write_bytes(bytes(data))
    assert replay(broken, tmp_path) == 1
    one_line_error(capsys, 'damaged')
    report = json.loads((tmp_path / 'replay.json').read_text())
    read = report['bag_read']
    assert any('chunk unreadable' in e for e in read['errors']), read['errors']
    assert read['bytes_unread'] > 0 and read['messages_lost'] > 0
    first, last = read['lost_time_range_s']
    assert 0.0 < first < last < STATES * 0.002
    assert 0 < read['joint_states'] < STATES
    # The gap in the joint states is longer than state.timeout: the controller stopped.
    assert report['status_steps'].get('stopping', 0) > 0
    # Before the lost chunk the replay is the whole bag's.
    run = replay_bag(broken, 'invariance').runs['invariance']
    before = int(first / 0.002)
    assert np.array_equal(run.command[:before], full.command[:before])


# -- unusable input: one line, exit 2 ---------------------------------------------------------

def test_missing_path_empty_and_non_mcap_files(tmp_path, capsys):
    assert replay(tmp_path / 'nowhere.mcap', tmp_path) == 2
    one_line_error(capsys, 'no such file or directory', 'nowhere.mcap')
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    assert replay(empty, tmp_path) == 2
    one_line_error(capsys, 'empty file')
    text = tmp_path / 'notes.mcap'
    text.write_text('not a bag at all\n')
    assert replay(text, tmp_path) == 2
    one_line_error(capsys, 'not an MCAP file')
    folder = tmp_path / 'folder'
    folder.mkdir()
    assert replay(folder, tmp_path) == 2
    one_line_error(capsys, 'without metadata.yaml or .mcap')


def test_bag_without_the_needed_topics(tmp_path, capsys):
    commands_only = tmp_path / 'commands.mcap'
    with McapRecorder(commands_only) as recorder:
        for k in range(10):
            recorder.write_command(k * 0.002, np.zeros(6))
    assert replay(commands_only, tmp_path) == 2
    one_line_error(capsys, 'no joint states on /joint_states',
                   '/forward_position_controller/commands (std_msgs/msg/Float64MultiArray)',
                   '--joint-states-topic')
    no_goal = write_bag(tmp_path / 'no_goal.mcap', steps=10, goal_at=())
    assert replay(no_goal, tmp_path) == 2
    one_line_error(capsys, 'no goals on /controller/goal_pose', '--goal-topic')


def test_messages_of_the_wrong_type(tmp_path, capsys):
    path = tmp_path / 'wrong_type.mcap'
    with McapRecorder(path) as recorder:
        recorder.write('/joint_states', 'std_msgs/msg/Float64MultiArray',
                       {'layout': {'dim': [], 'data_offset': 0}, 'data': [0.0] * 6}, 0.0)
        recorder.write_goal(0.0, pick_goal())
    assert replay(path, tmp_path) == 2
    one_line_error(capsys, '/joint_states carries std_msgs/msg/Float64MultiArray',
                   'expected sensor_msgs/msg/JointState')
    path = tmp_path / 'goal_type.mcap'
    with McapRecorder(path) as recorder:
        recorder.write_joint_state(0.0, JointStateSample(0.0, JOINTS, np.zeros(6)))
        recorder.write('/controller/goal_pose', 'sensor_msgs/msg/JointState',
                       joint_state_to_dict(JointStateSample(0.0, JOINTS, np.zeros(6))), 0.0)
    assert replay(path, tmp_path) == 2
    one_line_error(capsys, '/controller/goal_pose carries sensor_msgs/msg/JointState')


def _without_names(k, sample):
    message = joint_state_to_dict(sample)
    if k == 40:
        message.update(name=[], position=[], velocity=[])
    return message


def _lacking_elbow(k, sample):
    if k < 40:
        return sample
    keep = [i for i, name in enumerate(sample.names) if name != 'elbow_joint']
    return JointStateSample(sample.stamp, tuple(sample.names[i] for i in keep),
                            sample.position[keep], sample.velocity[keep])


def _nan_elbow(k, sample):
    if k != 40:
        return sample
    position = sample.position.copy()
    position[JOINTS.index('elbow_joint')] = math.nan
    return JointStateSample(sample.stamp, sample.names, position, sample.velocity)


def _short_positions(k, sample):
    message = joint_state_to_dict(sample)
    if k == 40:
        message['position'] = message['position'][:5]
    return message


BAD_STATES = [
    (_without_names, ['JointState without joint names']),
    (_lacking_elbow, ["lacks joint(s) ['elbow_joint']", '(60 of 100 messages']),
    (_nan_elbow, ["non-finite position {'elbow_joint': nan}"]),
    (_short_positions, ['5 positions for 6 names']),
]


@pytest.mark.parametrize('state, words', BAD_STATES, ids=[b[0].__name__ for b in BAD_STATES])
def test_unusable_joint_states_are_named(tmp_path, capsys, state, words):
    path = write_bag(tmp_path / 'bad.mcap', steps=100, state=state)
    assert replay(path, tmp_path / 'out') == 2
    one_line_error(capsys, '/joint_states: message 40', 'log time 0.080 s', *words)
    assert not (tmp_path / 'out' / 'replay.json').exists()


@pytest.mark.parametrize('state', [_nan_elbow, _lacking_elbow, _without_names])
def test_allow_bad_messages_replays_them_as_the_node_would(tmp_path, capsys, state):
    path = write_bag(tmp_path / 'bad.mcap', steps=300, state=state)
    assert replay(path, tmp_path, '--allow-bad-messages') == 0
    report = json.loads((tmp_path / 'replay.json').read_text())
    assert report['bag_read']['bad_messages'][0].startswith('/joint_states message 40 at 0.080 s')
    assert report['max_violation_rad'] == 0.0
    statuses = report['status_steps']
    # A bad state is refused by the loop (error), or missing (then stale: stopping).
    assert statuses.get('error', 0) + statuses.get('stopping', 0) > 0 or (
        state is _without_names)


def test_non_finite_goal_is_named(tmp_path, capsys):
    path = tmp_path / 'nan_goal.mcap'
    with McapRecorder(path) as recorder:
        recorder.write_joint_state(0.0, JointStateSample(0.0, JOINTS, np.zeros(6)))
        goal = pick_goal()
        recorder.write_goal(0.0, type(goal)(0.0, 'base_link', np.array([0.3, math.nan, 0.1]),
                                            goal.quaternion_xyzw))
    assert replay(path, tmp_path) == 2
    one_line_error(capsys, '/controller/goal_pose: message 0', 'non-finite position')


def test_output_folder_that_cannot_be_made(bag, tmp_path, capsys):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    assert replay(bag, blocker) == 2
    one_line_error(capsys, 'cannot create the output folder')


@pytest.mark.parametrize('case, words', [
    ('not_mcap', ['not an MCAP file']),
    ('nan_states', ["non-finite position {'elbow_joint': nan}"]),
    ('truncated', ['damaged', 'joint states that could be read']),
])
def test_through_a_subprocess(bag, tmp_path, case, words):
    if case == 'not_mcap':
        path = tmp_path / 'x.mcap'
        path.write_text('hello')
        code = 2
    elif case == 'nan_states':
        path = write_bag(tmp_path / 'nan.mcap', steps=60, state=_nan_elbow)
        code = 2
    else:
        path = tmp_path / 'cut.mcap'
        path.write_bytes(bag.read_bytes()[:len(bag.read_bytes()) // 2])
        code = 1
    done = subprocess.run(
        [sys.executable, '-m', 'joint_limits_qp', 'replay', str(path), '--method', 'invariance',
         '--no-figure', '--out', str(tmp_path / 'out')], capture_output=True, text=True,
        timeout=120)
    assert done.returncode == code, done.stderr
    assert done.stderr.count('\n') == 1 and 'Traceback' not in done.stderr, done.stderr
    for word in words:
        assert word in done.stderr


# -- configuration: refused at load, the key named --------------------------------------------

def _config(tmp_path, **changes):
    return config_file(tmp_path, {key.replace('__', '.'): v for key, v in changes.items()})


Q_MIN = parameters()['limits.q_min']
Q_MAX = parameters()['limits.q_max']


@pytest.mark.parametrize('changes, words', [
    ({'gains__stifness': [10.0] * 6}, ["unknown key 'gains.stifness'", "'gains.stiffness'"]),
    ({'limits__q_max': None}, ["missing required key 'limits.q_max'"]),
    ({'limits__ddq_max': None}, ["missing required key 'limits.ddq_max'"]),
    ({'limits__q_min': Q_MAX}, ['q_min must be below q_max']),
    ({'limits__q_min': [Q_MIN[0], Q_MIN[1], 2.0] + Q_MIN[3:]}, ['elbow_joint']),
    ({'rate': 500}, ['rate must be a double', 'write 500.0']),
    ({'limits__dq_max': [3, 3, 3, 3, 3, 3]}, ['limits.dq_max must be a list of doubles']),
    ({'limits__dq_max': 3.14}, ['limits.dq_max must be a list']),
    # Degrees for radians: beyond the robot's own limits, named.
    ({'limits__q_min': [-180.0, -180.0, 17.2, -286.5, -160.4, -360.0],
      'limits__q_max': [180.0, 8.6, 114.6, 0.0, -20.1, 360.0]},
     ["limits.q_min/limits.q_max of 'shoulder_pan_joint'", 'within robot_limits']),
    ({'state__timeout': -0.1}, ['state.timeout must be > 0']),
])
def test_bad_configuration_is_refused_with_the_key(bag, tmp_path, capsys, changes, words):
    assert replay(bag, tmp_path / 'out', '--config', str(_config(tmp_path, **changes))) == 2
    one_line_error(capsys, *words)


def test_bad_overrides_are_refused_with_the_key(bag, tmp_path, capsys):
    assert replay(bag, tmp_path, '--set', 'invariance.q=2.0') == 2
    one_line_error(capsys, "unknown key 'invariance.q'", "'invariance.p'")
    assert replay(bag, tmp_path, '--set', 'invariance.p=0.5') == 2
    one_line_error(capsys, 'p must be >= 1')
    assert main(['replay', str(bag), '--method', 'invariants', '--out', str(tmp_path)]) == 2
    one_line_error(capsys, "'invariants' is not one of", "did you mean 'invariance'")
    assert replay(bag, tmp_path, '--set', 'gains.stiffness') == 2
    one_line_error(capsys, 'KEY=VALUE')
