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

"""The reader: every message a ROS 2 MCAP bag still holds, in bounded time and memory.

:func:`read_messages` and :class:`BagReader` walk the records of the file itself with mcap's
record parsers and decode with mcap_ros2's decoder. They do not need the summary, so they read
files that were never finalised, cut short or damaged: they yield every message they can decode
and fill a :class:`BagReadReport` with what they could not (bytes unread, chunks that failed
their CRC, the time span of a cut chunk, undecodable messages). They are bounded on hostile
files (:class:`ReadLimits`): zeros and garbage are scanned at disk speed for the next chunk
whose header checks out, and reading resumes there; no chunk inflates past its declared size
nor past 64 MiB; a record's length running past the end is reported and skipped; messages
above the per-type limits (a JointState above 1000 joints) are skipped undecoded. An empty
file, a file that is not MCAP or a path without a bag raise
:class:`~joint_limits_qp.errors.BagError` with a one-line message.
"""

import contextlib
from dataclasses import dataclass, field, fields
import errno
import io
import os
from pathlib import Path
import struct
from typing import (
    Any,
    Callable,
    Dict,
    Iterable,
    Iterator,
    List,
    NamedTuple,
    Optional,
    Tuple,
    Union,
)
import zlib

import lz4.frame
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema, Statistics
from mcap_ros2.decoder import DecoderFactory
import yaml
import zstandard

from .layouts import joint_state_sizes
from .msg_definitions import normalize_type
from ..errors import BagError
from ..interfaces.topics import COMMAND_TYPE, DIAGNOSTICS_TYPE, GOAL_TYPE, JOINT_STATE_TYPE

_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_SIZE = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc

#: What the reader holds in memory at most, per record (see :class:`ReadLimits`).
MAX_CHUNK_BYTES = 64 * 1024 * 1024
#: Joints a ``sensor_msgs/msg/JointState`` may have when read (a UR5e has 6).
MAX_JOINTS = 1000
#: Largest message read, per type: about 1000 joints or values with room to spare.
MESSAGE_BYTE_LIMITS = {
    JOINT_STATE_TYPE: 1024 * 1024,
    COMMAND_TYPE: 1024 * 1024,
    GOAL_TYPE: 64 * 1024,
    DIAGNOSTICS_TYPE: 4 * 1024 * 1024,
}


@dataclass(frozen=True)
class ReadLimits:
    """What one record may cost the reader; larger ones are skipped and reported.

    A 500 Hz recording of the session's topics writes chunks of 32 KiB (``CHUNK_SIZE``) and
    messages of a few hundred bytes; rosbag2 writes chunks of about 1 MiB. The defaults are far
    above both and keep a hostile file (a chunk declaring gigabytes, a JointState with millions
    of joints) to a bounded time and memory.

    Attributes:
        max_chunk_bytes: uncompressed bytes of one chunk, as declared and as inflated.
        max_record_bytes: any other record read whole (schemas, metadata, the summary,
            messages outside chunks).
        max_joints: entries of each array of a ``sensor_msgs/msg/JointState``.
        message_bytes: bytes of one message, per type; types not listed have
            ``max_chunk_bytes``.
    """

    max_chunk_bytes: int = MAX_CHUNK_BYTES
    max_record_bytes: int = MAX_CHUNK_BYTES
    max_joints: int = MAX_JOINTS
    message_bytes: Dict[str, int] = field(default_factory=lambda: dict(MESSAGE_BYTE_LIMITS))

    def message_limit(self, msgtype: str) -> int:
        """The byte limit of one message of ``msgtype``."""
        return self.message_bytes.get(msgtype, self.max_chunk_bytes)


class RawMessage(NamedTuple):
    """One message as recorded, undecoded (see :meth:`BagReader.raw`)."""

    topic: str
    msgtype: str
    schema: Schema
    channel: Channel
    record: Message


class BagMessage(NamedTuple):
    """One decoded message: unpacks as ``(topic, msgtype, log_time_ns, message)``."""

    topic: str
    msgtype: str
    log_time_ns: int
    message: Any


#: Error lines a report keeps; the rest are counted.
MAX_ERRORS = 100


