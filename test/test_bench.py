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

"""``bench``: a smoke run with tiny counts (the JSON schema, the table, the plot), and the parts.

These are not timed tests: no assertion is made on a duration. The numbers the command prints
are checked for shape and consistency only (percentiles in order, targets evaluated).
"""

import json
import math
import os
import platform
import sys
from types import SimpleNamespace

from bound_oracle import invariance_position_bounds, position_bounds_within_step, viability_bounds
from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp import cli
from joint_limits_qp.bench import peers, stats
from joint_limits_qp.bench.machine import one_line
from joint_limits_qp.bench.runner import evaluate_targets, SCHEMA, TARGETS
from joint_limits_qp.bench.workload import joint_state_message
from joint_limits_qp.interfaces.messages import joint_state_from_msg
from joint_limits_qp.interfaces.state import JointStateSample
from joint_limits_qp.limits import JointLimits, make, prioritized_bounds
from joint_limits_qp.limits.base import fit_margins, mirrored, prioritized_mirrored
import numpy as np
import pytest

DIST_KEYS = {'count', 'p50_us', 'p99_us', 'p999_us', 'max_us', 'mean_us'}


def check_dist(dist, count=None):
    assert set(dist) == DIST_KEYS
    assert dist['count'] > 0
    if count is not None:
        assert dist['count'] == count
    assert 0.0 < dist['p50_us'] <= dist['p99_us'] <= dist['p999_us'] <= dist['max_us']


@pytest.fixture(scope='module')
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('bench')
    argv = ['bench', '--out', str(out), '--quick', '--steps', '150', '--growth-steps', '40',
            '--sizes', '1,6,12', '--chains', '7', '--skip', 'tsid']
    assert cli.main(argv) == 0
    return out, json.loads((out / 'bench.json').read_text())


def test_quick_run_writes_json_and_plot(quick_run, capsys):
    out, result = quick_run
    assert result['schema'] == SCHEMA
    assert result['quick'] is True and result['steps'] == 150
    png = (out / 'bench.png').read_bytes()
    assert png.startswith(b'\x89PNG') and len(png) > 10_000


def test_machine_is_described(quick_run):
    machine = quick_run[1]['machine']
    for key in ('cpu', 'cores', 'python', 'numpy', 'pinocchio', 'proxsuite', 'environment',
                'load_average_start', 'load_average_end'):
        assert key in machine, key
    assert machine['cpu'] and machine['numpy'] == np.__version__
    assert 'OPENBLAS_CORETYPE' in machine['environment']


def test_ur5e_section(quick_run):
    ur5e = quick_run[1]['ur5e']
    check_dist(ur5e['loop']['step'], 150)
    check_dist(ur5e['loop']['step_cpu'], 150)
    for key in ('joint_state_from_msg', 'bounds', 'RobotModel.kinematics', 'BoxQP.solve',
                'CartesianController.solve', 'cartesian_step'):
        check_dist(ur5e['parts'][key], 150)
    for key in ('pinocchio_kinematics', 'proxsuite_update_solve'):
        check_dist(ur5e['library'][key], 150)
    library = ur5e['library']
    assert library['floor_p50_us'] == pytest.approx(
        library['pinocchio_kinematics']['p50_us'] + library['proxsuite_update_solve']['p50_us'])
    assert set(ur5e['bounds']) == {'naive', 'psap', 'cbf', 'invariance', 'viability',
                                   'viability_jerk'}
    for dist in ur5e['bounds'].values():
        check_dist(dist, 150)
    # The parts were timed on the states the loop used: its bounds are reproduced exactly.
    assert ur5e['replay_inputs_max_bound_difference'] == 0.0


def test_growth_section(quick_run):
    growth = quick_run[1]['growth']
    entries = list(growth['bounds'].values()) + [growth['joint_space_qp'], growth['clip']]
    for entry in entries:
        assert entry['n'] == [1, 6, 12]
        assert len(entry['p50_us']) == 3 and all(v > 0 for v in entry['p50_us'])
        assert math.isfinite(entry['exponent']) and math.isfinite(entry['exponent_largest'])
    # proxsuite solves the box QP (28) to the closed form's solution.
    assert max(growth['qp_vs_clip_max_abs_difference']) < 1e-6
    robots = growth['cartesian']['robots']
    assert [r['robot'] for r in robots] == ['ur5e', 'chain7']
    assert [r['n'] for r in robots] == [6, 7]
    for robot in robots:
        check_dist(robot['cartesian_step'])
        check_dist(robot['loop_step'])


