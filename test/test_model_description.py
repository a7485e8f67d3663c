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

"""The robot model from a URDF string (robot_description) and the driver's tf_prefix."""

from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.motion.model import (
    default_urdf_path,
    parse_urdf_string,
    prefixed,
    RobotModel,
    UR5E_JOINTS,
)
import numpy as np
import pytest


def test_a_urdf_string_gives_the_files_model():
    text = default_urdf_path().read_text()
    from_text = RobotModel.from_urdf_string(text, joint_names=UR5E_JOINTS)
    from_file = RobotModel.from_urdf()
    q = np.array([0.3, -1.1, 1.2, -1.4, -1.5, 0.4])
    np.testing.assert_array_equal(from_text.pose(q).homogeneous, from_file.pose(q).homogeneous)
    np.testing.assert_array_equal(from_text.q_max, from_file.q_max)
    np.testing.assert_array_equal(from_text.dq_max, from_file.dq_max)
    np.testing.assert_array_equal(from_text.effort_max, from_file.effort_max)


@pytest.mark.parametrize('text, needle', [
    ('', 'is empty'), ('   ', 'is empty'), ('<robot name="x"><link', 'cannot parse'),
    (None, 'is empty'),
])
def test_a_bad_description_is_refused_naming_its_source(text, needle):
    with pytest.raises(InvalidParameterError, match=f'{needle}.*|.*{needle}') as raised:
        parse_urdf_string(text, source='/robot_description')
    assert '/robot_description' in str(raised.value)


def test_prefixed_puts_the_prefix_on_each_name():
    assert prefixed('ur_', ('base_link', 'tool0')) == ('ur_base_link', 'ur_tool0')
    assert prefixed('', UR5E_JOINTS) == UR5E_JOINTS
