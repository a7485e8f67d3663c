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

"""``python -m joint_limits_qp replay BAG --method NAME|all --out DIR``."""

import argparse
import json
from pathlib import Path
import sys

from . import FIGURE_NAME, MODES, REPORT_NAME, TIMINGS
from ..cli import add_config_arguments
from ..errors import BagError
from ..interfaces.topics import COMMAND_TOPIC, GOAL_TOPIC, JOINT_STATES_TOPIC
from ..limits import METHODS


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument('bag', type=Path, help='a ROS 2 MCAP bag: a .mcap file or a rosbag2 '
                        'folder with metadata.yaml')
    parser.add_argument('--method', default=None,
                        help=f"bound method ({', '.join(METHODS)}) or 'all'; default: the "
                             "configuration's")
    add_config_arguments(parser, 'override a controller parameter, e.g. gains.stiffness='
                                 '[20.0,20.0,20.0,10.0,10.0,10.0] (repeatable)',
                         metavar='KEY=VALUE')
    parser.add_argument('--mode', choices=MODES, default='open-loop',
                        help='open-loop: the recorded joint states; closed-loop: the recorded '
                             'goals drive the fake hardware (default: open-loop)')
    parser.add_argument('--timing', choices=TIMINGS, default='rate',
                        help="open loop: step at the controller's rate from the first joint "
                             "state (rate, default) or at each recorded command's log time, "
                             'as the recording controller stepped (commands)')
    parser.add_argument('--joint-states-topic', default=JOINT_STATES_TOPIC)
    parser.add_argument('--goal-topic', default=GOAL_TOPIC)
    parser.add_argument('--commands-topic', default=COMMAND_TOPIC)
    parser.add_argument('--allow-bad-messages', action='store_true',
                        help='replay past unusable joint states and goals, as the controller '
                             'node would receive them, instead of refusing the bag')
    parser.add_argument('--allow-damaged', action='store_true',
                        help='exit 0 on a truncated or corrupt bag (it is replayed with what '
                             'could be read either way; the report says what was lost)')
    parser.add_argument('--out', type=Path, default=Path('out/replay'),
                        help='output folder (default: out/replay)')
    parser.add_argument('--no-figure', action='store_true', help='skip the PNG')


def run(args) -> int:
    """Replay, write ``replay.json`` (and the figure), print the table; 1 on a damaged bag."""
    # Imported when the command runs, not when the command line builds its parser: the engine
    # loads pinocchio and proxsuite (about 0.8 s), the figure matplotlib.
    from .engine import method_config, replay_bag
    from .loading import Topics
    from .report import damaged
    from .table import format_table, recorded_driver_view_line, table_rows

    topics = Topics(args.joint_states_topic, args.goal_topic, args.commands_topic)
    result = replay_bag(args.bag, args.method, args.config, args.overrides, args.mode,
                        topics, args.allow_bad_messages, args.timing)
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BagError(f'{out}: cannot create the output folder ({error.strerror})') from None
    report = result.report
    config = method_config(args.config, args.overrides,
                            None if args.method == 'all' else args.method)
    if not args.no_figure:
        from .figure import plot

        plot(result, config, out / FIGURE_NAME)
        report['figure'] = FIGURE_NAME
    (out / REPORT_NAME).write_text(json.dumps(report, indent=2) + '\n')
    read = report['bag_read']
    print(f'replay of {result.session.bag} ({args.mode}): {read["description"]}')
    if args.method == 'all':
        print(format_table(report['table']))
        for name, reason in report['skipped'].items():
            print(f'{name} left out: {reason}')
    else:
        rows = table_rows({report['method']: report})
        print(format_table(rows))
        commands = report['recorded_commands']
        if commands is not None and commands['compared']:
            print(f'recorded commands: {commands["compared"]} compared, largest difference '
                  f'{commands["max_abs_difference_rad"]:.3g} rad'
                  + (' (identical)' if commands['identical'] else ''))
    line = recorded_driver_view_line(report)
    if line is not None:
        print(line)
    figure = '' if args.no_figure else f'; figure: {out / FIGURE_NAME}'
    print(f'report: {out / REPORT_NAME}{figure}')
    if result.session.report.needs_recovery:
        print(f'note: {result.session.bag} needs recovery to open in ros2 bag, rosbags or '
              f'Foxglove: python -m joint_limits_qp bag recover {result.session.bag} --out '
              'FIXED.mcap')
    if damaged(result.session.report):
        states = result.session.state_times
        print(f'{"warning" if args.allow_damaged else "error"}: {result.session.bag} is '
              f'damaged ({read["description"]}); replayed the {states.size} joint states that '
              f'could be read (0-{states[-1] * 1e-9:.3f} s); see {out / REPORT_NAME}',
              file=sys.stderr)
        return 0 if args.allow_damaged else 1
    return 0