def test_throughput_section(quick_run):
    through = quick_run[1]['throughput']
    sim = through['simulator']
    assert sim['goals'] == ['pick'] and sim['goals_reached'] == 1
    assert sim['real_time_factor'] == pytest.approx(sim['simulated_s'] / sim['wall_s'])
    replay = through['replay']
    assert replay['messages'] > sim['ticks'] and replay['messages_per_s'] > 0
    assert replay['steps'] == sim['ticks']


def test_peers_section(quick_run):
    section = quick_run[1]['peers']
    ours = section['ours']
    assert ours['goals_reached'] == ours['goals_sent'] == 1
    report = ours['limits_report']
    # Our loop keeps every limit (the invariance bounds with p = 2, at 500 Hz).
    assert report['position_excursion_rad'] <= 1e-6
    assert report['velocity_excursion_rad_s'] <= 1e-9
    assert report['acceleration_excursion_rad_s2'] <= 1e-9
    pink = section['pink']
    if 'skipped' in pink:
        assert 'pink' in pink['skipped']
    else:
        check_dist(pink['step'])
        assert set(pink['limits_report']) == set(report)
        assert 'pink_velocity_limits_only' in section
    assert section['clipping']['n'] == [1, 6, 12]


def test_targets_are_evaluated(quick_run, capsys):
    targets = quick_run[1]['targets']
    assert [t['key'] for t in targets] == [t[0] for t in TARGETS]
    for target in targets:
        if target['key'] == 'bounds_100_p50':   # n = 100 was not in this run's sizes
            assert target['value'] is None and target['met'] is None
        else:
            assert target['value'] > 0 and isinstance(target['met'], bool)


def test_table_is_printed(tmp_path, capsys):
    argv = ['bench', '--out', str(tmp_path), '--steps', '30', '--growth-steps', '20',
            '--sizes', '2', '--skip', 'chains', '--skip', 'sim', '--skip', 'pink',
            '--skip', 'tsid', '--skip', 'growth', '--skip', 'hostile']
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert 'control-loop step' in text and 'targets (docs/bench.md)' in text
    result = json.loads((tmp_path / 'bench.json').read_text())
    # The table names the machine the JSON describes, and that is this one.
    machine = result['machine']
    assert f'machine: {one_line(machine)}' in text.splitlines()
    assert machine['cpu'] and machine['cores'] == os.cpu_count()
    assert machine['python'] == platform.python_version()
    assert machine['numpy'] == np.__version__
    assert 'growth' in result and 'bounds' not in result['growth']   # only the Cartesian
    assert result['throughput'] == {}


def test_distribution_percentiles():
    dist = stats.Distribution.of(np.arange(1, 1001) * 1000)   # 1 ... 1000 us
    assert dist.count == 1000 and dist.max == 1000.0
    assert dist.p50 == pytest.approx(500.5)
    assert dist.p99 == pytest.approx(990.01)
    assert stats.Distribution.of([]).count == 0


def test_exponent_of_a_power_law():
    sizes = [1, 6, 12, 30, 100]
    exponent = stats.fit_exponent(sizes, [3.0 * n ** 1.5 for n in sizes])
    assert exponent.overall == pytest.approx(1.5) and exponent.largest == pytest.approx(1.5)
    flat = stats.fit_exponent(sizes, [10.0 + 0.01 * n for n in sizes])
    assert flat.overall < 0.1


def test_time_calls_cycles_inputs_in_order():
    seen = []
    samples = stats.time_calls(seen.append, [(1,), (2,), (3,)], steps=5, warmup=0)
    assert seen == [1, 2, 3, 1, 2] and samples.shape == (5,) and (samples > 0).all()


def test_message_object_is_what_the_conversion_takes():
    sample = JointStateSample(12.25, ('b', 'a'), np.array([0.5, -1.0]), np.array([0.1, 0.2]))
    converted = joint_state_from_msg(joint_state_message(sample))
    assert converted.names == ('b', 'a') and converted.stamp == pytest.approx(12.25)
    np.testing.assert_array_equal(converted.position, sample.position)
    np.testing.assert_array_equal(converted.velocity, sample.velocity)


