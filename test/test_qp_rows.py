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

"""The row QP: general rows, one slack each, the box always hard; warm-started and reused."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.motion.qp import BoxQP, RowQP, SLACK_TOLERANCE
import numpy as np
import proxsuite
import pytest
from qp_reference import soft_qp_with_every_row


def hard_reference(H, g, lower, upper, C, row_lower, row_upper):
    """The same QP with the rows hard (a fresh proxsuite solver, tight tolerances)."""
    n, m = C.shape[1], C.shape[0]
    qp = proxsuite.proxqp.dense.QP(n, 0, m, True)
    qp.settings.eps_abs = 1e-12
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 10000
    qp.init(H, g, None, None, C, row_lower, row_upper, lower, upper)
    qp.solve()
    return qp.results.info.status.name, np.array(qp.results.x)


def random_problem(rng, n, m):
    A = rng.normal(size=(n, n))
    H = A @ A.T + 0.1 * np.eye(n)
    g = rng.normal(0.0, 10.0, n)
    lower = -rng.uniform(1.0, 10.0, n)
    upper = rng.uniform(1.0, 10.0, n)
    C = rng.normal(size=(m, n))
    # Rows through a point inside the box: the hard problem is feasible.
    inside = rng.uniform(0.5 * lower, 0.5 * upper)
    centre = C @ inside
    row_lower = centre - rng.uniform(0.0, 2.0, m)
    row_upper = centre + rng.uniform(0.0, 2.0, m)
    row_lower[rng.random(m) < 0.3] = -np.inf
    return H, g, lower, upper, C, row_lower, row_upper


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_feasible_rows_are_met_without_slack_and_match_the_hard_qp(seed):
    rng = np.random.default_rng(seed)
    n, m = 6, 3
    qp = RowQP(n, m)     # one solver for the whole sequence, warm-started
    for _ in range(300):
        problem = random_problem(rng, n, m)
        solution = qp.solve(*problem)
        assert solution.solved, solution.status
        status, exact = hard_reference(*problem)
        assert status == 'PROXQP_SOLVED'
        np.testing.assert_allclose(solution.x, exact, atol=1e-6)
        assert solution.slack_used == 0, solution.slack
        _, _, lower, upper, C, row_lower, row_upper = problem
        values = C @ solution.x
        assert np.all(values <= row_upper + 1e-8) and np.all(values >= row_lower - 1e-8)
        assert np.all(solution.x >= lower - 1e-10) and np.all(solution.x <= upper + 1e-10)


def test_without_active_rows_it_is_the_box_qp():
    rng = np.random.default_rng(4)
    n = 6
    rows, box = RowQP(n, 2), BoxQP(n)
    for _ in range(200):
        H, g, lower, upper, C, _, _ = random_problem(rng, n, 2)
        far = np.full(2, 1e6)
        solution = rows.solve(H, g, lower, upper, C, -far, far)
        reference = box.solve(H, g, lower, upper)
        np.testing.assert_allclose(solution.x, reference.x, atol=1e-8)
        assert solution.slack_used == 0 and reference.slack is None


def test_a_row_the_box_cannot_meet_uses_its_slack_and_the_box_wins():
    qp = RowQP(2, 2, two_sided=[True, False])
    H, g = np.eye(2), np.zeros(2)
    lower, upper = np.array([-5.0, -5.0]), np.array([5.0, 5.0])
    # x0 >= 8 is beyond the box; x0 + x1 <= 1 can be met.
    C = np.array([[1.0, 0.0], [1.0, 1.0]])
    solution = qp.solve(H, g, lower, upper, C, np.array([8.0, -np.inf]), np.array([np.inf, 1.0]))
    assert solution.solved
    assert solution.x[0] == pytest.approx(5.0, abs=1e-9)      # the box wins
    assert solution.slack[0] == pytest.approx(3.0, abs=1e-7)   # the least violation
    assert solution.slack[1] <= SLACK_TOLERANCE
    assert solution.x.sum() <= 1.0 + 1e-8
    assert solution.slack_used == 1
    # Feasible again: the slack is released at once (the next solve is warm-started).
    again = qp.solve(H, g, lower, upper, C, np.array([4.0, -np.inf]), np.array([np.inf, 1.0]))
    assert again.slack_used == 0 and again.x[0] == pytest.approx(4.0, abs=1e-8)


@settings(max_examples=400, deadline=None)
@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0), st.floats(0.1, 10.0))
def test_one_variable_closed_form(target, row_upper, box):
    # min (x - target)^2 / 2 s.t. |x| <= box, x <= row_upper (soft): the box is hard, the row
    # holds wherever the box allows it, and the slack is exactly the overrun it cannot avoid.
    qp = RowQP(1, 1, two_sided=[False])
    solution = qp.solve(np.eye(1), np.array([-target]), np.array([-box]), np.array([box]),
                        np.ones((1, 1)), np.array([-np.inf]), np.array([row_upper]))
    assert solution.solved
    x = float(solution.x[0])
    expected = min(max(min(target, max(row_upper, -box)), -box), box)
    assert x == pytest.approx(expected, abs=1e-7)
    overrun = max(0.0, -box - row_upper)
    assert float(solution.slack[0]) == pytest.approx(overrun, abs=1e-7)
    if overrun > 1e-6:
        assert solution.slack_used == 1
    elif overrun == 0.0:
        assert solution.slack_used == 0


@pytest.mark.parametrize('bad', ['nan_C', 'nan_u', 'upper_minus_inf', 'lower_plus_inf',
                                 'crossed', 'nan_g'])
def test_non_finite_rows_are_refused_and_the_next_solve_is_cold(bad):
    qp = RowQP(2, 1)
    H, g = np.eye(2), np.array([-1.0, 0.0])
    box = np.array([5.0, 5.0])
    C, low, up = np.array([[1.0, 1.0]]), np.array([-1.0]), np.array([1.0])
    assert qp.solve(H, g, -box, box, C, low, up).solved
    C2, l2, u2, g2 = C.copy(), low.copy(), up.copy(), g.copy()
    if bad == 'nan_C':
        C2[0, 0] = np.nan
    elif bad == 'nan_u':
        u2[0] = np.nan
    elif bad == 'upper_minus_inf':
        u2[0] = -np.inf
    elif bad == 'lower_plus_inf':
        l2[0] = np.inf
    elif bad == 'crossed':
        l2[0] = 2.0
    else:
        g2[0] = np.nan
    refused = qp.solve(H, g2, -box, box, C2, l2, u2)
    assert refused.status == RowQP.NON_FINITE_INPUT and not refused.solved
    assert np.isnan(refused.x).all()
    after = qp.solve(H, g, -box, box, C, low, up)
    assert after.solved and after.x == pytest.approx([1.0, 0.0], abs=1e-8)


def test_capped_solves_report_it_and_the_next_starts_cold():
    rng = np.random.default_rng(7)
    qp = RowQP(6, 3, max_iter=1, max_iter_in=1)
    statuses = [qp.solve(*random_problem(rng, 6, 3)).status for _ in range(20)]
    assert 'PROXQP_MAX_ITER_REACHED' in statuses
    assert qp.max_iterations == 2 * (1 + 1)      # the hard attempt's and the soft QP's
    assert all(qp.solve(*random_problem(rng, 6, 3)).iterations <= qp.max_iterations
               for _ in range(20))


@pytest.mark.parametrize('hard_first', [True, False])
def test_upper_only_rows_ignore_their_lower_side_and_use_fewer_rows(hard_first):
    both = RowQP(2, 1, hard_first=hard_first)
    upper_only = RowQP(2, 1, two_sided=[False], hard_first=hard_first)
    H, box = np.eye(2), np.array([5.0, 5.0])
    C = np.array([[1.0, 0.0]])
    # Towards x0 = -3: the two-sided row's lower side 0.9 binds, the upper-only row's is ignored.
    g = np.array([3.0, 0.0])
    a = both.solve(H, g, -box, box, C, np.array([0.9]), np.array([1.0]))
    b = upper_only.solve(H, g, -box, box, C, np.array([0.9]), np.array([1.0]))
    assert a.x[0] == pytest.approx(0.9, abs=1e-9) and a.rows_sent == 1
    assert b.x[0] == pytest.approx(-3.0, abs=1e-9) and b.rows_sent == 1
    # Towards x0 = +3 both meet the upper side, with one proxsuite row for it.
    a = both.solve(H, -g, -box, box, C, np.array([-np.inf]), np.array([1.0]))
    b = upper_only.solve(H, -g, -box, box, C, np.array([0.9]), np.array([1.0]))
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    assert b.x[0] == pytest.approx(1.0, abs=1e-9)
    if not hard_first:
        assert set(both._soft) == {(1, 1, 1), (1, 1, 0)} and set(upper_only._soft) == {(1, 1, 0)}


@pytest.mark.parametrize('kwargs, match', [
    ({'n': 0, 'm': 1}, 'n >= 1'), ({'n': 2, 'm': 0}, 'm >= 1'), ({'n': 2, 'm': True}, 'm >= 1'),
    ({'n': 2, 'm': 1, 'slack_weight': 0.0}, 'slack_weight'),
    ({'n': 2, 'm': 1, 'slack_curvature': float('inf')}, 'slack_curvature'),
    ({'n': 2, 'm': 2, 'two_sided': [True]}, 'two_sided'),
    ({'n': 2, 'm': 1, 'max_iter': 0}, 'max_iter')])
def test_bad_arguments_are_refused_by_name(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        RowQP(**kwargs)


def test_an_active_mask_of_the_wrong_shape_is_refused_and_ints_are_booleans():
    qp = RowQP(2, 2, two_sided=[False, False])
    H, g, box = np.eye(2), np.array([-3.0, 0.0]), np.full(2, 5.0)
    C, low, up = np.eye(2), np.full(2, -np.inf), np.array([1.0, 1.0])
    with pytest.raises(InvalidParameterError, match='active'):
        qp.solve(H, g, -box, box, C, low, up, np.ones(3, bool))
    solution = qp.solve(H, g, -box, box, C, low, up, [0, 1])     # row 0 inactive
    assert solution.x[0] == pytest.approx(3.0, abs=1e-9) and solution.rows_sent == 1
    solution = qp.solve(H, g, -box, box, C, low, up, [1, 0])     # row 0 active
    assert solution.x[0] == pytest.approx(1.0, abs=1e-9) and solution.rows_sent == 1


def test_rows_of_the_wrong_shape_are_refused():
    qp = RowQP(2, 1)
    with pytest.raises(InvalidParameterError, match='expected'):
        qp.solve(np.eye(2), np.zeros(2), -np.ones(2), np.ones(2), np.ones((2, 2)),
                 np.zeros(2), np.ones(2))


@pytest.mark.parametrize('hard_first', [True, False])
@pytest.mark.parametrize('seed', [0, 1])
def test_leaving_rows_out_changes_nothing(seed, hard_first):
    # A warm-started sequence of random problems: some rows inactive (given junk that would
    # bind), some implied by the box, some the box cannot meet (their slack is used), the
    # active set changing every solve; against the QP with every row in it.
    rng = np.random.default_rng(seed)
    n, m = 6, 8
    qp = RowQP(n, m, two_sided=rng.random(m) < 0.5, hard_first=hard_first)
    sent, slacked = set(), 0
    for _ in range(400):
        H, g, lower, upper, C, row_lower, row_upper = random_problem(rng, n, m)
        row_lower[~qp._two_sided] = -np.inf
        active = rng.random(m) < rng.choice([0.0, 0.3, 0.8, 1.0])
        far = rng.random(m) < 0.3            # implied by the box
        reach = np.abs(C) @ np.maximum(-lower, upper)
        row_upper[far] = reach[far] + rng.uniform(0.0, 1.0)
        row_lower[far & qp._two_sided] = -reach[far & qp._two_sided] - 1.0
        beyond = rng.random(m) < 0.1         # the box cannot meet it
        row_upper[beyond] = -reach[beyond] - rng.uniform(0.1, 2.0)
        row_lower[beyond] = -np.inf
        junk = rng.normal(size=(m, n))
        C_sent = np.where(active[:, None], C, junk)
        u_sent = np.where(active, row_upper, -50.0)
        l_sent = np.where(active, row_lower, -np.inf)
        solution = qp.solve(H, g, lower, upper, C_sent, l_sent, u_sent, active)
        status, x, slack = soft_qp_with_every_row(H, g, lower, upper, C, row_lower, row_upper,
                                              active)
        assert solution.solved and status == 'PROXQP_SOLVED', (solution.status, status)
        np.testing.assert_allclose(solution.x, x, atol=1e-8)       # measured: 1.3e-10
        np.testing.assert_allclose(solution.slack, slack, atol=1e-8)
        assert solution.slack_used == int((slack > 1e-6).sum())
        assert np.all(solution.slack[~active] == 0.0)
        assert solution.rows_sent <= int(active.sum())
        sent.add(solution.rows_sent)
        slacked += solution.slack_used > 0
    assert 0 in sent and len(sent) >= 4 and slacked >= 20
    assert bool(qp._hard) == hard_first
