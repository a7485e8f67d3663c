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

"""The row QP leaves rows out soundly: against the QP with every row, on warm-started sequences.

Every row, sent or not, holds to the solver's tolerance or its overrun is reported as slack;
the rows the box implies to the last bit, the 0-iteration warm starts of one-sided rows, and
solvers reused across row sets of one size are the cases aimed at.
"""

from hypothesis import event, example, given, settings
from hypothesis import strategies as st
from joint_limits_qp.motion.qp import RowQP, SLACK_TOLERANCE
import numpy as np
import pytest
from qp_reference import soft_qp_with_every_row

RHO, EPSILON = 1e4, 1.0


def all_rows(H, g, lower, upper, C, row_lower, row_upper, active):
    """The soft QP with every active row (fresh solver, tight tolerances): status, x."""
    status, x, _ = soft_qp_with_every_row(H, g, lower, upper, C, row_lower, row_upper, active,
                                          rho=RHO, eps=EPSILON)
    return status, x


def overrun(x, C, row_lower, row_upper, active):
    """Each active row's violation at ``x`` (0 where it holds or is inactive)."""
    values = C.dot(x)
    with np.errstate(invalid='ignore'):
        over = np.maximum(np.maximum(values - row_upper, row_lower - values), 0.0)
    return np.where(active, over, 0.0)


def objective(x, H, g, C, row_lower, row_upper, active):
    """The soft QP's cost at ``x`` with the least slacks ``x`` needs."""
    sigma = overrun(x, C, row_lower, row_upper, active)
    return 0.5 * x.dot(H).dot(x) + g.dot(x) + RHO * sigma.sum() + 0.5 * EPSILON * sigma.dot(sigma)


def check_against_all_rows(solution, problem, two_sided):
    H, g, lower, upper, C, row_lower, row_upper, active = problem
    row_lower = np.where(two_sided, row_lower, -np.inf)      # an upper-only row's l is ignored
    if not solution.solved:
        # Reported (the controller brakes instead); the soft QP at its iteration cap with a
        # slack in use or a row within ~1e-12 of tight is proxsuite's, with or without the
        # rows left out (test_a_needed_slack_with_large_rows_is_solved_within_the_caps).
        assert solution.status == 'PROXQP_MAX_ITER_REACHED', solution.status
        return False
    status, reference = all_rows(H, g, lower, upper, C, row_lower, row_upper, active)
    if status != 'PROXQP_SOLVED':
        return False          # the reference did not converge either (100000 iterations)
    x = solution.x
    assert np.all(x >= lower - 1e-9) and np.all(x <= upper + 1e-9)
    # Every row, sent or left out: met to the tolerance, or its overrun is the reported slack.
    tolerance = 1e-9 * (1.0 + np.abs(C).sum(axis=1))
    over = overrun(x, C, row_lower, row_upper, active)
    assert np.all(over <= solution.slack + tolerance), (over, solution.slack, solution.rows_sent)
    assert np.all(solution.slack[~active] == 0.0)
    assert solution.slack_used == int(np.count_nonzero(solution.slack > SLACK_TOLERANCE))
    assert solution.slack_used >= int(np.count_nonzero(over > 1e-6))
    # As good as the QP with every row (the optimum is unique: H and the slacks' curvature > 0).
    mine = objective(x, H, g, C, row_lower, row_upper, active)
    best = objective(reference, H, g, C, row_lower, row_upper, active)
    assert mine <= best + 1e-6 * (1.0 + abs(best)), (mine, best, x, reference)
    np.testing.assert_allclose(x, reference, atol=1e-5)
    return True


# -- found by review --------------------------------------------------------------------------

