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

"""Faults between the controller and the hardware: limits held, recovery, what the user sees."""

import math

from command_support import assert_continuous
from joint_limits_qp.config import load_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.harness.fake_hardware import FakeHardware
from joint_limits_qp.interfaces.state import JointStateSample
from joint_limits_qp.motion.model import RobotModel
from joint_limits_qp.sim.faults import drive_goal as scenario_drive_goal
import numpy as np
import pytest

CONFIG = load_config(overrides=['trajectory.linear_speed=1.0', 'trajectory.angular_speed=2.0',
                                'trajectory.min_duration=0.3', 'method=viability'])
HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
LIFT = 1


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


def drive_goal(model):
    """A pose whose joint solution is 0.3 rad beyond shoulder_lift's upper limit."""
    return scenario_drive_goal(model, CONFIG, HOME)


def closed_loop(model, steps, corrupt=None):
    """The loop on the fake hardware; ``corrupt(k, sample)`` may replace a joint state."""
    loop = ControlLoop.from_config(CONFIG, model=model)
    hardware = FakeHardware(CONFIG.joint_names, HOME, CONFIG.dt)
    goal = drive_goal(model)
    commands, results = [], []
    for k in range(steps):
        t = k * CONFIG.dt
        sample = hardware.joint_state(t)
        if corrupt is not None:
            sample = corrupt(k, sample)
        result = loop.step(t, sample, goal if k == 0 else None)
        hardware.command(result.command)
        hardware.step()
        commands.append(result.command.copy())
        results.append(result)
    return loop, np.array(commands), results


def glitched(at, count, value):
    """Joint states ``at`` .. ``at + count - 1`` read shoulder_lift as ``value``."""
    def corrupt(k, sample):
        if not at <= k < at + count:
            return sample
        position = sample.position.copy()
        position[sample.names.index('shoulder_lift_joint')] = value
        return JointStateSample(sample.stamp, sample.names, position, sample.velocity)
    return corrupt


def test_an_encoder_glitch_past_the_limit_is_refused(model):
    """One joint state reading shoulder_lift 0.1 rad past its limit, at 2.3 rad/s.

    The loop used to re-synchronise to it: it commanded the arm to the glitch, 0.2 rad past the
    limit (sim faults, case jump). Now the jump to it (0.1 rad in 2 ms: 16 times the velocity
    limit) and the jump back are both refused as implausible, and the commands are those of
    the run without the glitch, to the bit.
    """
    _, clean, _ = closed_loop(model, 800)
    at = 700
    loop, commands, results = closed_loop(
        model, 800, glitched(at, 1, CONFIG.limits.q_max[LIFT] + 0.1))
    assert np.array_equal(commands, clean)
    assert loop.resync_count == 0 and loop.states_refused == 2
    for k in (at, at + 1):
        assert any('joint state refused: moved farther than the robot can' in w
                   and 'shoulder_lift_joint' in w for w in results[k].warnings)
    assert commands[:, LIFT].max() <= CONFIG.limits.q_max[LIFT] + 1e-9


def test_a_persistent_drift_converges_without_a_jump(model):
    """shoulder_lift measured 0.1 rad off the command for 1.2 s (the arm held back).

    The first such state is a jump (refused, as is the jump back at the end); the next ones
    persist, so after resync_samples
    of them the command converges to the measurement, continuously and within the limits.
    """
    at = 300
    _, commands, _ = closed_loop(model, 400, None)
    value = commands[at - 1, LIFT] - 0.1
    loop, commands, results = closed_loop(model, 1500, glitched(at, 600, value))
    # Converged, the command tracks the goal again, away from the held measurement: a
    # second disagreement follows while the hold lasts.
    assert loop.resync_count >= 1 and loop.states_refused == 2   # the jumps in and out
    statuses = [r.status for r in results]
    assert statuses[at + 1 + loop.resync_samples] == 'resynchronising'
    assert any('converges to the measurement' in w
               for w in results[at + loop.resync_samples].warnings)
    converged = [k for k, r in enumerate(results) if r.resynchronised]
    assert converged and converged[0] < at + 600
    assert abs(commands[converged[0], LIFT] - value) <= 0.1 * loop.resync_threshold
    assert_continuous(commands, CONFIG.limits.dq_max, CONFIG.limits.ddq_max, CONFIG.dt)
    assert commands[:, LIFT].max() <= CONFIG.limits.q_max[LIFT] + 1e-9