@dataclass
class BagReadReport:
    """What a read got, and what it could not (filled while iterating, final at the end).

    Attributes:
        files: the MCAP files read, in order.
        messages_read: messages yielded.
        topics: ``{topic: (msgtype, messages yielded)}``.
        messages_expected: messages of the selected topics that the files' summaries (or the
            rosbag2 metadata) announce; ``None`` when a file has neither.
        bytes_total: size of the files.
        bytes_unread: bytes that could not be used (a cut tail, corrupt records).
        truncated: a file ends inside its data section (no DataEnd record): not finalised
            (killed) or cut short; its unfinished last chunk is lost.
        summary_missing: a file has no valid summary/footer (``ros2 bag info`` needs one;
            ``python -m joint_limits_qp bag recover`` rewrites it).
        lost_time_range_ns: ``(first, last)`` log times of messages in chunks that were cut or
            corrupt, as far as their headers tell; ``None`` when unknown or nothing was lost.
        undecodable: messages of selected topics found but not decodable.
        too_large: messages skipped undecoded for being above :class:`ReadLimits`.
        damaged_records: problems with the file's structure (records, chunks, summary) rather
            than with what a message holds.
        out_of_order: messages whose log time is before the previous message's.
        missing_topics: selected topics with no message in the bag.
        errors: one line per problem (file, byte offset, what); the first
            :data:`MAX_ERRORS` (``errors_unlisted`` counts the others).
        errors_unlisted: problems beyond the first :data:`MAX_ERRORS`.
        notes: remarks that are not losses (e.g. no metadata.yaml, another profile).
        metadata: the MCAP metadata records, ``{name: {key: value}}``.
    """

    files: List[str] = field(default_factory=list)
    messages_read: int = 0
    topics: Dict[str, Tuple[str, int]] = field(default_factory=dict)
    messages_expected: Optional[int] = None
    bytes_total: int = 0
    bytes_unread: int = 0
    truncated: bool = False
    summary_missing: bool = False
    lost_time_range_ns: Optional[Tuple[int, int]] = None
    undecodable: int = 0
    too_large: int = 0
    damaged_records: int = 0
    out_of_order: int = 0
    missing_topics: List[str] = field(default_factory=list)
    errors: List[str] = field(default_factory=list)
    errors_unlisted: int = 0
    notes: List[str] = field(default_factory=list)
    metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)

    @property
    def messages_lost(self) -> Optional[int]:
        """Announced but not yielded messages, when the announcement is known."""
        if self.messages_expected is None:
            return None
        return max(0, self.messages_expected - self.messages_read)

    @property
    def needs_recovery(self) -> bool:
        """Whether a file lacks its summary or has damaged records.

        Tools that need the summary (rosbags, ``ros2 bag``, Foxglove) refuse such a file or
        stop at the damage; ``python -m joint_limits_qp bag recover`` writes a valid file of
        what was read.
        """
        return self.summary_missing or self.truncated or self.damaged_records > 0

    @property
    def complete(self) -> bool:
        """Nothing lost, nothing damaged: every message of the selected topics was yielded."""
        return (not self.errors and not self.truncated and not self.summary_missing
                and self.undecodable == 0 and self.too_large == 0 and self.bytes_unread == 0
                and self.messages_lost in (None, 0))

    def describe(self) -> str:
        """One line for a user: counts, and what was lost if anything."""
        text = f'{self.messages_read} messages on {len(self.topics)} topics'
        if self.complete:
            return text + ', bag complete'
        parts = []
        if self.truncated:
            parts.append('a file ends early (not finalised, or cut): what followed its last '
                         'whole chunk is lost')
        elif self.summary_missing:
            parts.append('no summary/footer (data complete)')
        if self.messages_lost:
            parts.append(f'{self.messages_lost} of {self.messages_expected} messages lost')
        if self.lost_time_range_ns is not None:
            first, last = self.lost_time_range_ns
            parts.append(f'lost log times {first * 1e-9:.3f}-{last * 1e-9:.3f} s')
        if self.bytes_unread:
            parts.append(f'{self.bytes_unread} of {self.bytes_total} bytes unreadable')
        if self.undecodable:
            parts.append(f'{self.undecodable} messages undecodable')
        if self.too_large:
            parts.append(f'{self.too_large} messages above the size limits skipped')
        if self.errors and not parts:
            parts.append(self.errors[0])
        if self.errors_unlisted:
            parts.append(f'{len(self.errors) + self.errors_unlisted} problems')
        return text + '; ' + '; '.join(parts)

    def _reset(self, errors: List[str], notes: List[str]):
        for f in fields(self):
            setattr(self, f.name, f.default_factory() if callable(f.default_factory)
                    else f.default)
        self.errors.extend(errors)
        self.notes.extend(notes)

    def _error(self, text: str):
        if len(self.errors) < MAX_ERRORS:
            self.errors.append(text)
        else:
            self.errors_unlisted += 1

    def _add_lost_range(self, first: int, last: int):
        if self.lost_time_range_ns is None:
            self.lost_time_range_ns = (first, last)
        else:
            self.lost_time_range_ns = (min(first, self.lost_time_range_ns[0]),
                                       max(last, self.lost_time_range_ns[1]))


def _one_line(err: BaseException) -> str:
    text = ' '.join(str(err).split()) or type(err).__name__
    return text if len(text) <= 200 else text[:197] + '...'


