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

"""The recorder: a ROS 2 MCAP bag that loses nothing, as ``ros2 bag record -s mcap`` writes it.

:class:`McapRecorder` writes with the ``mcap`` library's writer: profile ``ros2``, schemas named
``pkg/msg/Type`` of encoding ``ros2msg`` whose data are the Jazzy ``.msg`` texts with their
dependencies (:mod:`joint_limits_qp.bag.msg_definitions`), channels of encoding ``cdr`` with
rosbag2's channel metadata (the publishers' ``offered_qos_profiles`` and the ``topic_type_hash``),
messages in CDR (:mod:`~joint_limits_qp.bag.layouts`), rosbag2's ``rosbag2`` metadata record at
the start and at the end (:mod:`~joint_limits_qp.bag.rosbag2`), a Statistics record and the
summary. ``ros2 bag info`` and ``ros2 bag play`` (rosbag2 0.26.5) open the file, report
``ROS Distro: jazzy`` and replay each topic with its recorded QoS (the latched status latched);
Foxglove and rosbags open it too. A path without the ``.mcap`` suffix is a bag folder, as
``ros2 bag record -o NAME`` makes it: ``NAME/NAME_0.mcap`` and, when the recorder closes,
``NAME/metadata.yaml``.

What survives what:

- the ``with`` block ending normally, by an exception or by Ctrl-C (KeyboardInterrupt): the file
  is finalised (last chunk, summary, footer, ``metadata.yaml``) in ``__exit__``; a second Ctrl-C
  while finalising is held back until the file is complete. An unclosed recorder is finalised
  when garbage-collected or at interpreter exit.
- SIGKILL, a power cut, ``os._exit``: nothing runs. Messages are grouped in chunks, each
  written out when it holds ``chunk_size`` bytes (uncompressed, 32 KiB by default) or when a
  message comes ``flush_period`` (50 ms by default) of recorded time after the last one written
  out, and handed to the operating system at once (no user-space buffer). The file then holds
  every message but those of the chunk being filled: less than 50 ms of recorded time, whatever
  the topics' rates and sizes (for log times that do not go backwards). The file has no
  summary (and a folder no ``metadata.yaml``); the package's reader reads it and says so, and
  ``python -m joint_limits_qp bag recover`` rewrites it into a file every tool opens.
"""

import contextlib
import io
import math
import os
from pathlib import Path
import signal
import struct
import threading
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union
import weakref

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer
import numpy as np

from .layouts import Encoder, encoder, F64, Template
from .msg_definitions import (
    definitions_from_text,
    full_text,
    MSG_DEFINITIONS,
    normalize_type,
    type_hash,
)
from .rosbag2 import (
    bag_metadata,
    dump,
    METADATA_RECORD,
    metadata_yaml,
    OFFERED_QOS,
    QOS_KEY,
    qos_profiles_yaml,
    QosProfile,
    SERIALIZED_METADATA,
    TopicRecord,
    TYPE_HASH_KEY,
)
from .. import __version__
from ..errors import BagError, InvalidStateError
from ..interfaces.messages import (
    bounds_to_dict,
    command_to_dict,
    DIAGNOSTIC_LEVELS,
    diagnostics_to_dict,
    joint_state_to_dict,
    pose_goal_to_dict,
    stamp_to_dict,
    trajectory_to_dict,
)
from ..interfaces.state import JointStateSample, PoseGoal
from ..interfaces.topics import (
    BOUNDS_TOPIC,
    BOUNDS_TYPE,
    COMMAND_TOPIC,
    COMMAND_TYPE,
    DIAGNOSTICS_TOPIC,
    DIAGNOSTICS_TYPE,
    GOAL_TOPIC,
    GOAL_TYPE,
    JOINT_STATE_TYPE,
    JOINT_STATES_TOPIC,
    TRAJECTORY_TOPIC,
    TRAJECTORY_TYPE,
)

#: Uncompressed bytes per chunk at most.
CHUNK_SIZE = 32 * 1024
#: Recorded seconds after which the chunk being filled is written out: what a SIGKILL can cost
#: at most, whatever the topics' rates and sizes.
FLUSH_PERIOD = 0.05
#: The MCAP header's library field.
LIBRARY = f'{LIBRARY_IDENTIFIER} joint_limits_qp/{__version__}'
#: The bag file of a bag folder, as rosbag2 names its first file.
FOLDER_FILE = '{name}_0.mcap'

_COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 'none': CompressionType.NONE}
#: Layouts kept per message type; a session has one or two (more would be a new frame id or
#: joint set each message, which then take the generic path).
_MAX_TEMPLATES = 8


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


def _log_time_ns(t: float) -> int:
    if not (isinstance(t, (int, float)) and math.isfinite(t) and t >= 0.0):
        raise InvalidStateError(f'log time {t!r} s: must be finite and >= 0')
    return round(t * 1e9)


def _check_topic(topic: str):
    if not isinstance(topic, str) or not topic.startswith('/') or topic.endswith('/') \
            or any(c.isspace() for c in topic):
        raise BagError(f'topic {topic!r}: expected an absolute ROS name like /joint_states')


class _Channel:
    """A topic being written: its MCAP channel, type, encoder, QoS, hash and count."""

    __slots__ = ('id', 'msgtype', 'encode', 'qos', 'type_hash', 'count')

    def __init__(self, channel_id: int, msgtype: str, encode: Encoder,
                 qos: Sequence[QosProfile], hash_string: str):
        self.id = channel_id
        self.msgtype = msgtype
        self.encode = encode
        self.qos = tuple(qos)
        self.type_hash = hash_string
        self.count = 0


class _Bag:
    """The open file and what its rosbag2 metadata needs: what the finaliser closes.

    Kept apart from :class:`McapRecorder` so that the finaliser of an abandoned recorder holds
    no reference to the recorder.
    """

    def __init__(self, file: Path, folder: Optional[Path], stream: io.BufferedWriter,
                 writer: Writer, custom_data: Optional[Mapping[str, str]]):
        self.file = file
        self.folder = folder
        self.stream = stream
        self.writer = writer
        self.custom_data = dict(custom_data) if custom_data else None
        self.channels: Dict[str, _Channel] = {}
        self.start_ns: Optional[int] = None
        self.end_ns: Optional[int] = None
        self.finished = False

    def metadata(self) -> Dict[str, Any]:
        topics = [TopicRecord(topic, channel.msgtype, channel.qos, channel.type_hash,
                              channel.count) for topic, channel in self.channels.items()]
        return bag_metadata([self.file.name], topics, self.start_ns, self.end_ns,
                            self.custom_data)

    def write_metadata_record(self):
        self.writer.add_metadata(METADATA_RECORD, {SERIALIZED_METADATA: dump(self.metadata())})

    def finish(self):
        if self.finished:
            return
        self.finished = True
        try:
            self.write_metadata_record()
            self.writer.finish()
        finally:
            self.stream.close()
        if self.folder is not None:
            target = self.folder / 'metadata.yaml'
            partial = target.with_name('metadata.yaml.partial')
            partial.write_text(metadata_yaml(self.metadata()))
            os.replace(partial, target)

    def finish_quietly(self):
        with contextlib.suppress(Exception):
            self.finish()


def _open(path: Path) -> Tuple[Path, Optional[Path], io.BufferedWriter]:
    """The file to write (and the bag folder, if any), opened unbuffered."""
    folder = None
    if path.suffix != '.mcap' and path.exists():
        raise BagError(f'{path}: exists; a bag folder is never overwritten (rosbag2 refuses '
                       'too): choose another name, or a .mcap file')
    try:
        if path.suffix == '.mcap':
            path.parent.mkdir(parents=True, exist_ok=True)
            file = path
        else:
            path.mkdir(parents=True)
            folder = path
            file = path / FOLDER_FILE.format(name=path.name)
        raw = open(file, 'wb', buffering=0)  # closed by _Bag.finish
    except OSError as err:
        raise BagError(f'{path}: cannot create ({err.strerror or err})') from None
    return file, folder, _WriteThrough(raw)


