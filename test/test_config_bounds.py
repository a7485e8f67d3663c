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

"""Values that would break the control step are refused at load, naming key, value and bound.

The four values that loaded and then gave a NaN command or a step that never ended, the
viability precondition at 1 Hz, through the file, ``config_from_parameters`` (the ROS node's
``ros2 param set``) and ``--set``; then a sweep of every float parameter with huge and tiny
values: each is either refused naming its key, or the closed loop runs 200 finite steps (so
a parameter added later without a bound fails here).
"""

import copy
import math

from joint_limits_qp.cli import main
from joint_limits_qp.config import (
    config_from_parameters,
    CONTROLLER_PARAMETERS,
    default_config_path,
    FAKE_HARDWARE_PARAMETERS,
    load_config,
    load_fake_hardware_config,
    load_task_config,
    max_rate,
    TASK_PARAMETERS,
)
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import ConfigError, InvalidParameterError
from joint_limits_qp.harness.fake_hardware import FakeHardware
from joint_limits_qp.interfaces.state import PoseGoal
from joint_limits_qp.limits import make
from joint_limits_qp.motion.model import RobotModel
import numpy as np
import pytest
import yaml

DOCUMENT = yaml.safe_load(default_config_path().read_text())
PARAMETERS = DOCUMENT['controller']['ros__parameters']
SIX = 6

#: The values of the report, exactly as written in a file, and what the message must say.
REGRESSIONS = {
    'stiffness': ({'gains.stiffness': [1.0e+200] * SIX},
                  r'gains\.stiffness\[0\] 1e\+200 is above 2\.5e\+05 \(K dt\^2 must stay '
                  r'below 1 at 500 Hz for the discrete loop to be stable\)'),
    'linear_speed': ({'trajectory.linear_speed': 1.0e-300},
                     r'trajectory\.linear_speed 1e-300 is below 4\.\d+e-13 '),
    'min_duration': ({'trajectory.min_duration': 1.0e+300},
                     r'trajectory\.min_duration 1e\+300 is above 9\.01e\+12 \(dt / eps'),
    'posture_damping': ({'regularisation.posture_damping': 1.0e+300},
                        r'regularisation\.posture_damping 1e\+300 is above 500 \(1/dt'),
}


def write(tmp_path, changes, section='controller'):
    document = copy.deepcopy(DOCUMENT)
    document[section]['ros__parameters'].update(changes)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf()


@pytest.mark.parametrize('name', list(REGRESSIONS))
def test_the_reported_values_are_refused_from_the_file(tmp_path, name):
    changes, message = REGRESSIONS[name]
    with pytest.raises(ConfigError, match=message) as raised:
        load_config(write(tmp_path, changes))
    assert str(raised.value).startswith(f'controller: {next(iter(changes))}')


@pytest.mark.parametrize('name', list(REGRESSIONS))
def test_the_reported_values_are_refused_as_ros_parameters(name):
    changes, message = REGRESSIONS[name]
    parameters = dict(PARAMETERS, **changes)
    with pytest.raises(ConfigError, match=message):
        config_from_parameters(parameters)


@pytest.mark.parametrize('name', list(REGRESSIONS))
def test_the_reported_values_are_refused_on_the_command_line(tmp_path, capsys, name):
    (key, value), = REGRESSIONS[name][0].items()
    code = main(['sim', 'faults', '--case', 'jump', '--out', str(tmp_path / 'out'),
                 '--set', f'{key}={value!r}'])
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1
    assert err.startswith(f'error: controller: {key}')


def test_viability_at_1_hz_is_refused_naming_rate_joint_and_numbers(tmp_path):
    # The report: rate 1 Hz with viability passed the elbow limit by 0.195 rad at a step end.
    changes = {'rate': 1.0, 'method': 'viability'}
    for load in (lambda: load_config(write(tmp_path, changes)),
                 lambda: config_from_parameters(dict(PARAMETERS, **changes))):
        with pytest.raises(ConfigError) as raised:
            load()
        text = str(raised.value)
        assert text.startswith("controller: rate 1 Hz is too low for method 'viability'")
        assert 'limits.ddq_max' in text and "('elbow_joint')" in text
        assert 'dt |ddq_min|' in text and '5 > 3.14159' in text
        assert 'rate >= 3.1831 Hz' in text


def test_the_method_refuses_itself_at_1_hz_so_set_method_does_too(model):
    config = load_config()
    with pytest.raises(InvalidParameterError, match=r"viability at dt = 1 s.*'elbow_joint'"):
        make('viability', config.limits, 1.0)
    loop = ControlLoop(model, config.limits, 1.0, method='psap', method_params={'p': 100.0})
    with pytest.raises(InvalidParameterError, match='do not fit the control period'):
        loop.set_method('viability')
    assert loop.method == 'psap'