def _bag_files(path: Path, report: BagReadReport) -> Tuple[List[Path], Optional[Dict[str, int]]]:
    """The MCAP files of a bare file or a rosbag2 folder, and the metadata's topic counts."""
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if path.is_file() and path.name == 'metadata.yaml':
        path = path.parent
    if path.is_file():
        return [path], None
    metadata_file = path / 'metadata.yaml'
    if not metadata_file.is_file():
        files = sorted(path.glob('*.mcap'))
        if not files:
            raise BagError(f'{path}: a folder without metadata.yaml or .mcap files')
        report.notes.append(f'{path}: no metadata.yaml, reading its {len(files)} .mcap file(s)')
        return files, None
    try:
        info = yaml.safe_load(metadata_file.read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        raise BagError(f'{metadata_file}: not rosbag2 metadata ({_one_line(err)})') from None
    storage = info.get('storage_identifier')
    if storage not in (None, 'mcap'):
        raise BagError(f"{path}: storage '{storage}' is not MCAP; convert it with "
                       "'ros2 bag convert' or record with -s mcap")
    if str(info.get('compression_mode') or '').upper() == 'FILE':
        raise BagError(f"{path}: whole files compressed ({info.get('compression_format')}); "
                       'decompress them first')
    names = info.get('relative_file_paths') or [f.get('path') for f in info.get('files') or []]
    if not names:
        raise BagError(f'{metadata_file}: lists no bag files')
    counts = None
    topics = info.get('topics_with_message_count')
    if topics:
        with contextlib.suppress(KeyError, TypeError, ValueError):
            counts = {t['topic_metadata']['name']: int(t['message_count']) for t in topics}
    return [path / name for name in names], counts


def _open_checked(path: Path, single: bool, report: BagReadReport):
    """Open an MCAP file after checking its size and magic; ``None`` (reported) when unusable."""
    try:
        size = path.stat().st_size
        stream = open(path, 'rb')  # closed by the reader
    except OSError as err:
        problem = f'{path}: cannot open ({err.strerror or err})'
    else:
        head = stream.read(len(_MAGIC))
        if head == _MAGIC:
            return stream, size
        stream.close()
        if size == 0:
            problem = f'{path}: empty file (0 bytes), not an MCAP bag'
        elif head == b'SQLite f':
            problem = f"{path}: a SQLite (.db3) bag, not MCAP; convert it with 'ros2 bag convert'"
        elif _MAGIC.startswith(head):
            problem = f'{path}: cut within the MCAP magic ({size} bytes): nothing to read'
        else:
            problem = f'{path}: not an MCAP file (starts with {head!r})'
    if single:
        raise BagError(problem)
    report.errors.append(problem)
    return None


class _Damaged(Exception):
    """A record that cannot be used; the text says why."""


#: The opcodes MCAP defines (0x00 is reserved: zero-filled space is no record).
_OPCODES = frozenset(range(0x01, 0x10))
#: The fixed fields of each record's body: a shorter body is not that record.
_MIN_BODY = {Opcode.HEADER: 8, Opcode.FOOTER: 20, Opcode.SCHEMA: 14, Opcode.CHANNEL: 16,
             Opcode.MESSAGE: 22, Opcode.CHUNK: 40, Opcode.MESSAGE_INDEX: 6,
             Opcode.CHUNK_INDEX: 68, Opcode.ATTACHMENT: 36, Opcode.ATTACHMENT_INDEX: 44,
             Opcode.STATISTICS: 46, Opcode.METADATA: 8, Opcode.METADATA_INDEX: 20,
             Opcode.SUMMARY_OFFSET: 17, Opcode.DATA_END: 4}
_CHUNK_HEAD = struct.Struct('<BQQQQII')  # opcode, length, start, end, uncompressed, crc, len
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
_CHUNK_COMPRESSIONS = ('', 'zstd', 'lz4', 'none')
_MAX_COMPRESSION_NAME = 16
#: Bytes read to check a chunk's header.
_PEEK = _CHUNK_HEAD.size + _MAX_COMPRESSION_NAME + 8
#: Bytes scanned at a time when looking for the next chunk after damage.
_BLOCK = 4 * 1024 * 1024
_ZEROS_VIEW = memoryview(bytes(_BLOCK + _PEEK))
#: The most a compressor can inflate one byte to: zstd's RLE blocks (3 bytes for 128 KiB),
#: lz4's 255 repeats per length byte.
_MAX_RATIO = {'zstd': 44_000, 'lz4': 256}


def size_text(count: int) -> str:
    for unit, scale in (('GB', 1e9), ('MB', 1e6), ('kB', 1e3)):
        if count >= scale:
            return f'{count / scale:.1f} {unit}'
    return f'{count} bytes'


def _chunk_length(head: bytes, at: int, room: int) -> Optional[Tuple[int, int, str]]:
    """``(declared body length, body length its fields add up to, compression)`` or ``None``.

    ``head`` holds the bytes from ``at`` on (at least :data:`_PEEK` of them unless the file ends
    first); ``room`` is what is left of the section from ``at``. ``None`` when the bytes at
    ``at`` are no chunk: another opcode, no room for the fixed fields, an unknown compression,
    or records that end outside the section.
    """
    if len(head) - at < _CHUNK_HEAD.size:
        return None
    opcode, declared, first, last, _, _, name_length = _CHUNK_HEAD.unpack_from(head, at)
    if opcode != Opcode.CHUNK or first > last or name_length > _MAX_COMPRESSION_NAME:
        return None
    name_at = at + _CHUNK_HEAD.size
    if len(head) < name_at + name_length + 8:
        return None
    try:
        compression = head[name_at:name_at + name_length].decode('ascii')
    except UnicodeDecodeError:
        return None
    if compression not in _CHUNK_COMPRESSIONS:
        return None
    records, = struct.unpack_from('<Q', head, name_at + name_length)
    content = 40 + name_length + records
    if content > room - 9:
        return None
    return declared, content, compression


class _FileReader:
    """The records of one MCAP file, framing checked, errors reported instead of raised.

    Nothing is read whole before its size is checked against :class:`ReadLimits`; damage (a
    record whose length runs past the end, an unknown opcode, zeros or garbage) makes the walk
    look for the next chunk whose header checks out, block by block, so a damaged region costs
    a scan at disk speed and the chunks after it are read.
    """

    def __init__(self, path: Path, stream, size: int, report: BagReadReport,
                 limits: Optional['ReadLimits'] = None):
        self.path = path
        self.stream = stream
        self.size = size
        self.report = report
        self.limits = ReadLimits() if limits is None else limits
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.statistics: Optional[Statistics] = None
        self.data_end = size
        self.cut: Optional[Tuple[int, Optional[int], bytes]] = None
        self._buffer: Optional[bytearray] = None
        #: ``(channel_id, sequence, log_time, publish_time, data size) -> bool``: whether to
        #: skip a message before its data are copied (set by the BagReader).
        self.skip_message: Optional[Callable[[int, int, int, int, int], bool]] = None

    def error(self, what: str, offset: Optional[int] = None):
        """Report damage to the file's structure (:meth:`BagReadReport.needs_recovery`)."""
        self.report.damaged_records += 1
        self.message_error(what, offset)

    def message_error(self, what: str, offset: Optional[int] = None):
        """Report a problem with what a record holds (a message, a definition)."""
        where = self.path.name if offset is None else f'{self.path.name}: byte {offset}'
        self.report._error(f'{where}: {what}')

    def _read_at(self, offset: int, count: int) -> bytes:
        self.stream.seek(offset)
        return self.stream.read(count)

    def read_summary(self) -> bool:
        """Schemas, channels and statistics from the summary; ``False`` when there is none."""
        if self.size < 2 * len(_MAGIC) + _FOOTER_SIZE:
            return False
        footer_at = self.size - len(_MAGIC) - _FOOTER_SIZE
        tail = self._read_at(footer_at, _FOOTER_SIZE + len(_MAGIC))
        opcode, length, summary_start, _, crc = struct.unpack('<BQQQI', tail[:_FOOTER_SIZE])
        if tail[_FOOTER_SIZE:] != _MAGIC or opcode != Opcode.FOOTER or length != 20:
            return False
        if summary_start == 0:
            return True  # finalised, with an empty summary
        if not len(_MAGIC) <= summary_start <= footer_at:
            self.error('footer points outside the file; summary ignored', footer_at)
            return False
        if footer_at - summary_start > self.limits.max_record_bytes:
            self.error(f'summary of {size_text(footer_at - summary_start)} is above the limit of '
                       f'{size_text(self.limits.max_record_bytes)} (max_record_bytes); summary '
                       'ignored', summary_start)
            return False
        section = self._read_at(summary_start, footer_at - summary_start)
        if crc and zlib.crc32(tail[:_FOOTER_SIZE - 4], zlib.crc32(section)) != crc:
            self.error('summary fails its CRC; summary ignored', summary_start)
            return False
        self.data_end = summary_start
        for offset, opcode, body in self._walk(summary_start, footer_at):
            try:
                if opcode == Opcode.SCHEMA:
                    schema = Schema.read(ReadDataStream(io.BytesIO(body)))
                    self.schemas[schema.id] = schema
                elif opcode == Opcode.CHANNEL:
                    channel = Channel.read(ReadDataStream(io.BytesIO(body)))
                    self.channels[channel.id] = channel
                elif opcode == Opcode.STATISTICS:
                    self.statistics = Statistics.read(ReadDataStream(io.BytesIO(body)))
            except Exception as err:  # a damaged record must not end the read
                self.error(f'summary record unreadable ({_one_line(err)})', offset)
        self.cut = None
        return True

    # -- walking the records ------------------------------------------------------------------

    def _next_chunk(self, start: int, end: int) -> Tuple[Optional[int], bool]:
        """The offset of the next plausible chunk in ``[start, end)``, and whether all was zero.

        Scans blocks of :data:`_BLOCK` bytes with ``bytes.find`` for the chunk opcode and
        checks each hit's header (:func:`_chunk_length`), so zeros and garbage go at disk speed.
        """
        zeros = True
        position = start
        if self._buffer is None:
            self._buffer = bytearray(_BLOCK + _PEEK)  # one buffer: no allocation per block
        view = memoryview(self._buffer)
        while position < end:
            data_at = self._data_from(position, end)
            if data_at > position:  # a hole of a sparse file: zeros, not even read
                position = data_at
                continue
            self.stream.seek(position)
            count = self.stream.readinto(view[:min(_BLOCK + _PEEK, end - position)])
            if not count:
                break
            block = self._buffer if count == len(self._buffer) else view[:count].tobytes()
            usable = min(_BLOCK, count)
            hit = block.find(b'\x06', 0, usable)
            while hit >= 0:
                if _chunk_length(block, hit, end - position - hit) is not None:
                    break
                hit = block.find(b'\x06', hit + 1, usable)
            before = usable if hit < 0 else hit
            if zeros and view[:before] != _ZEROS_VIEW[:before]:
                zeros = False
            if hit >= 0:
                return position + hit, zeros
            position += usable
        return None, zeros

    def _data_from(self, position: int, end: int) -> int:
        """Where the file's data resume from ``position`` (the end of a hole), at most ``end``."""
        if not hasattr(os, 'SEEK_DATA'):
            return position
        descriptor = self.stream.fileno()
        # The buffered stream keeps its own idea of the descriptor's offset: put it back.
        kept = os.lseek(descriptor, 0, os.SEEK_CUR)
        try:
            return min(os.lseek(descriptor, position, os.SEEK_DATA), end)
        except OSError as err:  # ENXIO: only a hole is left; others: no hole support
            return end if err.errno == errno.ENXIO else position
        finally:
            os.lseek(descriptor, kept, os.SEEK_SET)

    def _skip_damage(self, offset: int, end: int, what: str,
                     found: Optional[Tuple[Optional[int], bool]] = None) -> Optional[int]:
        """Report the damage at ``offset`` and return where reading resumes (``None``: end).

        ``found`` is :meth:`_next_chunk`'s answer from ``offset + 1`` when already known.
        """
        resume, zeros = self._next_chunk(offset + 1, end) if found is None else found
        stop = end if resume is None else resume
        kind = 'zeros' if zeros and what == 'no MCAP record' else what
        self.report.bytes_unread += stop - offset
        if resume is None:
            self.error(f'{kind}: {size_text(stop - offset)} up to the end of the '
                       f'{"summary" if end < self.size - len(_MAGIC) else "file"} '
                       'hold no chunk and are skipped', offset)
        else:
            self.error(f'{kind}: {size_text(stop - offset)} skipped, reading resumes at the '
                       f'chunk at byte {resume}', offset)
        return resume

    def _walk(self, start: int, end: int) -> Iterator[Tuple[int, int, bytes]]:
        """Yield ``(offset, opcode, body)`` of the usable records of ``[start, end)``.

        A record cut by the end (and no chunk after it) ends the walk and is kept in
        :attr:`cut` as ``(offset, opcode or None, first bytes of its body)``.
        """
        limits = self.limits
        position = start
        while position < end:
            head = self._read_at(position, min(_PEEK, end - position))
            if len(head) < 9:
                self.cut = (position, None, b'')
                return
            opcode, length = struct.unpack_from('<BQ', head)
            if opcode == Opcode.CHUNK:
                found = _chunk_length(head, 0, end - position)
                if found is None:
                    if 9 + length > end - position and len(head) < _PEEK:
                        self.cut = (position, opcode, head[9:])  # the file ends in its header
                        return
                    found = self._next_chunk(position + 1, end)
                    if found[0] is None and 9 + length > end - position:
                        self.cut = (position, opcode, head[9:])
                        return
                    if len(head) >= 25:
                        first, last = struct.unpack_from('<QQ', head, 9)
                        if first <= last:  # else no times to trust
                            self.report._add_lost_range(first, last)
                    position = self._skip_damage(position, end, 'chunk with damaged fields',
                                                 found)
                    if position is None:
                        return
                    continue
                declared, content, _ = found
                if declared != content:
                    self.error(f'chunk declares {declared} bytes but its fields add up to '
                               f'{content}: read by its fields', position)
                length = content
                if length > limits.max_chunk_bytes + limits.max_chunk_bytes // 8 + 4096:
                    self.error(f'chunk of {size_text(length)} is above the limit of '
                               f'{size_text(limits.max_chunk_bytes)} (max_chunk_bytes): skipped '
                               'unread', position)
                    self.report.bytes_unread += 9 + length
                    self.report._add_lost_range(*struct.unpack_from('<QQ', head, 9))
                    position += 9 + length
                    continue
            elif opcode >= 0x80 and 9 + length <= end - position:
                position += 9 + length  # a private record (MCAP reserves 0x80-0xff): skipped
                continue
            elif opcode not in _OPCODES or length < _MIN_BODY.get(opcode, 0):
                position = self._skip_damage(position, end, 'no MCAP record')
                if position is None:
                    return
                continue
            elif 9 + length > end - position:
                found = self._next_chunk(position + 1, end)
                if found[0] is None:
                    self.cut = (position, opcode, head[9:])
                    return
                position = self._skip_damage(
                    position, end, f'a record (opcode {opcode:#04x}) declares {length} '
                    f'bytes, past the end of the file ({end - position - 9} left)', found)
                continue
            elif opcode == Opcode.ATTACHMENT:
                position += 9 + length  # not used: never read
                continue
            elif opcode == Opcode.MESSAGE and self.skip_message is not None and len(head) >= 31 \
                    and self.skip_message(*_MESSAGE_HEAD.unpack_from(head, 9), length - 22):
                position += 9 + length  # not selected, or above its type's limit: never read
                continue
            elif length > limits.max_record_bytes:
                self.error(f'record (opcode {opcode:#04x}) of {size_text(length)} is above the '
                           f'limit of {size_text(limits.max_record_bytes)} (max_record_bytes): '
                           'skipped unread', position)
                self.report.bytes_unread += 9 + length
                position += 9 + length
                continue
            yield position, opcode, self._read_at(position + 9, length)
            position += 9 + length

    def _chunk_records(self, chunk: Chunk, offset: int) -> Iterator[Any]:
        """The schemas, channels and messages of a chunk, inflated within the limits."""
        data = _inflate(chunk, self.limits.max_chunk_bytes)
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise _Damaged('its records fail their CRC')
        position, size = 0, len(data)
        while position < size:
            if size - position < 9:
                raise _Damaged(f'{size - position} stray bytes at its end')
            opcode, length = struct.unpack_from('<BQ', data, position)
            if opcode not in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE) \
                    or length > size - position - 9 or length < _MIN_BODY[opcode]:
                raise _Damaged(f'no record at its byte {position} (opcode {opcode:#04x}, '
                               f'length {length})')
            at = position + 9
            position = at + length
            if opcode == Opcode.MESSAGE:
                channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, at)
                if self.skip_message is None or not self.skip_message(
                        channel_id, sequence, log_time, publish_time, length - 22):
                    yield Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                                  publish_time=publish_time, data=data[at + 22:position])
                continue
            stream = ReadDataStream(io.BytesIO(data[at:position]))
            if opcode == Opcode.SCHEMA:
                yield Schema.read(stream)
            else:
                yield Channel.read(stream)

    def records(self) -> Iterator[Any]:
        """Schemas, channels, messages and metadata of the data section, in file order."""
        report = self.report
        data_end_seen = False
        for offset, opcode, body in self._walk(len(_MAGIC), self.data_end):
            try:
                if opcode == Opcode.CHUNK:
                    chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
                    inner = self._chunk_records(chunk, offset)
                    try:
                        first = next(inner, None)
                    except Exception as err:  # inflating, CRC, framing
                        self.error(f'chunk unreadable ({_one_line(err)})', offset)
                        report.bytes_unread += 9 + len(body)
                        report._add_lost_range(chunk.message_start_time,
                                               chunk.message_end_time)
                        continue
                    if first is not None:
                        yield first
                    yield from inner
                elif opcode == Opcode.MESSAGE:
                    yield Message.read(ReadDataStream(io.BytesIO(body)), len(body))
                elif opcode == Opcode.SCHEMA:
                    yield Schema.read(ReadDataStream(io.BytesIO(body)))
                elif opcode == Opcode.CHANNEL:
                    yield Channel.read(ReadDataStream(io.BytesIO(body)))
                elif opcode == Opcode.METADATA:
                    yield Metadata.read(ReadDataStream(io.BytesIO(body)))
                elif opcode == Opcode.HEADER:
                    header = Header.read(ReadDataStream(io.BytesIO(body)))
                    if header.profile != 'ros2':
                        report.notes.append(
                            f"{self.path.name}: profile '{header.profile}', not 'ros2'")
                elif opcode in (Opcode.DATA_END, Opcode.FOOTER):  # FOOTER: DataEnd skipped
                    data_end_seen = True
                    break
            except _Damaged as err:  # inside a chunk, after some of its records
                self.error(f'chunk partly unreadable ({err}): the rest of it is lost', offset)
                report._add_lost_range(chunk.message_start_time, chunk.message_end_time)
            except Exception as err:  # a damaged record must not end the read
                self.error(f'record (opcode {opcode:#04x}) unreadable ({_one_line(err)})',
                           offset)
                report.bytes_unread += 9 + len(body)
        if self.cut:
            offset, opcode, partial = self.cut
            report.bytes_unread += self.data_end - offset
            if opcode == Opcode.CHUNK and len(partial) >= 16:
                # A chunk's record starts with the log times of its first and last message.
                first, last = struct.unpack('<QQ', partial[:16])
                report._add_lost_range(first, last)
            self.error(f'file ends inside a record ({self.data_end - offset} bytes unreadable)',
                       offset)
        if not data_end_seen:
            report.truncated = True


