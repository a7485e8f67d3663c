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

"""ROS 2 bags in MCAP: a recorder that loses nothing, and a reader that survives damage.

Writing (:class:`McapRecorder`) uses mcap_ros2's writer: profile ``ros2``, schemas named
``pkg/msg/Type`` of encoding ``ros2msg`` whose data are the Jazzy ``.msg`` texts with their
dependencies (:mod:`joint_limits_qp.msg_definitions`), messages in CDR, a Statistics record and
the summary. That is what rosbag2_storage_mcap needs, so ``ros2 bag info FILE.mcap`` and
``ros2 bag play FILE.mcap`` open the bare file, and Foxglove opens it too.

What survives what:

- the ``with`` block ending normally, by an exception or by Ctrl-C (KeyboardInterrupt): the file
  is finalised (last chunk, summary, footer) in ``__exit__``; a second Ctrl-C while finalising is
  held back until the file is complete. An unclosed recorder is finalised when garbage-collected
  or at interpreter exit.
- SIGKILL, a power cut, ``os._exit``: nothing runs. Messages are grouped in chunks, each
  written out when it holds ``chunk_size`` bytes (uncompressed, 32 KiB by default) or when a
  message comes ``flush_period`` (50 ms by default) of recorded time after the last one written
  out, and handed to the operating system at once (no user-space buffer). The file then holds
  every message but those of the chunk being filled: less than 50 ms of recorded time, whatever
  the topics' rates and sizes (for log times that do not go backwards). The file has no
  summary; :func:`read_messages` reads it and says so, and ``python -m joint_limits_qp bag
  recover`` rewrites it into a file every tool opens.

Reading (:func:`read_messages`, :class:`BagReader`) walks the records of the file itself with
mcap's record parsers and decodes with mcap_ros2's decoder. It does not need the summary, so it
reads files that were never finalised, cut short or damaged: it yields every message it can
decode and fills a :class:`BagReadReport` with what it could not (bytes unread, chunks that
failed their CRC, the time span of a cut chunk, undecodable messages). It is bounded on hostile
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
import math
import os
from pathlib import Path
import signal
import struct
import threading
from typing import (
    Any,
    Callable,
    Dict,
    Iterable,
    Iterator,
    List,
    NamedTuple,
    Optional,
    Sequence,
    Tuple,
    Union,
)
import weakref
import zlib

import lz4.frame
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema, Statistics
from mcap.writer import CompressionType
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer
import numpy as np
import zstandard

from .errors import BagError, InvalidStateError
from .messages import (
    bounds_to_dict,
    command_to_dict,
    DIAGNOSTIC_LEVELS,
    diagnostics_to_dict,
    joint_state_to_dict,
    pose_goal_to_dict,
    stamp_to_dict,
)
from .msg_definitions import full_text, MSG_DEFINITIONS, normalize_type
from .state import JointStateSample, PoseGoal

JOINT_STATES_TOPIC = '/joint_states'
COMMAND_TOPIC = '/forward_position_controller/commands'
GOAL_TOPIC = '/controller/goal_pose'
DIAGNOSTICS_TOPIC = '/diagnostics'
BOUNDS_TOPIC = '/controller/bounds'

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
COMMAND_TYPE = 'std_msgs/msg/Float64MultiArray'
GOAL_TYPE = 'geometry_msgs/msg/PoseStamped'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
BOUNDS_TYPE = 'std_msgs/msg/Float64MultiArray'

#: Uncompressed bytes per chunk at most.
CHUNK_SIZE = 32 * 1024
#: Recorded seconds after which the chunk being filled is written out: what a SIGKILL can cost
#: at most, whatever the topics' rates and sizes.
FLUSH_PERIOD = 0.05

_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_SIZE = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc
_COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 'none': CompressionType.NONE}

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


# -- writing ------------------------------------------------------------------------------------

class _WriteThrough(io.BufferedWriter):
    """A file that hands every write to the OS at once.

    mcap's writer writes whole records (a finished chunk and its indexes at a time); buffering
    them in user space would leave the last chunk in the process's memory, lost on SIGKILL.
    """

    def write(self, data):
        count = super().write(data)
        self.flush()
        return count


@contextlib.contextmanager
def _sigint_held_back():
    """Delay a Ctrl-C until the block is done (only in the main thread, default handler)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            raise KeyboardInterrupt


