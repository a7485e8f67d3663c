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

"""The simulated pick-and-place of Section 4: the summary's guarantees, outputs, failure modes."""

import argparse
import json
from pathlib import Path

from joint_limits_qp.config import load_config
from joint_limits_qp.sim import pick_and_place
from joint_limits_qp.sim.pick_and_place import run_pick_and_place
import pytest

CONFIG = load_config()
JOINT_FIELDS = {'q_min', 'q_max', 'max_violation_rad', 'closest_to_upper_rad',
                'closest_to_lower_rad', 'max_abs_velocity', 'max_abs_acceleration',
                'max_abs_jerk', 'max_jerk_over_limit'}
LIFT, ELBOW = 'shoulder_lift_joint', 'elbow_joint'


@pytest.fixture(scope='module')
def default_run(tmp_path_factory):
    """The command as a user runs it (invariance, p = 2), with the bag and the figure."""
    out = tmp_path_factory.mktemp('pick_and_place')
    parser = argparse.ArgumentParser()
    pick_and_place.add_arguments(parser)
    assert pick_and_place.run(parser.parse_args(['--out', str(out)])) == 0
    return out, json.loads((out / 'summary.json').read_text())


@pytest.fixture(scope='module')
def runs():
    """The other runs, in memory only (no bag): faster."""
    return {
        'viability': run_pick_and_place(method='viability', figure=False)[0],
        'viability_jerk': run_pick_and_place(method='viability_jerk', figure=False)[0],
        'naive': run_pick_and_place(method='naive', figure=False)[0],
        'ignored': run_pick_and_place(ignore_task_limits=True, figure=False)[0],
    }


def worst_violation(summary):
    return max(joint['max_violation_rad'] for joint in summary['joints'].values())


def test_outputs_exist(default_run):
    out, _ = default_run
    assert (out / 'pick_and_place.mcap').stat().st_size > 10_000
    png = (out / 'pick_and_place.png').read_bytes()
    assert png.startswith(b'\x89PNG') and len(png) > 20_000


def test_summary_fields(default_run):
    _, summary = default_run
    for key in ('method', 'goals_reached', 'goals_total', 'joints', 'goals', 'step_time_us'):
        assert key in summary
    assert summary['method'] == 'invariance' and summary['method_parameters'] == {'p': 2.0}
    assert list(summary['joints']) == list(CONFIG.joint_names)
    for name, joint in summary['joints'].items():
        assert set(joint) == JOINT_FIELDS, name
        i = CONFIG.joint_names.index(name)
        assert joint['q_min'] == CONFIG.limits.q_min[i]
        assert joint['q_max'] == CONFIG.limits.q_max[i]
        assert joint['max_abs_velocity'] <= CONFIG.limits.dq_max[i] + 1e-9
        assert joint['max_abs_acceleration'] <= CONFIG.limits.ddq_max[i] + 1e-9
    assert set(summary['step_time_us']) == {'p50', 'p99', 'max'}
    assert [g['name'] for g in summary['goals']] == ['pick', 'intermediate', 'place', 'home']


def test_invariance_reaches_every_goal_and_the_upper_limits(default_run):
    _, summary = default_run
    assert summary['goals_reached'] == summary['goals_total'] == 4
    for goal in summary['goals']:
        assert goal['reached']
        assert goal['position_error_m'] <= CONFIG.position_tolerance
        assert goal['orientation_error_rad'] <= CONFIG.orientation_tolerance
    # Joints 2 and 3 reach their conservative upper limits, as in Fig. 3.
    for name in (LIFT, ELBOW):
        assert summary['joints'][name]['closest_to_upper_rad'] < 1e-4, name


def test_invariance_holds_the_limits_to_a_micro_radian(default_run):
    """PSAP-aided invariance (p = 2), the default: within 1e-6 rad at every step.

    Before (26) was also applied over the real step (limits/invariance.py) this run passed the
    elbow's limit by 2.5e-6 rad (ddq_max dt^2 / 8).
    """
    _, summary = default_run
    assert worst_violation(summary) <= 1e-6


def test_viability_holds_the_limits_and_reaches_every_goal(runs):
    summary = runs['viability']
    assert worst_violation(summary) <= 1e-6
    assert summary['goals_reached'] == summary['goals_total'] == 4
    for name in (LIFT, ELBOW):
        assert summary['joints'][name]['closest_to_upper_rad'] < 1e-4, name


def test_jerk_limited_viability_keeps_the_jerk_limit_and_reaches_every_goal(default_run, runs):
    summary = runs['viability_jerk']
    assert summary['method'] == 'viability_jerk'
    assert worst_violation(summary) == 0.0
    assert summary['goals_reached'] == summary['goals_total'] == 4
    for i, (name, joint) in enumerate(summary['joints'].items()):
        assert joint['max_abs_jerk'] <= CONFIG.limits.dddq_max[i] * (1.0 + 1e-9), name
        assert joint['max_jerk_over_limit'] <= 1.0 + 1e-9, name
    # The limit binds (the goal switches and the braking at q_max ask for more) ...
    assert summary['joints'][LIFT]['max_jerk_over_limit'] > 0.99
    # ... where invariance, which ignores it, goes far beyond it.
    _, invariance = default_run
    assert invariance['joints'][LIFT]['max_jerk_over_limit'] > 5.0