class McapRecorder:
    """Records a session to a ROS 2 MCAP bag (see the module for what survives a crash).

    Use it as a context manager::

        with McapRecorder(out / 'session.mcap') as bag:
            bag.write_joint_state(t, sample)
            bag.write_command(t, q_cmd)

    Times ``t`` are seconds (the package's clock, e.g. simulated time from 0) and become the
    messages' ``log_time`` and ``publish_time`` in nanoseconds.

    Args:
        path: the ``.mcap`` file to write (replaced if it exists; parent folders created), or,
            without that suffix, a bag folder to create (``NAME/NAME_0.mcap`` and
            ``NAME/metadata.yaml``; an existing one is refused).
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
        qos: the QoS offered by each topic's publishers, ``{topic: profile or [profiles]}``,
            written as the channel's ``offered_qos_profiles``; topics not given have
            :data:`~joint_limits_qp.bag.rosbag2.OFFERED_QOS` (the package's publishers; the
            goal topic's under any name), others none (``ros2 bag play`` then offers its
            default).
        custom_data: the rosbag2 metadata's ``custom_data`` (``ros2 bag record --custom-data``).

    Raises:
        BagError: the file cannot be created, or a bad argument.
    """

    def __init__(self, path: Union[str, Path], *, goal_topic: str = GOAL_TOPIC,
                 chunk_size: int = CHUNK_SIZE, compression: str = 'zstd',
                 diagnostics_name: str = 'joint_limits_qp: controller', hardware_id: str = '',
                 metadata: Optional[Dict[str, Dict[str, str]]] = None,
                 flush_period: Optional[float] = FLUSH_PERIOD,
                 qos: Optional[Mapping[str, Union[QosProfile, Sequence[QosProfile]]]] = None,
                 custom_data: Optional[Mapping[str, str]] = None):
        if compression not in _COMPRESSIONS:
            raise BagError(f'compression {compression!r}: expected one of {list(_COMPRESSIONS)}')
        if not isinstance(chunk_size, int) or chunk_size < 1024:
            raise BagError(f'chunk_size={chunk_size!r}: expected an integer >= 1024 bytes')
        _check_topic(goal_topic)
        if flush_period is not None and not (isinstance(flush_period, (int, float))
                                             and 0 < flush_period < math.inf):
            raise BagError(f'flush_period={flush_period!r}: expected seconds > 0, or None')
        self._qos: Dict[str, Tuple[QosProfile, ...]] = {
            topic: (profile,) for topic, profile in OFFERED_QOS.items()}
        self._qos[goal_topic] = (OFFERED_QOS[GOAL_TOPIC],)
        for topic, given in (qos or {}).items():
            profiles = (given,) if isinstance(given, QosProfile) else tuple(given)
            if not all(isinstance(p, QosProfile) for p in profiles):
                raise BagError(f'qos of {topic}: expected QosProfile(s), got {given!r}')
            self._qos[topic] = profiles
        self._flush_ns = None if flush_period is None else max(1, round(flush_period * 1e9))
        self._flushed_ns: Optional[int] = None
        self.goal_topic = goal_topic
        self.diagnostics_name = diagnostics_name
        self.hardware_id = hardware_id
        file, folder, stream = _open(Path(path))
        #: The bag as given: the ``.mcap`` file or the bag folder.
        self.path = Path(path)
        #: The MCAP file written (a folder's ``NAME_0.mcap``).
        self.file = file
        writer = Writer(stream, chunk_size=chunk_size, compression=_COMPRESSIONS[compression],
                        enable_crcs=True)
        self._writer = writer
        self._bag = _Bag(file, folder, stream, writer, custom_data)
        self._finalizer = weakref.finalize(self, self._bag.finish_quietly)
        writer.start(profile='ros2', library=LIBRARY)
        self._schemas: Dict[str, int] = {}
        self._types: Dict[str, Tuple[Mapping[str, str], str, Encoder]] = {}
        self._closed = False
        #: Whether the fixed layouts (:class:`~joint_limits_qp.bag.layouts.Template`) are used;
        #: the tests switch them off to compare with the generic encoder.
        self.fixed_layouts = True
        self._templates: Dict[tuple, Optional[Template]] = {}
        self._bag.write_metadata_record()   # as rosbag2 does when it opens a bag
        for name, data in (metadata or {}).items():
            self.add_metadata(name, data)

    # -- context manager and closing ------------------------------------------------------------

    def __enter__(self) -> 'McapRecorder':
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.close()
        return False

    def close(self):
        """Finalise the bag (last chunk, rosbag2 metadata, summary, footer, metadata.yaml).

        Safe to call twice.
        """
        if self._closed:
            return
        self._closed = True
        self._finalizer.detach()
        with _sigint_held_back():
            self._bag.finish()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` ran."""
        return self._closed

    @property
    def counts(self) -> Dict[str, int]:
        """Messages written so far, per topic."""
        return {topic: channel.count for topic, channel in self._bag.channels.items()}

    # -- generic writing ------------------------------------------------------------------------

    def register_type(self, msgtype: str, definition: str):
        """Make a type outside :mod:`~joint_limits_qp.bag.msg_definitions` writable.

        Args:
            msgtype: ``pkg/msg/Type``.
            definition: its full ``ros2msg`` text, dependencies included (the types it uses
                that the text leaves out are taken from
                :mod:`~joint_limits_qp.bag.msg_definitions`).

        Raises:
            BagError: a definition that does not parse.
        """
        msgtype = normalize_type(msgtype)
        definitions = {**MSG_DEFINITIONS, **definitions_from_text(msgtype, definition)}
        try:
            encode = encoder(msgtype, definitions)
        except (KeyError, ValueError) as err:
            raise BagError(f'{msgtype}: definition unusable ({err})') from None
        self._types[msgtype] = (definitions, definition, encode)

    def _type(self, msgtype: str) -> Tuple[Mapping[str, str], str, Encoder]:
        """``(definitions, full text, encoder)`` of a type the recorder can write."""
        known = self._types.get(msgtype)
        if known is None:
            if msgtype not in MSG_DEFINITIONS:
                raise BagError(f'no message definition for {msgtype!r}: known are '
                               f'{sorted(MSG_DEFINITIONS)}; see McapRecorder.register_type')
            known = (MSG_DEFINITIONS, full_text(msgtype), encoder(msgtype))
            self._types[msgtype] = known
        return known

    def _channel(self, topic: str, msgtype: str) -> _Channel:
        """The topic's channel, registered (schema first) when it has none yet."""
        channel = self._bag.channels.get(topic)
        if channel is not None:
            return channel
        definitions, text, encode = self._type(msgtype)
        try:
            hash_string = type_hash(msgtype, definitions)
        except (KeyError, ValueError):
            hash_string = ''   # what rosbag2 writes for a type without a hash
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            schema_id = self._writer.register_schema(msgtype, SchemaEncoding.ROS2,
                                                     text.encode())
            self._schemas[msgtype] = schema_id
        qos = self._qos.get(topic, ())
        channel_id = self._writer.register_channel(
            topic, MessageEncoding.CDR, schema_id,
            {QOS_KEY: qos_profiles_yaml(qos), TYPE_HASH_KEY: hash_string})
        channel = _Channel(channel_id, msgtype, encode, qos, hash_string)
        self._bag.channels[topic] = channel
        return channel

    def write(self, topic: str, msgtype: str, message: Any, t: float,
              publish_time: Optional[float] = None):
        """Write one message given as a dict (or an object with the message's fields).

        Args:
            topic: the topic, e.g. ``/joint_states``; one type per topic.
            msgtype: ``pkg/msg/Type`` (``pkg/Type`` is accepted).
            message: the fields, as :mod:`joint_limits_qp.interfaces.messages` builds them.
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
        known = self._bag.channels.get(topic)
        if known is None:
            _check_topic(topic)
        elif known.msgtype != msgtype:
            raise BagError(f'topic {topic} is {known.msgtype}, cannot write a {msgtype} on it')
        log_time = _log_time_ns(t)
        publish = log_time if publish_time is None else _log_time_ns(publish_time)
        encode = known.encode if known is not None else self._type(msgtype)[2]
        try:
            data = encode(message)
        except (ValueError, TypeError, AttributeError, KeyError, OverflowError,
                struct.error) as err:
            raise BagError(f'{topic}: message does not fit {msgtype}: {err}') from None
        # Registered once a message fits: a refused first message leaves the topic free.
        self._add(self._channel(topic, msgtype), data, log_time, publish)

    def _add(self, channel: _Channel, data: bytes, log_time: int, publish_time: int):
        self._writer.add_message(channel_id=channel.id, log_time=log_time, data=data,
                                 publish_time=publish_time, sequence=0)
        channel.count += 1
        bag = self._bag
        if bag.start_ns is None or log_time < bag.start_ns:
            bag.start_ns = log_time
        if bag.end_ns is None or log_time > bag.end_ns:
            bag.end_ns = log_time
        self._maybe_flush(log_time)

    def _maybe_flush(self, log_time: int):
        """Write the chunk being filled out once ``flush_period`` of recorded time passed."""
        if self._flush_ns is None:
            return
        if self._flushed_ns is None:
            self._flushed_ns = log_time
        elif log_time - self._flushed_ns >= self._flush_ns:
            self._writer.flush()
            self._flushed_ns = log_time

    def add_metadata(self, name: str, data: Dict[str, str]):
        """Write an MCAP metadata record (string keys and values), e.g. the run's settings."""
        if self._closed:
            raise BagError(f'{self.path}: recorder closed, cannot add metadata {name!r}')
        if str(name) == METADATA_RECORD:
            raise BagError(f"metadata {name!r} is rosbag2's own record, which the recorder "
                           'writes')
        self._writer.add_metadata(str(name), {str(k): str(v) for k, v in data.items()})

    # -- fixed layouts -------------------------------------------------------------------------

    def _template(self, topic: str, msgtype: str, key: tuple, make, stamped: bool,
                  sizes: Sequence[int]) -> Optional[Template]:
        """The template of a layout, once the topic's first message went the generic way.

        That first message registers the schema and the channel and checks the topic's type;
        ``None`` means: take the generic path.
        """
        channel = self._bag.channels.get(topic)
        if not self.fixed_layouts or channel is None or channel.msgtype != msgtype:
            return None
        try:
            return self._templates[key]
        except KeyError:
            pass
        if len(self._templates) >= _MAX_TEMPLATES:
            return None
        template = Template.build(channel.encode, make, stamped, sizes)
        self._templates[key] = template
        return template

    def _write_encoded(self, topic: str, data: bytes, t: float):
        """Write a message already encoded for a topic that has its channel."""
        if self._closed:
            raise BagError(f'{self.path}: recorder closed, cannot write {topic}')
        log_time = _log_time_ns(t)
        self._add(self._bag.channels[topic], data, log_time, log_time)

    # -- the session's topics -------------------------------------------------------------------

    def write_joint_state(self, t: float, sample: JointStateSample, frame_id: str = ''):
        """``/joint_states`` (sensor_msgs/msg/JointState), stamped with ``sample.stamp``."""
        try:
            position = np.asarray(sample.position, dtype=F64)
            velocity = None if sample.velocity is None else np.asarray(sample.velocity,
                                                                       dtype=F64)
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
        values = np.asarray(positions, dtype=F64)
        if values.ndim == 1:
            template = self._template(
                COMMAND_TOPIC, COMMAND_TYPE, ('command', values.size),
                lambda stamp, arrays: command_to_dict(arrays[0]), False, (values.size,))
            if template is not None:
                self._write_encoded(COMMAND_TOPIC, template.encode(None, (values,)), t)
                return
        self.write(COMMAND_TOPIC, COMMAND_TYPE, command_to_dict(positions), t)

    def write_trajectory(self, t: float, plan, joint_names, origin_ns: int = 0):
        """``/joint_trajectory_controller/joint_trajectory`` (trajectory_msgs/msg/JointTrajectory).

        Args:
            t: log time, s.
            plan: a :class:`~joint_limits_qp.streaming.plan.JointPlan` (times after
                ``origin_ns``).
            joint_names: the plan's joints, in its order.
            origin_ns: the plan's time origin, ns.
        """
        self.write(TRAJECTORY_TOPIC, TRAJECTORY_TYPE,
                   trajectory_to_dict(plan, joint_names, origin_ns), t)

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
        lower_values = np.asarray(lower, dtype=F64)
        upper_values = np.asarray(upper, dtype=F64)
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
