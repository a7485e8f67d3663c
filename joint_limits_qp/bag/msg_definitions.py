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

r"""The ROS 2 Jazzy message definitions the recorder writes, and their ``ros2msg`` full text.

Each constant is the verbatim ``.msg`` file of the Jazzy release (ros2/common_interfaces branch
``jazzy`` at 5283bd9, ros2/rcl_interfaces branch ``jazzy`` for ``builtin_interfaces``), comments
included, because that is what ``ros2 bag record`` stores: rosbag2's
``LocalMessageDefinitionSource`` reads the installed ``.msg`` file as it is.

:func:`full_text` concatenates a type's definition with those of all the types it uses, the way
rosbag2 does (``docs/message_definition_encoding.md`` of ros2/rosbag2): the top-level text first,
then for each dependency, in sorted order and depth first, each type once: a newline, a line of
80 ``=``, a line ``MSG: pkg/Type`` (the name as the field declares it) and the dependency's text.
This is the MCAP schema data of encoding ``ros2msg`` that rosbag2_storage_mcap, Foxglove,
mcap_ros2 and rosbags all parse.

:func:`fields` parses a definition into its fields (constants left out) the way rosidl turns a
``.msg`` into IDL members, and :func:`type_hash` computes from them the ``RIHS01_`` type hash of
REP-2011 as Jazzy's ``rosidl_generator_type_description`` does (``calculate_type_hash``: the
type description and its referenced types, sorted by name, default values removed, as compact
JSON, SHA-256). The hashes are derived here, not copied; ``test/test_recording_rosbag2.py``
checks them against the ``share/<pkg>/msg/<Type>.json`` files of a ROS 2 Jazzy build when one is
there. ``ros2 bag record`` stores them as the channels' ``topic_type_hash``.
"""

import hashlib
import json
import re
from typing import Dict, List, Mapping, NamedTuple, Optional, Tuple

BUILTIN_INTERFACES_TIME = """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9).
uint32 nanosec
"""


STD_MSGS_HEADER = """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""


STD_MSGS_MULTI_ARRAY_DIMENSION = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
"""


STD_MSGS_MULTI_ARRAY_LAYOUT = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
"""


STD_MSGS_FLOAT64_MULTI_ARRAY = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
float64[]         data          # array of data
"""


SENSOR_MSGS_JOINT_STATE = """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
"""


GEOMETRY_MSGS_POINT = """\
# This contains the position of a point in free space
float64 x
float64 y
float64 z
"""


GEOMETRY_MSGS_QUATERNION = """\
# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""


GEOMETRY_MSGS_POSE = """\
# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
"""


GEOMETRY_MSGS_POSE_STAMPED = """\
# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
Pose pose
"""


DIAGNOSTIC_MSGS_KEY_VALUE = """\
# What to label this value when viewing.
string key
# A value to track over time.
string value
"""


DIAGNOSTIC_MSGS_DIAGNOSTIC_STATUS = """\
# This message holds the status of an individual component of the robot.

# Possible levels of operations.
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3

# Level of operation enumerated above.
byte level
# A description of the test/component reporting.
string name
# A description of the status.
string message
# A hardware unique string.
string hardware_id
# An array of values associated with the status.
KeyValue[] values

"""


STD_MSGS_STRING = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
"""


DIAGNOSTIC_MSGS_DIAGNOSTIC_ARRAY = """\
# This message is used to send diagnostic information about the state of the robot.
std_msgs/Header header # for timestamp
DiagnosticStatus[] status # an array of components being reported on
"""


BUILTIN_INTERFACES_DURATION = """\
# Duration defines a period between two time points.
# Messages of this datatype are of ROS Time following this design:
# https://design.ros2.org/articles/clock_and_time.html

# Seconds component, range is valid over any possible int32 value.
int32 sec

# Nanoseconds component in the range of [0, 1e9).
uint32 nanosec
"""


