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

"""The state types' checks: JointOrder (joint states into the controller's order), goal_values."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError, InvalidStateError
from joint_limits_qp.interfaces import messages
from joint_limits_qp.interfaces.state import goal_values, JointOrder, JointStateSample
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

UR = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
      'wrist_2_joint', 'wrist_3_joint')
ALPHABETICAL = tuple(sorted(UR))


# -- JointOrder --------------------------------------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(st.permutations(UR + ('gripper_joint',)), st.lists(
    st.floats(-7, 7, allow_nan=False), min_size=7, max_size=7))
def test_order_matches_by_name_whatever_the_order(names, values):
    order = JointOrder(UR)
    by_name = dict(zip(names, values, strict=True))
    sample = JointStateSample(0.0, tuple(names), np.array(values), -np.array(values))
    q, dq = order.order(sample)
    assert q.tolist() == [by_name[n] for n in UR]
    assert dq.tolist() == [-by_name[n] for n in UR]


def test_order_caches_one_permutation_per_name_order():
    order = JointOrder(UR)
    first = order.permutation(ALPHABETICAL)
    assert order.permutation(list(ALPHABETICAL)) is first
    assert first.tolist() == [ALPHABETICAL.index(n) for n in UR]
    with pytest.raises(ValueError):
        first[0] = 1  # shared: read-only
    for k in range(3 * JointOrder.CACHE_SIZE):  # a publisher with ever new orders is bounded
        order.permutation(UR + (f'extra_{k}',))
    assert len(order._cache) <= JointOrder.CACHE_SIZE


def test_missing_duplicate_and_non_finite_joints_named():
    order = JointOrder(UR)
    names = tuple(n for n in ALPHABETICAL if n != 'elbow_joint')
    with pytest.raises(InvalidStateError, match="lacks joint.*'elbow_joint'"):
        order.order(JointStateSample(0.0, names, np.zeros(5)))
    with pytest.raises(InvalidStateError, match="'wrist_1_joint' twice"):
        order.order(JointStateSample(0.0, UR + ('wrist_1_joint',), np.zeros(7)))
    position = np.zeros(7)
    position[ALPHABETICAL.index('wrist_2_joint')] = np.nan
    nan_sample = JointStateSample(0.0, ALPHABETICAL + ('gripper',), position)
    with pytest.raises(InvalidStateError, match="non-finite position.*'wrist_2_joint'"):
        order.order(nan_sample)
    q, _ = order.order(nan_sample, check_finite=False)
    assert np.isnan(q[UR.index('wrist_2_joint')])
    position = np.zeros(7)
    position[-1] = np.inf  # a joint we do not use may be anything
    assert order.order(JointStateSample(0.0, ALPHABETICAL + ('gripper',), position))[1] is None
    velocity = np.zeros(6)
    velocity[0] = -np.inf
    with pytest.raises(InvalidStateError, match="non-finite velocity.*'elbow_joint'"):
        order.order(JointStateSample(0.0, ALPHABETICAL, np.zeros(6), velocity))


def test_joint_order_validates_names_and_maps_values():
    for bad, needle in ([(), 'no joint names'], [('a', 'a'), 'duplicate'], [('a', ''), 'not a']):
        with pytest.raises(InvalidParameterError, match=needle):
            JointOrder(bad)
    order = JointOrder(UR)
    assert order.index('elbow_joint') == 2 and len(order) == 6 and order.names == UR
    with pytest.raises(InvalidParameterError, match="unknown joint 'gripper'"):
        order.index('gripper')
    assert order.values({n: i for i, n in enumerate(UR)}).tolist() == list(range(6))
    with pytest.raises(InvalidParameterError, match='wrist_3_joint'):
        order.values(dict.fromkeys(UR[:5], 0.0))


def test_the_conversions_export_the_same_joint_order():
    assert messages.JointOrder is JointOrder


# -- goal_values -------------------------------------------------------------------------------

def test_goal_values_normalise_and_copy():
    position = np.array([0.3, -0.2, 0.1])
    quaternion = np.array([0.0, 2.0, 0.0, 0.0])
    p, q = goal_values(position, quaternion)
    assert p.tolist() == position.tolist() and p is not position
    assert q.tolist() == [0.0, 1.0, 0.0, 0.0]
    p[0] = 9.0
    assert position[0] == 0.3
    p, q = goal_values((1, 2, 3), [0, 0, 0, 1])
    assert p.dtype == float and q.tolist() == [0.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize('position, quaternion, needle', [
    ([np.nan, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0], 'goal pose: non-finite position [nan, 0.0, 0.3]'),
    ([0.3, 0.0, 0.3], [0.0, np.inf, 0.0, 0.0], 'goal pose: non-finite orientation'),
    ([0.3, 0.0, 0.3], [0.0, 0.0, 0.0, 1e-7], 'has zero norm'),
    ([0.3, 0.0], [0.0, 0.0, 0.0, 1.0], 'position has shape (2,), orientation (4,)'),
    ([0.3, 0.0, 0.3], [[0.0, 0.0, 0.0, 1.0]], 'orientation (1, 4)'),
    (['a', 0.0, 0.3], [0.0, 0.0, 0.0, 1.0], 'position and orientation must be numbers'),
    (None, [0.0, 0.0, 0.0, 1.0], 'position has shape ()'),
])
def test_goal_values_refuse_naming_the_problem(position, quaternion, needle):
    with pytest.raises(InvalidStateError) as error:
        goal_values(position, quaternion)
    assert needle in str(error.value)


def test_goal_values_unit_tolerance_and_prefix():
    almost = [0.0, 0.0, 0.0, 1.0 + 1e-7]
    assert goal_values([0, 0, 0], almost, unit_tolerance=1e-6)[1].tolist() == [0, 0, 0, 1]
    with pytest.raises(InvalidStateError,
                       match=r'^task: pick\.orientation must be a unit quaternion, has norm 2$'):
        goal_values([0, 0, 0], [0, 0, 0, 2.0], unit_tolerance=1e-6, prefix='task: pick.')
    assert goal_values([0, 0, 0], [0, 0, 0, 2.0])[1].tolist() == [0, 0, 0, 1]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
       st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4))
def test_goal_values_give_a_unit_quaternion_or_refuse(position, quaternion):
    if np.linalg.norm(quaternion) < 1e-6:
        with pytest.raises(InvalidStateError, match='zero norm'):
            goal_values(position, quaternion)
    else:
        p, q = goal_values(position, quaternion)
        assert p.tolist() == position
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12
