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
(:class:`~joint_limits_qp.bag.reader.BagReadReport`): whether the bag is complete, what was lost,
and whether it needs ``bag recover`` to open in other tools. The messages are counted, not
decoded, so a long bag takes seconds; damage costs a scan at disk speed (see
``docs/recording.md``).
"""

from pathlib import Path
from typing import Any, Dict, Optional

import yaml

from .reader import BagReader, ReadLimits, size_text
from .rosbag2 import (
    METADATA_RECORD,
    parse_qos_profiles,
    QOS_KEY,
    SERIALIZED_METADATA,
    TYPE_HASH_KEY,
)

#: Problems printed in full; the rest are counted.
SHOWN_ERRORS = 10


def bag_info(path, limits: Optional[ReadLimits] = None) -> Dict[str, Any]:
    """What a bag holds and what is wrong with it, as a JSON-ready dict.

    Args:
        path: a ``.mcap`` file or a rosbag2 folder.
        limits: a :class:`~joint_limits_qp.bag.reader.ReadLimits` (default limits).

    Raises:
        BagError: no bag at ``path`` (missing, empty, not MCAP).
    """
    reader = BagReader(path, limits=limits)
    topics: Dict[str, Dict[str, Any]] = {}
    for message in reader.raw():
        t = message.record.log_time
        entry = topics.get(message.topic)
        if entry is None:
            topics[message.topic] = entry = {
                'type': message.msgtype, 'count': 0, 'first_ns': t, 'last_ns': t,
                'serialization': message.channel.message_encoding,
                'qos': _qos(message.channel.metadata),
                'type_hash': message.channel.metadata.get(TYPE_HASH_KEY) or None}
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
        'ros_distro': _ros_distro(report.metadata),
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


def _qos(metadata: Dict[str, str]) -> Optional[list]:
    """The recorded publishers' QoS, ``[{reliability, durability}, ...]``; ``None``: unknown."""
    try:
        profiles = parse_qos_profiles(metadata.get(QOS_KEY, ''))
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        return None
    return [{'reliability': p.reliability, 'durability': p.durability} for p in profiles] or None


def _ros_distro(metadata: Dict[str, Dict[str, str]]) -> Optional[str]:
    """The ``ros_distro`` of rosbag2's metadata record, if the bag has one."""
    try:
        known = yaml.safe_load(metadata[METADATA_RECORD][SERIALIZED_METADATA])
        return str(known['ros_distro']) or None
    except (KeyError, TypeError, yaml.YAMLError):
        return None


def _seconds(ns: Optional[int]) -> str:
    return 'none' if ns is None else f'{ns * 1e-9:.6f} s'


def format_info(info: Dict[str, Any], bag: str = 'BAG') -> str:
    """The text ``bag info`` prints for :func:`bag_info`'s dict."""
    duration = info['duration_s']
    lines = [
        f"Files:             {', '.join(Path(f).name for f in info['files'])}",
        f"Bag size:          {size_text(info['bytes'])}",
        'Storage id:        mcap',
        f"ROS Distro:        {info['ros_distro'] or 'unknown'}",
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
                     f"Serialization Format: {entry['serialization']} | QoS: "
                     f"{_qos_text(entry['qos'])}")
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


def _qos_text(qos: Optional[list]) -> str:
    if not qos:
        return 'unknown'
    return ', '.join(f"{p['reliability']} {p['durability']}" for p in qos)
