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

"""rclpy messages from the core's message dicts and back, QoS profiles, topic names.

The contents of every message come from :mod:`joint_limits_qp.interfaces.messages` (``*_to_dict``),
the code the simulator's recorder uses: :func:`msg_from_dict` only copies such a dict into an rclpy
message, field by field, and :func:`msg_to_dict` turns a received message into the plain dict
that :class:`~joint_limits_qp.bag.McapRecorder` writes. Sequence fields are assigned as
lists (``tolist()``), which rclpy takes with ``ROS_PYTHON_CHECK_FIELDS=1`` too. The 500 Hz
messages (the command, the bounds, the joint state) are filled directly, reusing one message
and a precomputed layout.

QoS (the publishers' from :data:`joint_limits_qp.interfaces.topics.OFFERED_QOS`, the table the
recorder writes into a bag too; the subscriptions' here):

- ``/joint_states`` is subscribed best effort, keep last 1: it matches the reliable publisher of
  the UR driver's joint_state_broadcaster (SystemDefaults) and any sensor-data publisher, and
  only the newest state matters. The fake hardware publishes it like the broadcaster (reliable,
  depth 10).
- the command is published reliable, depth 10, as the forward_position_controller subscribes
  (SystemDefaults). The fake hardware subscribes with depth 100, so that a stall of its
  process (tens of ms on a loaded laptop) delays commands instead of dropping them: each one is
  integrated and recorded;
- ``~/status`` is latched: reliable, transient local, depth 1, so a late subscriber (the goal
  sender, ``ros2 topic echo``) gets the current status at once; so is ``robot_description``
  (robot_state_publisher's profile), published and subscribed with it;
- goals, diagnostics and bounds are reliable, depth 10;
- the plans of the trajectory interface are published reliable, depth 1, as CDR bytes
  (:class:`~joint_limits_qp.bag.layouts.TrajectoryLayout`: ~10 us where rclpy's serialisation
  of a JointTrajectory object takes ~170 us a message): only the newest plan
  matters (joint_trajectory_controller subscribes SystemDefaults, reliable keep-last 1 with
  Cyclone DDS, and replaces its trajectory with the newest at each update), and a backlog of
  retransmissions collapses to the newest instead of delivering stale plans one by one.
"""

import array
import importlib
from typing import Any, Dict, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosidl_parser.definition import AbstractNestedType, NamespacedType
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

from ..errors import InvalidStateError
from ..interfaces.messages import bounds_to_dict
from ..interfaces.topics import BOUNDS_TOPIC as RESOLVED_BOUNDS_TOPIC

# The controller's own topics are relative to its node name (``/controller/goal_pose``, ...).
from ..interfaces.topics import (
    COMMAND_TOPIC,
    DESCRIPTION_TOPIC,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    OFFERED_QOS,
    TRAJECTORY_TOPIC,
)
from ..interfaces.topics import GOAL_TOPIC as RESOLVED_GOAL_TOPIC
from ..interfaces.topics import NODE_BOUNDS_TOPIC as BOUNDS_TOPIC
from ..interfaces.topics import NODE_GOAL_TOPIC as GOAL_TOPIC
from ..interfaces.topics import NODE_STATUS_TOPIC as STATUS_TOPIC
from ..interfaces.topics import NODE_TWIST_TOPIC as TWIST_TOPIC
from ..interfaces.topics import QosProfile as PlainQos
from ..interfaces.topics import STATUS_TOPIC as RESOLVED_STATUS_TOPIC


