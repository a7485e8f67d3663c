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

"""Bad configuration files are refused at load, naming the key.

Unknown keys, missing limits, inconsistent limits, wrong units and wrong types, through
:func:`~joint_limits_qp.config.load_config` and through the command line (one line, exit 2).
test_config.py covers the loader's basics; this file goes through the issue's list.
"""

import copy
import math
import subprocess
import sys

from joint_limits_qp.cli import main
from joint_limits_qp.config import default_config_path, load_config, load_fake_hardware_config
from joint_limits_qp.errors import ConfigError
import pytest
import yaml

DOCUMENT = yaml.safe_load(default_config_path().read_text())
PARAMETERS = dict(DOCUMENT['controller']['ros__parameters'])
# The robot's limits come from the URDF where the file has none (it has none for these).
_URDF = load_config().model
PARAMETERS.setdefault('robot_limits.q_min', _URDF.q_min.tolist())
PARAMETERS.setdefault('robot_limits.q_max', _URDF.q_max.tolist())
PARAMETERS.setdefault('limits.dq_max', _URDF.dq_max.tolist())
DEGREES = 180.0 / math.pi


def write(tmp_path, changes=None, section='controller', document=None):
    """The default file with ``changes`` (``None`` deletes the key) in ``section``."""
    document = copy.deepcopy(DOCUMENT if document is None else document)
    parameters = document[section]['ros__parameters']
    for key, value in (changes or {}).items():
        if value is None:
            parameters.pop(key)
        else:
            parameters[key] = value
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


def scaled(key, factor):
    return [value * factor for value in PARAMETERS[key]]


BAD_FILES = {
    # unknown keys
    'misspelt key': ({'limits.dq_maxx': [3.0] * 6}, r"unknown key 'limits\.dq_maxx'.*did you "
                     r"mean 'limits\.dq_max'"),
    'key of another method': ({'viability.p': 2.0}, r"unknown key 'viability\.p'"),
    # missing limits
    'no q_min': ({'limits.q_min': None}, r"missing required key 'limits\.q_min'"),
    'no q_max': ({'limits.q_max': None}, r"missing required key 'limits\.q_max'"),
    'no ddq_max': ({'limits.ddq_max': None}, r"missing required key 'limits\.ddq_max'"),
    # inconsistent limits
    'q_min == q_max': ({'limits.q_min': [-3.0, 0.15, 0.3, -5.0, -2.8, -6.0]},
                       r"q_min must be below q_max: joint 1 \('shoulder_lift_joint'\)"),
    'q_min > q_max': ({'limits.q_min': [-3.0, -3.0, 2.5, -5.0, -2.8, -6.0]},
                      r"q_min must be below q_max: joint 2 \('elbow_joint'\)"),
    'limits beyond the robot': ({'limits.q_max': [3.0, 0.15, 4.0, 0.0, -0.35, 6.0]},
                                r"limits\.q_min/limits\.q_max of 'elbow_joint'.*robot_limits"),
    'robot limits beyond the URDF': (
        {'robot_limits.q_max': [7.0] + PARAMETERS['robot_limits.q_max'][1:]},
        r"robot_limits\.q_max of 'shoulder_pan_joint' is 7 rad, beyond the URDF's"),
    'zero velocity limit': ({'limits.dq_max': [3.0, 0.0, 3.0, 3.0, 3.0, 3.0]},
                            r"dq_max must be positive: joint 1 \('shoulder_lift_joint'\)"),
    'negative acceleration limit': ({'limits.ddq_max': [5.0, 5.0, -5.0, 10.0, 10.0, 10.0]},
                                    r"ddq_max must be positive: joint 2 \('elbow_joint'\)"),
    'five limits for six joints': ({'limits.ddq_max': [5.0] * 5},
                                   r'limits\.ddq_max needs 6 values, got 5'),
    # wrong units
    'velocities in deg/s': ({'limits.dq_max': scaled('limits.dq_max', DEGREES)},
                            r"limits\.dq_max of 'shoulder_pan_joint' is 180 rad/s, above the "
                            r"URDF's velocity limit 3\.14159 \(in degrees\?"),
    'positions in degrees': ({'robot_limits.q_min': scaled('robot_limits.q_min', DEGREES),
                              'robot_limits.q_max': scaled('robot_limits.q_max', DEGREES),
                              'limits.q_min': scaled('limits.q_min', DEGREES),
                              'limits.q_max': scaled('limits.q_max', DEGREES)},
                             r"robot_limits\.q_min of 'shoulder_pan_joint' is -360 rad, beyond "
                             r"the URDF's position limits.*\(in degrees\?"),
    'period instead of rate': ({'rate': 0.002}, r'rate must be >= 1 Hz, got 0\.002 \(the rate '
                               r'is in Hz'),
    'an integer for a double': ({'rate': 500}, r'rate must be a double, got 500 \(write 500\.0\)'),
    # wrong types
    'text for a number': ({'invariance.p': 'two'}, r'invariance\.p must be a double'),
    'a scalar for a list': ({'limits.dq_max': 3.0}, r'limits\.dq_max must be a list'),
    'a text in a list': ({'limits.dq_max': [3.0, 'fast', 3.0, 3.0, 3.0, 3.0]},
                         r"limits\.dq_max must be a list of doubles, got 'fast'"),
    'a boolean for a double': ({'state.timeout': True}, r'state\.timeout must be a double'),
    'non-finite limit': ({'limits.ddq_max': [5.0, math.inf, 5.0, 10.0, 10.0, 10.0]},
                         r'limits\.ddq_max must be finite'),
    'unknown method': ({'method': 'viabilty'}, r"method 'viabilty' is not one of.*did you "
                       r"mean 'viability'"),
    # the robot model
    'joint not in the URDF': ({'joint_names': ['a', 'b', 'c', 'd', 'e', 'f']},
                              r"joint_names: joint 'a' is not in the model"),
    'frame not in the URDF': ({'tool_frame': 'gripper'},
                              r"tool_frame: frame 'gripper' is not in the model"),
    'missing URDF': ({'urdf': '/no/such/robot.urdf'},
                     r"urdf: URDF file '/no/such/robot\.urdf' does not exist"),
    # the jerk limits (viability_jerk)
    'zero jerk limit': ({'limits.dddq_max': [200.0, 0.0, 200.0, 400.0, 400.0, 400.0]},
                        r"limits\.dddq_max: dddq_max must be positive: joint 1 "
                        r"\('shoulder_lift_joint'\)"),
    'five jerk limits': ({'limits.dddq_max': [200.0] * 5},
                         r'limits\.dddq_max needs 6 values, got 5'),
    'jerk limit below the rounding': (
        {'limits.dddq_max': [1e-13, 200.0, 200.0, 400.0, 400.0, 400.0]},
        r'limits\.dddq_max\[shoulder_pan_joint\] 1e-13 is below 5\.55e-13 \(eps ddq_max'),
    'viability_jerk without a jerk limit': ({'method': 'viability_jerk', 'limits.dddq_max': None},
                                            r'method viability_jerk needs limits\.dddq_max'),
}