TRAJECTORY_MSGS_JOINT_TRAJECTORY_POINT = """\
# Each trajectory point specifies either positions[, velocities[, accelerations]]
# or positions[, effort] for the trajectory to be executed.
# All specified values are in the same order as the joint names in JointTrajectory.msg.

# Single DOF joint positions for each joint relative to their "0" position.
# The units depend on the specific joint type: radians for revolute or
# continuous joints, and meters for prismatic joints.
float64[] positions

# The rate of change in position of each joint. Units are joint type dependent.
# Radians/second for revolute or continuous joints, and meters/second for
# prismatic joints.
float64[] velocities

# Rate of change in velocity of each joint. Units are joint type dependent.
# Radians/second^2 for revolute or continuous joints, and meters/second^2 for
# prismatic joints.
float64[] accelerations

# The torque or the force to be applied at each joint. For revolute/continuous
# joints effort denotes a torque in newton-meters. For prismatic joints, effort
# denotes a force in newtons.
float64[] effort

# Desired time from the trajectory start to arrive at this trajectory point.
builtin_interfaces/Duration time_from_start
"""


TRAJECTORY_MSGS_JOINT_TRAJECTORY = """\
# The header is used to specify the coordinate frame and the reference time for
# the trajectory durations
std_msgs/Header header

# The names of the active joints in each trajectory point. These names are
# ordered and must correspond to the values in each trajectory point.
string[] joint_names

# Array of trajectory points, which describe the positions, velocities,
# accelerations and/or efforts of the joints at each time point.
JointTrajectoryPoint[] points
"""


#: Verbatim ``.msg`` texts by full type name ``pkg/msg/Type``.
MSG_DEFINITIONS: Dict[str, str] = {
    'builtin_interfaces/msg/Time': BUILTIN_INTERFACES_TIME,
    'std_msgs/msg/Header': STD_MSGS_HEADER,
    'std_msgs/msg/MultiArrayDimension': STD_MSGS_MULTI_ARRAY_DIMENSION,
    'std_msgs/msg/MultiArrayLayout': STD_MSGS_MULTI_ARRAY_LAYOUT,
    'std_msgs/msg/Float64MultiArray': STD_MSGS_FLOAT64_MULTI_ARRAY,
    'std_msgs/msg/String': STD_MSGS_STRING,
    'sensor_msgs/msg/JointState': SENSOR_MSGS_JOINT_STATE,
    'geometry_msgs/msg/Point': GEOMETRY_MSGS_POINT,
    'geometry_msgs/msg/Quaternion': GEOMETRY_MSGS_QUATERNION,
    'geometry_msgs/msg/Pose': GEOMETRY_MSGS_POSE,
    'geometry_msgs/msg/PoseStamped': GEOMETRY_MSGS_POSE_STAMPED,
    'diagnostic_msgs/msg/KeyValue': DIAGNOSTIC_MSGS_KEY_VALUE,
    'diagnostic_msgs/msg/DiagnosticStatus': DIAGNOSTIC_MSGS_DIAGNOSTIC_STATUS,
    'diagnostic_msgs/msg/DiagnosticArray': DIAGNOSTIC_MSGS_DIAGNOSTIC_ARRAY,
    'builtin_interfaces/msg/Duration': BUILTIN_INTERFACES_DURATION,
    'trajectory_msgs/msg/JointTrajectoryPoint': TRAJECTORY_MSGS_JOINT_TRAJECTORY_POINT,
    'trajectory_msgs/msg/JointTrajectory': TRAJECTORY_MSGS_JOINT_TRAJECTORY,
}

#: The separator line rosbag2 writes before each dependency.
SEPARATOR = '=' * 80

_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))

# rosbag2's MSG_FIELD_TYPE_REGEX: the first word of a line (comments start with '#' and never
# match), with an optional array suffix, followed by whitespace.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')