@pytest.mark.parametrize('hard_first', [True, False])
@pytest.mark.parametrize('two_sided', [True, False])
def test_a_one_sided_row_released_with_the_same_gradient_is_solved_again(hard_first, two_sided):
    # Found by review: x <= 0 binds (multiplier 1), then x <= 2 with the same H and g.
    # proxsuite kept x = 0 in 0 iterations, and the check of 0-iteration solves passed it: with
    # the row's other side -inf its scale was inf, so no multiplier of a one-sided row (a wall,
    # a collision pair, any row of the soft QP) was checked. x stayed 0 for every later solve
    # of the same g: an arm at rest against a wall that moved away stays at rest.
    qp = RowQP(1, 1, two_sided=[two_sided], hard_first=hard_first)
    H, g = np.eye(1), np.array([-1.0])
    lower, upper, C = np.array([-5.0]), np.array([5.0]), np.ones((1, 1))
    no_lower = np.array([-np.inf])
    assert qp.solve(H, g, lower, upper, C, no_lower, np.array([0.0])).x[0] == pytest.approx(
        0.0, abs=1e-9)
    for row_upper, expected in ((2.0, 1.0), (2.0, 1.0), (0.5, 0.5), (0.0, 0.0), (1.0, 1.0),
                                (3.0, 1.0)):
        solution = qp.solve(H, g, lower, upper, C, no_lower, np.array([row_upper]))
        assert solution.solved and solution.rows_sent == 1
        assert solution.x[0] == pytest.approx(expected, abs=1e-8), (row_upper, solution)


def test_the_same_in_six_joints_with_a_slack_in_use():
    # The soft QP's rows are one-sided too ([C, -I] z <= u): a row beyond the box uses its
    # slack, then the other row is released with H and g unchanged.
    rng = np.random.default_rng(3)
    n = 6
    A = rng.normal(size=(n, n))
    H = A.dot(A.T) + np.eye(n)
    target = rng.uniform(-1.0, 1.0, n)
    g = -H.dot(target)
    lower, upper = np.full(n, -10.0), np.full(n, 10.0)
    C = np.vstack((rng.normal(size=n), np.eye(n)[0]))
    beyond = -np.abs(C[1]).sum() * 10.0 - 1.0            # x0 <= beyond: the box wins
    qp = RowQP(n, 2, two_sided=[False, False])
    no_lower = np.full(2, -np.inf)
    tight = np.array([C[0].dot(target) - 1.0, beyond])
    first = qp.solve(H, g, lower, upper, C, no_lower, tight)
    assert first.solved and first.slack_used == 1
    released = np.array([C[0].dot(target) + 5.0, beyond])
    solution = qp.solve(H, g, lower, upper, C, no_lower, released)
    active = np.ones(2, bool)
    assert check_against_all_rows(
        solution, (H, g, lower, upper, C, no_lower, released, active), np.zeros(2, bool))


def test_a_row_implied_to_the_last_bit_holds_to_the_box_tolerance():
    # Reviewed, not a bug: a row tight at the corner the solution sits in is left out as
    # implied, and proxsuite meets the box only to eps_abs (x = upper + 1e-11), so the row is
    # overrun by up to |C_i|_1 eps_abs (2.5e-10 for |C_ij| ~ 30) where, sent, it holds to
    # eps_abs. The controller clips x into the box, after which the row holds to rounding.
    # Sending such rows is worse: a row outside the corner by 1e-12, sent, ended the soft QP
    # at its iteration cap. Rounding of the extremes (~n ulp of sum |C_ij| |b_j|) exceeds
    # eps_abs only for boxes of ~1e6.
    rng = np.random.default_rng(1)
    n = 6
    for _ in range(100):
        A = rng.normal(size=(n, n))
        H = A.dot(A.T) + 0.1 * np.eye(n)
        lower, upper = -rng.uniform(1.0, 10.0, n), rng.uniform(1.0, 10.0, n)
        C = rng.normal(0.0, 30.0, (1, n))
        corner = np.where(C[0] > 0.0, upper, lower)
        g = -H.dot(3.0 * corner)                              # the optimum beyond the corner
        u = C.dot(corner)
        solution = RowQP(n, 1, two_sided=[False]).solve(H, g, lower, upper, C,
                                                         np.array([-np.inf]), u)
        assert solution.solved
        assert C.dot(solution.x)[0] - u[0] <= 2e-11 * np.abs(C).sum()
        clipped = np.clip(solution.x, lower, upper)
        assert C.dot(clipped)[0] - u[0] <= 1e-13 * (1.0 + np.abs(C).dot(np.abs(corner)))