@pytest.mark.parametrize('name', list(BAD_FILES))
def test_a_bad_file_is_refused_naming_the_key(tmp_path, name):
    changes, message = BAD_FILES[name]
    with pytest.raises(ConfigError, match=message) as raised:
        load_config(write(tmp_path, changes))
    assert '\n' not in str(raised.value)
    assert str(raised.value).startswith('controller: ')


def test_the_jerk_limits_are_parsed():
    config = load_config(overrides=['method=viability_jerk'])
    assert list(config.limits.dddq_max) == PARAMETERS['limits.dddq_max']
    assert list(config.with_limits(config.robot_q_min).limits.dddq_max) == list(
        config.limits.dddq_max)
    # Empty: no jerk limit, and every other method runs as before.
    assert load_config(overrides=['limits.dddq_max=[]']).limits.dddq_max is None


def test_the_default_file_passes_the_new_checks():
    config = load_config()
    assert config.rate == 500.0 and config.limits.dq_max[0] == pytest.approx(math.pi)


def test_overrides_are_checked_like_the_file():
    with pytest.raises(ConfigError, match=r"unknown key 'invariance\.q'"):
        load_config(overrides=['invariance.q=2'])
    with pytest.raises(ConfigError, match=r'rate must be >= 1 Hz'):
        load_config(overrides=['rate=0.002'])
    with pytest.raises(ConfigError, match=r'limits\.dq_max of .* \(in degrees\?'):
        load_config(overrides=['limits.dq_max=[180, 180, 180, 180, 180, 180]'])
    with pytest.raises(ConfigError, match="override 'invariance.p' must be KEY=VALUE"):
        load_config(overrides=['invariance.p'])


def test_other_sections_refuse_unknown_keys(tmp_path):
    path = write(tmp_path, {'noise': 0.1}, section='fake_hardware')
    with pytest.raises(ConfigError, match=r"fake_hardware: unknown key 'noise'.*noise_std"):
        load_fake_hardware_config(path)


@pytest.mark.parametrize('command', [['sim', 'faults', '--case', 'jump'],
                                     ['sim', 'pick-and-place', '--no-figure']])
def test_the_commands_refuse_a_bad_file_in_one_line(tmp_path, capsys, command):
    path = write(tmp_path, {'limits.dq_max': scaled('limits.dq_max', DEGREES)})
    code = main(command + ['--config', str(path), '--out', str(tmp_path / 'out')])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.err.count('\n') == 1
    assert captured.err.startswith('error: controller: limits.dq_max of ')
    assert not (tmp_path / 'out').exists() or not any((tmp_path / 'out').iterdir())


def test_a_bad_file_in_a_subprocess_has_no_traceback(tmp_path):
    path = write(tmp_path, {'limits.q_max': None})
    done = subprocess.run(
        [sys.executable, '-m', 'joint_limits_qp', 'sim', 'faults', '--config', str(path),
         '--out', str(tmp_path / 'out')], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr == ("error: controller: missing required key 'limits.q_max' (enforced "
                           'upper position limits, rad)\n')
    assert 'Traceback' not in done.stdout + done.stderr