def test_another_method_that_does_not_fit_the_rate_does_not_refuse_the_file():
    # Only the configured method must fit; at 3 Hz the UR5e's limits fit neither viability
    # nor invariance p = 1 (>= 10 / pi Hz), and psap is configured.
    slow = ['rate=3.0', 'regularisation.posture_damping=2.0',
            'gains.stiffness=[5.0, 5.0, 5.0, 5.0, 5.0, 5.0]',
            'gains.damping=[4.0, 4.0, 4.0, 4.0, 4.0, 4.0]']
    config = load_config(overrides=slow + ['method=psap'])
    assert config.method == 'psap' and config.rate == 3.0
    for method in ('viability', 'invariance'):
        with pytest.raises(ConfigError, match=f"too low for method '{method}'"):
            load_config(overrides=slow + [f'method={method}', 'invariance.p=1.0'])
    load_config(overrides=slow + ['method=invariance', 'invariance.p=2.0'])   # no guarantee


def test_just_inside_the_rate_bound_loads():
    # The lowest rate at which viability fits the UR5e's limits: the wrists' dt ddq_max <=
    # dq_max, 10 rad/s^2 and pi rad/s. Just above it loads, just below it is refused.
    lowest = 10.0 / math.pi
    slow = ['method=viability', 'regularisation.posture_damping=2.0']
    load_config(overrides=slow + [f'rate={lowest * (1 + 1e-9)!r}'])
    with pytest.raises(ConfigError, match="too low for method 'viability'"):
        load_config(overrides=slow + [f'rate={lowest * (1 - 1e-6)!r}'])


def test_the_bounds_scale_with_the_rate():
    # K dt^2 < 1: at 1000 Hz 5e5 passes that 500 Hz refuses.
    stiff = 'gains.stiffness=[4.0e+5, 4.0e+5, 4.0e+5, 4.0e+5, 4.0e+5, 4.0e+5]'
    damp = 'gains.damping=[1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0]'
    with pytest.raises(ConfigError, match=r'gains\.stiffness\[0\] 400000 is above 2\.5e\+05'):
        load_config(overrides=[stiff, damp])
    load_config(overrides=[stiff, damp, 'rate=1000.0', 'fake_hardware:rate=1000.0'])
    with pytest.raises(ConfigError, match=r'gains\.damping\[0\] 0 is below 0\.01'):
        load_config(overrides=['gains.damping=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]'])
    with pytest.raises(ConfigError, match=r'rate 1e\+09 is above 4\.23e\+07 Hz'):
        load_config(overrides=['rate=1.0e+9'])
    assert max_rate(load_config().limits) == pytest.approx(4.233e7, rel=1e-3)


def test_regularisation_bounds():
    with pytest.raises(ConfigError, match=r'regularisation\.damping \+ regularisation\.'
                       r'posture_weight 1e\+300 is above the lightest of regularisation\.'
                       r'task_weights, 1 '):
        load_config(overrides=['regularisation.damping=1.0e+300'])
    with pytest.raises(ConfigError, match=r'regularisation\.task_weights\[0\] 1e\+300 is '
                       r'above 1\.4\de\+03 '):
        load_config(overrides=['regularisation.task_weights=[1.0e+300, 1.0, 1.0, 1.0, 1.0, 1.0]'])
    load_config(overrides=['regularisation.task_weights=[100.0, 100.0, 100.0, 1.0, 1.0, 1.0]'])


# -- the sweep: every float parameter, huge and tiny ---------------------------------------

#: Huge, tiny, huge negative, and 1e154 (whose square overflows: 1e154 gains made steps last
#: seconds).
SWEEP_VALUES = (1e300, 1e-300, -1e300, 1e154)


def _float_keys(table):
    return [key for key, spec in table.items() if spec.type in ('double', 'double[]')]


def _value(table, key, value):
    spec = table[key]
    if spec.type == 'double':
        return value
    default = spec.default if spec.default else PARAMETERS.get(key, [0.0] * SIX)
    return [value] * len(default or [0.0] * SIX)