def test_naive_bounds_overshoot(runs):
    """The failure of Section 2: (3)-(5) cannot stop a joint arriving at speed in one step."""
    summary = runs['naive']
    assert summary['joints'][ELBOW]['max_violation_rad'] > 1e-3
    assert summary['joints'][LIFT]['max_violation_rad'] > 1e-3


def test_ignoring_the_task_limits_would_exceed_them(runs):
    """Only the robot's limits enforced: the same task passes the task limits by far."""
    summary = runs['ignored']
    assert summary['limits_enforced'] == 'robot'
    assert summary['goals_reached'] == 4
    assert summary['joints'][LIFT]['max_violation_rad'] > 0.1
    assert summary['joints'][ELBOW]['max_violation_rad'] > 0.2


def test_the_summary_reports_the_timing(default_run):
    """Timing is reported, not asserted (a shared machine is no clock: see bench)."""
    _, summary = default_run
    assert summary['simulated_time_s'] > 15.0
    assert summary['real_time_factor'] > 0.0
    times = summary['step_time_us']
    assert 0.0 < times['p50'] <= times['p99'] <= times['max']


def test_the_bag_holds_every_tick(default_run):
    rosbags = pytest.importorskip('rosbags.highlevel')
    from rosbags.typesys import get_typestore, Stores
    out, summary = default_run
    steps = round(summary['simulated_time_s'] / CONFIG.dt)
    with rosbags.AnyReader([Path(out / 'pick_and_place.mcap')],
                           default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        goals = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            [c for c in reader.connections if c.topic == '/controller/goal_pose'])]
    assert counts['/joint_states'] == counts['/forward_position_controller/commands'] == steps
    assert counts['/controller/bounds'] == steps
    assert counts['/controller/goal_pose'] == 4 and 0 < counts['/diagnostics'] < steps
    assert types['/joint_states'] == 'sensor_msgs/msg/JointState'
    assert types['/diagnostics'] == 'diagnostic_msgs/msg/DiagnosticArray'
    assert [g.header.frame_id for g in goals] == ['base_link'] * 4
    assert goals[0].pose.position.z == pytest.approx(-0.35)


def test_measurement_noise_does_not_reach_the_command(runs):
    """The bounds use the integrated command, not the noisy measurement.

    With 0.5 mrad of position noise (below the re-synchronisation threshold) the command
    differs from the noise-free run only by the first measurement's noise, from which the
    integrated command starts, and the limits hold as without noise.
    """
    _, clean, _ = run_pick_and_place(method='viability', figure=False)
    summary, noisy, _ = run_pick_and_place(
        method='viability', figure=False, overrides=['fake_hardware:noise_std=0.0005'])
    assert summary['goals_reached'] == 4
    assert 'error' not in noisy.status
    offset = noisy.q[0] - clean.q[0]
    assert 0.0 < abs(offset).max() < 0.003
    assert abs(noisy.q - clean.q).max() < 0.005
    assert worst_violation(summary) <= 1e-6


def test_simulator_refuses_mismatched_hardware():
    from joint_limits_qp.control_loop import ControlLoop
    from joint_limits_qp.errors import InvalidParameterError
    from joint_limits_qp.harness.fake_hardware import FakeHardware
    from joint_limits_qp.sim.closed_loop import Simulator
    loop = ControlLoop.from_config(CONFIG)
    names = CONFIG.joint_names
    with pytest.raises(InvalidParameterError, match='dt'):
        Simulator(loop, FakeHardware(names, [0.0] * 6, 0.008))
    with pytest.raises(InvalidParameterError, match='joints'):
        Simulator(loop, FakeHardware(tuple(reversed(names)), [0.0] * 6, CONFIG.dt))


def test_the_driver_sees_no_step_or_acceleration_over_the_limits(default_run, runs):
    """The driver's view: steps within dq_max dt, second differences within ddq_max dt^2.

    Every 2 ms position the fake hardware applied, against the task's limits (relative
    tolerance 1e-6); the acceleration limit is reached (the joints brake at it).
    """
    _, summary = default_run
    for label, run in (('invariance', summary), ('viability', runs['viability'])):
        view = run['driver_view']
        assert view['tolerance'] == 1e-6
        assert view['samples'] == round(run['simulated_time_s'] / CONFIG.dt) + 1, label
        assert view['steps_over'] == 0 and view['second_differences_over'] == 0, label
        assert view['non_finite'] == 0 and view['worst_step_ratio'] <= 1.0 + 1e-6, label
        assert 0.5 < view['worst_second_difference_ratio'] <= 1.0 + 1e-6, label


