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

"""Command line: ``python -m joint_limits_qp <command> ...`` (console script ``joint_limits_qp``).

Each command lives in its own module, which provides ``add_arguments(parser)`` and
``run(args) -> int``. The command table below is all the parser needs to list the commands, so
``python -m joint_limits_qp --help`` imports no command; the one command named on the command
line is imported to add its arguments (its ``--help`` and its run), and no other. A command's
module therefore imports its dependencies (numpy, pinocchio, matplotlib) at the top, as usual.
"""

import argparse
import importlib
import sys
from typing import Optional, Sequence

from .errors import JointLimitsQPError

#: (command words, module, one-line help). Nested commands are written with a space.
COMMANDS = (
    ('reproduce section3', 'joint_limits_qp.studies.section3',
     'the one-joint comparison of Section 3 (Fig. 1a-1d)'),
    ('reproduce appendix', 'joint_limits_qp.studies.appendix',
     'where the in-step position bounds (35)-(36) dominate Algorithm 4 (Fig. 4)'),
    ('sim pick-and-place', 'joint_limits_qp.sim.pick_and_place',
     'the UR5e pick-and-place of Section 4, simulated at 500 Hz and recorded to MCAP'),
    ('sim walls', 'joint_limits_qp.sim.walls',
     'the pick-and-place with a virtual wall its motion would cross (distances, slack)'),
    ('sim collision', 'joint_limits_qp.sim.collision',
     'the pick-and-place with collision distances to the box, table and pedestal'),
    ('sim faults', 'joint_limits_qp.sim.faults',
     'fault injection in the closed loop (stale, NaN, glitches, bad goals, ...)'),
    ('replay', 'joint_limits_qp.replay.cli',
     'feed a recorded ROS 2 MCAP bag to the controller offline'),
    ('bag info', 'joint_limits_qp.bag.info_command',
     "topics, counts, rates and damage of a bag (what 'ros2 bag info' prints)"),
    ('bag recover', 'joint_limits_qp.bag.recover_command',
     'write a valid, indexed MCAP of everything readable in a damaged or unfinished bag'),
    ('bench', 'joint_limits_qp.bench',
     'per-step cost of the bounds, the QP and the control loop'),
    ('bench-node', 'joint_limits_qp.ros.bench_node',
     'the controller node at 500 Hz with rclpy: timing, CPU, what the hardware applied'),
)


def add_config_arguments(parser: argparse.ArgumentParser, overrides_help: Optional[str] = None,
                         metavar: str = '[SECTION:]KEY=VALUE'):
    """Add ``--config`` and, with ``overrides_help``, ``--set`` to a command's parser.

    ``--config``: the parameter file; ``--set``: repeatable, into ``args.overrides``. The
    options every command that loads the configuration takes.
    """
    from pathlib import Path

    parser.add_argument('--config', type=Path, default=None,
                        help='ROS 2 parameter file (default: config/ur5e.yaml)')
    if overrides_help is not None:
        parser.add_argument('--set', dest='overrides', action='append', default=[],
                            metavar=metavar, help=overrides_help)


def selected_command(argv: Sequence[str]) -> Optional[str]:
    """The command words of :data:`COMMANDS` that ``argv`` names, or ``None`` (none, or unknown).

    The top-level parser and the command groups take no options but ``--help``, so the first
    word that is not an option names the command, or its group and then the next one.
    """
    words = [arg for arg in argv if not arg.startswith('-')]
    for command, _, _ in COMMANDS:
        parts = command.split()
        if words[:len(parts)] == parts:
            return command
    return None


def build_parser(argv: Optional[Sequence[str]] = None):
    """The parser, with the arguments of the command ``argv`` names (every command if ``None``).

    Only the named command's module is imported; the others get their help line only.
    """
    selected = None if argv is None else selected_command(argv)
    parser = argparse.ArgumentParser(
        prog='python -m joint_limits_qp',
        description='Joint-limit-safe QP resolved-acceleration control for the UR5e.')
    groups = {}
    top = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for words, module, help_text in COMMANDS:
        parts = words.split()
        if len(parts) == 1:
            sub = top.add_parser(parts[0], help=help_text, description=help_text)
        else:
            if parts[0] not in groups:
                group = top.add_parser(parts[0], help=f'{parts[0]} commands')
                groups[parts[0]] = group.add_subparsers(
                    dest='subcommand', metavar='SUBCOMMAND', required=True)
            sub = groups[parts[0]].add_parser(parts[1], help=help_text, description=help_text)
        sub.set_defaults(_module=module)
        if argv is None or words == selected:
            _add_arguments(sub, module)
    return parser


def _add_arguments(sub, module):
    try:
        importlib.import_module(module).add_arguments(sub)
    except ModuleNotFoundError as error:
        # Only the command's own module (or its package) missing makes it unavailable; a
        # missing dependency inside it is a real error, reported when the command runs.
        if not (error.name == module or module.startswith(f'{error.name}.')):
            sub.set_defaults(_missing=f'{module} needs {error.name!r}, which is missing')
        else:
            sub.set_defaults(_missing=f'{module} is not part of this build')
    except Exception as error:  # noqa: B902 - one broken command must not break the rest
        sub.set_defaults(_missing=f'{module} failed to load: {error!r}')


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    missing = getattr(args, '_missing', None)
    if missing:
        parser.error(f'this command is not available: {missing}')
    try:
        return importlib.import_module(args._module).run(args)
    except JointLimitsQPError as error:
        # Expected failures (bad input, bad configuration) get one line, no traceback.
        print(f'error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
