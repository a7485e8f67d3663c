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

"""validation.positive_number: the package's one check of a positive scalar parameter."""

from joint_limits_qp.checks.command_history import CommandHistory
from joint_limits_qp.checks.validation import positive_number
from joint_limits_qp.config import load_config
from joint_limits_qp.errors import ConfigError, InvalidParameterError
from joint_limits_qp.limits import JointLimits, make
from joint_limits_qp.motion.trajectory import SplineParameters
import numpy as np
import pytest


@pytest.mark.parametrize('value, kwargs, needle', [
    (0.0, {}, 'dt must be > 0, got 0'),
    (-1.0, {}, 'dt must be > 0, got -1'),
    (0.5, {'minimum': 1.0, 'inclusive': True}, 'dt must be >= 1, got 0.5'),
    (1.0, {'minimum': 1.0}, 'dt must be > 1, got 1'),
    (float('nan'), {}, 'dt must be finite, got nan'),
    (float('inf'), {}, 'dt must be finite, got inf'),
    ('fast', {}, "dt must be a number, got 'fast'"),
    (None, {}, 'dt must be a number, got None'),
])
def test_positive_number_rejects(value, kwargs, needle):
    with pytest.raises(InvalidParameterError) as error:
        positive_number('dt', value, **kwargs)
    assert needle in str(error.value)


def test_positive_number_accepts():
    assert positive_number('p', 1, minimum=1.0, inclusive=True) == 1.0
    assert positive_number('dt', '0.002') == 0.002
    assert positive_number('dt', 5e-324) == 5e-324
    value = positive_number('p', np.float32(2.5))
    assert isinstance(value, float) and value == 2.5


@pytest.mark.parametrize('build', [
    lambda: make('naive', JointLimits(q_min=-1.0, q_max=1.0, dq_max=1.0, ddq_max=10.0),
                 dt=-0.002),
    lambda: SplineParameters(linear_speed=-0.002),
    lambda: CommandHistory(6, dt=-0.002),
], ids=['bound method', 'spline', 'command history'])
def test_the_constructors_use_it(build):
    with pytest.raises(InvalidParameterError, match=r'must be > 0, got -0\.002'):
        build()


@pytest.mark.parametrize('key, value, needle', [
    ('rate', -1.0, 'controller: rate must be > 0, got -1'),
    ('state.timeout', 0.0, 'controller: state.timeout must be > 0, got 0'),
])
def test_the_configuration_names_the_key(key, value, needle):
    with pytest.raises(ConfigError) as error:
        load_config(overrides=[('controller', key, value)])
    assert needle in str(error.value)