def closed_loop_steps(model, overrides, steps=200):
    """Load everything with ``overrides`` and run the closed loop.

    Returns:
        The commands and the share of the QP solves that did not succeed or ended at the
        iteration cap (such a solve takes milliseconds: a value that makes most solves end
        there is harmful). Counted, not timed: the test must not depend on the machine's load.
    """
    config = load_config(overrides=overrides)
    hardware_config = load_fake_hardware_config(overrides=overrides)
    task = load_task_config(overrides=overrides)
    loop = ControlLoop.from_config(config, model=model)
    hardware = FakeHardware.from_config(hardware_config)
    assert hardware.dt == pytest.approx(config.dt, rel=1e-12)
    waypoint = task.waypoints[0]
    goal = PoseGoal(0.0, task.frame_id, waypoint.position, waypoint.quaternion_xyzw)
    commands = []
    capped = []
    cap = loop._controller.max_iterations
    t = 0.0
    for k in range(steps):
        result = loop.step(t, hardware.joint_state(t), goal if k == 1 else None)
        assert result.command is not None
        assert np.isfinite(result.command).all() and np.isfinite(result.velocity).all()
        assert not any(w.startswith('QP:') for w in result.warnings), result.warnings
        hardware.command(result.command)
        hardware.step()
        commands.append(result.command)
        if result.solution is not None:
            capped.append(result.solution.iterations >= cap or not result.solution.solved)
        t += config.dt
    return np.array(commands), float(np.mean(capped)) if capped else 0.0


CASES = ([('controller', key, v) for key in _float_keys(CONTROLLER_PARAMETERS)
          for v in SWEEP_VALUES]
         + [('fake_hardware', key, v) for key in _float_keys(FAKE_HARDWARE_PARAMETERS)
            for v in SWEEP_VALUES]
         + [('pick_and_place', key, v) for key in _float_keys(TASK_PARAMETERS)
            for v in SWEEP_VALUES]
         + [('pick_and_place', 'pick.position', v) for v in SWEEP_VALUES])


@pytest.mark.parametrize('section,key,value', CASES,
                         ids=[f'{s}:{k}={v:g}' for s, k, v in CASES])
def test_every_float_parameter_is_bounded_or_harmless(model, section, key, value):
    table = {'controller': CONTROLLER_PARAMETERS, 'fake_hardware': FAKE_HARDWARE_PARAMETERS,
             'pick_and_place': TASK_PARAMETERS}[section]
    written = [value] * 3 if key == 'pick.position' else _value(table, key, value)
    overrides = [(section, key, written)]
    if key == 'rate':    # the simulator runs both at one rate
        other = 'fake_hardware' if section == 'controller' else 'controller'
        overrides.append((other, 'rate', written))
    try:
        commands, capped = closed_loop_steps(model, overrides)
    except ConfigError as error:
        assert key in str(error), f'{error} does not name {key}'
        return
    assert commands.shape == (200, SIX)
    assert capped < 0.9          # most solves take 1-7 iterations; at the cap, milliseconds


#: Values just inside each bound: they load and the loop runs (the bounds are not needlessly
#: strict). At 500 Hz: K < 2.5e5, D < 1000, K dt / 2 < D, D_p <= 500, W <= 1.4e3,
#: lambda^2 + w <= min W, speeds above 4.3e-13 m/s and 6.5e-13 rad/s, dt <= T <= 9e12 s,
#: ddq_max <= 3142 rad/s^2, p <= 4.5e15.
JUST_INSIDE = {
    'stiffness and damping': [('controller', 'gains.stiffness', [2.4999e5] * SIX),
                              ('controller', 'gains.damping', [999.9] * SIX)],
    'least damping': [('controller', 'gains.damping', [0.0101] * SIX)],
    'posture damping': [('controller', 'regularisation.posture_damping', 500.0)],
    'task weights': [('controller', 'regularisation.task_weights', [1.4e3] * SIX)],
    'regularisation': [('controller', 'regularisation.damping', 0.9996)],
    'slow splines': [('controller', 'trajectory.linear_speed', 4.4e-13),
                     ('controller', 'trajectory.angular_speed', 6.6e-13)],
    'longest spline': [('controller', 'trajectory.min_duration', 9.0e12)],
    'shortest spline': [('controller', 'trajectory.min_duration', 0.002)],
    'fastest rate': [('controller', 'rate', 4.2e7), ('fake_hardware', 'rate', 4.2e7)],
    'acceleration': [('controller', 'limits.ddq_max', [3141.0] * SIX)],
    'horizon': [('controller', 'invariance.p', 4.4e15)],
    'noise': [('fake_hardware', 'noise_std', 6.28)],
}


@pytest.mark.parametrize('name', list(JUST_INSIDE))
def test_values_just_inside_the_bounds_run(model, name):
    commands, capped = closed_loop_steps(model, JUST_INSIDE[name])
    assert commands.shape == (200, SIX) and capped < 0.9
