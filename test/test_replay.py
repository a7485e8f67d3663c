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

"""``replay``: modes, timing, topics, report fields, figure, ``--method all``, determinism."""

import json
from types import SimpleNamespace

from command_support import assert_continuous
from joint_limits_qp.cli import main
from joint_limits_qp.config import load_config
from joint_limits_qp.errors import BagError
from joint_limits_qp.interfaces.state import JointStateSample
from joint_limits_qp.limits import METHODS
from joint_limits_qp.replay import load_session, replay, replay_bag, Topics
from joint_limits_qp.replay.report import jerk_figures
from joint_limits_qp.replay.table import format_table
import numpy as np
import pytest
from replay_support import as_rosbag2_folder, HOME, record_bag, write_bag

CONFIG = load_config()

#: The methods ``--method all`` replays: every one (the configuration sets the jerk limit
#: that viability_jerk needs).
CONFIGURABLE = list(METHODS)
assert CONFIG.limits.dddq_max is not None


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('replay') / 'invariance.mcap'
    record_bag(path, 'invariance', duration=1.2)
    return path


@pytest.mark.parametrize('mode', ['open-loop', 'closed-loop'])
def test_deterministic_bit_identical_commands(bag, mode):
    session = load_session(bag, CONFIG.joint_names)
    for method in ('viability', 'psap'):
        config = load_config(overrides=[f'method={method}'])
        first, second = replay(session, config, mode), replay(session, config, mode)
        for name in ('command', 'velocity', 'acceleration', 'q', 'dq'):
            assert np.array_equal(getattr(first, name), getattr(second, name)), name
        assert first.status == second.status
    # From a fresh read too (another Session, other arrays).
    again = replay_bag(bag, 'psap', mode=mode).runs['psap']
    assert np.array_equal(again.command, second.command)


def test_report_fields_and_figure(bag, tmp_path, capsys):
    out = tmp_path / 'out'
    assert main(['replay', str(bag), '--method', 'cbf', '--set', 'cbf.alpha=20.0',
                 '--out', str(out)]) == 0
    report = json.loads((out / 'replay.json').read_text())
    assert (report['method'], report['params'], report['mode']) == (
        'cbf', {'alpha1': 20.0, 'alpha2': 20.0, 'alpha3': 20.0}, 'open-loop')
    assert report['bag'] == str(bag)
    assert set(report['joints']) == set(CONFIG.joint_names)
    for joint in report['joints'].values():
        assert set(joint) >= {'max_violation_rad', 'closest_to_upper_rad', 'closest_to_lower_rad',
                              'max_abs_velocity', 'max_abs_acceleration'}
    assert report['steps'] == 600 and report['duration_s'] == pytest.approx(1.198)
    assert 0 < report['step_time_us']['p50'] <= report['step_time_us']['p99'] <= (
        report['step_time_us']['max'])
    read = report['bag_read']
    assert read['complete'] and read['messages_lost'] == 0 and not read['damaged']
    assert read['messages_read'] == read['joint_states'] + read['goals'] + read['commands']
    assert read['joint_states'] == read['commands'] == 600 and read['goals'] == 1
    commands = report['recorded_commands']
    # No bound is active in the bag's first 1.2 s: every method commands the same.
    assert commands['compared'] == 600 and commands['max_abs_difference_rad'] == 0.0
    assert report['goals_sent'] == report['goals_accepted'] == 1
    assert (out / 'replay.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = capsys.readouterr().out
    assert 'cbf' in text and 'replay.json' in text


def test_method_all_table(bag, tmp_path, capsys):
    assert main(['replay', str(bag), '--method', 'all', '--mode', 'closed-loop', '--out',
                 str(tmp_path), '--no-figure']) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith('method'))
    rows = lines[header + 2:header + 2 + len(CONFIGURABLE)]
    assert [row.split()[0] for row in rows] == CONFIGURABLE
    for word in ('violation', 'closest', 'max|dq|', 'max|ddq|', 'jerk', 'chatter', 'p50', 'p99',
                 'goals'):
        assert word in lines[header]
    report = json.loads((tmp_path / 'replay.json').read_text())
    for row in report['table']:
        assert row['max_abs_jerk'] == report['methods'][row['method']]['max_abs_jerk'] > 0.0
    assert report['method'] == 'all' and list(report['methods']) == CONFIGURABLE
    invariance = next(r for r in report['table'] if r['method'] == 'invariance')
    assert invariance['command_difference_rad'] == 0.0     # the method that recorded the bag
    assert invariance['max_violation_rad'] == report['methods']['invariance'][
        'max_violation_rad']
    assert report['skipped'] == {}
    # The columns line up whatever the length of the names (viability_jerk is the longest):
    # each violation ends under its header.
    end = lines[header].index('violation') + len('violation')
    assert all(row[end - 1] != ' ' and row[end] == ' ' for row in rows)


