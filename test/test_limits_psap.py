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

"""PSAP, Algorithm 1 with eqs. (8), (9) and checkFlippingBounds (Algorithm 2)."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError, JointLimitsQPError
from joint_limits_qp.limits import JointLimits, make, PSAPBounds
from limits_support import PAPER_LIMITS
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only


def test_hand_computed_case_of_section_3():
    # p = 100, dt = 1 ms: a horizon of 0.1 s. At q = 1.9 rad, dq = 2 rad/s:
    # (9) upper 2 (2.09 - 1.9 - 0.2) / 0.01 = -2, lower 2 (-0.31 - 1.9 - 0.2) / 0.01 = -482;
    # (8) upper (3.14 - 2) / 0.1 = 11.4, lower (-3.14 - 2) / 0.1 = -51.4; (5) [-20, 20].
    lower, upper = make('psap', PAPER_LIMITS, 0.001, p=100).bounds([1.9], [2.0])
    assert lower[0] == pytest.approx(-20.0)
    assert upper[0] == pytest.approx(-2.0)
    # Moving away from the limit the velocity bound (8) binds instead.
    lower, upper = make('psap', PAPER_LIMITS, 0.001, p=100).bounds([1.0], [-3.0])
    assert (lower[0], upper[0]) == pytest.approx((-1.4, 20.0))


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-5.0, 5.0), st.floats(1.0, 300.0),
       st.sampled_from([0.001, 0.002, 0.01]))
def test_psap_is_the_naive_bound_over_p_steps(q, dq, p, dt):
    # (8)-(9) are (3)-(4) with dt replaced by p dt.
    psap = make('psap', PAPER_LIMITS, dt, p=p).bounds([q], [dq])
    naive = make('naive', PAPER_LIMITS, p * dt).bounds([q], [dq])
    np.testing.assert_allclose(psap, naive, rtol=1e-12, atol=1e-9)


def test_flipping_lets_the_velocity_run_past_its_limit():
    # Below q_min, near the velocity limit: (9) asks for at least
    # 2 (-0.31 + 1 - 0.313) / 0.01 = 75.4, (8) for at most (3.14 - 3.13) / 0.1 = 0.1.
    # Algorithm 2 swaps them to [0.1, 75.4] and clips to [0.1, 20]: ddq = 20 takes the
    # velocity to 3.15 > 3.14.
    lower, upper = make('psap', PAPER_LIMITS, 0.001, p=100).bounds([-1.0], [3.13])
    assert (lower[0], upper[0]) == pytest.approx((0.1, 20.0))
    assert 3.13 + 0.001 * upper[0] > PAPER_LIMITS.dq_max[0]


def test_asymmetric_limits():
    limits = JointLimits(q_min=-1.0, q_max=1.0, dq_min=-1.0, dq_max=4.0, ddq_min=-10.0,
                         ddq_max=30.0)
    lower, upper = make('psap', limits, 0.01, p=10).bounds([0.0], [0.0])
    # (8): [-1 / 0.1, 4 / 0.1] = [-10, 40]; (9): [-200, 200]; (5): [-10, 30].
    assert (lower[0], upper[0]) == (-10.0, 30.0)


@pytest.mark.parametrize('p, needle', [
    (0.5, 'p must be >= 1, got 0.5'),
    (0.0, 'p must be >= 1, got 0'),
    (-3, 'p must be >= 1, got -3'),
    (float('nan'), 'p must be finite, got nan'),
    ('ten', "p must be a number, got 'ten'"),
])
def test_bad_p_is_rejected(p, needle):
    with pytest.raises(InvalidParameterError) as error:
        make('psap', PAPER_LIMITS, 0.001, p=p)
    assert isinstance(error.value, JointLimitsQPError)
    assert needle in str(error.value)


def test_p_1_is_accepted_and_default_is_the_papers_100():
    # Algorithm 1 line 2 prints p > 1, the text p >= 1: p = 1 is the naive method.
    assert make('psap', PAPER_LIMITS, 0.001, p=1).p == 1.0
    assert PSAPBounds(PAPER_LIMITS, 0.001).p == 100.0
    with pytest.raises(InvalidParameterError, match='dt must be > 0, got -0.001'):
        make('psap', PAPER_LIMITS, -0.001)