def normalize_type(name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or the short ``pkg/Type``."""
    parts = name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return name


def dependencies(msgtype: str) -> Tuple[str, ...]:
    """The types a definition refers to, as written (``pkg/Type``), sorted as rosbag2 sorts them.

    Raises:
        KeyError: when ``msgtype`` is not in :data:`MSG_DEFINITIONS`.
    """
    package = msgtype.split('/')[0]
    found = set()
    for match in _FIELD_TYPE.finditer(MSG_DEFINITIONS[normalize_type(msgtype)]):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        found.add(name if '/' in name else f'{package}/{name}')
    return tuple(sorted(found))


def full_text(msgtype: str) -> str:
    """The ``ros2msg`` schema text of ``msgtype``: its definition followed by its dependencies.

    Args:
        msgtype: a type of :data:`MSG_DEFINITIONS`, as ``pkg/msg/Type`` (or ``pkg/Type``).

    Raises:
        KeyError: naming the type when it (or a type it uses) is not defined here.
    """
    seen = set()

    def append(name: str) -> str:
        text = MSG_DEFINITIONS[normalize_type(name)]
        for dep in dependencies(name):
            if dep not in seen:
                seen.add(dep)
                text += f'\n{SEPARATOR}\nMSG: {dep}\n' + append(dep)
        return text

    if normalize_type(msgtype) not in MSG_DEFINITIONS:
        raise KeyError(f'no message definition for {msgtype!r}')
    return append(msgtype)


def definitions_from_text(msgtype: str, text: str) -> Dict[str, str]:
    """Split a ``ros2msg`` full text (as :func:`full_text` makes) into one text per type.

    Args:
        msgtype: the top-level type, ``pkg/msg/Type``.
        text: its definition, then each dependency after a separator line and ``MSG: pkg/Type``.

    Returns:
        ``{pkg/msg/Type: text}`` of the top-level type and every type the text defines.
    """
    parts = re.split(r'\n?={80}\nMSG: ([A-Za-z0-9_/]+)\n', text)
    found = {normalize_type(msgtype): parts[0]}
    for name, body in zip(parts[1::2], parts[2::2], strict=True):
        found[normalize_type(name)] = body
    return found


class Field(NamedTuple):
    """One field of a message definition, as rosidl makes it an IDL member.

    Attributes:
        name: the field's name.
        base: a primitive type (``float64``, ``string``, ...) or a message type ``pkg/msg/Type``.
        sequence: ``True`` for ``T[]`` and ``T[<=N]``.
        size: ``N`` of ``T[N]`` (a fixed array) or of ``T[<=N]`` (a bound); ``None`` otherwise.
        string_bound: ``N`` of ``string<=N``; 0 when unbounded.
        default: the default value as written (``float64 w 1``: ``'1'``), else ``None``.
    """

    name: str
    base: str
    sequence: bool = False
    size: Optional[int] = None
    string_bound: int = 0
    default: Optional[str] = None

    @property
    def is_array(self) -> bool:
        """Whether the field holds several values (a fixed array or a sequence)."""
        return self.sequence or self.size is not None


_FIELD_LINE = re.compile(
    r'([A-Za-z][A-Za-z0-9_/]*)(?:<=(\d+))?(?:\[(<=)?(\d*)\])?\s+([A-Za-z][A-Za-z0-9_]*)\s*(=)?\s*(.*)')


def fields(msgtype: str, definitions: Mapping[str, str] = MSG_DEFINITIONS) -> List[Field]:
    """The fields of ``msgtype``'s definition, in order; constants (``NAME=value``) left out.

    A type named without a package is the package's own (``Pose`` in geometry_msgs), ``Header``
    is ``std_msgs/msg/Header``.

    Raises:
        KeyError: naming the type when ``definitions`` lacks it.
        ValueError: a line that is no field.
    """
    msgtype = normalize_type(msgtype)
    if msgtype not in definitions:
        raise KeyError(f'no message definition for {msgtype!r}')
    package = msgtype.split('/')[0]
    found = []
    for line in definitions[msgtype].splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        match = _FIELD_LINE.match(line)
        if match is None:
            raise ValueError(f'{msgtype}: not a field: {line!r}')
        base, string_bound, bounded, size, name, constant, rest = match.groups()
        if constant:
            continue
        if base not in _PRIMITIVES:
            if base == 'Header':
                base = 'std_msgs/Header'
            base = normalize_type(base if '/' in base else f'{package}/{base}')
        if size == '' and bounded:
            raise ValueError(f'{msgtype}: a bounded sequence without its bound: {line!r}')
        found.append(Field(name, base, sequence=size == '' or bool(bounded),
                           size=int(size) if size else None,
                           string_bound=int(string_bound or 0), default=rest or None))
    return found


#: rosidl's FIELD_TYPE ids (type_description_interfaces/msg/FieldType) of the .msg primitives:
#: ``char`` is ``uint8`` in IDL, ``byte`` is ``octet``.
_FIELD_TYPE_IDS = {'int8': 2, 'uint8': 3, 'char': 3, 'int16': 4, 'uint16': 5, 'int32': 6,
                   'uint32': 7, 'int64': 8, 'uint64': 9, 'float32': 10, 'float64': 11,
                   'bool': 15, 'byte': 16, 'string': 17, 'wstring': 18}
_NESTED_TYPE_ID = 1
_BOUNDED_STRING_IDS = {'string': 21, 'wstring': 22}
#: Added to the value type's id: a fixed array, a bounded, an unbounded sequence.
_ARRAY_ID_OFFSET, _BOUNDED_ID_OFFSET, _SEQUENCE_ID_OFFSET = 48, 96, 144


def _type_description(msgtype: str, definitions: Mapping[str, str]) -> Dict:
    described = []
    for item in fields(msgtype, definitions):
        if item.base in _FIELD_TYPE_IDS:
            type_id = _FIELD_TYPE_IDS[item.base]
            if item.string_bound:
                type_id = _BOUNDED_STRING_IDS[item.base]
        else:
            type_id = _NESTED_TYPE_ID
        if item.sequence:
            type_id += _BOUNDED_ID_OFFSET if item.size is not None else _SEQUENCE_ID_OFFSET
        elif item.size is not None:
            type_id += _ARRAY_ID_OFFSET
        described.append({'name': item.name, 'type': {
            'type_id': type_id, 'capacity': item.size or 0,
            'string_capacity': item.string_bound,
            'nested_type_name': '' if item.base in _FIELD_TYPE_IDS else item.base}})
    return {'type_name': normalize_type(msgtype), 'fields': described}


def type_hash(msgtype: str, definitions: Mapping[str, str] = MSG_DEFINITIONS) -> str:
    """The REP-2011 type hash ``RIHS01_<sha256>`` of ``msgtype``, as Jazzy computes it.

    rosidl_generator_type_description's ``calculate_type_hash``: the type's description and
    the descriptions of every type it refers to (recursively, sorted by name), without default
    values, dumped as JSON with ``', '`` and ``': '`` separators, hashed with SHA-256.

    Raises:
        KeyError: naming the type when it (or a type it uses) is not in ``definitions``.
    """
    top = _type_description(msgtype, definitions)
    referenced: Dict[str, Dict] = {}
    pending = [f['type']['nested_type_name'] for f in top['fields']]
    while pending:
        name = pending.pop()
        if name and name not in referenced:
            referenced[name] = _type_description(name, definitions)
            pending.extend(f['type']['nested_type_name'] for f in referenced[name]['fields'])
    hashable = {'type_description': top,
                'referenced_type_descriptions': [referenced[k] for k in sorted(referenced)]}
    text = json.dumps(hashable, ensure_ascii=True, allow_nan=False, separators=(', ', ': '))
    return 'RIHS01_' + hashlib.sha256(text.encode('utf-8')).hexdigest()