def test_resync_samples_is_validated(model):
    for bad in (0, 1.5, True):
        with pytest.raises(InvalidParameterError, match='resync_samples'):
            ControlLoop(model, CONFIG.limits, CONFIG.dt, resync_samples=bad)


def test_the_initial_velocity_is_clipped_into_the_velocity_limits(model):
    loop = ControlLoop.from_config(CONFIG, model=model)
    names = CONFIG.joint_names
    velocity = np.zeros(6)
    velocity[3] = 5.0   # 1.6 times wrist_1's limit: believable as a spike, clipped
    result = loop.step(0.0, JointStateSample(0.0, names, HOME.copy(), velocity))
    assert np.all(np.abs(result.velocity) <= CONFIG.limits.dq_max + 1e-12)


def test_an_impossible_initial_velocity_is_refused(model):
    loop = ControlLoop.from_config(CONFIG, model=model)
    velocity = np.zeros(6)
    velocity[3] = 40.0   # 13 times wrist_1's limit: no UR5e turns that fast
    result = loop.step(0.0, JointStateSample(0.0, CONFIG.joint_names, HOME.copy(), velocity))
    assert result.command is None and loop.states_refused == 1
    assert any('velocity beyond' in w and 'wrist_1_joint' in w for w in result.warnings)


# -- the fault-injection runs (sim faults) ----------------------------------------------------

GUARANTEED = (('invariance', {'p': 1.0}), ('viability', {}))


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    from joint_limits_qp.sim.faults import run_faults
    out = tmp_path_factory.mktemp('faults')
    report = run_faults(methods=GUARANTEED, out=out)
    report['out'] = out
    return report


def results_of(report, case):
    found = [r for r in report['results'] if r['case'] == case]
    assert [r['method'] for r in found] == ['invariance(p=1)', 'viability']
    return found


def test_every_case_ran_and_was_written(report):
    import json

    from joint_limits_qp.sim.faults import CASES
    written = json.loads((report['out'] / 'faults.json').read_text())
    assert written['results'] == report['results']
    assert [r['case'] for r in written['results']] == [c for c in CASES for _ in GUARANTEED]
    for r in written['results']:
        assert r['guarantees_limits'], r['method']
        assert r['recovered'], (r['case'], r['method'], r['recovery'])
        assert r['passed'], (r['case'], r['method'])


VIABLE_CASES = ('stale', 'late', 'jump', 'nan', 'missing_joint', 'goal_unreachable',
                'goal_wrong_frame', 'goal_every_step', 'switch_method', 'switch_gains',
                'commands_dropped')


@pytest.mark.parametrize('case', VIABLE_CASES)
def test_limits_held_from_a_viable_start(report, case):
    for r in results_of(report, case):
        assert r['viable_start']
        assert r['max_violation_rad'] <= 1e-6, r['method']
        # The commanded velocity and acceleration stay within their limits too.
        assert r['max_velocity_ratio'] <= 1.0 + 1e-9
        assert r['max_acceleration_ratio'] <= 1.0 + 1e-9
        assert r['fault_at_s'] is not None or case.startswith('goal_')


@pytest.mark.parametrize('case', ['start_outside', 'start_at_limit_moving',
                                  'start_outside_moving_out'])
def test_from_outside_back_inside_within_the_limits(report, case):
    for r in results_of(report, case):
        assert not r['viable_start']
        assert r['returned_inside_s'] is not None and r['returned_inside_s'] < 1.0
        assert r['max_velocity_ratio'] <= 1.0 + 1e-9
        assert r['max_acceleration_ratio'] <= 1.0 + 1e-9
        # The command itself never jumps: its finite differences keep the limits as well.
        assert r['command_velocity_ratio'] <= 1.0 + 1e-9
        assert r['command_acceleration_ratio'] <= 1.0 + 1e-6
        # No further out than braking at the acceleration limit must go, and no less.
        assert r['unavoidable_violation_rad'] - 1e-4 <= r['max_violation_rad']
        assert r['max_violation_rad'] <= r['unavoidable_violation_rad'] + 1e-6


