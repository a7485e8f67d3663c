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

"""The naive bounds, eqs. (3)-(5), made feasible with Algorithm 2."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import JointLimits, make, NaiveBounds
from limits_support import greedy_push, PAPER_LIMITS
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

# q in [-1, 1], |dq| <= 2, |ddq| <= 50, and dt = 0.1 s: round numbers to compute by hand.
LIMITS = JointLimits(q_min=-1.0, q_max=1.0, dq_max=2.0, ddq_max=50.0)


def test_hand_computed_cases():
    method = make('naive', LIMITS.subset([0] * 5), 0.1)
    q = np.array([0.0, 0.95, -1.05, -1.5, 0.99])
    dq = np.array([0.0, 1.0, 0.0, 0.0, 1.9])
    lower, upper = method.bounds(q, dq)
    # 0: at rest in the middle: (3) gives [-20, 20], (4) [-200, 200], (5) [-50, 50].
    # 1: (3) [-30, 10]; (4) upper 2 (1 - 0.95 - 0.1) / 0.01 = -10.
    # 2: below q_min at rest: (4) lower 2 (-1 + 1.05) / 0.01 = 10, (3) upper 20.
    # 3: further below: (4) lower 100 > (3) upper 20; Algorithm 2 swaps them to [20, 100],
    #    clipped into (5): [20, 50], which lets the velocity reach 5 > 2 in one step.
    # 4: arriving fast: (4) upper 2 (1 - 0.99 - 0.19) / 0.01 = -36, (3) lower -39.
    np.testing.assert_allclose(lower, [-20.0, -30.0, 10.0, 20.0, -39.0])
    np.testing.assert_allclose(upper, [20.0, -10.0, 20.0, 50.0, -36.0])
    assert 0.0 + 0.1 * upper[3] > LIMITS.dq_max[0]


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-5.0, 5.0), st.sampled_from([0.001, 0.004, 0.032]))
def test_naive_is_psap_with_p_1(q, dq, dt):
    naive = make('naive', PAPER_LIMITS, dt).bounds([q], [dq])
    psap = make('psap', PAPER_LIMITS, dt, p=1).bounds([q], [dq])
    np.testing.assert_array_equal(naive, psap)


def test_no_parameters():
    assert NaiveBounds.parameters == ()
    assert make('naive', LIMITS, 0.001).params == {}
    with pytest.raises(InvalidParameterError, match="unknown parameter 'p'"):
        make('naive', LIMITS, 0.001, p=2)
    with pytest.raises(InvalidParameterError, match='dt must be > 0, got 0'):
        make('naive', LIMITS, 0.0)


def test_one_step_bounds_do_not_keep_the_limit():
    # The paper's point about (3)-(5): a joint at full speed cannot stop in one step. Pushed
    # into the limit (always the upper bound), the joint of Section 3 overshoots by about
    # dq_max^2 / (2 ddq_max) = 0.25 rad.
    q = np.array([-0.31, 0.0, 1.0])
    push = greedy_push(PAPER_LIMITS, 'naive', {}, 0.001, q, np.zeros(3), 2000)
    print(f'naive: pushed into q_max, overshoot {push["end"].max():.4f} rad')
    assert 0.2 < push['end'].max() <= 3.14 ** 2 / 40.0 + 1e-3
    assert push['speed'].max() <= 3.14 + 1e-9 and push['acceleration'].max() <= 20.0
