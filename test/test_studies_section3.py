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

"""The Section 3 study: the paper's headline numbers, the JSON and the figures."""

import argparse
import json
import subprocess
import sys
from types import SimpleNamespace

from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.studies import section3
import numpy as np
import pytest

HEADLINE = ('psap_p100', 'cbf_a15', 'invariance_p1', 'invariance_p2')
REQUIRED = ('violation_rad', 'rms_error_rad', 'max_abs_velocity', 'max_abs_acceleration',
            'acceleration_total_variation')


@pytest.fixture(scope='module')
def paper_setup():
    """The paper's full setup: 10 s at 1 ms, proxsuite, for the cases the paper reports."""
    return section3.run_study(HEADLINE + ('psap_p200',))


def test_psap_p100_exceeds_by_the_papers_0_021(paper_setup):
    # The paper prints 0.021 rad, i.e. three decimals: any value in [0.0205, 0.0215] is it.
    # (A semi-implicit Euler instead of (1)-(2) would give 0.0199: the tolerance is not loose
    # enough to hide a different integration.)
    violation = paper_setup['psap_p100'].metrics['violation_rad']
    assert abs(violation - 0.021) <= 5e-4
    # It is the first approach to the upper limit that overshoots most.
    assert paper_setup['psap_p100'].metrics['violation_upper_rad'] == violation


@pytest.mark.parametrize('key', ['cbf_a15', 'invariance_p2'])
def test_cbf_15_and_invariance_p2_stay_within_1e4(paper_setup, key):
    assert paper_setup[key].metrics['violation_rad'] <= 1e-4


def test_invariance_p1_chatters_and_p2_does_not(paper_setup):
    p1 = paper_setup['invariance_p1'].metrics['acceleration_total_variation']
    p2 = paper_setup['invariance_p2'].metrics['acceleration_total_variation']
    assert p1 > section3.CHATTER_TV > p2
    assert p1 > 50.0 * p2
    # p = 1 keeps the limit exactly; p = 2 pays for its smoothness with microradians.
    assert paper_setup['invariance_p1'].metrics['violation_rad'] <= 1e-9


def test_tracking_is_best_with_invariance_then_cbf_then_psap(paper_setup):
    rms = [paper_setup[key].metrics['rms_error_rad']
           for key in ('invariance_p2', 'cbf_a15', 'psap_p100')]
    assert rms[0] < rms[1] < rms[2]


def test_velocity_and_acceleration_limits_always_hold(paper_setup):
    for result in paper_setup.values():
        assert result.metrics['max_abs_velocity'] <= 3.14 + 1e-9
        assert result.metrics['max_abs_acceleration'] <= 20.0 + 1e-9


def test_proxsuite_solved_eq_28_exactly(paper_setup):
    for result in paper_setup.values():
        assert result.metrics['qp_max_deviation'] <= 1e-8
        assert result.metrics['qp_mean_iterations'] < 20


def test_psap_overshoot_grows_again_beyond_p_100(paper_setup):
    # Our explanation of the difference from the paper's "larger p, smaller oscillations":
    # with the acceleration limit inactive, (9) is a spring-damper of stiffness 2 / (p dt)^2,
    # damping 2 / (p dt) (damping ratio 1 / sqrt(2) for any p) whose overshoot scales with
    # p dt; below p ~ 100 the acceleration limit saturates and the overshoot grows instead.
    # Fewer, slower oscillations with p, but the largest excursion is smallest near p = 100.
    p100 = paper_setup['psap_p100'].metrics
    p200 = paper_setup['psap_p200'].metrics
    assert 1.6 < p200['violation_rad'] / p100['violation_rad'] < 2.4
    assert p200['excursions'] < p100['excursions']


def test_comparison_agrees_with_the_paper(paper_setup):
    checks = section3.comparison(paper_setup)
    assert len(checks) == 5
    assert all(check['agrees'] for check in checks), checks


def test_proxsuite_and_the_closed_form_give_the_same_run():
    qp = section3.run_case('cbf', {'alpha': 30.0}, duration=2.0)
    clip = section3.run_case('cbf', {'alpha': 30.0}, duration=2.0, solver='clip')
    np.testing.assert_allclose(qp.trajectory.q, clip.trajectory.q, atol=1e-9)
    np.testing.assert_allclose(qp.trajectory.ddq[1:], clip.trajectory.ddq[1:], atol=1e-7)
    assert clip.metrics['qp_max_deviation'] == 0.0


