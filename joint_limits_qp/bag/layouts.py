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

r"""The CDR layouts of the messages the package records, in one place.

Encoding (:func:`encoder`): a message given as a dict (or an object with the fields) becomes
the CDR bytes of its type, driven by the type's definition (:func:`~joint_limits_qp.
msg_definitions.fields`): little-endian CDR (encapsulation ``00 01 00 00``), each primitive
aligned to its size counted from after the 4-byte encapsulation header, strings as a uint32
length that counts the terminating NUL, sequences as a uint32 count then the elements, fixed
arrays without a count. These are exactly the bytes mcap_ros2's writer produces (its leniency
included: a missing field is its default, or zero; numbers are converted with ``float``/``int``,
strings with ``str``), which ``test/test_recording_layouts.py`` checks against mcap_ros2's
public ``Writer`` byte for byte.

Fixed layouts (:class:`Template`): the session's periodic messages keep one layout for the
whole run (the same frame id, joint names and array lengths; only the stamp and the float64
values change). In CDR, where each field lands depends only on the lengths of what precedes
it, so a message of a known layout is the layout's encoding with the stamp and the float64
sequences overwritten in place: ~1 us instead of ~10-25 us of pure Python per message.

The trajectory interface's plans (:class:`TrajectoryLayout`): a ``trajectory_msgs/JointTrajectory``
for fixed joint names, packed with one precompiled ``struct`` per number of points (positions and
velocities, no accelerations or efforts): ~10 us for a 10-point plan where rclpy's own
serialisation of the message object takes ~170 us; published as bytes
(``Publisher.publish(bytes)``) and tested against rclpy's ``serialize_message`` and the generic
encoder byte for byte.

Reading: :func:`joint_state_sizes` walks a JointState's CDR to its array lengths without
decoding it, so the reader refuses a message with millions of joints before building it.
:class:`JointStateDecoder` turns a JointState's CDR straight into a
:class:`~joint_limits_qp.interfaces.state.JointStateSample` (what
:func:`~joint_limits_qp.interfaces.messages.joint_state_from_msg` makes of the message object), for
the controller's raw subscription: no message object, the names decoded once while they repeat.
"""

import math
import struct
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .msg_definitions import Field, fields, MSG_DEFINITIONS, normalize_type
from ..errors import BagError, InvalidStateError
from ..interfaces.messages import plan_times_ns
from ..interfaces.state import JointStateSample

#: CDR little-endian encapsulation header.
CDR_HEADER = b'\x00\x01\x00\x00'
#: ``builtin_interfaces/Time`` as it is encoded (sec, nanosec), at a 4-aligned offset.
STAMP = struct.Struct('<iI')
F64 = np.dtype('<f8')

_PRIMITIVE_FORMATS = {
    'bool': '?', 'byte': 'B', 'char': 'b', 'int8': 'b', 'uint8': 'B', 'int16': 'h',
    'uint16': 'H', 'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q',
    'float32': 'f', 'float64': 'd'}
_STRUCTS = {name: struct.Struct('<' + code) for name, code in _PRIMITIVE_FORMATS.items()}
_FLOATS = frozenset(('float32', 'float64'))
_UINT32 = struct.Struct('<I')

Encoder = Callable[[Any], bytes]


def _get(message: Any, name: str) -> Any:
    """A field of a dict or an object; ``None`` when absent (then its default is written)."""
    try:
        return message[name]
    except (KeyError, TypeError, IndexError):
        pass
    return getattr(message, name, None)


def _default(item: Field) -> Any:
    if item.base in ('string', 'wstring'):
        return item.default.strip('"\'') if item.default is not None else ''
    if item.default is None:
        return False if item.base == 'bool' else 0
    if item.base == 'bool':
        return item.default.strip().lower() in ('true', '1')
    return float(item.default) if item.base in _FLOATS else int(item.default, 0)


