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

"""The fake-hardware and task sections validated from parameter dictionaries (no file)."""

from joint_limits_qp.config import (
    default_config_path,
    fake_hardware_from_parameters,
    load_fake_hardware_config,
    load_task_config,
    task_from_parameters,
)
from joint_limits_qp.errors import ConfigError
import numpy as np
import pytest
import yaml

DOCUMENT = yaml.safe_load(default_config_path().read_text())
HARDWARE = DOCUMENT['fake_hardware']['ros__parameters']
TASK = DOCUMENT['pick_and_place']['ros__parameters']


def test_the_dictionaries_give_the_files_configurations():
    hardware = fake_hardware_from_parameters(HARDWARE)
    from_file = load_fake_hardware_config()
    assert hardware.joint_names == from_file.joint_names and hardware.rate == from_file.rate
    np.testing.assert_array_equal(hardware.initial_positions, from_file.initial_positions)
    task = task_from_parameters(TASK)
    assert (task.frame_id, task.goal_timeout, task.settle_time) == (
        'base_link', load_task_config().goal_timeout, load_task_config().settle_time)
    for a, b in zip(task.waypoints, load_task_config().waypoints, strict=True):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.quaternion_xyzw, b.quaternion_xyzw)


@pytest.mark.parametrize('changes, needle', [
    ({'noise': 0.1}, r"fake_hardware: unknown key 'noise'.*noise_std"),
    ({'rate': 500}, r'fake_hardware: rate must be a double'),
    ({'initial_positions': [0.0] * 5}, r'initial_positions needs 6 values'),
    ({'initial_positions': [9.0] + HARDWARE['initial_positions'][1:]},
     r"initial_positions of 'shoulder_pan_joint' is 9 rad, outside the URDF's"),
])
def test_a_bad_fake_hardware_value_is_named(changes, needle):
    with pytest.raises(ConfigError, match=needle):
        fake_hardware_from_parameters(dict(HARDWARE, **changes))


@pytest.mark.parametrize('changes, needle', [
    ({'pick.position': [0.25, -0.5]}, r'pick\.position needs 3 values'),
    ({'pick.orientation': [1.0, 1.0, 0.0, 0.0]}, r'pick\.orientation must be a unit quaternion'),
    ({'pick.position': [3.0, 0.0, 0.0]}, r'pick\.position .* above the reach'),
    ({'waypoints': ['pick', 'intermediate', 'place', 'home', 'nowhere']},
     r"missing required key 'nowhere\.position'"),
    ({'goal_timout': 3.0}, r"unknown key 'goal_timout'.*goal_timeout"),
])
def test_a_bad_task_value_is_named(changes, needle):
    with pytest.raises(ConfigError, match=needle):
        task_from_parameters(dict(TASK, **changes))