# -- the property -----------------------------------------------------------------------------

def pools(seed, n, m):
    """Two of each input, so that a sequence repeats H, g, the box or C bit for bit."""
    rng = np.random.default_rng(seed)
    Hs = [np.eye(n)]
    A = rng.normal(size=(n, n))
    Hs.append(A.dot(A.T) + np.eye(n))
    gs = [rng.normal(0.0, 10.0, n) for _ in range(2)]
    boxes = []
    for _ in range(2):
        lower, upper = -rng.uniform(0.5, 5.0, n), rng.uniform(0.5, 5.0, n)
        boxes.append((lower, upper))
    Cs = [rng.normal(0.0, 1.0, (m, n)) for _ in range(2)]
    return rng, Hs, gs, boxes, Cs


#: How a row's side is drawn: relative to the extreme of C_i x over the box on that side.
SIDES = ('free', 'extreme', 'just_inside', 'just_outside', 'inside', 'beyond', 'same',
         'released', 'zero')

step = st.tuples(st.integers(0, 1), st.integers(0, 1), st.integers(0, 1), st.integers(0, 1),
                 st.lists(st.tuples(st.sampled_from(SIDES), st.sampled_from(SIDES),
                                    st.booleans()), min_size=3, max_size=3))


def side(kind, extreme, centre, sign, rng, previous):
    """A bound for the side whose extreme over the box is ``extreme`` (``sign``: +1 upper)."""
    scale = 1.0 + abs(extreme)
    if kind == 'free':
        return sign * np.inf
    if kind == 'zero':                                  # a wall touched at rest: C x <= 0
        return 0.0
    if kind == 'extreme':
        return extreme
    if kind == 'just_inside':
        return extreme - sign * 1e-12 * scale     # binding to within 1e-12
    if kind == 'just_outside':
        return extreme + sign * 1e-12 * scale
    if kind == 'inside':
        return centre + sign * rng.uniform(0.0, 0.5) * abs(extreme - centre)
    if kind == 'beyond':
        return centre - sign * rng.uniform(0.1, 2.0) * (1.0 + abs(extreme - centre))
    if kind == 'released' and np.isfinite(previous):   # the last step's, loosened
        return previous + sign * 0.5 * abs(extreme - centre)
    return previous                                     # 'same': the last step's, bit for bit


AT_REST = {'seed': 0, 'n': 1, 'm': 1, 'two_sided': [False] * 3, 'at_rest': True, 'steps': [
    (0, 0, 0, 0, [('zero', 'free', True)] + [('free', 'free', False)] * 2),
    (0, 0, 0, 0, [('released', 'free', True)] + [('free', 'free', False)] * 2)]}


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 3), m=st.integers(1, 3),
       two_sided=st.lists(st.booleans(), min_size=3, max_size=3), hard_first=st.booleans(),
       steps=st.lists(step, min_size=1, max_size=6), at_rest=st.booleans())
