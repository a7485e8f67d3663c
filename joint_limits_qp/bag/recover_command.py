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

"""``bag recover BAG --out FIXED.mcap``: the command of :mod:`~joint_limits_qp.bag.recover`.

Its parser imports nothing heavy (the command line builds every command's parser); the reader
and the writer are imported when the command runs (0.2-0.4 s of imports).
"""

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser):
    """The command's arguments."""
    parser.add_argument('bag', type=Path, help='the damaged or unfinished bag: a .mcap file '
                        'or a rosbag2 folder')
    parser.add_argument('--out', type=Path, required=True,
                        help='the .mcap file to write (not the bag itself)')


def run(args) -> int:
    """Recover, then say what was written and what the damaged bag had lost."""
    from .recover import recover

    result = recover(args.bag, args.out)
    report = result.report
    print(f'{result.out}: {result.messages} messages on {len(result.topics)} topics written '
          '(summary, chunk index, statistics and footer)')
    if report.complete:
        print(f'{args.bag} was complete: nothing was lost')
    else:
        print(f'{args.bag}: {report.describe()}')
    return 0