def test_method_all_replays_viability_jerk_within_its_jerk_limit(bag):
    # The loop passes each step's acceleration to the next step's bounds, in both modes: the
    # jerk limit holds on the replayed commands (test_replay_regression: also where it binds,
    # and the simulator's viability_jerk commands are reproduced bit for bit).
    for mode in ('open-loop', 'closed-loop'):
        report = replay_bag(bag, 'all', mode=mode).report
        jerk = report['methods']['viability_jerk']
        assert 0.0 < jerk['jerk_limit_ratio'] <= 1.0 + 1e-9, mode
        assert jerk['max_violation_rad'] == 0.0 and jerk['goals_sent'] >= 1


def test_method_all_without_a_jerk_limit_leaves_viability_jerk_out(bag, tmp_path, capsys):
    assert main(['replay', str(bag), '--method', 'all', '--set', 'limits.dddq_max=[]',
                 '--out', str(tmp_path), '--no-figure']) == 0
    out = capsys.readouterr().out
    assert 'viability_jerk left out: needs a jerk limit (limits.dddq_max)' in out
    report = json.loads((tmp_path / 'replay.json').read_text())
    others = [name for name, cls in METHODS.items() if not cls.uses_previous_acceleration]
    assert list(report['methods']) == others and list(report['skipped']) == ['viability_jerk']


def test_rosbag2_folder_replays_like_the_file(bag, tmp_path):
    single = replay_bag(bag, 'invariance').runs['invariance']
    copy = tmp_path / 'copy.mcap'
    copy.write_bytes(bag.read_bytes())
    folder = as_rosbag2_folder(copy, tmp_path / 'rosbag2')
    for path in (folder, folder / 'metadata.yaml'):
        result = replay_bag(path, 'invariance')
        assert np.array_equal(result.runs['invariance'].command, single.command)
        assert result.report['recorded_commands']['identical']


def test_open_loop_uses_the_recorded_states_closed_loop_the_goals(tmp_path):
    # The recorded arm stays at home while a goal is sent: open loop, the controller drifts
    # away from the recording and converges back to it (never farther than the threshold plus
    # what it moves while it confirms the drift and brakes); closed loop it goes to the goal.
    path = write_bag(tmp_path / 'still.mcap', steps=500)
    threshold = ['state.resync_threshold=0.01']
    open_loop = replay_bag(path, 'invariance', overrides=threshold)
    closed = replay_bag(path, 'invariance', overrides=threshold, mode='closed-loop')
    assert open_loop.report['resynchronisations'] > 0
    assert closed.report['resynchronisations'] == 0
    travel = np.abs(closed.runs['invariance'].q[-1] - closed.runs['invariance'].q[0]).max()
    assert travel > 0.03
    assert open_loop.runs['invariance'].steps == closed.runs['invariance'].steps == 500
    assert np.abs(open_loop.runs['invariance'].command - HOME).max() < 0.02
    limits = load_config().limits
    for run in (open_loop.runs['invariance'], closed.runs['invariance']):
        assert_continuous(run.command, limits.dq_max, limits.ddq_max, 0.002)