@example(hard_first=False, **AT_REST)     # found with 3000 examples: a stale 0-iteration solve
@example(hard_first=True, **AT_REST)
def test_leaving_rows_out_is_the_qp_with_every_row(seed, n, m, two_sided, hard_first, steps,
                                                   at_rest):
    # at_rest: H, g, the box and C the same every step, only the sides and the active mask
    # change (an arm at rest while a wall moves).
    rng, Hs, gs, boxes, Cs = pools(seed, n, m)
    two_sided = np.array(two_sided[:m])
    qp = RowQP(n, m, two_sided=two_sided, hard_first=hard_first)
    row_lower, row_upper = np.full(m, -np.inf), np.full(m, np.inf)
    for h, k, b, c, kinds in steps:
        if at_rest:
            h = k = b = c = 0
        H, g, (lower, upper), C = Hs[h], gs[k], boxes[b], Cs[c]
        highest = np.maximum(C, 0.0).dot(upper) + np.minimum(C, 0.0).dot(lower)
        lowest = np.maximum(C, 0.0).dot(lower) + np.minimum(C, 0.0).dot(upper)
        centre = C.dot(0.5 * (lower + upper))
        active = np.array([kinds[i][2] for i in range(m)])
        new_upper, new_lower = row_upper.copy(), row_lower.copy()
        for i in range(m):
            up_kind, low_kind, _ = kinds[i]
            new_upper[i] = side(up_kind, highest[i], centre[i], 1.0, rng, row_upper[i])
            new_lower[i] = side(low_kind, lowest[i], centre[i], -1.0, rng, row_lower[i])
            if not two_sided[i]:
                new_lower[i] = -np.inf
            elif new_lower[i] > new_upper[i]:
                new_lower[i], new_upper[i] = new_upper[i], new_lower[i]
        row_lower, row_upper = new_lower, new_upper
        solution = qp.solve(H, g, lower, upper, C, row_lower, row_upper, active)
        checked = check_against_all_rows(
            solution, (H, g, lower, upper, C, row_lower, row_upper, active), two_sided)
        event('checked' if checked else 'not solved')


def needed_slack_problems(seed, count, scale):
    """Single rows the box misses by 0.1 (the slack is needed), ``|C_ij| ~ scale``."""
    rng = np.random.default_rng(seed)
    n = 6
    for _ in range(count):
        A = rng.normal(size=(n, n))
        H = A.dot(A.T) + np.eye(n)
        g = rng.normal(0.0, 10.0, n)
        lower, upper = -rng.uniform(1.0, 5.0, n), rng.uniform(1.0, 5.0, n)
        C = rng.normal(0.0, scale, (1, n))
        highest = np.maximum(C, 0.0).dot(upper) + np.minimum(C, 0.0).dot(lower)
        yield H, g, lower, upper, -C, np.array([-np.inf]), -(highest + 0.1), np.ones(1, bool)


@pytest.mark.parametrize('scale, allowed', [(10.0, 0), (30.0, 3)])
def test_a_needed_slack_with_large_rows_is_solved_within_the_caps(scale, allowed):
    """A row the box misses by 0.1, ``|C_ij| ~ 10`` (a torque row), the controller's caps.

    Found by review (an expected failure until the soft QP's tolerance and proximal parameter
    were fixed; not caused by leaving rows out): with a slack in use the multipliers are
    ~``rho |C_ij|`` (1e5-1e6), the dual residual's rounding was above ``eps_abs`` and the
    multipliers took more than 10 outer iterations to grow from ``mu_in = 1e-3``: 33 of these
    40 (307 of 400 over seeds 0-9) ended at the cap, the step braked and the slack was not
    counted. With ``SOFT_EPS_REL`` and ``SOFT_MU_IN``: none of 200 here at ``|C_ij| ~ 10``
    (0 of 400 over seeds 0-9); at ``|C_ij| ~ 30`` a few still do (3 of these 200; 398 of 400
    before, 1 of 400 after over seeds 0-9), hence the rate. Each solved one is checked
    against the QP with every row where that reference converges (all but 1 of 200 at 10,
    5 at 30): the box wins, the slack is the least overrun in the row's units (0.1 or more: where a
    ``|C_ij|`` is small ``rho |C_ij|`` may not hold that joint at its bound) and counted.
    """
    failed = total = checked = 0
    for seed in range(5):
        for problem in needed_slack_problems(seed, 40, scale):
            qp = RowQP(6, 1, two_sided=[False], max_iter=10, max_iter_in=10)
            solution = qp.solve(*problem)
            total += 1
            if not solution.solved:
                failed += 1
                assert solution.status == 'PROXQP_MAX_ITER_REACHED', solution.status
                continue
            assert solution.slack_used == 1 and solution.slack[0] >= 0.1 - 1e-9
            checked += check_against_all_rows(solution, problem, np.zeros(1, bool))
    assert failed <= allowed, f'{failed} of {total} at the iteration cap'
    assert checked >= total - failed - 10, f'only {checked} checked against the reference'
