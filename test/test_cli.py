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

"""The command line: ``--help`` imports no command; each command builds its own parser."""

import json
from pathlib import Path
import subprocess
import sys

from joint_limits_qp import cli
import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Prints the package's modules and numpy's presence after ``main(argv)`` (argv from stdin).
PROBE = """
import json, sys
from joint_limits_qp import cli
argv = json.loads(sys.stdin.read())
try:
    cli.main(argv)
except SystemExit:
    pass
loaded = sorted(m for m in sys.modules if m.startswith(('joint_limits_qp', 'numpy', 'pinocchio')))
print(json.dumps(loaded), file=sys.stderr)
"""


def loaded_after(argv):
    done = subprocess.run([sys.executable, '-c', PROBE], input=json.dumps(argv), cwd=ROOT,
                          capture_output=True, text=True, timeout=120, check=True)
    return json.loads(done.stderr.strip().splitlines()[-1]), done.stdout


def test_help_imports_no_command_and_no_numpy():
    loaded, text = loaded_after(['--help'])
    assert loaded == ['joint_limits_qp', 'joint_limits_qp.cli', 'joint_limits_qp.errors'], loaded
    for words, _, _ in cli.COMMANDS:
        assert words.split()[0] in text


def test_a_command_imports_its_own_module_only():
    loaded, text = loaded_after(['sim', 'faults', '--help'])
    assert 'joint_limits_qp.sim.faults' in loaded and '--case' in text
    others = [module for words, module, _ in cli.COMMANDS if words != 'sim faults']
    assert not set(others) & set(loaded), set(others) & set(loaded)


@pytest.mark.parametrize('argv, expected', [
    ([], None),
    (['--help'], None),
    (['bench', '--skip', 'pink'], 'bench'),
    (['bench-node', '--out', 'bench'], 'bench-node'),
    (['sim', 'faults', '--out', 'sim'], 'sim faults'),
    (['sim', '--help'], None),
    (['replay', 'bag.mcap', '--method', 'all'], 'replay'),
    (['bag', 'info', 'replay'], 'bag info'),
    (['nonsense', 'sim', 'faults'], None),
])
def test_selected_command(argv, expected):
    assert cli.selected_command(argv) == expected


@pytest.mark.parametrize('words', [words for words, _, _ in cli.COMMANDS])
def test_every_command_has_its_help(words, capsys):
    with pytest.raises(SystemExit) as done:
        cli.main([*words.split(), '--help'])
    assert done.value.code == 0
    assert words.split()[-1] in capsys.readouterr().out


def test_the_full_parser_has_every_command_s_arguments():
    parser = cli.build_parser()
    args = parser.parse_args(['sim', 'faults', '--case', 'nan'])
    assert args.cases == ['nan'] and args._module == 'joint_limits_qp.sim.faults'


def test_an_unknown_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(['simulate'])
    assert done.value.code == 2 and 'invalid choice' in capsys.readouterr().err
