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

"""The Appendix study (Fig. 4): where (35)/(36) dominate Algorithm 4, and how often."""

import argparse
import json
import subprocess
import sys

from bound_oracle import stopping_bounds
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.motion.integration import extreme_in_step
from joint_limits_qp.studies import appendix
import numpy as np
import pytest

LIMITS = appendix.paper_limits()


@pytest.fixture(scope='module')
def study():
    return appendix.run_study(samples=400_000, resolution=300)


def test_dominated_states_grow_with_dt(study):
    counts = [row['dominated'] for row in study['dt']]
    assert [row['dt_ms'] for row in study['dt']] == [1, 2, 4, 8, 16, 32]
    assert all(a <= b for a, b in zip(counts, counts[1:], strict=False))
    assert counts[-1] > counts[-2] > 0
    # The region's area grows as dt^3: a factor 8 per doubling.
    areas = np.array([row['region_area_viable'] for row in study['dt']])
    np.testing.assert_allclose(areas[1:] / areas[:-1], 8.0, rtol=0.05)


def test_region_is_the_in_step_peak_set_of_the_viable_boundary(study):
    # Inside the viable set the dominated states are exactly those whose peak falls inside
    # the step, 2 (q_M - q) < dt dq (so dq < |ddq_m| dt), between the viability boundary
    # q_M - q = dq^2 / (2 |ddq_m|) and that line: an area of |ddq_m|^2 dt^3 / 12 per limit.
    for row in study['dt']:
        dt = row['dt_ms'] * 1e-3
        assert row['region_area_viable'] == pytest.approx(2 * 400.0 * dt ** 3 / 12, rel=0.02)


def test_counts_match_the_area_of_the_region(study):
    # Poisson: the sampled count is the expected one within a few standard deviations.
    for row in study['dt']:
        expected = row['expected_dominated']
        assert abs(row['dominated'] - expected) <= 4.0 * np.sqrt(expected) + 3.0, row


def test_in_the_viable_set_only_35_matters(study):
    # (36) is the end-of-step position, which Algorithm 4's root already keeps for viable
    # states; the Appendix's addition that matters there is (35), the peak inside the step.
    # Algorithm 4 with (26), as InvarianceBounds implements it, therefore gives the same count.
    for row in study['dt']:
        assert row['by_36'] == 0
        assert row['by_35'] == row['dominated']
        assert row['dominated_vs_invariance_with_26'] == row['dominated']
        assert row['dominated_upper'] + row['dominated_lower'] == row['dominated']


@pytest.mark.parametrize('dt', [0.004, 0.032])
def test_dominated_exactly_where_algorithm_4_lets_the_position_cross_inside_the_step(dt):
    # Independent of (35)/(36): take Algorithm 4's largest admissible acceleration and look
    # at the highest position within the step, eq. (33).
    q, dq, dominated, viable, _ = appendix.region_grid(LIMITS, dt, 'upper', 300)
    q, dq, dominated = q.ravel(), dq.ravel(), dominated.ravel()
    inside = q <= 2.09
    _, upper = stopping_bounds(q, dq, -0.31, 2.09, -20.0, 20.0, dt)
    ddq = np.minimum(upper, 20.0)
    highest, _ = extreme_in_step(q, dq, ddq, dt)
    crosses = highest > 2.09 + 1e-12
    agree = (crosses == dominated)[inside]
    assert agree.mean() > 0.999          # a few cells on the boundary may round either way
    assert np.any(dominated & inside & viable.ravel())


def test_the_region_is_self_similar():
    # In units of |ddq| dt^2 and |ddq| dt the region does not depend on dt.
    *_, small, _, _ = appendix.region_grid(LIMITS, 0.002, 'upper', 200)
    *_, large, _, _ = appendix.region_grid(LIMITS, 0.032, 'upper', 200)
    assert np.mean(small != large) < 0.005


def test_lower_limit_mirrors_the_upper(study):
    for row in study['dt'][3:]:
        upper, lower = row['dominated_upper'], row['dominated_lower']
        assert abs(upper - lower) <= 4.0 * np.sqrt(upper + lower) + 3.0


def test_viable_area_closed_form():
    q, dq = appendix.sample_viable(LIMITS, 200_000, seed=1)
    box = 2.4 * 6.28
    assert appendix.viable_area(LIMITS) == pytest.approx(box * q.shape[0] / 200_000, rel=0.01)


def test_bad_arguments_raise():
    with pytest.raises(InvalidParameterError, match="reference must be 'algorithm4'"):
        appendix.dominance(np.zeros(1), np.zeros(1), LIMITS, 0.001, reference='psap')
    with pytest.raises(InvalidParameterError, match="side must be 'upper' or 'lower'"):
        appendix.region_grid(LIMITS, 0.001, side='left')


def test_command_writes_json_and_figures(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    appendix.add_arguments(parser)
    assert appendix.run(parser.parse_args(['--out', str(tmp_path), '--samples', '20000'])) == 0
    data = json.loads((tmp_path / 'appendix.json').read_text())
    assert set(data) >= {'setup', 'dt', 'figures', 'runtime_s'}
    assert data['setup']['samples_drawn'] == 20000
    assert 0 < data['setup']['viable_samples'] <= 20000
    for row in data['dt']:
        assert set(row) >= {'dt_ms', 'dominated', 'by_35', 'by_36', 'fraction',
                            'expected_dominated', 'region_area_viable'}
    assert data['figures'] == ['fig4a_regions.png', 'fig4b_counts.png']
    for name in data['figures']:
        content = (tmp_path / name).read_bytes()
        assert content[:8] == b'\x89PNG\r\n\x1a\n' and len(content) > 20000, name
    assert 'dominated' in capsys.readouterr().out
    with pytest.raises(InvalidParameterError, match='--samples must be positive'):
        appendix.run(parser.parse_args(['--out', str(tmp_path), '--samples', '0']))


def test_documented_command_line(tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'joint_limits_qp', 'reproduce', 'appendix', '--out',
         str(tmp_path), '--samples', '2000', '--no-figures'],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert len(json.loads((tmp_path / 'appendix.json').read_text())['dt']) == 6