def test_run_case_trajectory():
    result = section3.run_case(section3.CASE_BY_KEY['viability'], duration=0.5)
    traj = result.trajectory
    assert traj.t.shape == traj.q.shape == traj.ddq.shape == (501,)
    assert traj.q[0] == 0.0 and traj.dq[0] == 0.0 and np.isnan(traj.ddq[0])
    np.testing.assert_allclose(traj.q_ref[1:], 3.0 * np.sin(traj.t[1:]))
    # The bounds of step k hold the acceleration of step k, and (1)-(2) connect the states.
    assert np.all(traj.lower[1:] <= traj.ddq[1:] + 1e-9)
    assert np.all(traj.ddq[1:] <= traj.upper[1:] + 1e-9)
    np.testing.assert_allclose(traj.dq[1:], traj.dq[:-1] + 0.001 * traj.ddq[1:], atol=1e-12)
    assert result.case.key == 'viability'


def test_metrics_by_hand():
    t = np.arange(5) * 0.001
    nan = np.nan
    traj = section3.Trajectory(
        t=t, q=np.array([0.0, 2.0, 2.1, 2.05, -0.4]), dq=np.array([0.0, 1.0, -3.5, 0.0, 0.0]),
        ddq=np.array([nan, 1.0, -2.0, 3.0, 3.0]), q_ref=np.array([nan, 2.0, 3.0, 2.0, 0.0]),
        lower=np.full(5, nan), upper=np.full(5, nan), highest=np.array([nan, 2, 2.2, 2.1, 0]),
        lowest=np.array([nan, 0.0, 2.0, -0.5, -0.4]), qp_deviation=np.full(5, nan),
        qp_iterations=np.zeros(5, dtype=int))
    m = section3.metrics(traj)
    assert m['violation_upper_rad'] == pytest.approx(0.01)
    assert m['violation_lower_rad'] == pytest.approx(0.09)
    assert m['violation_rad'] == pytest.approx(0.09)
    assert m['violation_in_step_rad'] == pytest.approx(0.19)
    assert m['excursions'] == 2
    # Errors against the clipped reference (2, 2.09, 2, 0): 0, 0.01, 0.05, -0.4.
    assert m['rms_error_rad'] == pytest.approx(np.sqrt((0.01 ** 2 + 0.05 ** 2 + 0.16) / 4))
    assert m['max_abs_velocity'] == 3.5 and m['max_abs_acceleration'] == 3.0
    assert m['acceleration_total_variation'] == pytest.approx(3.0 + 5.0 + 0.0)
    # From rest: ddq 0 -> 1 -> -2 -> 3 -> 3, the largest change 5 in 1 ms.
    assert m['max_abs_jerk'] == pytest.approx(5000.0)
    assert m['qp_max_deviation'] == 0.0


def test_bad_arguments_raise():
    with pytest.raises(InvalidParameterError, match="solver must be 'proxsuite' or 'clip'"):
        section3.run_case('psap', {'p': 100}, solver='osqp')
    with pytest.raises(InvalidParameterError, match='duration must be a positive number'):
        section3.run_case('psap', {'p': 100}, duration=-1.0)
    with pytest.raises(InvalidParameterError, match="unknown case 'psap_p7'"):
        section3.select_cases(['psap_p100', 'psap_p7'])
    with pytest.raises(InvalidParameterError, match='p must be >= 1, got 0.5'):
        section3.run_case('psap', {'p': 0.5}, duration=0.1)


def run_command(*argv):
    parser = argparse.ArgumentParser()
    section3.add_arguments(parser)
    return section3.run(parser.parse_args(list(argv)))


def test_command_writes_the_json_the_table_and_the_figures(tmp_path, capsys):
    # All cases, shortened to 1.5 s (the headline numbers above use the full 10 s).
    assert run_command('--out', str(tmp_path), '--duration', '1.5') == 0
    data = json.loads((tmp_path / 'section3.json').read_text())
    assert set(data) >= {'setup', 'cases', 'paper', 'comparison', 'runtime_s', 'figures'}
    assert list(data['cases']) == [case.key for case in section3.CASES]
    assert {'psap_p1', 'psap_p10', 'psap_p50', 'psap_p100', 'psap_p200', 'cbf_a5', 'cbf_a10',
            'cbf_a15', 'cbf_a30', 'cbf_a50', 'invariance_p1', 'invariance_p2', 'viability',
            'naive', 'viability_jerk_j500', 'viability_jerk_j2000',
            'viability_jerk_j10000'} == set(data['cases'])
    for key, case in data['cases'].items():
        for name in REQUIRED:
            assert isinstance(case[name], float) and np.isfinite(case[name]), (key, name)
        assert case['violation_rad'] >= 0.0
    assert data['setup']['duration_s'] == 1.5 and data['setup']['steps'] == 1500
    assert data['paper']['psap_p100']['violation_rad'] == 0.021
    for check in data['comparison']:
        assert set(check) == {'claim', 'paper', 'ours', 'agrees'}
    names = ['fig1a_psap.png', 'fig1b_cbf.png', 'fig1c_invariance.png', 'fig1d_tracking.png',
             'fig1e_jerk.png']
    assert data['figures'] == names
    for name in names:
        content = (tmp_path / name).read_bytes()
        assert content[:8] == b'\x89PNG\r\n\x1a\n' and len(content) > 20000, name
    table = (tmp_path / 'section3.md').read_text()
    assert '| psap_p100 |' in table and '| paper says |' in table
    out = capsys.readouterr()
    assert '| case |' in out.out
    assert out.err.count('section3 [') == len(section3.CASES)      # progress, one per case


