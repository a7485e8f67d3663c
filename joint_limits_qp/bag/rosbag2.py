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

"""What ``ros2 bag record -s mcap`` (rosbag2 0.26.5, Jazzy) writes besides the messages.

- Each channel's metadata: ``offered_qos_profiles``, the QoS of the topic's publishers as
  rosbag2_storage serialises them (``serialize_rclcpp_qos_vector``: a YAML sequence of
  profiles, policies by name), and ``topic_type_hash``, the type's ``RIHS01_`` hash
  (:func:`~joint_limits_qp.bag.msg_definitions.type_hash`). ``ros2 bag play`` offers the recorded
  QoS (a latched topic is replayed latched); without it, its default (reliable, volatile).
- A metadata record named ``rosbag2`` whose ``serialized_metadata`` is the bag's metadata (the
  ``BagMetadata`` YAML of version 9: counts, times, files, topics with their QoS, ``ros_distro``)
  written when the file opens and again when it closes; ``ros2 bag info FILE.mcap`` reads the
  last one (``ROS Distro: jazzy``).
- For a bag folder, ``metadata.yaml``: the same YAML under ``rosbag2_bagfile_information``,
  next to ``<folder name>_0.mcap``.

The YAML is written as yaml-cpp's ``YAML::Dump`` writes it (block style, two-space indents,
``""`` for empty strings, ``~`` for null): byte for byte what ``ros2 bag record`` wrote for the
same publishers here (``test_ros_rosbag2.py``); any YAML parser reads it. The QoS profiles are
those rosbag2 discovers for the publishers (``get_publishers_info_by_topic``): with
rmw_cyclonedds on Jazzy, history and depth included (``keep_last``, 10 for the package's
publishers, 1 for the latched status); ``ros2 bag play`` offers the first profile with its
default history.
"""

from dataclasses import dataclass
import json
import re
from typing import Any, Dict, List, Mapping, Optional, Sequence

import yaml

# The publishers' QoS is the topics' (kept importable here, where the bag writes it).
from ..interfaces.topics import INFINITE, LATCHED, OFFERED_QOS, QosProfile, RELIABLE  # noqa: F401

#: The version of rosbag2's BagMetadata that rosbag2 0.26.5 writes.
METADATA_VERSION = 9
#: The distribution the recorded definitions and hashes are those of.
ROS_DISTRO = 'jazzy'
#: The name of rosbag2's MCAP metadata record, and its key.
METADATA_RECORD = 'rosbag2'
SERIALIZED_METADATA = 'serialized_metadata'
#: Channel metadata keys.
QOS_KEY = 'offered_qos_profiles'
TYPE_HASH_KEY = 'topic_type_hash'
#: A start time no message has (rosbag2's ``nanoseconds::max()`` before the first message).
NO_START = 2 ** 63 - 1

# -- yaml-cpp's emitter, for the values rosbag2 writes ------------------------------------------

_PLAIN = re.compile(r'[A-Za-z0-9_/.][A-Za-z0-9_/.\-]*')
_RESERVED = frozenset(('~', 'null', 'true', 'false', 'yes', 'no', 'on', 'off', 'y', 'n'))


def _scalar(value: Any) -> str:
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if text == '':
        return '""'
    if _PLAIN.fullmatch(text) and text.lower() not in _RESERVED:
        return text
    return json.dumps(text)


def _emit(value: Any, indent: int, lines: List[str]):
    pad = ' ' * indent
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, dict) and item:
                lines.append(f'{pad}{key}:')
                _emit(item, indent + 2, lines)
            elif isinstance(item, list) and item:
                lines.append(f'{pad}{key}:')
                _emit(item, indent + 2, lines)
            elif isinstance(item, list):
                lines.append(f'{pad}{key}:')
                lines.append(f'{pad}  []')
            elif isinstance(item, dict):
                lines.append(f'{pad}{key}:')
                lines.append(f'{pad}  {{}}')
            else:
                lines.append(f'{pad}{key}: {_scalar(item)}')
    elif isinstance(value, list):
        if not value:
            lines.append(f'{pad}[]')
        for item in value:
            if isinstance(item, (dict, list)) and item:
                nested: List[str] = []
                _emit(item, indent + 2, nested)
                lines.append(f'{pad}- {nested[0][indent + 2:]}')
                lines.extend(nested[1:])
            else:
                lines.append(f'{pad}- {_scalar(item)}')
    else:
        lines.append(f'{pad}{_scalar(value)}')


def dump(value: Any) -> str:
    """``value`` (dicts, lists, strings, ints, bools, ``None``) as ``YAML::Dump`` writes it."""
    lines: List[str] = []
    _emit(value, 0, lines)
    return '\n'.join(lines)


def qos_profiles_yaml(profiles: Sequence[QosProfile]) -> str:
    """A channel's ``offered_qos_profiles`` (``serialize_rclcpp_qos_vector``, version 9)."""
    return dump([profile.as_dict() for profile in profiles])


def parse_qos_profiles(text: str) -> List[QosProfile]:
    """The profiles of an ``offered_qos_profiles`` string (version 9); ``[]`` when empty."""
    if not text.strip():
        return []
    return [QosProfile.from_dict(item) for item in yaml.safe_load(text) or []]


@dataclass
class TopicRecord:
    """One topic of the bag metadata."""

    name: str
    msgtype: str
    offered_qos: Sequence[QosProfile]
    type_hash: str
    message_count: int = 0
    serialization_format: str = 'cdr'


def bag_metadata(files: Sequence[str], topics: Sequence[TopicRecord], start_ns: Optional[int],
                 end_ns: Optional[int], custom_data: Optional[Mapping[str, str]] = None,
                 ros_distro: str = ROS_DISTRO) -> Dict[str, Any]:
    """rosbag2's ``BagMetadata`` (version 9) of an MCAP bag, as a dict in rosbag2's key order.

    Args:
        files: the bag's file names (relative to the bag folder).
        topics: its topics, with their message counts.
        start_ns: log time of the first message (``None``: no message yet).
        end_ns: log time of the last message.
        custom_data: ``ros2 bag record --custom-data`` entries.
        ros_distro: ``ROS_DISTRO`` of the recording.
    """
    count = sum(topic.message_count for topic in topics)
    start = NO_START if start_ns is None else int(start_ns)
    duration = 0 if start_ns is None or end_ns is None else int(end_ns) - int(start_ns)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': topic.name,
                'type': topic.msgtype,
                'serialization_format': topic.serialization_format,
                'offered_qos_profiles': [p.as_dict() for p in topic.offered_qos],
                'type_description_hash': topic.type_hash,
            },
            'message_count': int(topic.message_count),
        } for topic in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': list(files),
        'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}
                  for name in files[:1]],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def metadata_yaml(metadata: Mapping[str, Any]) -> str:
    """A bag folder's ``metadata.yaml`` (no final newline, as rosbag2 writes it)."""
    return dump({'rosbag2_bagfile_information': dict(metadata)})
