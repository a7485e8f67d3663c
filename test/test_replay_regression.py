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

"""Bag-based regression tests: simulator bags replayed with every method.

The bags are recorded here (``replay_support.record_bag``: 2.6 s towards the pick pose, in which
``elbow_joint`` reaches its upper task limit). Float64 positions and integer-nanosecond
times survive the bag exactly, so a replay with the method and parameters that recorded a bag
must give its commands bit for bit, in both modes; no tolerance is needed.
"""

import json

from joint_limits_qp.cli import main
from joint_limits_qp.limits import METHODS
from joint_limits_qp.replay import replay_bag
import numpy as np
import pytest
from replay_support import record_bag

#: Every method: the configuration sets the jerk limit that viability_jerk needs.
CONFIGURABLE = list(METHODS)

#: The methods that guarantee the limits (Section 2 of the paper, and ours on the jerk).
GUARANTEED = ('invariance', 'viability', 'viability_jerk')
MODES = ('open-loop', 'closed-loop')


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """``{method: (bag, recorded commands)}``, recorded on first use."""
    folder = tmp_path_factory.mktemp('bags')
    cache = {}

    def get(method):
        if method not in cache:
            path = folder / f'{method}.mcap'
            cache[method] = (path, record_bag(path, method))
        return cache[method]
    return get


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('method', CONFIGURABLE)
def test_recorded_commands_are_reproduced_bit_for_bit(bags, method, mode):
    bag, recorded = bags(method)
    result = replay_bag(bag, method, mode=mode)
    commands = result.report['recorded_commands']
    assert commands['compared'] == commands['recorded'] == recorded.shape[0]
    assert commands['identical'] and commands['max_abs_difference_rad'] == 0.0, commands
    replayed = result.runs[method].command
    replayed = replayed[np.isfinite(replayed).all(axis=1)]
    assert np.array_equal(replayed, recorded)       # the bag's and the simulator's commands
    assert result.report['bag_read']['complete']


@pytest.mark.parametrize('mode', MODES)
@pytest.mark.parametrize('recorded_with', ['naive', 'invariance'])
def test_limits_held_by_the_methods_that_guarantee_them(bags, recorded_with, mode):
    bag, _ = bags(recorded_with)
    report = replay_bag(bag, 'all', mode=mode).report
    assert set(report['methods']) == set(CONFIGURABLE)
    assert [row['method'] for row in report['table']] == CONFIGURABLE
    for name in GUARANTEED:
        rep = report['methods'][name]
        assert rep['max_violation_rad'] <= 1e-6, (name, rep['joints'])
        assert rep['velocity_excursion_rad_s'] <= 1e-9, name
        assert rep['acceleration_excursion_rad_s2'] <= 1e-9, name
        assert rep['steps'] == report['methods']['naive']['steps']
    # The bag takes the arm to a limit: the naive method passes it (the test could fail).
    assert report['methods']['naive']['max_violation_rad'] > 1e-3
    # There invariance's acceleration jumps beyond the jerk limit; viability_jerk, replayed
    # with its previous acceleration, keeps it.
    assert report['methods']['invariance']['jerk_limit_ratio'] > 1.0
    assert report['methods']['viability_jerk']['jerk_limit_ratio'] <= 1.0 + 1e-9
    elbow = report['methods']['invariance']['joints']['elbow_joint']
    assert elbow['closest_to_upper_rad'] < 1e-3


def test_a_changed_gain_is_detected(bags):
    bag, _ = bags('invariance')
    stiffer = 'gains.stiffness=[20.0, 20.0, 20.0, 10.0, 10.0, 10.0]'
    for mode in MODES:
        commands = replay_bag(bag, 'invariance', overrides=[stiffer],
                              mode=mode).report['recorded_commands']
        assert not commands['identical']
        assert commands['max_abs_difference_rad'] > 1e-5, commands
        assert commands['steps_differing'] > 0.9 * commands['compared']
    # A changed method parameter too.
    commands = replay_bag(bag, 'invariance', overrides=['invariance.p=1.0']).report[
        'recorded_commands']
    assert not commands['identical']


def test_the_command_line_reports_reproduction_and_gain_change(bags, tmp_path, capsys):
    bag, _ = bags('invariance')
    assert main(['replay', str(bag), '--method', 'invariance', '--out', str(tmp_path / 'a'),
                 '--no-figure']) == 0
    same = json.loads((tmp_path / 'a' / 'replay.json').read_text())
    assert same['recorded_commands']['identical']
    assert '(identical)' in capsys.readouterr().out
    assert main(['replay', str(bag), '--method', 'invariance', '--no-figure', '--out',
                 str(tmp_path / 'b'), '--set',
                 'gains.stiffness=[10.0, 10.0, 10.0, 30.0, 30.0, 30.0]']) == 0
    changed = json.loads((tmp_path / 'b' / 'replay.json').read_text())
    assert changed['recorded_commands']['max_abs_difference_rad'] > 1e-5
    assert changed['params'] == same['params'] == {'p': 2.0}