def test_command_subset_without_figures(tmp_path):
    assert run_command('--out', str(tmp_path), '--duration', '0.2', '--cases',
                       'naive,psap_p100', '--no-figures', '--solver', 'clip') == 0
    data = json.loads((tmp_path / 'section3.json').read_text())
    assert list(data['cases']) == ['psap_p100', 'naive']
    assert data['figures'] == [] and not list(tmp_path.glob('*.png'))


def test_documented_command_line(tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'joint_limits_qp', 'reproduce', 'section3', '--out',
         str(tmp_path), '--duration', '0.3', '--cases', 'psap_p100', '--no-figures'],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'psap_p100' in json.loads((tmp_path / 'section3.json').read_text())['cases']
    bad = subprocess.run(
        [sys.executable, '-m', 'joint_limits_qp', 'reproduce', 'section3', '--out',
         str(tmp_path), '--cases', 'psap_p7'], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "unknown case 'psap_p7'" in bad.stderr


@pytest.fixture(scope='module')
def jerk_cases():
    """The jerk-limited cases, the full 10 s (eq. (28) in closed form: it is the QP's)."""
    return {key: section3.run_case(section3.CASE_BY_KEY[key], solver='clip')
            for key in ('viability_jerk_j500', 'viability_jerk_j2000', 'viability_jerk_j10000')}


@pytest.mark.parametrize('key', ['viability_jerk_j500', 'viability_jerk_j2000',
                                 'viability_jerk_j10000'])
def test_jerk_limited_viability_keeps_the_limits_and_the_jerk(jerk_cases, key):
    result = jerk_cases[key]
    m = result.metrics
    assert m['violation_rad'] == 0.0 and m['violation_in_step_rad'] == 0.0
    ddq = result.trajectory.ddq[1:]
    jerk = np.abs(np.diff(np.concatenate([[0.0], ddq]))) / section3.DT
    assert jerk.max() <= result.case.dddq_max * (1.0 + 1e-9)
    assert m['max_abs_jerk'] == pytest.approx(jerk.max())
    # The target: no chattering (viability: ~170,000 rad/s^2).
    assert m['acceleration_total_variation'] < 1000.0


@pytest.mark.parametrize('counts, marks', [
    ((14, 24, 18, 12, 8), (True, False)),    # the paper's setup: p = 1 does not ring
    ((30, 24, 18, 12, 8), (True, True)),
    ((14, 24, 18, 20, 8), (False, False)),
])
def test_fewer_oscillations_marked_only_where_the_counts_fall(counts, marks):
    keys = ('psap_p1', 'psap_p10', 'psap_p50', 'psap_p100', 'psap_p200')
    results = {key: SimpleNamespace(metrics={'excursions': count, 'rms_error_rad': 0.1 * i,
                                             'violation_rad': 0.02})
               for i, (key, count) in enumerate(zip(keys, counts, strict=True))}
    rows = {row['claim']: row for row in section3.comparison(results)}
    claim = 'PSAP: larger p, fewer oscillations beyond the limits'
    assert rows[f'{claim} (p = 10 to 200)']['agrees'] is marks[0]
    assert rows[f'{claim} (p = 1 to 10)']['agrees'] is marks[1]
    assert rows[f'{claim} (p = 1 to 10)']['ours'] == f'{counts[0]}, {counts[1]} excursions'


@pytest.mark.parametrize('key', ['viability_jerk_j2000', 'viability_jerk_j10000'])
def test_jerk_limited_viability_tracks_within_10_percent_of_invariance(paper_setup, jerk_cases,
                                                                       key):
    # The target at 2,000 and 10,000 rad/s^3; at 500 rad/s^3 the error is 28 % larger (the
    # acceleration takes 80 ms from one limit to the other): docs/jerk_viability.md.
    invariance = paper_setup['invariance_p2'].metrics['rms_error_rad']
    assert jerk_cases[key].metrics['rms_error_rad'] <= 1.1 * invariance


def test_fig_1e_needs_a_jerk_limited_case(tmp_path):
    results = section3.run_study(['invariance_p2', 'viability_jerk_j2000'], duration=1.2,
                                 solver='clip')
    written = section3.figures(results, tmp_path)
    assert [p.rsplit('/', 1)[-1] for p in written] == [
        'fig1c_invariance.png', 'fig1d_tracking.png', 'fig1e_jerk.png']
    assert len((tmp_path / 'fig1e_jerk.png').read_bytes()) > 20000
    (tmp_path / 'none').mkdir()
    without = section3.figures({'invariance_p2': results['invariance_p2']}, tmp_path / 'none')
    assert without and not any('fig1e' in p for p in without)
