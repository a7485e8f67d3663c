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
"""

import re
from typing import Dict, Tuple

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


DIAGNOSTIC_MSGS_DIAGNOSTIC_ARRAY = """\
# This message is used to send diagnostic information about the state of the robot.
std_msgs/Header header # for timestamp
DiagnosticStatus[] status # an array of components being reported on
"""


#: Verbatim ``.msg`` texts by full type name ``pkg/msg/Type``.
MSG_DEFINITIONS: Dict[str, str] = {
    'builtin_interfaces/msg/Time': BUILTIN_INTERFACES_TIME,
    'std_msgs/msg/Header': STD_MSGS_HEADER,
    'std_msgs/msg/MultiArrayDimension': STD_MSGS_MULTI_ARRAY_DIMENSION,
    'std_msgs/msg/MultiArrayLayout': STD_MSGS_MULTI_ARRAY_LAYOUT,
    'std_msgs/msg/Float64MultiArray': STD_MSGS_FLOAT64_MULTI_ARRAY,
    'sensor_msgs/msg/JointState': SENSOR_MSGS_JOINT_STATE,
    'geometry_msgs/msg/Point': GEOMETRY_MSGS_POINT,
    'geometry_msgs/msg/Quaternion': GEOMETRY_MSGS_QUATERNION,
    'geometry_msgs/msg/Pose': GEOMETRY_MSGS_POSE,
    'geometry_msgs/msg/PoseStamped': GEOMETRY_MSGS_POSE_STAMPED,
    'diagnostic_msgs/msg/KeyValue': DIAGNOSTIC_MSGS_KEY_VALUE,
    'diagnostic_msgs/msg/DiagnosticStatus': DIAGNOSTIC_MSGS_DIAGNOSTIC_STATUS,
    'diagnostic_msgs/msg/DiagnosticArray': DIAGNOSTIC_MSGS_DIAGNOSTIC_ARRAY,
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
