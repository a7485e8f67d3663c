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

"""``python -m joint_limits_qp bag info BAG``: what ``ros2 bag info`` prints, for damaged bags too.

Topics, types, message counts, rates, the time span, and what the reader found wrong
(:class:`~joint_limits_qp.recording.BagReadReport`): whether the bag is complete, what was lost,
and whether it needs ``bag recover`` to open in other tools. The messages are counted, not
decoded, so a long bag takes seconds; damage costs a scan at disk speed (see
``docs/recording.md``).
"""

import argparse
import json
from pathlib import Path
from typing import Any, Dict, Optional

#: Problems printed in full; the rest are counted.
SHOWN_ERRORS = 10


def bag_info(path, limits=None) -> Dict[str, Any]:
    """What a bag holds and what is wrong with it, as a JSON-ready dict.

    Args:
        path: a ``.mcap`` file or a rosbag2 folder.
        limits: a :class:`~joint_limits_qp.recording.ReadLimits` (default limits).

    Raises:
        BagError: no bag at ``path`` (missing, empty, not MCAP).
    """
    from .recording import BagReader

    reader = BagReader(path, limits=limits)
    topics: Dict[str, Dict[str, Any]] = {}
    for message in reader.raw():
        t = message.record.log_time
        entry = topics.get(message.topic)
        if entry is None:
            topics[message.topic] = entry = {
                'type': message.msgtype, 'count': 0, 'first_ns': t, 'last_ns': t,
                'serialization': message.channel.message_encoding}
        entry['count'] += 1
        entry['first_ns'] = min(entry['first_ns'], t)
        entry['last_ns'] = max(entry['last_ns'], t)
    report = reader.report
    for entry in topics.values():
        span = (entry['last_ns'] - entry['first_ns']) * 1e-9
        entry['rate_hz'] = (entry['count'] - 1) / span if span > 0 else None
    first = min((e['first_ns'] for e in topics.values()), default=None)
    last = max((e['last_ns'] for e in topics.values()), default=None)
    return {
        'path': str(path),
        'files': list(report.files),
        'bytes': report.bytes_total,
        'messages': sum(e['count'] for e in topics.values()),
        'messages_expected': report.messages_expected,
        'start_ns': first,
        'end_ns': last,
        'duration_s': None if first is None else (last - first) * 1e-9,
        'topics': dict(sorted(topics.items())),
        'metadata': sorted(report.metadata),
        'complete': report.complete,
        'needs_recovery': report.needs_recovery,
        'summary_missing': report.summary_missing,
        'truncated': report.truncated,
        'bytes_unread': report.bytes_unread,
        'lost_time_range_ns': report.lost_time_range_ns,
        'undecodable': report.undecodable,
        'description': report.describe(),
        'errors': list(report.errors),
        'errors_unlisted': report.errors_unlisted,
        'notes': list(report.notes),
    }


def _seconds(ns: Optional[int]) -> str:
    return 'none' if ns is None else f'{ns * 1e-9:.6f} s'


def format_info(info: Dict[str, Any], bag: str = 'BAG') -> str:
    """The text ``bag info`` prints for :func:`bag_info`'s dict."""
    from .recording import _size

    duration = info['duration_s']
    lines = [
        f"Files:             {', '.join(Path(f).name for f in info['files'])}",
        f"Bag size:          {_size(info['bytes'])}",
        'Storage id:        mcap',
        f"Duration:          {'none' if duration is None else f'{duration:.6f} s'}",
        f"Start:             {_seconds(info['start_ns'])}",
        f"End:               {_seconds(info['end_ns'])}",
        f"Messages:          {info['messages']}"
        + ('' if info['messages_expected'] is None
           else f" (the summary announces {info['messages_expected']})"),
    ]
    width = max((len(t) for t in info['topics']), default=0)
    for k, (topic, entry) in enumerate(info['topics'].items()):
        rate = 'n/a' if entry['rate_hz'] is None else f"{entry['rate_hz']:.1f} Hz"
        lines.append(f"{'Topic information: ' if k == 0 else ' ' * 19}Topic: {topic:<{width}} | "
                     f"Type: {entry['type']} | Count: {entry['count']} | Rate: {rate} | "
                     f"Serialization Format: {entry['serialization']}")
    if not info['topics']:
        lines.append('Topic information: none')
    if info['metadata']:
        lines.append(f"Metadata:          {', '.join(info['metadata'])}")
    lines.append(f"State:             {'complete' if info['complete'] else 'damaged'}: "
                 f"{info['description']}")
    errors = info['errors']
    for k, error in enumerate(errors[:SHOWN_ERRORS]):
        lines.append(f"{'Problems:          ' if k == 0 else ' ' * 19}{error}")
    hidden = len(errors) - SHOWN_ERRORS + info['errors_unlisted']
    if hidden > 0:
        lines.append(f"{' ' * 19}... and {hidden} more (--json lists the first 100)")
    for k, note in enumerate(info['notes']):
        lines.append(f"{'Notes:             ' if k == 0 else ' ' * 19}{note}")
    if info['needs_recovery']:
        lines.append('Recovery:          needed (ros2 bag, rosbags and Foxglove need a summary '
                     f'and whole records): python -m joint_limits_qp bag recover {bag} --out '
                     'FIXED.mcap')
    else:
        lines.append('Recovery:          not needed')
    return '\n'.join(lines)


def add_arguments(parser: argparse.ArgumentParser):
    """The command's arguments."""
    parser.add_argument('bag', type=Path, help='a ROS 2 MCAP bag: a .mcap file or a rosbag2 '
                        'folder with metadata.yaml')
    parser.add_argument('--json', action='store_true', help='print the information as JSON')


def run(args) -> int:
    """Print the bag's information; 0 even when the bag is damaged (that is information)."""
    info = bag_info(args.bag)
    print(json.dumps(info, indent=2) if args.json else format_info(info, str(args.bag)))
    return 0