def _simulator():
    from joint_limits_qp.config import load_fake_hardware_config
    from joint_limits_qp.control_loop import ControlLoop
    from joint_limits_qp.harness.fake_hardware import FakeHardware
    from joint_limits_qp.sim.closed_loop import Simulator
    return Simulator(ControlLoop.from_config(CONFIG),
                     FakeHardware.from_config(load_fake_hardware_config(), limits=CONFIG.limits))


def test_the_simulator_sequences_goals_as_the_node_does(default_run):
    """The GoalSequence's outcomes: accepted (tracking seen), reached and settled in order."""
    _, summary = default_run
    goals = summary['goals']
    assert [g['name'] for g in goals] == ['pick', 'intermediate', 'place', 'home']
    settle = 0.2
    for previous, goal in zip(goals, goals[1:], strict=False):
        # The next goal goes with the step after the previous one stayed reached settle_time.
        assert goal['sent_s'] - previous['reached_s'] == pytest.approx(settle + CONFIG.dt,
                                                                       abs=1.5 * CONFIG.dt)


def test_a_goal_the_loop_refuses_ends_the_simulated_sequence_as_the_node_does():
    from joint_limits_qp.interfaces.state import PoseGoal
    simulator = _simulator()
    far = PoseGoal(0.0, 'base_link', [3.0, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0])   # out of reach
    near = PoseGoal(0.0, 'base_link', [0.4919, 0.1333, 0.4879],
                    [0.7071067811865476, -0.7071067811865476, 0.0, 0.0])
    outcomes = simulator.run_goals([far, near], timeout=30.0, settle_time=0.2,
                                   names=['far', 'near'], accept_timeout=0.1)
    assert [o.name for o in outcomes] == ['far']      # the sequence stopped: near not sent
    assert 'not accepted within 0.1 s' in outcomes[0].failure
    assert not outcomes[0].reached and outcomes[0].accepted is None
    assert simulator.t == pytest.approx(0.1 + CONFIG.dt, abs=1.5 * CONFIG.dt)


def test_a_goal_not_reached_in_time_is_given_up_for_the_next_in_the_simulator():
    # The next goal is sent while the loop still tracks the one given up: the loop takes it
    # (a new ``tracking``), so it counts as accepted at its send time.
    from joint_limits_qp.config import load_task_config
    from joint_limits_qp.interfaces.state import PoseGoal
    task = load_task_config()
    goals = [PoseGoal(0.0, task.frame_id, w.position, w.quaternion_xyzw)
             for w in task.waypoints[:2]]
    simulator = _simulator()
    outcomes = simulator.run_goals(goals, timeout=0.5, names=['pick', 'intermediate'])
    assert [o.failure for o in outcomes] == ['not reached within 0.5 s'] * 2
    assert outcomes[1].sent == pytest.approx(0.5, abs=1e-9)
    assert outcomes[1].accepted == pytest.approx(0.5, abs=1.5 * CONFIG.dt)
    assert simulator.t == pytest.approx(1.0, abs=1e-9)


def test_a_goal_refused_while_tracking_another_is_not_reported_reached():
    # pick is given up after 6 s (it takes ~8 s) and the next goal, out of reach, is sent
    # while the loop still tracks pick: the loop refuses it and tracks on, so the status
    # stays ``tracking``; it must not count as accepted, nor as reached when pick is.
    from joint_limits_qp.config import load_task_config
    from joint_limits_qp.interfaces.state import PoseGoal
    task = load_task_config()
    pick = PoseGoal(0.0, task.frame_id, task.waypoints[0].position,
                    task.waypoints[0].quaternion_xyzw)
    far = PoseGoal(0.0, task.frame_id, [5.0, 5.0, 5.0], [0.0, 1.0, 0.0, 0.0])
    simulator = _simulator()
    outcomes = simulator.run_goals([pick, far], timeout=6.0, names=['pick', 'far'],
                                   accept_timeout=0.1)
    assert [o.name for o in outcomes] == ['pick', 'far']
    assert outcomes[0].failure == 'not reached within 6 s'
    assert not outcomes[1].reached and outcomes[1].accepted is None
    assert 'not accepted within 0.1 s' in outcomes[1].failure
    assert simulator.loop.goal_active        # still on its way to pick


def test_run_sequence_refuses_a_sequence_that_waits_for_a_ready_status():
    from joint_limits_qp.config import load_task_config
    from joint_limits_qp.errors import InvalidParameterError
    from joint_limits_qp.harness.goal_sequence import GoalSequence
    task = load_task_config()
    with pytest.raises(InvalidParameterError, match='wait_for_ready=False'):
        _simulator().run_sequence(GoalSequence(task.waypoints, task.frame_id, 2.0, 30.0, 0.2))
