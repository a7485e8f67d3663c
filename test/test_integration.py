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

"""The double integration of eqs. (1)-(2) and the extreme inside a step, eq. (33)."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.motion.integration import extreme_in_step, integrate, position_in_step
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

value = st.floats(-50.0, 50.0)
period = st.floats(1e-4, 0.1)


def test_integrate_is_eqs_1_and_2():
    q, dq = integrate(np.array([1.0, -2.0]), np.array([0.5, 3.0]), np.array([-4.0, 10.0]), 0.1)
    # (1): dq_k = dq + dt ddq; (2): q_k = q + dt dq + dt^2 ddq / 2.
    np.testing.assert_allclose(dq, [0.5 - 0.4, 3.0 + 1.0])
    np.testing.assert_allclose(q, [1.0 + 0.05 - 0.02, -2.0 + 0.3 + 0.05])


def test_integrate_accepts_lists_and_scalars_and_returns_new_arrays():
    q0 = np.array([0.0, 1.0])
    q, dq = integrate(q0, [0.0, 0.0], 2.0, 0.5)
    np.testing.assert_allclose(q, [0.25, 1.25])
    np.testing.assert_allclose(dq, [1.0, 1.0])
    assert q is not q0 and q0[0] == 0.0
    assert q.dtype == dq.dtype == np.float64


@settings(max_examples=200, deadline=None)
@given(value, value, value, period, st.floats(0.0, 1.0))
def test_integration_is_exact_for_a_held_acceleration(q, dq, ddq, dt, split):
    # Constant acceleration: two shorter steps land exactly where one long step does.
    one = integrate(np.array([q]), np.array([dq]), np.array([ddq]), dt)
    first = integrate(np.array([q]), np.array([dq]), np.array([ddq]), split * dt)
    two = integrate(*first, np.array([ddq]), (1.0 - split) * dt)
    np.testing.assert_allclose(two, one, rtol=1e-12, atol=1e-12)
    assert position_in_step(q, dq, ddq, dt) == pytest.approx(one[0][0], rel=1e-12, abs=1e-12)


def test_extreme_in_step_hand_cases():
    q = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    dq = np.array([1.0, 1.0, -1.0, 0.0, 2.0])
    ddq = np.array([1.0, -20.0, 20.0, 0.0, -10.0])
    highest, lowest = extreme_in_step(q, dq, ddq, 0.1)
    # 0: no sign change: the ends, 0 and 0.105.
    # 1: dq reverses at t = 0.05: peak 1 * 0.05 - 10 * 0.0025 = 0.025; the end is -0.0.
    # 2: the mirror: trough -0.025.
    # 3: at rest: 1 throughout.
    # 4: reverses exactly at the end of the step (t = 0.2 > dt = 0.1): the end, 0.15.
    np.testing.assert_allclose(highest, [0.105, 0.025, 0.0, 1.0, 0.15], atol=1e-15)
    np.testing.assert_allclose(lowest, [0.0, 0.0, -0.025, 1.0, 0.0], atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(value, value, value, period)
# A subnormal ddq overflows -dq / ddq to inf (outside the step, so the result is right, and
# extreme_in_step silences the warning): pytest's filterwarnings=error would catch a leak.
@pytest.mark.filterwarnings('error:overflow encountered in divide')
def test_extreme_in_step_brackets_the_whole_parabola(q, dq, ddq, dt):
    highest, lowest = extreme_in_step(np.array([q]), np.array([dq]), np.array([ddq]), dt)
    t = np.linspace(0.0, dt, 1001)
    path = position_in_step(q, dq, ddq, t)
    scale = 1e-12 * max(1.0, abs(q), abs(dq), abs(ddq))
    assert lowest[0] <= path.min() + scale and path.max() <= highest[0] + scale
    # ... and is attained (at an end or at t = -dq / ddq).
    candidates = [q, path[-1]]
    if ddq != 0.0 and 0.0 < -dq / ddq < dt:
        candidates.append(position_in_step(q, dq, ddq, -dq / ddq))
    assert highest[0] == pytest.approx(max(candidates), rel=1e-12, abs=1e-12)
    assert lowest[0] == pytest.approx(min(candidates), rel=1e-12, abs=1e-12)