def test_start_cases_are_what_they_say(report):
    assert results_of(report, 'start_outside')[0]['initial_violation_rad'] == pytest.approx(0.1)
    moving = results_of(report, 'start_at_limit_moving')[0]
    assert moving['initial_violation_rad'] == 0.0
    assert moving['unavoidable_violation_rad'] == pytest.approx(0.5 ** 2 / (2 * 5.0))


def kinds(result, text):
    return sum(count for kind, count in result['warnings'].items() if text in kind)


def test_stale_states_stop_the_arm_and_say_so(report):
    for r in results_of(report, 'stale'):
        path = [status for _, status in r['statuses']]
        assert path[:3] == ['tracking', 'stopping', 'holding']
        # 0.3 s without joint states, the first 0.1 s within the timeout.
        assert kinds(r, 'no valid joint state') == pytest.approx(0.2 / CONFIG.dt, abs=2)


def test_a_glitch_is_refused_and_not_followed(report):
    for r in results_of(report, 'jump'):
        assert r['resyncs'] == 0
        assert kinds(r, 'joint state refused: moved farther than the robot can') == 2
        assert r['command_velocity_ratio'] <= 1.0


def test_late_states_are_lag_not_drift(report):
    """60 ms late at 2.3 rad/s, stamped when taken: lag, not drift.

    The drift against the newest command is 0.14 rad > 0.05, but against the commands at their
    stamps it is none: no re-synchronisation (it used to jump the command 0.14 rad in one
    step), and the limits hold.
    """
    for r in results_of(report, 'late'):
        assert r['resyncs'] == 0 and kinds(r, 'converges') == 0
        assert r['command_velocity_ratio'] <= 1.0
        assert r['max_violation_rad'] <= 1e-6


@pytest.mark.parametrize('case, joint', [('nan', 'shoulder_lift_joint'),
                                         ('missing_joint', 'elbow_joint')])
def test_bad_states_are_refused_naming_the_joint(report, case, joint):
    for r in results_of(report, case):
        assert 'error' in [status for _, status in r['statuses']]
        assert kinds(r, 'joint state refused') == 10
        assert any(joint in message for message in r['first_warnings'].values())


def test_wrong_frame_goal_is_refused(report):
    for r in results_of(report, 'goal_wrong_frame'):
        assert kinds(r, "frame 'tool0' is not the base frame") == 1


def test_dropped_commands_are_not_seen_by_the_controller(report):
    """The controller keeps a smooth command; the hardware catches up missed steps at once."""
    for r in results_of(report, 'commands_dropped'):
        assert r['commands_dropped'] > 10
        # The fake hardware catching up reports up to 3x the commanded velocity: refused as
        # implausible (no UR5e joint turns at 2 pi rad/s), and nothing else to say.
        assert set(r['warnings']) <= {k for k in r['warnings'] if 'velocity beyond' in k}
        assert r['resyncs'] == 0
        assert r['command_velocity_ratio'] <= 1.0
        assert r['hardware_velocity_ratio'] > 1.0


def test_every_case_reports_the_drivers_view(report):
    for r in report['results']:
        view = r['driver_view']
        assert view['samples'] == round(r['duration_s'] / 0.002) + 1, (r['case'], r['method'])
        assert view['non_finite'] == 0
    # Dropped commands: the hardware holds, then jumps: the driver sees the jumps.
    for r in results_of(report, 'commands_dropped'):
        view = r['driver_view']
        assert view['steps_over'] > 0 and view['second_differences_over'] > 0
        assert view['worst_step_ratio'] == pytest.approx(r['hardware_velocity_ratio'])
    # A case without a fault on the wires to the hardware: inside the limits at every update.
    for r in results_of(report, 'goal_wrong_frame'):
        assert r['driver_view']['steps_over'] == 0
        assert r['driver_view']['second_differences_over'] == 0


def test_no_fault_of_the_inputs_makes_the_hardware_jump(report):
    """Faults in what the controller receives (states, goals, switches) move nothing abruptly.

    0 updates above dq_max dt or ddq_max dt^2 in what the hardware applied. Before, ``late``
    stepped 22.6 dq_max dt (re-synchronising to the past).
    """
    on_the_wires = {'commands_dropped', 'late_ticks'}
    for r in report['results']:
        if r['case'] in on_the_wires:
            continue
        view = r['driver_view']
        assert view['steps_over'] == 0, (r['case'], r['method'], view['worst_step_ratio'])
        assert view['second_differences_over'] == 0, (r['case'], r['method'])
        assert r['command_velocity_ratio'] <= 1.0 + 1e-9


