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

"""``python -m joint_limits_qp bag recover BAG --out FIXED.mcap``: a valid bag of what is readable.

A recording killed (SIGKILL, power cut) has no summary and ends inside a chunk; a damaged one
has records that other tools stop at. Both are read with the project's damage-tolerant
:class:`~joint_limits_qp.bag.reader.BagReader`, and everything it reads is written anew with the
``mcap`` library's writer: the original schemas, channels (topic, encoding, metadata: the
recorded QoS and type hashes) and metadata records, every message with its log time, publish
time, sequence and bytes as recorded (nothing is decoded or re-encoded), in chunks with their
message indexes, then the summary (schemas, channels, statistics, chunk and metadata indexes,
summary offsets), the footer and the end magic. rosbag2's ``rosbag2`` record is written anew
for what the file now holds (its counts and times; the ROS distribution and custom data of the
bag's last such record, if it had one). rosbags, ``ros2 bag`` and Foxglove open the result.

The output is written to a temporary file next to it and renamed when complete, so an
interrupted recovery leaves no half-written file; it is then read back and must hold exactly
the messages written.
"""

from dataclasses import dataclass
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple

from mcap.writer import CompressionType, IndexType, Writer
import yaml

from .reader import BagReader, BagReadReport, ReadLimits
from .rosbag2 import (
    bag_metadata,
    dump,
    METADATA_RECORD,
    parse_qos_profiles,
    QOS_KEY,
    ROS_DISTRO,
    SERIALIZED_METADATA,
    TopicRecord,
    TYPE_HASH_KEY,
)
from .writer import LIBRARY
from ..errors import BagError

#: Uncompressed bytes per chunk of the recovered file (rosbag2's MCAP default is of this size).
CHUNK_SIZE = 1024 * 1024


@dataclass
class Recovery:
    """What :func:`recover` did.

    Attributes:
        out: the file written.
        messages: messages written.
        topics: ``{topic: messages written}``.
        report: the read of the damaged bag (what was lost, and where).
    """

    out: Path
    messages: int
    topics: Dict[str, int]
    report: BagReadReport


def recover(bag, out, limits: Optional[ReadLimits] = None) -> Recovery:
    """Write everything readable in ``bag`` to a valid, indexed MCAP file ``out``.

    Args:
        bag: a ``.mcap`` file or a rosbag2 folder (its files are written into one).
        out: the ``.mcap`` to write (replaced if it exists; parent folders created).
        limits: a :class:`~joint_limits_qp.bag.reader.ReadLimits` (default limits).

    Raises:
        BagError: no bag at ``bag``, ``out`` is the bag itself or inside it, ``out`` cannot be
            written, or the written file does not read back as written.
    """
    bag, out = Path(bag), Path(out)
    source = bag.resolve()
    target = out.resolve()
    if target == source or source in target.parents:
        raise BagError(f'{out}: is {"the bag itself" if target == source else "inside the bag"}'
                       '; write the recovered file elsewhere')
    reader = BagReader(bag, limits=limits)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + '.partial')
        stream = open(partial, 'wb')
    except OSError as err:
        raise BagError(f'{out}: cannot write ({err.strerror or err})') from None
    schemas: Dict[Tuple, int] = {}
    channels: Dict[Tuple, int] = {}
    topics: Dict[str, int] = {}
    records: Dict[str, Dict[str, Any]] = {}
    times: List[int] = []
    try:
        with stream:
            writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD,
                            index_types=IndexType.ALL, use_chunking=True, use_statistics=True,
                            use_summary_offsets=True, enable_crcs=True)
            writer.start(profile='ros2', library=f'{LIBRARY} bag recover')
            for message in reader.raw():
                schema, channel, record = message.schema, message.channel, message.record
                schema_key = (schema.name, schema.encoding, bytes(schema.data))
                schema_id = schemas.get(schema_key)
                if schema_id is None:
                    schema_id = schemas[schema_key] = writer.register_schema(*schema_key)
                channel_key = (channel.topic, channel.message_encoding, schema_id,
                               tuple(sorted(channel.metadata.items())))
                channel_id = channels.get(channel_key)
                if channel_id is None:
                    channel_id = channels[channel_key] = writer.register_channel(
                        channel.topic, channel.message_encoding, schema_id,
                        dict(channel.metadata))
                writer.add_message(channel_id, log_time=record.log_time, data=record.data,
                                   publish_time=record.publish_time, sequence=record.sequence)
                topics[channel.topic] = topics.get(channel.topic, 0) + 1
                records.setdefault(channel.topic, {'msgtype': message.msgtype,
                                                   'metadata': channel.metadata})
                times.append(record.log_time)
            metadata = dict(reader.report.metadata)
            rosbag2 = _rosbag2_record(metadata.pop(METADATA_RECORD, None), records, topics,
                                      min(times, default=None), max(times, default=None),
                                      out.name)
            for name, data in metadata.items():
                writer.add_metadata(name, data)
            writer.add_metadata(METADATA_RECORD, rosbag2)
            writer.finish()
        _check(partial, topics)
        os.replace(partial, out)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return Recovery(out, sum(topics.values()), topics, reader.report)


def _rosbag2_record(previous: Optional[Mapping[str, str]], channels: Dict[str, Dict[str, Any]],
                    counts: Dict[str, int], start_ns: Optional[int], end_ns: Optional[int],
                    name: str) -> Dict[str, str]:
    """rosbag2's metadata record of the recovered file."""
    distro, custom = ROS_DISTRO, None
    try:
        known = yaml.safe_load((previous or {}).get(SERIALIZED_METADATA, '')) or {}
        distro = str(known.get('ros_distro') or distro)
        custom = known.get('custom_data') or None
    except (yaml.YAMLError, AttributeError):
        pass    # an unreadable record: what the recovered file holds is written anyway
    topics = []
    for topic, entry in channels.items():
        try:
            qos = parse_qos_profiles(entry['metadata'].get(QOS_KEY, ''))
        except (yaml.YAMLError, KeyError, TypeError, ValueError):
            qos = []
        topics.append(TopicRecord(topic, entry['msgtype'], qos,
                                  entry['metadata'].get(TYPE_HASH_KEY, ''), counts[topic]))
    metadata = bag_metadata([name], topics, start_ns, end_ns, custom, distro)
    return {SERIALIZED_METADATA: dump(metadata)}


def _check(path: Path, topics: Dict[str, int]):
    """The written file must read back complete, with the counts written."""
    reader = BagReader(path)
    got: Dict[str, int] = {}
    for message in reader.raw():
        got[message.topic] = got.get(message.topic, 0) + 1
    if got != topics or not reader.report.complete:
        raise BagError(f'{path}: the recovered file does not read back as written '
                       f'({reader.report.describe()}); nothing was replaced')