def _coerce(value: Any, item: Field) -> Any:
    if value is None:
        return _default(item)
    if item.base in ('string', 'wstring'):
        return str(value)
    if item.base in _FLOATS:
        return float(value)
    if item.base == 'bool':
        return bool(value)
    return int(value)


class _Buffer:
    __slots__ = ('data',)

    def __init__(self):
        self.data = bytearray(CDR_HEADER)

    def align(self, size: int):
        padding = -(len(self.data) - 4) % size
        if padding:
            self.data += bytes(padding)

    def primitive(self, base: str, value: Any):
        packer = _STRUCTS[base]
        if packer.size > 1:
            self.align(packer.size)
        self.data += packer.pack(value)

    def string(self, value: str):
        encoded = value.encode('utf-8')
        self.align(4)
        self.data += _UINT32.pack(len(encoded) + 1)
        self.data += encoded
        self.data += b'\x00'


class _TypeEncoder:
    """The encoder of one type (and, through ``nested``, of the types it uses)."""

    def __init__(self, msgtype: str, definitions: Mapping[str, str],
                 known: Dict[str, '_TypeEncoder'], using: Tuple[str, ...] = ()):
        self.msgtype = msgtype
        known[msgtype] = self
        self.fields = fields(msgtype, definitions)
        using = using + (msgtype,)
        for item in self.fields:
            if item.base == 'wstring':
                raise BagError(f'{msgtype}.{item.name}: wstring fields are not supported')
            if item.base in using:   # ROS 2 has no recursive types; encoding would not end
                raise BagError(f'{msgtype}.{item.name}: {item.base} contains itself '
                               f'({" -> ".join(using + (item.base,))})')
            if item.base not in _STRUCTS and item.base != 'string' and item.base not in known:
                _TypeEncoder(item.base, definitions, known, using)
        self.known = known

    def write(self, buffer: _Buffer, message: Any):
        if not self.fields:
            buffer.primitive('uint8', 0)   # rosidl's structure_needs_at_least_one_member
        for item in self.fields:
            value = _get(message, item.name)
            if item.is_array:
                self._write_array(buffer, item, value)
            elif item.base == 'string':
                buffer.string(_coerce(value, item))
            elif item.base in _STRUCTS:
                buffer.primitive(item.base, _coerce(value, item))
            else:
                self.known[item.base].write(buffer, {} if value is None else value)

    def _write_array(self, buffer: _Buffer, item: Field, value: Any):
        if value is None:
            values: Sequence[Any] = []
        elif isinstance(value, (str, dict)):
            raise ValueError(f'field {item.name!r} is an array ({item.base}), got {value!r:.40}')
        elif isinstance(value, (bytes, bytearray)):
            values = list(value)
        else:
            try:
                values = list(value)
            except TypeError:
                raise ValueError(f'field {item.name!r} is an array ({item.base}), got '
                                 f'{type(value).__name__}') from None
        if not item.sequence:   # a fixed array: padded or cut to its size
            values = (values + [None] * item.size)[:item.size]
        else:
            if item.size is not None:   # a bounded sequence: cut to its bound
                values = values[:item.size]
            buffer.align(4)
            buffer.data += _UINT32.pack(len(values))
        if item.base == 'float64' and values and all(
                isinstance(v, (float, np.floating)) for v in values):
            buffer.align(8)
            buffer.data += np.asarray(values, dtype=F64).tobytes()
        elif item.base == 'string':
            for element in values:
                buffer.string(_coerce(element, item))
        elif item.base in _STRUCTS:
            for element in values:
                buffer.primitive(item.base, _coerce(element, item))
        else:
            nested = self.known[item.base]
            for element in values:
                nested.write(buffer, {} if element is None else element)


