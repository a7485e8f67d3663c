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

"""The proxsuite box QP of eqs. (28)-(29) against its closed form, warm-started and reused."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.motion.qp import (
    BoxQP,
    clip_solution,
    joint_space_reference,
    JointSpaceQP,
    QPSolution,
)
import numpy as np
import pytest

TOL = 1e-9
#: Where the unconstrained optimum lies this close to a bound the QP is degenerate: the
#: duality gap shrinks with the square of the distance to the optimum, so a solver that stops
#: at a gap tolerance eps (1e-10 in BoxQP) has x good to ~eps / distance only, and to
#: ~sqrt(eps) = 1e-5 with the optimum exactly on a bound.
DEGENERATE_MARGIN = 0.1
DEGENERATE_TOL = 5e-5


def check_against_clip(solution, reference, lower, upper):
    """Assert agreement with the closed form: 1e-9, or DEGENERATE_TOL near a bound."""
    assert solution.solved, solution.status
    exact = clip_solution(reference, lower, upper)
    error = np.abs(solution.x - exact)
    margin = np.minimum(np.abs(reference - lower), np.abs(reference - upper))
    fixed = lower == upper
    regular = (margin >= DEGENERATE_MARGIN) | fixed
    assert np.all(error[regular] <= TOL), (error, margin)
    assert np.all(error <= DEGENERATE_TOL), (error, margin)
    # Never outside the box, degenerate or not.
    assert np.all(solution.x >= lower - 1e-10) and np.all(solution.x <= upper + 1e-10)
    return float(error[regular].max(initial=0.0))


def mixed_boxes(rng, n, count):
    """Box QPs that change wildly from one solve to the next: the hard case for a warm start.

    A quarter each: a random reference; one within 1e-12..10 of a bound; one exactly at a
    bound; a fixed acceleration (``lower == upper``).
    """
    for _ in range(count):
        lower = rng.uniform(-20.0, 20.0, n)
        upper = lower + rng.uniform(0.0, 20.0, n)
        kind = rng.integers(4)
        if kind == 0:
            reference = rng.normal(0.0, 50.0, n)
        elif kind == 1:
            bound = np.where(rng.random(n) < 0.5, lower, upper)
            reference = bound + rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-12, 1, n)
        elif kind == 2:
            reference = np.where(rng.random(n) < 0.5, lower, upper)
        else:
            upper = lower.copy()
            reference = rng.normal(0.0, 50.0, n)
        yield reference, lower, upper


@pytest.mark.parametrize('n', [1, 6])
@pytest.mark.parametrize('seed', [0, 1])
def test_reused_warm_started_solver_matches_the_clip(n, seed):
    # One solver object for the whole sequence, warm-started from the previous result: this
    # is how the controller uses it. Without the duality-gap check proxsuite reported
    # PROXQP_SOLVED on such sequences with x up to 0.6 away from the optimum.
    qp = JointSpaceQP(n)
    rng = np.random.default_rng(seed)
    iterations = []
    for reference, lower, upper in mixed_boxes(rng, n, 1500):
        solution = qp.solve(reference, lower, upper)
        check_against_clip(solution, reference, lower, upper)
        iterations.append(solution.iterations)
    # Degenerate problems must not make the solver run to its iteration cap.
    assert max(iterations) < 100


@settings(max_examples=60, deadline=None)
@given(st.lists(
    st.tuples(st.floats(-1e3, 1e3), st.floats(-50.0, 50.0), st.floats(0.0, 50.0)),
    min_size=1, max_size=20))
def test_1dof_sequence_matches_the_closed_form(problems):
    qp = JointSpaceQP(1)
    for reference, lower, width in problems:
        lo = np.array([lower])
        up = np.array([lower + width])
        check_against_clip(qp.solve(np.array([reference]), lo, up), np.array([reference]), lo, up)


@pytest.mark.parametrize('n', [1, 6])
def test_slowly_varying_sequence_like_the_control_loop(n):
    # The Section 3 situation: the reference and the bounds move a little each step, and the
    # upper bound becomes active and inactive again (the reference crosses it smoothly, so
    # only a few steps are near-degenerate). Before the duality-gap check this was 0.05 off.
    qp = JointSpaceQP(n)
    phase = np.arange(n)
    worst = 0.0
    for k in range(3000):
        t = k * 1e-3
        reference = 100.0 * np.sin(5.0 * t + phase)
        lower = np.full(n, -20.0)
        upper = 20.0 - 40.0 * np.maximum(0.0, np.sin(3.0 * t + phase))
        worst = max(worst, check_against_clip(qp.solve(reference, lower, upper), reference,
                                              lower, upper))
    assert worst <= TOL


def test_warm_start_reuses_the_previous_solution():
    qp = BoxQP(3)
    H = np.eye(3)
    g = np.array([-30.0, 5.0, 0.3])
    lower, upper = -np.ones(3), np.ones(3)
    first = qp.solve(H, g, lower, upper)
    again = qp.solve(H, g, lower, upper)
    assert first.iterations > 0
    assert again.iterations <= 1      # started at the optimum
    nearby = qp.solve(H, 1.01 * g, lower, upper)
    cold = BoxQP(3).solve(H, 1.01 * g, lower, upper)
    assert nearby.iterations < cold.iterations
    np.testing.assert_allclose(nearby.x, cold.x, atol=TOL)


def test_a_changed_hessian_is_sent_to_the_solver():
    # Diagonal H: the closed form is still a clip, of -g / h.
    qp = BoxQP(2)
    g = np.array([-8.0, 3.0])
    lower, upper = np.array([-1.0, -10.0]), np.array([10.0, 10.0])
    for h in ([1.0, 1.0], [4.0, 0.5], [2.0, 2.0], [1.0, 1.0]):
        H = np.diag(h)
        solution = qp.solve(H, g, lower, upper)
        np.testing.assert_allclose(solution.x, np.clip(-g / np.array(h), lower, upper), atol=TOL)


def test_solution_fields():
    qp = JointSpaceQP(3)
    reference = np.array([50.0, -50.0, 1.0])
    lower, upper = np.array([-20.0, -20.0, -20.0]), np.array([20.0, 20.0, 20.0])
    solution = qp.solve(reference, lower, upper)
    assert isinstance(solution, QPSolution)
    assert solution.solved and solution.status == 'PROXQP_SOLVED'
    assert solution.x.shape == (3,) and solution.x.dtype == np.float64
    np.testing.assert_allclose(solution.x, [20.0, -20.0, 1.0], atol=TOL)
    # Stationarity of (28), x - ddq_r + z = 0: z > 0 at an active upper bound, < 0 at a lower.
    np.testing.assert_allclose(solution.z_box, reference - solution.x, atol=1e-8)
    assert solution.z_box[0] > 0 > solution.z_box[1]
    assert abs(solution.z_box[2]) < 1e-8
    assert isinstance(solution.iterations, int) and solution.iterations >= 0
    assert solution.solve_time_us > 0.0
    # The solution is a snapshot: the next solve does not change it.
    x = solution.x.copy()
    qp.solve(-reference, lower, upper)
    np.testing.assert_array_equal(solution.x, x)


def test_joint_space_reference_is_eq_29():
    ddq_r = joint_space_reference(
        np.array([1.0, -2.0]), np.array([0.5, 0.0]), np.array([0.1, -1.0]), 5000.0,
        2.0 * np.sqrt(5000.0))
    expected = [5000.0 * 0.5 - 2.0 * np.sqrt(5000.0) * 0.1,
                5000.0 * -2.0 + 2.0 * np.sqrt(5000.0)]
    np.testing.assert_allclose(ddq_r, expected)


@pytest.mark.parametrize('n', [0, -1, 1.5])
def test_box_qp_rejects_bad_sizes(n):
    with pytest.raises(InvalidParameterError, match=str(n)):
        BoxQP(n)


def test_large_references_do_not_run_to_the_iteration_cap():
    # Section 3's CBF cases ask for ~1e4 rad/s^2 against a bound near 0: the duality gap
    # cannot be computed to better than ~2e-11 there, so a purely absolute gap tolerance
    # below that ended such solves at max_iter (PROXQP_MAX_ITER_REACHED).
    qp = JointSpaceQP(1)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        lower = np.array([rng.uniform(0.0, 1e-3)])
        reference = np.array([rng.uniform(-2e4, -5e3)])
        solution = qp.solve(reference, lower, np.array([20.0]))
        assert solution.solved and solution.iterations < 100
        assert abs(solution.x[0] - lower[0]) <= TOL


def test_a_changed_box_with_the_same_gradient_is_solved_again():
    # Found by hypothesis: after a first box of width 0 at 0, proxsuite returned the old
    # solution in 0 iterations for the same g and a wider box (x = 0 instead of 1).
    qp = JointSpaceQP(1)
    reference = np.array([1.0])
    assert abs(qp.solve(reference, np.zeros(1), np.zeros(1)).x[0]) <= TOL
    for upper, expected in ((2.0, 1.0), (2.0, 1.0), (0.5, 0.5), (0.0, 0.0), (1.0, 1.0)):
        solution = qp.solve(reference, np.zeros(1), np.array([upper]))
        assert solution.solved
        assert abs(solution.x[0] - expected) <= TOL, (upper, solution)