def _inflate(chunk: Chunk, limit: int) -> bytes:
    """A chunk's records, never more than ``limit`` bytes nor more than the chunk declares.

    Raises:
        _Damaged: the declared size is above ``limit`` or impossible for the compressed size,
            the data inflate to another size, or do not decompress.
    """
    declared = chunk.uncompressed_size
    compression = chunk.compression
    packed = len(chunk.data)
    if declared > limit:
        raise _Damaged(f'declares {size_text(declared)} uncompressed, above the limit of '
                       f'{size_text(limit)} (max_chunk_bytes); not decompressed')
    if compression in ('', 'none'):
        if packed != declared:
            raise _Damaged(f'uncompressed, but declares {declared} bytes for {packed}')
        return chunk.data
    if declared > _MAX_RATIO[compression] * packed + 64:
        raise _Damaged(f'declares {size_text(declared)} from {size_text(packed)} of '
                       f'{compression}, more than it can inflate to')
    try:
        if compression == 'zstd':
            framed = zstandard.frame_content_size(chunk.data)
            if framed >= 0 and framed != declared:
                raise _Damaged(f'declares {declared} bytes, its zstd frame {framed}')
            reader = zstandard.ZstdDecompressor().stream_reader(
                io.BytesIO(chunk.data), read_across_frames=True)
            pieces, got = [], 0
            while got <= declared:
                piece = reader.read(declared + 1 - got)
                if not piece:
                    break
                pieces.append(piece)
                got += len(piece)
            data = b''.join(pieces)
        else:
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data,
                                                                max_length=declared + 1)
    except _Damaged:
        raise
    except Exception as err:  # zstd/lz4 errors on corrupt data
        raise _Damaged(f'{compression} data corrupt ({_one_line(err)})') from None
    if len(data) != declared:
        more = 'more' if len(data) > declared else 'fewer'
        raise _Damaged(f'inflates to {more} than the {declared} bytes it declares')
    return data


