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

"""update_config (a run-time change, validated alone) and apply_to_loop."""

from joint_limits_qp.config import (
    config_from_parameters,
    FIXED_KEYS,
    load_config,
    update_config,
)
from joint_limits_qp.config.apply import apply_to_loop
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import ConfigError
import numpy as np
import pinocchio as pin
import pytest

CONFIG = load_config()

CHANGES = [
    {'method': 'viability'},
    {'method': 'cbf', 'cbf.alpha2': 20.0},
    {'cbf.alpha1': 5.0},
    {'psap.p': 50.0, 'invariance.p': 1.5},
    {'gains.stiffness': [20.0] * 6},
    {'gains.stiffness': [20.0] * 6, 'gains.damping': [9.0] * 6},
    {'regularisation.damping': 2e-4},
    {'trajectory.linear_speed': 0.1, 'trajectory.min_duration': 2.0},
    {'goal.position_tolerance': 0.002, 'state.timeout': 0.3, 'state.resync_threshold': 0.1},
]


def same(a, b):
    assert a.parameters == b.parameters
    assert a.method == b.method and a.method_parameters == b.method_parameters
    np.testing.assert_array_equal(a.gains.stiffness, b.gains.stiffness)
    np.testing.assert_array_equal(a.gains.damping, b.gains.damping)
    for part in ('regularisation', 'spline'):
        x, y = vars(getattr(a, part)), vars(getattr(b, part))
        assert x.keys() == y.keys()
        assert all(np.array_equal(x[k], y[k]) for k in x), part
    assert (a.position_tolerance, a.orientation_tolerance, a.resync_threshold,
            a.joint_state_timeout) == (b.position_tolerance, b.orientation_tolerance,
                                       b.resync_threshold, b.joint_state_timeout)
    assert a.model.model is b.model.model


@pytest.mark.parametrize('changes', CHANGES, ids=lambda c: ','.join(c))
def test_an_update_is_the_full_validation_of_the_same_values(changes):
    updated = update_config(CONFIG, changes)
    full = config_from_parameters(dict(CONFIG.parameters, **changes), CONFIG.model)
    same(updated, full)


@pytest.mark.parametrize('changes', [
    {'method': 'bogus'}, {'psap.p': 0.5}, {'cbf.alpha2': -1.0}, {'invariance.p': float('nan')},
    {'gains.stiffness': [-1.0] * 6}, {'gains.stiffness': [1.0] * 5},
    {'gains.stiffness': [3.0e5] * 6}, {'regularisation.damping': 10.0},
    {'trajectory.min_duration': 1e-4}, {'state.timeout': 0.0}, {'method': 3},
], ids=lambda c: ','.join(c))
def test_a_bad_update_is_refused_with_the_full_validations_message(changes):
    with pytest.raises(ConfigError) as full:
        config_from_parameters(dict(CONFIG.parameters, **changes), CONFIG.model)
    with pytest.raises(ConfigError) as updated:
        update_config(CONFIG, changes)
    assert str(updated.value) == str(full.value)


@pytest.mark.parametrize('key', sorted(FIXED_KEYS))
def test_the_robot_rate_and_limits_are_fixed_once_configured(key):
    with pytest.raises(ConfigError, match=f'{key} is fixed once configured'):
        update_config(CONFIG, {key: CONFIG.parameters.get(key)})


def test_an_update_parses_no_urdf(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError('a URDF was parsed')
    monkeypatch.setattr(pin, 'buildModelFromUrdf', refuse)
    monkeypatch.setattr(pin, 'buildModelFromXML', refuse)
    for changes in CHANGES:
        update_config(CONFIG, changes)


def test_an_unknown_key_is_refused_with_a_suggestion():
    with pytest.raises(ConfigError, match=r"unknown key 'cbf\.alpha4'.*did you mean"):
        update_config(CONFIG, {'cbf.alpha4': 1.0})


def test_apply_to_loop_sets_what_changed_and_keeps_the_rest():
    loop = ControlLoop.from_config(CONFIG, model=CONFIG.model)
    new = update_config(CONFIG, {'method': 'cbf', 'cbf.alpha3': 7.0, 'state.timeout': 0.25})
    changed = apply_to_loop(loop, CONFIG, new)
    assert changed == {'method', 'cbf.alpha3', 'state.timeout'}
    assert loop.method == 'cbf' and loop.joint_state_timeout == 0.25
    assert apply_to_loop(loop, new, new) == frozenset()