def encoder(msgtype: str, definitions: Mapping[str, str] = MSG_DEFINITIONS) -> Encoder:
    """The CDR encoder of ``msgtype``: ``encode(message) -> bytes``.

    Raises:
        KeyError: the type or a type it uses is not in ``definitions``.
        BagError: a definition the encoder does not support (wstring).
    The encoder raises ``ValueError``, ``TypeError`` or ``struct.error`` for a message that
    does not fit the type.
    """
    top = _TypeEncoder(normalize_type(msgtype), definitions, {})

    def encode(message: Any) -> bytes:
        buffer = _Buffer()
        top.write(buffer, message)
        return bytes(buffer.data)

    return encode


class Template:
    """One fixed message layout's encoding, and where its stamp and float64 values go in it.

    The offsets are found, not computed: the layout is encoded with sentinel values, each of
    which must occur exactly once; a probe with other values is then encoded both ways and
    must come out identical, else the layout is not used (:meth:`build` returns ``None``) and
    its messages take the generic encoder.
    """

    __slots__ = ('_data', '_stamp', '_slots')

    def __init__(self, data: bytes, stamp: Optional[int], slots: Sequence[Tuple[int, int]]):
        self._data = data
        self._stamp = stamp
        self._slots = tuple(slots)

    @classmethod
    def build(cls, encode: Encoder,
              make: Callable[[Optional[Dict[str, int]], List[List[float]]], Any],
              stamped: bool, sizes: Sequence[int]) -> Optional['Template']:
        """The template of the layout that ``make(stamp, arrays)`` builds, or ``None``.

        Args:
            encode: the type's encoder (:func:`encoder`).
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

        stamp_at = where(STAMP.pack(stamp['sec'], stamp['nanosec'])) if stamped else None
        slots = [(where(struct.pack(f'<{len(values)}d', *values)) if values else 0, len(values))
                 for values in arrays]
        if (stamped and stamp_at is None) or any(at is None for at, _ in slots):
            return None
        template = cls(data, stamp_at, slots)
        probe_stamp = {'sec': 1234567, 'nanosec': 89} if stamped else None
        probe = [[(-1.0) ** i * (i + 1.5) * math.pi for i in range(size)] for size in sizes]
        expected = encode(make(probe_stamp, probe))
        got = template.encode(probe_stamp, [np.array(values, dtype=F64) for values in probe])
        return template if got == expected else None

    def encode(self, stamp: Optional[Dict[str, int]], arrays: Sequence[np.ndarray]) -> bytes:
        """The message for ``stamp`` and the float64 sequences (``'<f8'`` arrays of the sizes).

        The callers guarantee the sizes (they are part of the layout's key): a wrong one would
        change the message's length.
        """
        data = bytearray(self._data)
        if self._stamp is not None:
            STAMP.pack_into(data, self._stamp, stamp['sec'], stamp['nanosec'])
        for (at, size), values in zip(self._slots, arrays, strict=True):
            if size:
                data[at:at + 8 * size] = values.tobytes()
        return bytes(data)


class TrajectoryLayout:
    """CDR bytes of ``trajectory_msgs/msg/JointTrajectory`` for fixed joint names (see the module).

    Args:
        joint_names: the joints of every message.
        frame_id: ``header.frame_id``.
    """

    def __init__(self, joint_names: Sequence[str], frame_id: str = ''):
        self.joint_names = tuple(str(name) for name in joint_names)
        self.n = len(self.joint_names)
        head = _Buffer()
        head.primitive('int32', 0)      # header.stamp, overwritten
        head.primitive('uint32', 0)
        head.string(frame_id)
        head.align(4)
        head.data += _UINT32.pack(self.n)
        for name in self.joint_names:
            head.string(name)
        head.align(4)
        self._head = head.data          # then the number of points, then the points
        self._points: Dict[int, struct.Struct] = {}

    def _points_struct(self, count: int) -> struct.Struct:
        """The ``struct`` of the point count and ``count`` points, as they fall after the head."""
        packer = self._points.get(count)
        if packer is not None:
            return packer
        at = len(self._head) - 4        # CDR alignment counts from after the encapsulation
        parts = ['<I']
        at += 4
        for _ in range(count):
            for _array in range(2):     # positions, velocities: count, then the doubles
                parts.append('I')
                at += 4
                pad = -at % 8 if self.n else 0
                parts.append('x' * pad + 'd' * self.n)
                at += pad + 8 * self.n
            parts.append('II')          # accelerations, effort: empty
            at += 8
            parts.append('iI')          # time_from_start
            at += 8
        packer = struct.Struct(''.join(parts))
        self._points[count] = packer
        return packer

    def encode(self, stamp_ns: int, offsets_ns: Sequence[int], positions: np.ndarray,
               velocities: np.ndarray) -> bytes:
        """The message: stamp, and per point its time from the stamp, positions, velocities.

        Args:
            stamp_ns: ``header.stamp``, ns (>= 0).
            offsets_ns: each point's ``time_from_start``, ns.
            positions: ``(m, n)``.
            velocities: ``(m, n)``.
        """
        count = len(offsets_ns)
        packer = self._points_struct(count)
        n = self.n
        values = [count]
        for offset, q, dq in zip(offsets_ns, np.asarray(positions, dtype=float).tolist(),
                                 np.asarray(velocities, dtype=float).tolist(), strict=True):
            values.append(n)
            values += q
            values.append(n)
            values += dq
            values += (0, 0, *divmod(int(offset), 1_000_000_000))
        head = bytearray(self._head)
        STAMP.pack_into(head, 4, *divmod(int(stamp_ns), 1_000_000_000))
        return bytes(head) + packer.pack(*values)

    def encode_plan(self, plan, origin_ns: int = 0) -> bytes:
        """The message of a :class:`~joint_limits_qp.streaming.plan.JointPlan`, encoded.

        The plan's times count from ``origin_ns``; the bytes are those of
        :func:`~joint_limits_qp.interfaces.messages.trajectory_to_dict`'s message.

        Raises:
            InvalidStateError: as :func:`~joint_limits_qp.interfaces.messages.plan_times_ns`, or a
            plan of
                another number of joints.
        """
        if plan.positions.shape[1] != self.n:
            raise InvalidStateError(
                f'a plan of {plan.positions.shape[1]} joints for {self.n} joint names')
        stamp_ns, offsets = plan_times_ns(plan, origin_ns)
        return self.encode(stamp_ns, offsets.tolist(), plan.positions, plan.velocities)


class JointStateDecoder:
    """``sensor_msgs/msg/JointState`` CDR bytes to a ``JointStateSample`` (see the module).

    The same sample, and the same refusals, as
    :func:`~joint_limits_qp.interfaces.messages.joint_state_from_msg` on the deserialised message:
    the stamp in seconds, positions and velocities as float64 arrays (an empty velocity: ``None``),
    effort ignored. The names' bytes are compared with the previous message's and decoded only
    when they change (a driver sends the same names every time). Every length is checked against
    the bytes that remain before anything is built, so a crafted message (a count of 2^32, a
    string running past the end) is refused with its reason, never allocated.

    Args:
        max_joints: the most joints (names, and values per array) a message may carry.
    """

    def __init__(self, max_joints: int = 1024):
        self.max_joints = int(max_joints)
        self._names_bytes: Optional[bytes] = None
        self._names: Tuple[str, ...] = ()

    def decode(self, data) -> Any:
        """The sample of one message's CDR bytes.

        Raises:
            InvalidStateError: not the CDR of a JointState (too short, a length past the end,
                a string without its NUL or not UTF-8, big-endian), more than ``max_joints``,
                no names, or a position or velocity array of another length than the names.
        """
        data = bytes(data)
        size = len(data)
        if size < 16 or data[:2] != b'\x00\x01':
            raise InvalidStateError('JointState CDR: not little-endian CDR or too short '
                                    f'({size} bytes)')
        sec, nanosec = STAMP.unpack_from(data, 4)
        at = 12
        frame = _UINT32.unpack_from(data, at)[0]
        at += 4 + frame
        at = _aligned(at, 4)
        if at + 4 > size:
            raise InvalidStateError('JointState CDR: ends in header.frame_id')
        count = _UINT32.unpack_from(data, at)[0]
        if count > self.max_joints:
            raise InvalidStateError(f'JointState CDR: {count} names, more than '
                                    f'{self.max_joints}')
        if count == 0:
            raise InvalidStateError('JointState without joint names')
        names_start = at
        known = self._names_bytes
        if known is not None and data.startswith(known, names_start):
            # The names of the previous message, byte for byte (their count included).
            return self._arrays(data, names_start + len(known), size, count, sec, nanosec)
        at += 4
        for _ in range(count):
            at = _aligned(at, 4)
            if at + 4 > size:
                raise InvalidStateError('JointState CDR: ends in the names')
            length = _UINT32.unpack_from(data, at)[0]
            at += 4 + length
            if length == 0 or at > size or data[at - 1] != 0:
                raise InvalidStateError('JointState CDR: a name past the end or without its '
                                        'NUL')
        names_bytes = data[names_start:at]
        if names_bytes != self._names_bytes:
            names = []
            inner = names_start + 4
            try:
                for _ in range(count):
                    inner = _aligned(inner, 4)
                    length = _UINT32.unpack_from(data, inner)[0]
                    names.append(data[inner + 4:inner + 3 + length].decode('utf-8'))
                    inner += 4 + length
            except UnicodeDecodeError:
                raise InvalidStateError('JointState CDR: a name that is not UTF-8') from None
            self._names, self._names_bytes = tuple(names), names_bytes
        return self._arrays(data, at, size, count, sec, nanosec)

    def _arrays(self, data: bytes, at: int, size: int, count: int, sec: int, nanosec: int):
        """Position and velocity from ``at`` (after the names), and the sample."""
        arrays = []
        for field in ('position', 'velocity'):
            at = _aligned(at, 4)
            if at + 4 > size:
                raise InvalidStateError(f'JointState CDR: ends before {field}')
            length = _UINT32.unpack_from(data, at)[0]
            at = _aligned(at + 4, 8)
            if length > self.max_joints or at + 8 * length > size:
                raise InvalidStateError(f'JointState CDR: {field} of {length} values past the '
                                        'end')
            arrays.append(np.frombuffer(data, F64, length, at).copy() if length else None)
            at += 8 * length
        position, velocity = arrays
        if position is None or position.shape[0] != count:
            raise InvalidStateError(f'JointState has {0 if position is None else len(position)} '
                                    f'positions for {count} names')
        if velocity is not None and velocity.shape[0] != count:
            raise InvalidStateError(
                f'JointState has {velocity.shape[0]} velocities for {count} names')
        return JointStateSample(stamp=sec + nanosec * 1e-9, names=self._names,
                                position=position, velocity=velocity)


def _aligned(at: int, size: int) -> int:
    """``at`` moved up to a multiple of ``size`` counted from after the CDR header."""
    return 4 + -(-(at - 4) // size) * size


def joint_state_sizes(data: bytes, limit: int) -> Optional[int]:
    """The first array length above ``limit`` of a JointState's CDR, else ``None``.

    Walks the header and the names (at most ``limit`` of them) to the lengths of name,
    position, velocity and effort; a message too short to hold them is left to the decoder.
    """
    try:
        at = 4 + 8                                        # encapsulation, stamp
        at += 4 + struct.unpack_from('<I', data, at)[0]    # frame_id
        at = _aligned(at, 4)
        names, = struct.unpack_from('<I', data, at)
        if names > limit:
            return names
        at += 4
        for _ in range(names):
            at += 4 + struct.unpack_from('<I', data, at)[0]
            at = _aligned(at, 4)
        for _ in range(3):
            at = _aligned(at, 4)
            count, = struct.unpack_from('<I', data, at)
            if count > limit:
                return count
            at = _aligned(at + 4, 8) + 8 * count
    except struct.error:
        return None
    return None