def test_huge_finite_states_and_far_goals_are_refused(report):
    for r in results_of(report, 'huge_state'):
        assert kinds(r, 'joint state refused: position outside') > 0
        assert r['resyncs'] == 0 and r['passed'] and r['recovered']
    for r in results_of(report, 'far_goal'):
        assert any('out of reach' in m for m in r['first_warnings'].values())
        assert r['passed'] and r['recovered']


def test_lag_of_200_ms_is_not_drift(report):
    for r in results_of(report, 'lag'):
        assert r['resyncs'] == 0 and r['passed'] and r['recovered']
        assert kinds(r, 'out of order') == 1    # where the lag begins: the stamp goes back


def test_a_goal_every_third_step_is_tracked_without_a_fallback(report):
    for r in results_of(report, 'goal_stream'):
        assert not any('braking' in k for k in r['warnings'])
        assert r['passed'] and r['recovered']


def test_late_ticks_make_the_hardware_jump_not_the_commands(report):
    """A command that misses its update is overwritten by the next (newest wins).

    The hardware holds, then moves two steps. The controller's own stream stays continuous; in
    ROS the step runs on the joint state's arrival to stay in phase (docs/ros.md).
    """
    for r in results_of(report, 'late_ticks'):
        assert r['command_velocity_ratio'] <= 1.0 + 1e-9
        assert r['driver_view']['worst_step_ratio'] > 1.0
        assert r['driver_view']['worst_step_ratio'] <= 2.0 + 1e-9
        assert r['passed']


def test_the_command_prints_a_table_and_fails_on_bad_input(tmp_path, capsys):
    from joint_limits_qp.cli import main
    code = main(['sim', 'faults', '--out', str(tmp_path), '--case', 'jump',
                 '--method', 'viability'])
    out = capsys.readouterr().out
    assert code == 0
    lines = out.splitlines()
    assert lines[0].split()[:4] == ['case', 'method', 'start', 'max']
    assert lines[2].split()[:3] == ['jump', 'viability', 'viable']
    assert (tmp_path / 'faults.json').is_file()
    assert main(['sim', 'faults', '--out', str(tmp_path), '--case', 'nope']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and "unknown fault case 'nope'" in err
    assert main(['sim', 'faults', '--out', str(tmp_path), '--method', 'viability:q']) == 2
    assert 'KEY=NUMBER' in capsys.readouterr().err
    assert main(['sim', 'faults', '--out', str(tmp_path), '--method', 'invariance:p=0.5']) == 2
    assert 'p must be >= 1' in capsys.readouterr().err


def test_warning_kinds_drop_the_numbers_only():
    from joint_limits_qp.sim.faults import parse_method, warning_kind
    assert warning_kind("goal ignored: frame 'tool0' is not 'base_link'") == (
        "goal ignored: frame 'tool0' is not 'base_link'")
    assert warning_kind('no valid joint state for 0.102 s (> 0.1): stopping') == (
        'no valid joint state for # s (> #): stopping')
    assert parse_method('invariance:p=1') == ('invariance', {'p': 1.0})
    assert parse_method('viability') == ('viability', {})


def test_with_the_trajectory_interface_the_wire_faults_are_played_on_not_held(tmp_path):
    # The same dropped and late commands as plans: the fake joint_trajectory_controller plays
    # the last plan on, so the hardware neither holds nor jumps (the position interface above:
    # steps over dq_max dt in both cases).
    from joint_limits_qp.sim.faults import run_faults
    report = run_faults(methods=(('viability', {}),), cases=('commands_dropped', 'late_ticks'),
                        out=tmp_path, command_interface='trajectory')
    assert report['command_interface'] == 'trajectory'
    for r in report['results']:
        view = r['driver_view']
        assert view['steps_over'] == 0 and view['worst_step_ratio'] <= 1.0, r['case']
        assert r['max_violation_rad'] <= 1e-6 and r['recovered'] and r['passed']
