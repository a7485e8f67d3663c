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

"""Exponential CBF bounds, Algorithm 3 with eqs. (17) and (19)."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.limits import CBFBounds, JointLimits, make
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

LIMITS = JointLimits(q_min=-1.0, q_max=1.0, dq_max=2.0, ddq_max=50.0)


def test_hand_computed_cases():
    # alpha1 = 5, alpha2 = 30, alpha3 = 10: (17) has damping 35 and stiffness 150.
    method = make('cbf', LIMITS.subset([0] * 3), 0.001, alpha1=5, alpha2=30, alpha3=10)
    lower, upper = method.bounds([0.5, 0.9, 1.2], [1.0, 1.0, 0.0])
    # 0: (17) [-35 - 150 * 1.5, -35 + 150 * 0.5] = [-260, 40]; (19) [10 (-2 - 1), 10 (2 - 1)]
    #    = [-30, 10].
    # 1: (17) upper -35 + 150 * 0.1 = -20 binds.
    # 2: beyond q_max at rest: (17) upper 150 * -0.2 = -30 < (19) lower -20: Algorithm 2
    #    swaps them to [-30, -20].
    np.testing.assert_allclose(lower, [-30.0, -30.0, -30.0])
    np.testing.assert_allclose(upper, [10.0, -20.0, -20.0])


def test_alpha_sets_all_three_and_each_can_be_overridden():
    method = make('cbf', LIMITS, 0.001, alpha=7)
    assert (method.alpha1, method.alpha2, method.alpha3) == (7.0, 7.0, 7.0)
    method = make('cbf', LIMITS, 0.001, alpha=7, alpha2=3)
    assert (method.alpha1, method.alpha2, method.alpha3) == (7.0, 3.0, 7.0)
    assert CBFBounds(LIMITS, 0.001).params == {'alpha1': 15.0, 'alpha2': 15.0, 'alpha3': 15.0}


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.3, 3.3), st.floats(1.0, 500.0))
def test_velocity_barrier_19_is_8_with_alpha3_one_over_p_dt(dq, p):
    # Far from the position limits only the velocity parts bind: (19) with
    # alpha3 = 1 / (p dt), evaluated at dq_{k-1} (the printed (19) writes dq_k), equals (8).
    wide = JointLimits(q_min=-1e4, q_max=1e4, dq_max=3.14, ddq_max=20.0)
    dt = 0.001
    cbf = make('cbf', wide, dt, alpha1=1.0, alpha2=1.0, alpha3=1.0 / (p * dt))
    psap = make('psap', wide, dt, p=p)
    np.testing.assert_allclose(cbf.bounds([0.0], [dq]), psap.bounds([0.0], [dq]), rtol=1e-12,
                               atol=1e-9)


@pytest.mark.parametrize('params, needle', [
    ({'alpha': 0.0}, 'alpha must be > 0, got 0'),
    ({'alpha': -15.0}, 'alpha must be > 0, got -15'),
    ({'alpha1': 0.0}, 'alpha1 must be > 0, got 0'),
    ({'alpha2': -1.0}, 'alpha2 must be > 0, got -1'),
    ({'alpha3': float('nan')}, 'alpha3 must be finite, got nan'),
    ({'alpha': float('inf')}, 'alpha must be finite, got inf'),
])
def test_bad_alphas_are_rejected(params, needle):
    with pytest.raises(InvalidParameterError) as error:
        make('cbf', LIMITS, 0.001, **params)
    assert needle in str(error.value)