def _finish(writer: Ros2Writer, stream: io.BufferedWriter):
    try:
        writer.finish()
    finally:
        stream.close()


def _finish_quietly(writer: Ros2Writer, stream: io.BufferedWriter):
    with contextlib.suppress(Exception):
        _finish(writer, stream)


_STAMP = struct.Struct('<II')  # builtin_interfaces/Time as mcap_ros2 writes it (sec, nanosec)
_F64 = np.dtype('<f8')
#: Layouts kept per message type; a session has one or two (more would be a new frame id or
#: joint set each message, which then take the generic path).
_MAX_TEMPLATES = 8


class _Template:
    r"""mcap_ros2's CDR encoding of one fixed message layout, and where its numbers go in it.

    The session's periodic messages keep one layout for the whole run: the same frame id, joint
    names and array lengths; only the stamp and the float64 values change. In CDR, where each
    field lands (and the padding before it) depends only on the lengths of what precedes it, so
    a message of the same layout is mcap_ros2's encoding of any message of that layout with the
    stamp and the float64 sequences overwritten in place: the same bytes (tested against
    mcap_ros2 in test/test_recording.py), in ~1 us instead of mcap_ros2's ~10-25 us of pure
    Python per message.

    The offsets are found, not computed: the template is encoded by mcap_ros2 with sentinel
    values, each of which must occur exactly once; a probe with other values is then encoded
    both ways and must come out identical, else the layout is not used (``build`` returns
    ``None``) and its messages take the generic path.
    """

    __slots__ = ('_data', '_stamp', '_slots')

    def __init__(self, data: bytes, stamp: Optional[int], slots: Sequence[Tuple[int, int]]):
        self._data = data
        self._stamp = stamp
        self._slots = tuple(slots)

    @classmethod
    def build(cls, encode: Callable[[Any], bytes],
              make: Callable[[Optional[Dict[str, int]], List[List[float]]], Any],
              stamped: bool, sizes: Sequence[int]) -> Optional['_Template']:
        """The template of the layout that ``make(stamp, arrays)`` builds, or ``None``.

        Args:
            encode: mcap_ros2's encoder of the type.
            make: the message (as the generic path builds it) for a stamp dict (``None`` when
                not ``stamped``) and one list of floats per variable float64 sequence.
            stamped: whether the message has a header stamp to patch.
            sizes: the lengths of the variable float64 sequences.
        """
        def sentinels(offset):
            # Distinct doubles no real field holds (exponent -900), one per value.
            return [[math.ldexp(1.0 + (offset + 64 * j + i) * 2.0 ** -30, -900)
                     for i in range(size)] for j, size in enumerate(sizes)]

        stamp = {'sec': 0x5A3C5A3C, 'nanosec': 987654321} if stamped else None
        arrays = sentinels(1)
        try:
            data = encode(make(stamp, arrays))
        except Exception:  # the generic path raises the proper error for this message
            return None

        def where(pattern):
            at = data.find(pattern)
            return at if at >= 0 and data.find(pattern, at + 1) < 0 else None

        stamp_at = where(_STAMP.pack(stamp['sec'], stamp['nanosec'])) if stamped else None
        slots = [(where(struct.pack(f'<{len(values)}d', *values)) if values else 0, len(values))
                 for values in arrays]
        if (stamped and stamp_at is None) or any(at is None for at, _ in slots):
            return None
        template = cls(data, stamp_at, slots)
        probe_stamp = {'sec': 1234567, 'nanosec': 89} if stamped else None
        probe = [[(-1.0) ** i * (i + 1.5) * math.pi for i in range(size)] for size in sizes]
        expected = encode(make(probe_stamp, probe))
        got = template.encode(probe_stamp, [np.array(values, dtype=_F64) for values in probe])
        return template if got == expected else None

    def encode(self, stamp: Optional[Dict[str, int]], arrays: Sequence[np.ndarray]) -> bytes:
        """The message for ``stamp`` and the float64 sequences (``'<f8'`` arrays of the sizes).

        The callers guarantee the sizes (they are part of the layout's key): a wrong one would
        change the message's length.
        """
        data = bytearray(self._data)
        if self._stamp is not None:
            _STAMP.pack_into(data, self._stamp, stamp['sec'], stamp['nanosec'])
        for (at, size), values in zip(self._slots, arrays, strict=True):
            if size:
                data[at:at + 8 * size] = values.tobytes()
        return bytes(data)