class BagReader:
    """Reads a ROS 2 MCAP bag, a bare ``.mcap`` or a rosbag2 folder, and reports losses.

    Files are checked when the reader is made (:class:`BagError` for a missing path, an empty
    or non-MCAP file, a folder without a bag); messages are decoded lazily while iterating, in
    file order (the order they were written in), files in the order of ``metadata.yaml``.
    :attr:`report` is complete once the iteration ends.

    Args:
        path: a ``.mcap`` file, a rosbag2 folder (its ``metadata.yaml`` lists the files) or the
            ``metadata.yaml`` itself.
        topics: topics to yield (default all).
        report: a report object to fill (default a new one, :attr:`report`).
        limits: what one record or message may cost (default :class:`ReadLimits`).
    """

    def __init__(self, path: Union[str, Path], topics: Optional[Iterable[str]] = None,
                 report: Optional[BagReadReport] = None, limits: Optional[ReadLimits] = None):
        self.path = Path(path)
        self.limits = ReadLimits() if limits is None else limits
        self.topics = None if topics is None else frozenset(topics)
        self.report = BagReadReport() if report is None else report
        files, self._metadata_counts = _bag_files(self.path, self.report)
        self._files: List[Path] = []
        for file in files:
            if not file.is_file():
                if len(files) == 1:
                    raise BagError(f'{file}: listed in metadata.yaml but missing')
                self.report.errors.append(f'{file}: listed in metadata.yaml but missing')
                continue
            opened = _open_checked(file, len(files) == 1, self.report)
            if opened is not None:
                opened[0].close()
                self._files.append(file)
        if not self._files:
            raise BagError(f'{self.path}: no readable MCAP file ({self.report.errors[0]})')
        self._initial_errors = list(self.report.errors)
        self._initial_notes = list(self.report.notes)

    def __iter__(self) -> Iterator[BagMessage]:
        return self._iterate(decode=True)

    def raw(self) -> Iterator[RawMessage]:
        """Every message whose channel and schema are known, undecoded, in file order.

        The report is filled as by iterating, except that nothing is decoded: messages that
        would not decode, or are above the message limits, are yielded too (they are what was
        recorded); ``undecodable`` counts only messages without a channel or schema.
        """
        return self._iterate(decode=False)

    def _iterate(self, decode: bool) -> Iterator[Any]:
        report = self.report
        # Each iteration starts a fresh report (same object, so callers holding it see it).
        report._reset(self._initial_errors, self._initial_notes)
        expected: Optional[int] = 0
        seen_topics = set()
        last_time = None
        factory = DecoderFactory()
        for path in self._files:
            opened = _open_checked(path, False, report)
            if opened is None:
                continue
            stream, size = opened
            with stream:
                report.files.append(str(path))
                report.bytes_total += size
                reader = _FileReader(path, stream, size, report, self.limits)
                reader.skip_message = self._skipper(reader, decode)
                if not reader.read_summary():
                    report.summary_missing = True
                if reader.statistics is None:
                    expected = None
                elif expected is not None:
                    expected += sum(
                        count for channel_id, count in
                        reader.statistics.channel_message_counts.items()
                        if channel_id in reader.channels
                        and self._selected(reader.channels[channel_id].topic))
                decoders: Dict[int, Any] = {}
                for record in reader.records():
                    if isinstance(record, Message):
                        if decode:
                            decoded = self._decode(record, reader, decoders, factory)
                        else:
                            decoded = self._undecoded(record, reader, decoders)
                        if decoded is None:
                            continue
                        topic, msgtype, message = decoded
                        seen_topics.add(topic)
                        if last_time is not None and record.log_time < last_time:
                            report.out_of_order += 1
                        last_time = record.log_time
                        report.messages_read += 1
                        count = report.topics.get(topic, (msgtype, 0))[1]
                        report.topics[topic] = (msgtype, count + 1)
                        yield (BagMessage(topic, msgtype, record.log_time, message) if decode
                               else message)
                    elif isinstance(record, Schema):
                        reader.schemas.setdefault(record.id, record)
                    elif isinstance(record, Channel):
                        reader.channels.setdefault(record.id, record)
                    elif isinstance(record, Metadata):
                        report.metadata[record.name] = dict(record.metadata)
        if expected is None and self._metadata_counts is not None:
            expected = sum(c for t, c in self._metadata_counts.items() if self._selected(t))
            report.notes.append('expected message counts from metadata.yaml')
        report.messages_expected = expected
        if self.topics is not None:
            report.missing_topics = sorted(self.topics - seen_topics)

    def _selected(self, topic: str) -> bool:
        return self.topics is None or topic in self.topics

    def _decode(self, record: Message, reader: _FileReader, decoders: Dict[int, Any],
                factory: DecoderFactory) -> Optional[Tuple[str, str, Any]]:
        report = self.report
        channel = reader.channels.get(record.channel_id)
        if channel is None:
            report.undecodable += 1
            if record.channel_id not in decoders:
                decoders[record.channel_id] = None
                reader.message_error(f'messages on channel {record.channel_id}, whose definition '
                                     'was lost: skipped')
            return None
        if not self._selected(channel.topic):
            return None
        entry = decoders.get(record.channel_id)
        if entry is None and record.channel_id not in decoders:
            entry = self._decoder_for(channel, reader, factory)
            decoders[record.channel_id] = entry
        if entry is None:
            report.undecodable += 1
            return None
        msgtype, decode = entry
        problem = self._too_large(msgtype, record.data)
        if problem:
            report.too_large += 1
            reader.message_error(f'{channel.topic}: a message at log time {record.log_time} ns '
                                 f'{problem}: skipped')
            return None
        try:
            return channel.topic, msgtype, decode(record.data)
        except Exception as err:  # one bad message must not end the read
            report.undecodable += 1
            reader.message_error(f'{channel.topic}: a message at log time {record.log_time} '
                                 f'ns does not decode as {msgtype} ({_one_line(err)})')
            return None

    def _skipper(self, reader: _FileReader, decode: bool):
        """The reader's ``skip_message``: topics not selected, and (decoding) the too large."""
        report, limits = self.report, self.limits

        def skip(channel_id, sequence, log_time, publish_time, size) -> bool:
            channel = reader.channels.get(channel_id)
            if channel is None:
                return False  # reported where the message is decoded
            if not self._selected(channel.topic):
                return True
            if not decode:
                return False
            schema = reader.schemas.get(channel.schema_id)
            if schema is None:
                return False
            msgtype = normalize_type(schema.name)
            limit = limits.message_limit(msgtype)
            if size <= limit:
                return False
            report.too_large += 1
            reader.message_error(f'{channel.topic}: a message at log time {log_time} ns is '
                                 f'{size_text(size)}, above the limit of {size_text(limit)} for '
                                 f'{msgtype}: skipped')
            return True

        return skip

    def _undecoded(self, record: Message, reader: _FileReader, seen: Dict[int, Any]
                   ) -> Optional[Tuple[str, str, RawMessage]]:
        report = self.report
        channel = reader.channels.get(record.channel_id)
        schema = None if channel is None else reader.schemas.get(channel.schema_id)
        if channel is not None and not self._selected(channel.topic):
            return None
        if schema is None:
            report.undecodable += 1
            if record.channel_id not in seen:
                seen[record.channel_id] = None
                what = (f'channel {record.channel_id}' if channel is None
                        else f'{channel.topic} (schema {channel.schema_id})')
                reader.message_error(f'messages on {what}, whose definition was lost: skipped')
            return None
        msgtype = normalize_type(schema.name)
        return channel.topic, msgtype, RawMessage(channel.topic, msgtype, schema, channel, record)

    def _too_large(self, msgtype: str, data: bytes) -> Optional[str]:
        """Why a message is above the limits (checked before decoding), or ``None``."""
        limit = self.limits.message_limit(msgtype)
        if len(data) > limit:
            return (f'is {size_text(len(data))}, above the limit of {size_text(limit)} for '
                    f'{msgtype}')
        if msgtype == JOINT_STATE_TYPE:
            joints = joint_state_sizes(data, self.limits.max_joints)
            if joints is not None:
                return (f'has {joints} joints, above the limit of {self.limits.max_joints} '
                        '(max_joints)')
        return None

    def _decoder_for(self, channel: Channel, reader: _FileReader, factory: DecoderFactory):
        schema = reader.schemas.get(channel.schema_id)
        if schema is None:
            reader.message_error(f'{channel.topic}: no schema (id {channel.schema_id}): skipped')
            return None
        try:
            decode = factory.decoder_for(channel.message_encoding, schema)
        except Exception as err:  # mcap_ros2 raises on bad definitions
            reader.message_error(f'{channel.topic}: definition of {schema.name} unparsable '
                                 f'({_one_line(err)}): skipped')
            return None
        if decode is None:
            reader.message_error(f"{channel.topic}: encoding '{channel.message_encoding}' with "
                                 f"schema encoding '{schema.encoding}' is not ROS 2 CDR: skipped")
            return None
        return normalize_type(schema.name), decode

    def read_all(self) -> List[BagMessage]:
        """All messages as a list (the report is then complete)."""
        return list(self)


def read_messages(path: Union[str, Path], topics: Optional[Iterable[str]] = None,
                  report: Optional[BagReadReport] = None) -> Iterator[BagMessage]:
    """Yield ``(topic, msgtype, log_time_ns, message)`` of a ROS 2 MCAP bag.

    A bare ``.mcap`` or a rosbag2 folder. A cut or damaged file yields what can be read;
    ``report`` (pass one to get it) then says what was lost. See :class:`BagReader`.

    Raises:
        BagError: at the call, for a missing path, an empty or non-MCAP file, no bag files.
    """
    return iter(BagReader(path, topics, report))