def test_limits_report_measures_excursions_and_chattering():
    limits = JointLimits(q_min=-1.0, q_max=1.0, dq_max=2.0, ddq_max=10.0, names=['j'])
    q = np.array([[0.0], [0.5], [1.25], [0.9]])
    dq = np.array([[0.0], [2.5], [-1.0], [-2.0]])
    ddq = np.array([[0.0], [4.0], [-12.0], [4.0]])
    report = peers.limits_report(q, dq, ddq, limits, dt=0.5)
    assert report['position_excursion_rad'] == pytest.approx(0.25)
    assert report['velocity_excursion_rad_s'] == pytest.approx(0.5)
    assert report['acceleration_excursion_rad_s2'] == pytest.approx(2.0)
    assert report['chattering_index'] == pytest.approx(4.0 + 16.0 + 16.0)
    assert report['chattering_per_s'] == pytest.approx(36.0 / 2.0)
    inside = peers.limits_report(q * 0.5, dq * 0.5, ddq * 0.5, limits, dt=0.5)
    assert inside['position_excursion_rad'] == inside['velocity_excursion_rad_s'] == 0.0


def test_tsid_without_an_environment_is_skipped_or_fails_clearly(tmp_path):
    limits = JointLimits(q_min=-1.0, q_max=1.0, dq_max=2.0, ddq_max=10.0)
    states = np.zeros((3, 1))
    skipped = peers.run_tsid(None, states, states, limits, 0.002, 'robot.urdf', None)
    assert 'skipped' in skipped
    missing = str(tmp_path / 'no-such-python')
    failed = peers.run_tsid(missing, states, states, limits, 0.002, 'robot.urdf', None)
    assert 'failed' in failed and 'no-such-python' in failed['failed']


def test_pink_missing_is_skipped_with_a_note(monkeypatch):
    monkeypatch.setitem(sys.modules, 'pink', None)
    outcome = peers.run_pink(SimpleNamespace(), SimpleNamespace(), 10)
    assert 'skipped' in outcome and 'requirements-bench.txt' in outcome['skipped']


def test_bad_sizes_are_refused(capsys):
    with pytest.raises(SystemExit):
        cli.main(['bench', '--sizes', '0,6'])
    assert 'sizes must be >= 1' in capsys.readouterr().err


def test_evaluate_targets_without_sections():
    targets = evaluate_targets({})
    assert all(t['value'] is None and t['met'] is None for t in targets)


# -- the hot-path optimisations made with the benchmarks keep the bounds bit for bit ----------

@st.composite
def limits_and_states(draw):
    n = draw(st.integers(1, 7))
    floats = st.floats(0.05, 5.0)
    q_max = np.array(draw(st.lists(floats, min_size=n, max_size=n)))
    q_min = -np.array(draw(st.lists(floats, min_size=n, max_size=n)))
    dq_max = np.array(draw(st.lists(floats, min_size=n, max_size=n)))
    ddq_max = 5.0 * np.array(draw(st.lists(floats, min_size=n, max_size=n)))
    limits = JointLimits(q_min=q_min, q_max=q_max, dq_max=dq_max, ddq_max=ddq_max,
                         dq_min=-0.7 * dq_max, ddq_min=-1.3 * ddq_max)
    # Inside, at and beyond the limits, moving either way at up to twice the speed limit.
    q = np.array(draw(st.lists(st.floats(-1.2, 1.2), min_size=n, max_size=n)))
    q = np.where(q >= 0.0, q * q_max, -q * q_min)
    dq = 2.0 * dq_max * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n)))
    # Periods the limits fit (viability and invariance p = 1 refuse the others).
    max_dt = fit_margins(limits, 0.001)[1]
    periods = [dt for dt in (0.001, 0.002, 0.01, 0.032) if dt <= max_dt] or [0.5 * max_dt]
    dt = draw(st.sampled_from(periods))
    return limits, q, dq, dt


def _velocity_box(limits, dq, dt):
    step = np.full(limits.n, 1.0 / dt) * dq
    return limits.dq_min / dt - step, limits.dq_max / dt - step