def rclpy_qos(profile: PlainQos) -> QoSProfile:
    """The rclpy profile of a :class:`~joint_limits_qp.interfaces.topics.QosProfile`.

    Keep last, its depth, reliability and durability; the other policies at rclpy's defaults,
    as the package's publishers offer them.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=profile.depth,
        reliability=(ReliabilityPolicy.BEST_EFFORT if profile.reliability == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if profile.durability == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


#: What the package's publishers offer (``topics.OFFERED_QOS``).
JOINT_STATE_PUBLISHER_QOS = rclpy_qos(OFFERED_QOS[JOINT_STATES_TOPIC])
COMMAND_QOS = rclpy_qos(OFFERED_QOS[COMMAND_TOPIC])
TRAJECTORY_QOS = rclpy_qos(OFFERED_QOS[TRAJECTORY_TOPIC])
GOAL_QOS = rclpy_qos(OFFERED_QOS[RESOLVED_GOAL_TOPIC])
#: The twist stream's subscription: depth 1 (the newest command is the one that counts; a
#: flood collapses to it), best effort (it matches reliable and best-effort publishers alike:
#: joystick and SpaceMouse drivers publish either).
TWIST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT)
STATUS_QOS = rclpy_qos(OFFERED_QOS[RESOLVED_STATUS_TOPIC])
#: A follower of the status (the goal sender, the bench): latched as the publisher, but deep,
#: so that every transition is taken even when its executor lags (a depth-1 reader keeps only
#: the newest: a 'stopping' between 'tracking' and 'holding', or a 'reached' followed at once
#: by the next goal's 'tracking', would be lost).
STATUS_SUBSCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                                     reliability=ReliabilityPolicy.RELIABLE,
                                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = rclpy_qos(OFFERED_QOS[DIAGNOSTICS_TOPIC])
BOUNDS_QOS = rclpy_qos(OFFERED_QOS[RESOLVED_BOUNDS_TOPIC])
#: Best effort, depth 1: matches joint_state_broadcaster's reliable publisher and sensor-data ones.
JOINT_STATE_SUBSCRIPTION_QOS = rclpy_qos(PlainQos(reliability='best_effort', depth=1))
#: The fake hardware's command subscription, as ros2_control's (reliable, keep last 1,
#: volatile): the newest command only, compatible with the controller's reliable publisher.
COMMAND_SUBSCRIPTION_QOS = rclpy_qos(PlainQos(depth=1))
#: The fake hardware's (and its recorder's) subscriptions to the 500 Hz topics: 0.2 s of backlog.
BACKLOG_QOS = rclpy_qos(PlainQos(depth=100))
#: robot_state_publisher's profile for ``robot_description``: reliable, transient local, 1.
DESCRIPTION_QOS = rclpy_qos(PlainQos(durability='transient_local', depth=1))


def _message_class(namespaced: NamespacedType):
    module = importlib.import_module('.'.join(namespaced.namespaces))
    return getattr(module, namespaced.name)


def _fields(msg_class):
    return zip(msg_class.get_fields_and_field_types().items(), msg_class.SLOT_TYPES,
               strict=True)


def fill_msg(msg, data: Dict[str, Any]):
    """Copy a dict of fields (as the core's message conversions build them) into ``msg``.

    Nested messages and sequences of messages recurse; ``byte`` fields take an integer (the
    dicts' convention, mcap_ros2's too) and become the ``bytes`` rclpy wants. Fields missing
    from ``data`` keep their defaults.

    Returns:
        ``msg``.
    """
    for (name, type_name), slot in _fields(type(msg)):
        if name not in data:
            continue
        value = data[name]
        if isinstance(slot, NamespacedType):
            fill_msg(getattr(msg, name), value)
        elif isinstance(slot, AbstractNestedType) and isinstance(slot.value_type,
                                                                 NamespacedType):
            item_class = _message_class(slot.value_type)
            setattr(msg, name, [fill_msg(item_class(), item) for item in value])
        elif type_name == 'octet' and isinstance(value, int):
            setattr(msg, name, bytes((value,)))
        else:
            setattr(msg, name, list(value) if isinstance(value, tuple) else value)
    return msg


def msg_from_dict(msg_class, data: Dict[str, Any]):
    """A new ``msg_class`` message filled from ``data`` (see :func:`fill_msg`)."""
    return fill_msg(msg_class(), data)


def diagnostics_msg(data: Dict[str, Any]):
    """A ``diagnostic_msgs/DiagnosticArray`` from a ``messages.diagnostics_to_dict`` dict.

    The same message as ``msg_from_dict(DiagnosticArray, data)``, built field by field without
    the generic introspection (239 -> 84 us for the controller's 33 values on a loaded
    machine, in the thread that runs the step).
    """
    header = data['header']
    stamp = header['stamp']
    return DiagnosticArray(
        header=Header(stamp=Time(sec=stamp['sec'], nanosec=stamp['nanosec']),
                      frame_id=header['frame_id']),
        status=[DiagnosticStatus(
            level=bytes((status['level'],)), name=status['name'], message=status['message'],
            hardware_id=status['hardware_id'],
            values=[KeyValue(key=item['key'], value=item['value'])
                    for item in status['values']])
            for status in data['status']])


def msg_to_dict(msg) -> Dict[str, Any]:
    """The fields of an rclpy message as plain Python (for the MCAP recorder).

    Sequences become lists, nested messages dicts, ``byte`` fields integers.
    """
    out: Dict[str, Any] = {}
    for (name, type_name), slot in _fields(type(msg)):
        value = getattr(msg, name)
        if isinstance(slot, NamespacedType):
            out[name] = msg_to_dict(value)
        elif isinstance(slot, AbstractNestedType) and isinstance(slot.value_type,
                                                                 NamespacedType):
            out[name] = [msg_to_dict(item) for item in value]
        elif type_name == 'octet':
            out[name] = value[0] if isinstance(value, bytes) else int(value)
        elif isinstance(slot, AbstractNestedType):
            out[name] = value.tolist() if hasattr(value, 'tolist') else list(value)
        else:
            out[name] = value
    return out


def bounds_layout(count: int) -> MultiArrayLayout:
    """The ``bound`` x ``joint`` layout of the core's ``bounds_to_dict``."""
    layout = bounds_to_dict([0.0] * count, [0.0] * count)['layout']
    return MultiArrayLayout(
        dim=[MultiArrayDimension(label=d['label'], size=d['size'], stride=d['stride'])
             for d in layout['dim']],
        data_offset=layout['data_offset'])


def bounds_msg(count: int) -> Float64MultiArray:
    """A bounds message with its layout, to be reused: set ``data`` to lower + upper."""
    return Float64MultiArray(layout=bounds_layout(count))


def bounds_message(count: int) -> 'Float64Message':
    """A preallocated bounds message: ``fill(lower, upper)`` (see :class:`Float64Message`)."""
    return Float64Message(2 * count, bounds_layout(count))


class Float64Message:
    """One ``std_msgs/Float64MultiArray`` of a fixed size, refilled in place every step.

    Its ``data`` is one ``array.array('d')`` of ``size`` values for the message's lifetime;
    :meth:`fill` copies the values into it through a numpy view of its memory: no list, no
    array and no ``data`` setter per step (measured with ``bench-node --breakdown``: 0.55-0.6 us,
    against 0.77 us for ``tolist()`` through the setter and 5.4 us with
    ``ROS_PYTHON_CHECK_FIELDS=1``). rclpy's publish reads the array through the buffer
    protocol, so what is published is what :meth:`fill` wrote, in its order, all ``size``
    values. The view pins the array: it cannot be resized (``BufferError``), and
    :meth:`fill` refuses values of another shape instead of broadcasting or truncating them.

    Only :meth:`fill` writes: never assign ``msg.data`` (a new array would leave the view
    writing into the old one).

    Args:
        size: the number of values (> 0; even for :meth:`fill` with two halves).
        layout: the message's ``MultiArrayLayout`` (default: empty, as the command).

    Attributes:
        msg: the message to publish.
        filled: whether :meth:`fill` has written values yet (a new message holds zeros,
            which are no command).
    """

    def __init__(self, size: int, layout: Optional[MultiArrayLayout] = None):
        if size <= 0:
            raise InvalidStateError(f'Float64Message: size {size!r} must be > 0')
        self.msg = (Float64MultiArray() if layout is None else
                    Float64MultiArray(layout=layout))
        self.msg.data = array.array('d', bytes(8 * size))
        self._values = np.frombuffer(self.msg.data, dtype=np.float64)
        self.size = int(size)
        self._shape = (self.size,)
        self._half = (self.size // 2,) if self.size % 2 == 0 else None
        self._lower = self._values[:self.size // 2]
        self._upper = self._values[self.size // 2:]
        self.filled = False

    @property
    def values(self) -> np.ndarray:
        """A read-only view of the message's values."""
        view = self._values.view()
        view.flags.writeable = False
        return view

    def fill(self, values, upper=None) -> Float64MultiArray:
        """Copy ``values`` (``size`` floats; with ``upper``: half each) into the message.

        Returns:
            the message.

        Raises:
            InvalidStateError: values of another shape than ``(size,)`` (or two halves).
        """
        if upper is None:
            if getattr(values, 'shape', None) != self._shape:
                values = self._checked(values, self._shape)
            self._values[:] = values
        else:
            half = self._half
            if getattr(values, 'shape', None) != half:
                values = self._checked(values, half)
            if getattr(upper, 'shape', None) != half:
                upper = self._checked(upper, half)
            self._lower[:] = values
            self._upper[:] = upper
        self.filled = True
        return self.msg

    def _checked(self, values, shape):
        try:
            array = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise InvalidStateError(f'not numbers for a message of {self.size}: {err}') from None
        if array.shape != shape:
            raise InvalidStateError(
                f'{array.shape} values for a message of {self.size}'
                + ('' if shape == self._shape else ' (two halves)'))
        return array


__all__ = ['BACKLOG_QOS', 'BOUNDS_QOS', 'BOUNDS_TOPIC', 'COMMAND_QOS', 'COMMAND_SUBSCRIPTION_QOS',
           'COMMAND_TOPIC', 'TRAJECTORY_QOS', 'TRAJECTORY_TOPIC',
           'DIAGNOSTICS_QOS', 'DIAGNOSTICS_TOPIC', 'GOAL_QOS', 'GOAL_TOPIC', 'TWIST_QOS',
           'TWIST_TOPIC',
           'JOINT_STATES_TOPIC', 'JOINT_STATE_PUBLISHER_QOS', 'JOINT_STATE_SUBSCRIPTION_QOS',
           'STATUS_QOS', 'STATUS_SUBSCRIPTION_QOS', 'STATUS_TOPIC', 'DESCRIPTION_QOS',
           'DESCRIPTION_TOPIC', 'bounds_layout',
           'bounds_message', 'bounds_msg', 'diagnostics_msg', 'Float64Message', 'fill_msg',
           'msg_from_dict', 'msg_to_dict']