def _log_time_ns(t: float) -> int:
    if not (isinstance(t, (int, float)) and math.isfinite(t) and t >= 0.0):
        raise InvalidStateError(f'log time {t!r} s: must be finite and >= 0')
    return round(t * 1e9)


class McapRecorder:
    """Records a session to a ROS 2 MCAP bag (see the module for what survives a crash).

    Use it as a context manager::

        with McapRecorder(out / 'session.mcap') as bag:
            bag.write_joint_state(t, sample)
            bag.write_command(t, q_cmd)

    Times ``t`` are seconds (the package's clock, e.g. simulated time from 0) and become the
    messages' ``log_time`` and ``publish_time`` in nanoseconds.

    Args:
        path: the ``.mcap`` file to write (replaced if it exists; parent folders created).
        goal_topic: topic of the goal poses.
        chunk_size: uncompressed bytes per chunk at most.
        flush_period: recorded seconds after which the chunk being filled is written out,
            even if not full; ``None``: only full chunks are. What a SIGKILL can lose is what
            was written since, less than this much recorded time (log times that do not go
            backwards).
        compression: ``'zstd'`` (rosbag2's default for MCAP), ``'lz4'`` or ``'none'``.
        diagnostics_name: ``DiagnosticStatus.name`` of the controller's diagnostics.
        hardware_id: ``DiagnosticStatus.hardware_id``.
        metadata: MCAP metadata records to write first, ``{name: {key: value}}`` (strings),
            e.g. the method and configuration of the run.

    Raises:
        BagError: the file cannot be created, or a bad argument.
    """

    def __init__(self, path: Union[str, Path], *, goal_topic: str = GOAL_TOPIC,
                 chunk_size: int = CHUNK_SIZE, compression: str = 'zstd',
                 diagnostics_name: str = 'joint_limits_qp: controller', hardware_id: str = '',
                 metadata: Optional[Dict[str, Dict[str, str]]] = None,
                 flush_period: Optional[float] = FLUSH_PERIOD):
        if compression not in _COMPRESSIONS:
            raise BagError(f'compression {compression!r}: expected one of {list(_COMPRESSIONS)}')
        if not isinstance(chunk_size, int) or chunk_size < 1024:
            raise BagError(f'chunk_size={chunk_size!r}: expected an integer >= 1024 bytes')
        _check_topic(goal_topic)
        if flush_period is not None and not (isinstance(flush_period, (int, float))
                                             and 0 < flush_period < math.inf):
            raise BagError(f'flush_period={flush_period!r}: expected seconds > 0, or None')
        self._flush_ns = None if flush_period is None else max(1, round(flush_period * 1e9))
        self._flushed_ns: Optional[int] = None
        self.path = Path(path)
        self.goal_topic = goal_topic
        self.diagnostics_name = diagnostics_name
        self.hardware_id = hardware_id
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            raw = open(self.path, 'wb', buffering=0)  # closed by _finish
        except OSError as err:
            raise BagError(f'{self.path}: cannot create ({err.strerror or err})') from None
        self._stream = _WriteThrough(raw)
        self._writer = Ros2Writer(self._stream, chunk_size=chunk_size,
                                  compression=_COMPRESSIONS[compression])
        self._finalizer = weakref.finalize(self, _finish_quietly, self._writer, self._stream)
        self._schemas: Dict[str, Any] = {}
        self._topic_types: Dict[str, str] = {}
        self._extra_definitions: Dict[str, str] = {}
        self._counts: Dict[str, int] = {}
        self._closed = False
        # mcap_ros2's writer has no call that takes bytes already encoded: its mcap writer,
        # channel ids and encoders are used for the fixed layouts (_Template). Should a later
        # mcap_ros2 rename them, every message takes the generic path.
        self._mcap = getattr(self._writer, '_writer', None)
        self._ros2_channels = getattr(self._writer, '_channel_ids', None)
        self._ros2_encoders = getattr(self._writer, '_encoders', None)
        if not (hasattr(self._mcap, 'add_message') and isinstance(self._ros2_channels, dict)
                and isinstance(self._ros2_encoders, dict)):
            self._ros2_channels = None
        if not hasattr(self._mcap, 'flush'):
            raise BagError('this mcap library has no Writer.flush (mcap >= 1.2 needed for '
                           'flush_period); pass flush_period=None')
        self._templates: Dict[tuple, Optional[_Template]] = {}
        for name, data in (metadata or {}).items():
            self.add_metadata(name, data)

    # -- context manager and closing ------------------------------------------------------------

    def __enter__(self) -> 'McapRecorder':
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close()
        return False

    def close(self):
        """Finalise the file (last chunk, summary, footer) and close it; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._finalizer.detach()
        with _sigint_held_back():
            _finish(self._writer, self._stream)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` ran."""
        return self._closed

    @property
    def counts(self) -> Dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    # -- generic writing ------------------------------------------------------------------------

    def register_type(self, msgtype: str, definition: str):
        """Make a type outside :mod:`~joint_limits_qp.msg_definitions` writable.

        Args:
            msgtype: ``pkg/msg/Type``.
            definition: its full ``ros2msg`` text, dependencies included.
        """
        self._extra_definitions[normalize_type(msgtype)] = definition

    def _schema(self, msgtype: str):
        schema = self._schemas.get(msgtype)
        if schema is None:
            if msgtype in self._extra_definitions:
                text = self._extra_definitions[msgtype]
            elif msgtype in MSG_DEFINITIONS:
                text = full_text(msgtype)
            else:
                raise BagError(f'no message definition for {msgtype!r}: known are '
                               f'{sorted(MSG_DEFINITIONS)}; see McapRecorder.register_type')
            schema = self._writer.register_msgdef(msgtype, text)
            self._schemas[msgtype] = schema
        return schema

    def write(self, topic: str, msgtype: str, message: Any, t: float,
              publish_time: Optional[float] = None):
        """Write one message given as a dict (or an object with the message's fields).

        Args:
            topic: the topic, e.g. ``/joint_states``; one type per topic.
            msgtype: ``pkg/msg/Type`` (``pkg/Type`` is accepted).
            message: the fields, as :mod:`joint_limits_qp.messages` builds them.
            t: log time, seconds.
            publish_time: publish time, seconds (default ``t``).

        Raises:
            BagError: recorder closed, a topic already written with another type, no definition
                for the type, or a message that does not fit the type (nothing is written).
            InvalidStateError: a negative or non-finite time.
        """
        if self._closed:
            raise BagError(f'{self.path}: recorder closed, cannot write {topic}')
        msgtype = normalize_type(msgtype)
        known = self._topic_types.get(topic)
        if known is None:
            _check_topic(topic)
        elif known != msgtype:
            raise BagError(f'topic {topic} is {known}, cannot write a {msgtype} on it')
        log_time = _log_time_ns(t)
        publish = log_time if publish_time is None else _log_time_ns(publish_time)
        schema = self._schema(msgtype)
        # mcap_ros2 registers the channel before encoding: the topic is taken even if this
        # message fails to encode.
        self._topic_types[topic] = msgtype
        try:
            self._writer.write_message(topic, schema, message, log_time=log_time,
                                       publish_time=publish)
        except (ValueError, TypeError, AttributeError, KeyError, struct.error) as err:
            raise BagError(f'{topic}: message does not fit {msgtype}: {err}') from None
        self._counts[topic] = self._counts.get(topic, 0) + 1
        self._maybe_flush(log_time)

    def _maybe_flush(self, log_time: int):
        """Write the chunk being filled out once ``flush_period`` of recorded time passed."""
        if self._flush_ns is None:
            return
        if self._flushed_ns is None:
            self._flushed_ns = log_time
        elif log_time - self._flushed_ns >= self._flush_ns:
            self._mcap.flush()
            self._flushed_ns = log_time

    def add_metadata(self, name: str, data: Dict[str, str]):
        """Write an MCAP metadata record (string keys and values), e.g. the run's settings."""
        if self._closed:
            raise BagError(f'{self.path}: recorder closed, cannot add metadata {name!r}')
        self._writer.add_metadata(str(name), {str(k): str(v) for k, v in data.items()})

    # -- fixed layouts -------------------------------------------------------------------------

    def _template(self, topic: str, msgtype: str, key: tuple, make, stamped: bool,
                  sizes: Sequence[int]) -> Optional[_Template]:
        """The template of a layout, once the topic's first message went the generic way.

        That first message registers the schema, the channel and mcap_ros2's encoder, and
        checks the topic's type; ``None`` means: take the generic path.
        """
        channels = self._ros2_channels
        if channels is None or topic not in channels or self._topic_types.get(topic) != msgtype:
            return None
        try:
            return self._templates[key]
        except KeyError:
            pass
        if len(self._templates) >= _MAX_TEMPLATES:
            return None
        encoder = self._ros2_encoders.get(self._schemas[msgtype].id)
        template = None if encoder is None else _Template.build(encoder, make, stamped, sizes)
        self._templates[key] = template
        return template

    def _write_encoded(self, topic: str, data: bytes, t: float):
        """Write a message already encoded for a topic that has its channel."""
        if self._closed:
            raise BagError(f'{self.path}: recorder closed, cannot write {topic}')
        log_time = _log_time_ns(t)
        self._mcap.add_message(channel_id=self._ros2_channels[topic], log_time=log_time,
                               data=data, publish_time=log_time, sequence=0)
        self._counts[topic] += 1
        self._maybe_flush(log_time)

    # -- the session's topics -------------------------------------------------------------------

    def write_joint_state(self, t: float, sample: JointStateSample, frame_id: str = ''):
        """``/joint_states`` (sensor_msgs/msg/JointState), stamped with ``sample.stamp``."""
        try:
            position = np.asarray(sample.position, dtype=_F64)
            velocity = None if sample.velocity is None else np.asarray(sample.velocity,
                                                                       dtype=_F64)
            names = tuple(sample.names)
        except (TypeError, ValueError):
            position = velocity = names = None
        if position is not None and position.ndim == 1 and (
                velocity is None or velocity.ndim == 1):
            sizes = (position.size, 0 if velocity is None else velocity.size)

            def make(stamp, arrays):
                msg = joint_state_to_dict(sample, frame_id)
                msg['header']['stamp'] = stamp
                msg['position'], msg['velocity'] = arrays
                return msg

            template = self._template(JOINT_STATES_TOPIC, JOINT_STATE_TYPE,
                                      ('joint_state', frame_id, names, sizes), make, True, sizes)
            if template is not None:
                self._write_encoded(JOINT_STATES_TOPIC, template.encode(
                    stamp_to_dict(sample.stamp), (position, velocity)), t)
                return
        self.write(JOINT_STATES_TOPIC, JOINT_STATE_TYPE, joint_state_to_dict(sample, frame_id), t)

    def write_command(self, t: float, positions):
        """``/forward_position_controller/commands`` (std_msgs/msg/Float64MultiArray)."""
        values = np.asarray(positions, dtype=_F64)
        if values.ndim == 1:
            template = self._template(
                COMMAND_TOPIC, COMMAND_TYPE, ('command', values.size),
                lambda stamp, arrays: command_to_dict(arrays[0]), False, (values.size,))
            if template is not None:
                self._write_encoded(COMMAND_TOPIC, template.encode(None, (values,)), t)
                return
        self.write(COMMAND_TOPIC, COMMAND_TYPE, command_to_dict(positions), t)

    def write_goal(self, t: float, goal: PoseGoal):
        """The goal topic (geometry_msgs/msg/PoseStamped), stamped with ``goal.stamp``."""
        self.write(self.goal_topic, GOAL_TYPE, pose_goal_to_dict(goal), t)

    def write_diagnostics(self, t: float, method: str, solve_time_us: float, lower, upper,
                          status: str = 'OK', extra: Optional[Dict[str, Any]] = None, *,
                          level: Optional[int] = None, deadline_misses: Optional[int] = None):
        """The controller's diagnostics, on standard types only.

        - ``/diagnostics`` (diagnostic_msgs/msg/DiagnosticArray): one status named
          ``diagnostics_name`` whose message is ``status`` and whose key-values are ``method``,
          ``solve_time_us``, ``status``, ``deadline_misses`` (when given), then ``extra`` in its
          order (floats written with ``repr``, so they read back exactly);
        - ``/controller/bounds`` (std_msgs/msg/Float64MultiArray): the active acceleration
          bounds, the n lower then the n upper values, with a ``bound`` x ``joint`` layout.

        Args:
            t: time, seconds (header stamp and log time of both messages).
            method: the bound method's name.
            solve_time_us: the QP's solve time, microseconds.
            lower: lower acceleration bounds, controller joint order.
            upper: upper acceleration bounds.
            status: short status text (``'OK'``, the solver's status, a warning).
            extra: more key-values.
            level: the DiagnosticStatus level (0 OK, 1 WARN, 2 ERROR, 3 STALE); by default
                ``status`` when it names a level, else OK.
            deadline_misses: steps over the control period so far.
        """
        if level is None:
            level = DIAGNOSTIC_LEVELS.get(str(status).upper(), 0)
        values: List[Tuple[str, Any]] = [('method', method), ('solve_time_us', solve_time_us),
                                         ('status', status)]
        if deadline_misses is not None:
            values.append(('deadline_misses', int(deadline_misses)))
        values.extend((extra or {}).items())
        bounds = bounds_to_dict(lower, upper)  # checked before anything is written
        self.write(DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE, diagnostics_to_dict(
            t, self.diagnostics_name, str(status), values, level=level,
            hardware_id=self.hardware_id), t)
        self.write(BOUNDS_TOPIC, BOUNDS_TYPE, bounds, t)

    def write_bounds(self, t: float, lower, upper):
        """``/controller/bounds`` alone, for callers that write ``/diagnostics`` less often.

        ROS convention publishes ``/diagnostics`` at about 1 Hz (diagnostic_aggregator); the
        bounds change every step.
        """
        lower_values = np.asarray(lower, dtype=_F64)
        upper_values = np.asarray(upper, dtype=_F64)
        size = lower_values.size
        if lower_values.ndim == 1 and upper_values.shape == (size,) and size:
            template = self._template(
                BOUNDS_TOPIC, BOUNDS_TYPE, ('bounds', size),
                lambda stamp, arrays: bounds_to_dict(*arrays), False, (size, size))
            if template is not None:
                self._write_encoded(BOUNDS_TOPIC, template.encode(
                    None, (lower_values, upper_values)), t)
                return
        self.write(BOUNDS_TOPIC, BOUNDS_TYPE, bounds_to_dict(lower, upper), t)


