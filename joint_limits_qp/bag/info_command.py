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

"""``python -m joint_limits_qp bag info BAG``: the command of :mod:`~joint_limits_qp.bag.info`.

Its parser imports nothing heavy (the command line builds every command's parser); the reader
is imported when the command runs (0.2-0.4 s of imports: mcap, zstandard, lz4, numpy, yaml).
"""

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser):
    """The command's arguments."""
    parser.add_argument('bag', type=Path, help='a ROS 2 MCAP bag: a .mcap file or a rosbag2 '
                        'folder with metadata.yaml')
    parser.add_argument('--json', action='store_true', help='print the information as JSON')


def run(args) -> int:
    """Print the bag's information; 0 even when the bag is damaged (that is information)."""
    from .info import bag_info, format_info

    info = bag_info(args.bag)
    print(json.dumps(info, indent=2) if args.json else format_info(info, str(args.bag)))
    return 0