@settings(max_examples=300, deadline=None)
@given(limits_and_states(), st.sampled_from([1.0, 2.0, 3.5]))
def test_invariance_class_equals_the_oracle(case, p):
    limits, q, dq, dt = case
    lower, upper = make('invariance', limits, dt, p=p).bounds(q, dq)
    pos_low, pos_high = invariance_position_bounds(q, dq, limits.q_min, limits.q_max,
                                                   limits.ddq_min, limits.ddq_max, p * dt)
    if p != 1.0:     # (26) over the real step too
        step = dt * dq
        pos_high = np.minimum(pos_high, 2.0 / (dt * dt) * (limits.q_max - q - step))
        pos_low = np.maximum(pos_low, 2.0 / (dt * dt) * (limits.q_min - q - step))
    expected = prioritized_bounds((limits.ddq_min, limits.ddq_max),
                                  _velocity_box(limits, dq, dt), (pos_low, pos_high))
    np.testing.assert_array_equal(lower, expected.lower)
    np.testing.assert_array_equal(upper, expected.upper)


@settings(max_examples=300, deadline=None)
@given(limits_and_states())
def test_viability_class_equals_the_oracle(case):
    limits, q, dq, dt = case
    lower, upper = make('viability', limits, dt).bounds(q, dq)
    in_low, in_high = position_bounds_within_step(q, dq, limits.q_min, limits.q_max, dt)
    via_low, via_high = viability_bounds(q, dq, limits.q_min, limits.q_max, limits.ddq_min,
                                         limits.ddq_max, dt)
    expected = prioritized_bounds(
        (limits.ddq_min, limits.ddq_max), _velocity_box(limits, dq, dt),
        (np.maximum(in_low, via_low), np.minimum(in_high, via_high)))
    # The oracle stops within the step with dq / -dt, the class with dq * (1 / dt):
    # the two may differ in the last bit.
    np.testing.assert_allclose(lower, expected.lower, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(upper, expected.upper, rtol=1e-15, atol=0.0)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-50.0, 50.0)] * 4), min_size=1, max_size=6))
def test_prioritized_mirrored_equals_prioritized_bounds(values):
    vel_low, vel_high, pos_low, pos_high = (np.array(v) for v in zip(*values, strict=True))
    vel_low, vel_high = np.minimum(vel_low, vel_high), np.maximum(vel_low, vel_high)
    acc = (np.full(len(values), -20.0), np.full(len(values), 30.0))
    got = prioritized_mirrored(acc, mirrored(acc[1], acc[0]), mirrored(acc[0], acc[1]),
                               mirrored(vel_high, vel_low), mirrored(pos_high, pos_low))
    expected = prioritized_bounds(acc, (vel_low, vel_high), (pos_low, pos_high))
    np.testing.assert_array_equal(got.lower, expected.lower)
    np.testing.assert_array_equal(got.upper, expected.upper)


def test_the_hostile_section_replays_every_scenario(tmp_path, capsys):
    """``--only hostile``: each scenario timed, with what the loop counted; nothing else run."""
    from joint_limits_qp.bench.hostile import scenarios
    argv = ['bench', '--out', str(tmp_path), '--steps', '300', '--only', 'hostile']
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    result = json.loads((tmp_path / 'bench.json').read_text())
    assert 'ur5e' not in result and 'growth' not in result
    section = result['hostile']
    from joint_limits_qp.motion.model import RobotModel
    names = set(scenarios(RobotModel.from_urdf(), [], 300))
    assert names < set(section)
    for name in names:
        entry = section[name]
        assert entry['count'] > 0 and entry['max_us'] >= entry['p50_us'] > 0
        assert entry['non_finite_commands'] == 0
        assert entry['step_ratio'] <= 1.0 + 1e-6
        assert entry['second_difference_ratio'] <= 1.0 + 1e-6
        assert name in text
    assert section['joint_at_1e155_rad']['states_refused'] > 0
    assert section['cartesian_qp_at_1e6']['max_iterations'] <= (
        section['cartesian_qp_at_1e6']['iteration_cap'])
    assert section['worst_step_us'] == max(section[n]['max_us'] for n in names)