def _check_topic(topic: str):
    if not isinstance(topic, str) or not topic.startswith('/') or topic.endswith('/') \
            or any(c.isspace() for c in topic):
        raise BagError(f'topic {topic!r}: expected an absolute ROS name like /joint_states')


# -- reading ------------------------------------------------------------------------------------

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
    import yaml  # only for folders: a bare .mcap needs no YAML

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


def _size(count: int) -> str:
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
            self.error(f'summary of {_size(footer_at - summary_start)} is above the limit of '
                       f'{_size(self.limits.max_record_bytes)} (max_record_bytes); summary '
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
            self.error(f'{kind}: {_size(stop - offset)} up to the end of the '
                       f'{"summary" if end < self.size - len(_MAGIC) else "file"} '
                       'hold no chunk and are skipped', offset)
        else:
            self.error(f'{kind}: {_size(stop - offset)} skipped, reading resumes at the '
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
                    self.error(f'chunk of {_size(length)} is above the limit of '
                               f'{_size(limits.max_chunk_bytes)} (max_chunk_bytes): skipped '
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
                self.error(f'record (opcode {opcode:#04x}) of {_size(length)} is above the limit '
                           f'of {_size(limits.max_record_bytes)} (max_record_bytes): skipped '
                           'unread', position)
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
        raise _Damaged(f'declares {_size(declared)} uncompressed, above the limit of '
                       f'{_size(limit)} (max_chunk_bytes); not decompressed')
    if compression in ('', 'none'):
        if packed != declared:
            raise _Damaged(f'uncompressed, but declares {declared} bytes for {packed}')
        return chunk.data
    if declared > _MAX_RATIO[compression] * packed + 64:
        raise _Damaged(f'declares {_size(declared)} from {_size(packed)} of {compression}, '
                       'more than it can inflate to')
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
                                 f'{_size(size)}, above the limit of {_size(limit)} for '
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
            return (f'is {_size(len(data))}, above the limit of {_size(limit)} for '
                    f'{msgtype}')
        if msgtype == JOINT_STATE_TYPE:
            joints = _joint_state_sizes(data, self.limits.max_joints)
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


def _joint_state_sizes(data: bytes, limit: int) -> Optional[int]:
    """The first array length above ``limit`` of a JointState's CDR, else ``None``.

    Walks the header and the names (at most ``limit`` of them) to the lengths of name,
    position, velocity and effort; a message too short to hold them is left to the decoder.
    """
    try:
        at = 4 + 8                                      # encapsulation, stamp
        at += 4 + struct.unpack_from('<I', data, at)[0]  # frame_id
        at = 4 + -(-(at - 4) // 4) * 4
        names, = struct.unpack_from('<I', data, at)
        if names > limit:
            return names
        at += 4
        for _ in range(names):
            at += 4 + struct.unpack_from('<I', data, at)[0]
            at = 4 + -(-(at - 4) // 4) * 4
        for _ in range(3):
            at = 4 + -(-(at - 4) // 4) * 4
            count, = struct.unpack_from('<I', data, at)
            if count > limit:
                return count
            at = 4 + -(-(at + 4 - 4) // 8) * 8 + 8 * count
    except struct.error:
        return None
    return None


def read_messages(path: Union[str, Path], topics: Optional[Iterable[str]] = None,
                  report: Optional[BagReadReport] = None) -> Iterator[BagMessage]:
    """Yield ``(topic, msgtype, log_time_ns, message)`` of a ROS 2 MCAP bag.

    A bare ``.mcap`` or a rosbag2 folder. A cut or damaged file yields what can be read;
    ``report`` (pass one to get it) then says what was lost. See :class:`BagReader`.

    Raises:
        BagError: at the call, for a missing path, an empty or non-MCAP file, no bag files.
    """
    return iter(BagReader(path, topics, report))