def test_the_loop_steps_at_its_rate_and_notices_a_gap(tmp_path):
    # Joint states at 250 Hz: 500 Hz steps, every other one without a new state; a 0.2 s gap
    # (longer than state.timeout = 0.1 s) stops the arm.
    slow = write_bag(tmp_path / 'slow.mcap', steps=250, dt=0.004)
    run = replay_bag(slow, 'invariance').runs['invariance']
    assert run.steps == 499 and 'stopping' not in run.status

    def gap(k, sample):
        return None if 100 <= k < 200 else sample
    run = replay_bag(write_bag(tmp_path / 'gap.mcap', steps=400, state=gap),
                     'invariance').runs['invariance']
    stopping = [k for k, status in enumerate(run.status) if status == 'stopping']
    assert stopping and 150 <= stopping[0] <= 152 and stopping[-1] < 200


def test_topics_are_configurable(tmp_path, capsys):
    path = write_bag(tmp_path / 'other.mcap', steps=100, goal_topic='/my/goal')
    assert main(['replay', str(path), '--out', str(tmp_path), '--no-figure']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'no goals on /controller/goal_pose' in err
    assert '/my/goal' in err and '--goal-topic' in err
    assert main(['replay', str(path), '--goal-topic', '/my/goal', '--out', str(tmp_path),
                 '--no-figure']) == 0
    report = json.loads((tmp_path / 'replay.json').read_text())
    assert report['topics']['goal'] == '/my/goal' and report['goals_sent'] == 1
    assert report['recorded_commands'] is None     # the bag has none


def test_joint_states_in_another_order_with_extra_joints(tmp_path):
    def shuffled(k, sample):
        names = tuple(reversed(sample.names)) + ('gripper_joint',)
        position = np.append(sample.position[::-1], 0.01)
        return JointStateSample(sample.stamp, names, position, None)
    path = write_bag(tmp_path / 'shuffled.mcap', steps=100, state=shuffled)
    plain = write_bag(tmp_path / 'plain.mcap', steps=100)
    a = replay_bag(path, 'invariance').runs['invariance']
    b = replay_bag(plain, 'invariance').runs['invariance']
    assert np.array_equal(a.command, b.command)


def test_replay_bag_api_counts_for_the_bench(bag):
    result = replay_bag(bag)
    assert result.messages_read == result.session.report.messages_read > 0
    assert result.steps == 600 and list(result.runs) == [CONFIG.method]
    assert isinstance(result.report, dict) and result.report['method'] == CONFIG.method


def test_joint_states_topic_is_configurable(tmp_path):
    path = write_bag(tmp_path / 'robot.mcap', steps=20, states_topic='/robot/joint_states')
    with pytest.raises(BagError, match='no joint states on /joint_states.*/robot/joint_states'):
        load_session(path, CONFIG.joint_names)
    session = load_session(path, CONFIG.joint_names, Topics(joint_states='/robot/joint_states'))
    assert len(session.states) == 20 and session.commands is None


def test_timing_from_the_recorded_commands(bag, tmp_path, capsys):
    # The simulator commands on the rate's grid: both timings give its commands.
    result = replay_bag(bag, 'invariance', timing='commands')
    assert result.report['timing'] == 'commands'
    assert result.report['recorded_commands']['identical']
    assert np.array_equal(result.runs['invariance'].t_ns, result.session.command_times)
    path = write_bag(tmp_path / 'irregular.mcap', steps=50)
    with pytest.raises(BagError, match='--timing commands needs recorded commands'):
        replay_bag(path, 'invariance', timing='commands')
    assert main(['replay', str(bag), '--timing', 'commands', '--mode', 'closed-loop',
                 '--out', str(tmp_path), '--no-figure']) == 2
    assert 'open loop only' in capsys.readouterr().err


def test_drivers_view_of_recorded_and_replayed_commands(bag, tmp_path, capsys):
    """The simulator's bag: its commands, resampled at 500 Hz by log time, stay in the limits."""
    assert main(['replay', str(bag), '--method', 'all', '--out', str(tmp_path),
                 '--no-figure']) == 0
    out = capsys.readouterr().out
    assert 'drv step' in out and "recorded commands, driver's view" in out
    report = json.loads((tmp_path / 'replay.json').read_text())
    for name, rep in report['methods'].items():
        recorded = rep['driver_view']['recorded_commands']
        replayed = rep['driver_view']['replayed_commands']
        assert recorded['samples'] == recorded['commands'] > 500
        assert recorded['steps_over'] == 0 and recorded['second_differences_over'] == 0
        assert replayed['steps_over'] == 0, name
        row = next(r for r in report['table'] if r['method'] == name)
        assert row['driver_step_ratio'] == replayed['worst_step_ratio']
    invariance = report['methods']['invariance']['driver_view']
    assert invariance['replayed_commands'] == invariance['recorded_commands']


def test_drivers_view_of_commands_logged_out_of_phase(tmp_path):
    """Commands of a smooth ramp logged with a jitter: the driver holds and jumps."""
    from joint_limits_qp.bag import McapRecorder
    from joint_limits_qp.replay import commands_driver_view
    from replay_support import pick_goal

    rng = np.random.default_rng(1)
    dt, count = 0.002, 1000
    ramp = np.array(HOME) + np.outer(0.6 * np.pi * dt * np.arange(count), np.eye(6)[0])
    with McapRecorder(tmp_path / 'jitter.mcap') as recorder:
        recorder.write_goal(0.0, pick_goal())
        for k in range(count):
            recorder.write_joint_state(k * dt, JointStateSample(
                k * dt, CONFIG.joint_names, ramp[k], np.zeros(6)))
            recorder.write_command(k * dt + 0.001 + rng.uniform(-0.0012, 0.0012), ramp[k])
    session = load_session(tmp_path / 'jitter.mcap', CONFIG.joint_names)
    view = commands_driver_view(session.command_times, session.commands, CONFIG)
    assert view['commands'] == count and view['steps_over'] > 0
    assert view['worst_step_ratio'] >= 1.2 - 1e-9          # two commands in one update
    assert view['share_second_differences_over'] > 0.2
    on_time = commands_driver_view(np.arange(count) * 2_000_000, ramp, CONFIG)
    assert on_time['steps_over'] == 0 and on_time['second_differences_over'] == 0
    assert commands_driver_view(np.arange(2), None, CONFIG) is None


def test_a_bag_with_a_joint_at_1e20_rad_reads_completely_but_its_states_are_refused(tmp_path):
    """The bag is intact; the states are not what a UR5e can report: refused, never commanded."""
    def absurd(k, sample):
        if k < 100:
            return sample
        position = sample.position.copy()
        position[0] = 1e20
        return JointStateSample(sample.stamp, sample.names, position, sample.velocity)
    path = write_bag(tmp_path / 'absurd.mcap', steps=300, state=absurd)
    result = replay_bag(path, 'invariance')
    report = result.report
    assert report['bag_read']['complete']
    assert report['joint_states_refused'] == 200
    assert report['resynchronisations'] == 0
    command = result.runs['invariance'].command
    assert np.isfinite(command).all() and np.abs(command).max() < 7.0


def test_jerk_of_the_commanded_accelerations(bag):
    result = replay_bag(bag, 'psap')
    run, report = result.runs['psap'], result.report
    # Independently: consecutive steps that both have a command, |ddq_k - ddq_k-1| / dt.
    ddq = run.acceleration
    both = np.isfinite(ddq[1:]).all(axis=1) & np.isfinite(ddq[:-1]).all(axis=1)
    expected = float(np.max(np.abs(ddq[1:] - ddq[:-1])[both]) / CONFIG.dt)
    assert report['max_abs_jerk'] == pytest.approx(expected, rel=1e-12) and expected > 0.0
    limit = getattr(CONFIG.limits, 'dddq_max', None)
    if limit is None:
        assert report['jerk_limit_ratio'] is None
    else:
        per_joint = np.max(np.abs(ddq[1:] - ddq[:-1])[both], axis=0) / CONFIG.dt
        assert report['jerk_limit_ratio'] == pytest.approx(
            float(np.max(per_joint / np.broadcast_to(np.abs(limit), per_joint.shape))))


def test_jerk_ratio_over_a_configured_limit_and_the_table_unit():
    ddq = np.array([[0.0, 0.0], [1.0, -2.0], [np.nan, np.nan], [50.0, 0.0], [49.0, 0.5]])
    without = SimpleNamespace(dt=0.5, limits=SimpleNamespace())
    # |1 - 0| / 0.5 = 2, |-2 - 0| / 0.5 = 4; the NaN row breaks the sequence (no 49 / 0.5).
    assert jerk_figures(ddq, without) == (4.0, None)
    scalar = SimpleNamespace(dt=0.5, limits=SimpleNamespace(dddq_max=8.0))
    assert jerk_figures(ddq, scalar) == (4.0, 0.5)
    per_joint = SimpleNamespace(dt=0.5, limits=SimpleNamespace(dddq_max=[2.0, 16.0]))
    assert jerk_figures(ddq, per_joint) == (4.0, 1.0)     # joint 1: 2 / 2
    for unusable in (0.0, np.inf, np.nan, [1.0, 2.0, 3.0]):   # no ratio, the peak still
        assert jerk_figures(ddq, SimpleNamespace(dt=0.5, limits=SimpleNamespace(
            dddq_max=unusable))) == (4.0, None)
    row = {'method': 'naive', 'max_violation_rad': 0.0, 'closest_approach_rad': 0.1,
           'max_abs_velocity': 1.0, 'max_abs_acceleration': 2.0, 'velocity_limit_ratio': 0.5,
           'acceleration_limit_ratio': 0.5, 'chattering_index': 1.0, 'step_p50_us': 10.0,
           'step_p99_us': 20.0, 'goals_reached': 1, 'goals_sent': 1,
           'command_difference_rad': None, 'max_abs_jerk': 1234.0, 'jerk_limit_ratio': None}
    assert 'rad/s3' in format_table([row]) and '1.23e+03' in format_table([row])
    table = format_table([{**row, 'jerk_limit_ratio': 0.25}])
    assert 'x lim' in table and ' 0.25 ' in table


@pytest.mark.parametrize('mode', ['open-loop', 'closed-loop'])
def test_a_trajectory_bag_replays_its_plans(tmp_path, mode):
    # The simulator streaming plans to the fake JTC: replay runs the same stream and gets the
    # same plans (knots bit for bit, times within the bag's nanosecond), and judges the plans
    # as JTC plays them.
    path = tmp_path / 'plans.mcap'
    record_bag(path, 'invariance', duration=1.2, command_interface='trajectory')
    report = replay_bag(path, 'invariance', mode=mode).report
    assert report['command_interface'] == 'trajectory'
    assert report['recorded_commands'] is None
    plans = report['recorded_plans']
    assert plans['recorded'] > 500 and plans['compared'] == plans['recorded']
    assert plans['identical'] and plans['max_abs_difference_rad'] < 1e-8
    for key in ('replayed_plans', 'recorded_plans'):
        view = report['driver_view'][key]
        assert view['samples'] > 500 and view['steps_over'] == 0
        assert view['worst_step_ratio'] > 0.01          # it moved


def test_replayed_plans_that_differ_are_reported(tmp_path):
    # Another latency margin on the same bag: each plan's new knot lies later, so the plans
    # differ although the loop's commands do not: compared, not identical, the difference named.
    path = tmp_path / 'plans.mcap'
    record_bag(path, 'invariance', duration=1.2, command_interface='trajectory')
    report = replay_bag(path, 'invariance',
                        overrides=['command.latency_margin=0.008']).report
    plans = report['recorded_plans']
    assert plans['compared'] > 500 and not plans['identical']
    assert plans['max_abs_difference_rad'] > 1e-6


def test_a_position_bag_has_no_plans(tmp_path):
    path = tmp_path / 'commands.mcap'
    record_bag(path, 'invariance', duration=0.4)
    report = replay_bag(path, 'invariance').report
    assert report['command_interface'] == 'position' and report['recorded_plans'] is None
    assert report['driver_view']['replayed_plans'] is None
