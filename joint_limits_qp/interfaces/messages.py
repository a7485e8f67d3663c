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

"""Conversions between ROS 2 messages and the package's plain data, using message fields only.

Reading (``*_from_msg``) touches nothing but the fields of the message (``msg.name``,
``msg.position``, ``msg.header.stamp.sec``, ...), so the same function serves an rclpy message
and a message decoded from a bag by mcap_ros2 (which gives objects with the same attribute
names). Writing (``*_to_dict``) builds plain dicts that mcap_ros2's CDR encoder takes.

The types:

- ``sensor_msgs/msg/JointState`` <-> :class:`~joint_limits_qp.interfaces.state.JointStateSample`;
- ``geometry_msgs/msg/PoseStamped`` <-> :class:`~joint_limits_qp.interfaces.state.PoseGoal`;
- ``std_msgs/msg/Float64MultiArray``: the position command (empty layout, as the
  forward_position_controller expects) and the acceleration bounds (a 2 x n layout);
- ``diagnostic_msgs/msg/DiagnosticArray``: the controller's diagnostics as key-values;
- ``trajectory_msgs/msg/JointTrajectory`` <-> :class:`~joint_limits_qp.streaming.plan.JointPlan`:
  the trajectory interface's plans (absolute timing: ``header.stamp`` is the first knot,
  ``time_from_start`` of each point counts from it; positions and velocities, no
  accelerations).

:class:`~joint_limits_qp.interfaces.state.JointOrder` (imported here too, for the callers that take
it from here) puts a joint state, whatever its order, into the controller's joint order.
"""

import math
from typing import Dict, Iterable, Tuple

import numpy as np

from .state import goal_values, JointOrder, JointStateSample, PoseGoal
from ..errors import InvalidParameterError, InvalidStateError
from ..streaming.plan import JointPlan

#: Largest ``sec`` of ``builtin_interfaces/Time`` (int32; mcap_ros2 encodes it as uint32, so
#: negative stamps are refused rather than written wrongly).
_MAX_SEC = 2**31 - 1

#: Levels of ``diagnostic_msgs/msg/DiagnosticStatus``.
DIAGNOSTIC_LEVELS = {'OK': 0, 'WARN': 1, 'ERROR': 2, 'STALE': 3}


def stamp_to_seconds(stamp) -> float:
    """Seconds of a ``builtin_interfaces/msg/Time`` (``sec + 1e-9 nanosec``)."""
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_to_dict(t: float) -> Dict[str, int]:
    """``builtin_interfaces/msg/Time`` fields for ``t`` seconds, rounded to the nanosecond.

    Raises:
        InvalidStateError: ``t`` non-finite, negative, or beyond 2038 (int32 seconds).
    """
    if not math.isfinite(t) or t < 0.0:
        raise InvalidStateError(f'time stamp {t!r} s: must be finite and >= 0')
    ns = round(t * 1e9)
    sec, nanosec = divmod(ns, 1_000_000_000)
    if sec > _MAX_SEC:
        raise InvalidStateError(f'time stamp {t!r} s: beyond the int32 seconds of a ROS time')
    return {'sec': sec, 'nanosec': nanosec}


def _header(t: float, frame_id: str) -> dict:
    return {'stamp': stamp_to_dict(t), 'frame_id': frame_id}


def _float_array(values, what: str) -> np.ndarray:
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidStateError(f'{what}: not numbers ({err})') from None
    if array.ndim != 1:
        raise InvalidStateError(f'{what}: expected a flat sequence, got shape {array.shape}')
    return array


def joint_state_from_msg(msg) -> JointStateSample:
    """A :class:`JointStateSample` from a ``sensor_msgs/msg/JointState``.

    The stamp is ``header.stamp`` in seconds; positions and velocities become float arrays (a
    copy: the sample must not change when the message object is reused); an empty velocity
    array (allowed by the message) becomes ``None``; ``effort`` is ignored. Values are not
    checked for finiteness here: :meth:`~joint_limits_qp.interfaces.state.JointOrder.order` checks
    the joints it uses.

    Raises:
        InvalidStateError: not a JointState (a field missing), no names, or a position/velocity
            array whose length differs from the number of names.
    """
    try:
        names = tuple(msg.name)
        raw_position = msg.position
        raw_velocity = msg.velocity
        stamp = stamp_to_seconds(msg.header.stamp)
    except AttributeError as err:
        raise InvalidStateError(f'not a sensor_msgs/msg/JointState: {err}') from None
    count = len(names)
    if count == 0:
        raise InvalidStateError('JointState without joint names')
    position = _float_array(raw_position, 'JointState.position')
    if position.shape[0] != count:
        raise InvalidStateError(
            f'JointState has {position.shape[0]} positions for {count} names')
    velocity = None
    if len(raw_velocity) != 0:
        velocity = _float_array(raw_velocity, 'JointState.velocity')
        if velocity.shape[0] != count:
            raise InvalidStateError(
                f'JointState has {velocity.shape[0]} velocities for {count} names')
    return JointStateSample(stamp=stamp, names=names, position=position, velocity=velocity)


def joint_state_to_dict(sample: JointStateSample, frame_id: str = '') -> dict:
    """``sensor_msgs/msg/JointState`` fields of ``sample`` (velocity ``[]`` when ``None``)."""
    return {
        'header': _header(sample.stamp, frame_id),
        'name': list(sample.names),
        'position': np.asarray(sample.position, dtype=float).tolist(),
        'velocity': [] if sample.velocity is None
        else np.asarray(sample.velocity, dtype=float).tolist(),
        'effort': [],
    }


def pose_goal_from_msg(msg) -> PoseGoal:
    """A :class:`PoseGoal` from a ``geometry_msgs/msg/PoseStamped``.

    The quaternion is normalised (senders such as RViz send quaternions that are unit only to
    float precision); its order stays ROS's ``(x, y, z, w)``.

    Raises:
        InvalidStateError: not a PoseStamped, non-finite values, or a quaternion of (near) zero
            norm, which has no orientation.
    """
    try:
        stamp = stamp_to_seconds(msg.header.stamp)
        frame_id = str(msg.header.frame_id)
        p = msg.pose.position
        o = msg.pose.orientation
        position = np.array((p.x, p.y, p.z), dtype=float)
        quaternion = np.array((o.x, o.y, o.z, o.w), dtype=float)
    except AttributeError as err:
        raise InvalidStateError(f'not a geometry_msgs/msg/PoseStamped: {err}') from None
    position, quaternion = goal_values(position, quaternion)
    return PoseGoal(stamp=stamp, frame_id=frame_id, position=position, quaternion_xyzw=quaternion)


def twist_command_from_msg(msg, base_frame: str, tool_frame: str):
    """A :class:`~joint_limits_qp.teleop.twist.TwistCommand` from a ``TwistStamped``.

    ``header.frame_id`` names the frame of the twist: the base frame (or empty: the base
    frame, as MoveIt Servo takes it) or the tool frame; any other frame is refused, since the
    controller knows no transform to it. The twist is of the tool point (linear, m/s) and the
    tool's rotation (angular, rad/s), in that frame's axes. Its stamp is ``header.stamp``; its
    speeds are judged by the loop against the configured maxima.

    Raises:
        CommandRefused: not a TwistStamped, a frame other than these two, or a value that is
            not finite (reason ``not_finite``).
    """
    from ..teleop.commands import CommandRefused
    from ..teleop.twist import BASE, TOOL, TwistCommand

    try:
        stamp = stamp_to_seconds(msg.header.stamp)
        frame_id = str(msg.header.frame_id)
        linear = msg.twist.linear
        angular = msg.twist.angular
        linear = (float(linear.x), float(linear.y), float(linear.z))
        angular = (float(angular.x), float(angular.y), float(angular.z))
    except (AttributeError, TypeError, ValueError) as err:
        raise CommandRefused('type', f'not a geometry_msgs/msg/TwistStamped: {err}') from None
    if frame_id in ('', base_frame):
        frame = BASE
    elif frame_id == tool_frame:
        frame = TOOL
    else:
        raise CommandRefused('frame', f'twist in frame {frame_id!r}: expected the base frame '
                                      f'{base_frame!r} (or empty) or the tool frame '
                                      f'{tool_frame!r}')
    return TwistCommand(stamp, linear, angular, frame)


def pose_goal_to_dict(goal: PoseGoal) -> dict:
    """``geometry_msgs/msg/PoseStamped`` fields of ``goal``."""
    x, y, z = (float(v) for v in goal.position)
    qx, qy, qz, qw = (float(v) for v in goal.quaternion_xyzw)
    return {
        'header': _header(goal.stamp, goal.frame_id),
        'pose': {
            'position': {'x': x, 'y': y, 'z': z},
            'orientation': {'x': qx, 'y': qy, 'z': qz, 'w': qw},
        },
    }


def command_to_dict(positions) -> dict:
    """``std_msgs/msg/Float64MultiArray`` of a position command, with the empty layout.

    The forward_position_controller reads ``data`` only, one value per joint in its order.
    """
    return {'layout': {'dim': [], 'data_offset': 0},
            'data': np.asarray(positions, dtype=float).ravel().tolist()}


def command_from_msg(msg) -> np.ndarray:
    """The ``data`` of a ``std_msgs/msg/Float64MultiArray`` command as a float array.

    Raises:
        InvalidStateError: not a Float64MultiArray.
    """
    try:
        data = msg.data
    except AttributeError as err:
        raise InvalidStateError(f'not a std_msgs/msg/Float64MultiArray: {err}') from None
    return _float_array(data, 'Float64MultiArray.data')


def bounds_to_dict(lower, upper) -> dict:
    """``std_msgs/msg/Float64MultiArray`` of acceleration bounds: ``lower`` then ``upper``.

    The layout says so: ``dim[0]`` is ``bound`` (size 2: lower, upper; stride 2 n), ``dim[1]``
    is ``joint`` (size n, stride n), joints in the controller's (command) order.

    Raises:
        InvalidStateError: ``lower`` and ``upper`` of different or zero length.
    """
    lower = np.asarray(lower, dtype=float).ravel()
    upper = np.asarray(upper, dtype=float).ravel()
    count = lower.shape[0]
    if count == 0 or upper.shape[0] != count:
        raise InvalidStateError(
            f'bounds: {lower.shape[0]} lower and {upper.shape[0]} upper values')
    return {
        'layout': {
            'dim': [{'label': 'bound', 'size': 2, 'stride': 2 * count},
                    {'label': 'joint', 'size': count, 'stride': count}],
            'data_offset': 0,
        },
        'data': lower.tolist() + upper.tolist(),
    }


def bounds_from_msg(msg) -> Tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` from a bounds message written by :func:`bounds_to_dict`.

    Raises:
        InvalidStateError: a layout other than ``bound`` x ``joint``, or data of another length.
    """
    data = command_from_msg(msg)
    try:
        dims = [(d.label, int(d.size)) for d in msg.layout.dim]
        offset = int(msg.layout.data_offset)
    except AttributeError as err:
        raise InvalidStateError(f'bounds message without a layout: {err}') from None
    if len(dims) != 2 or dims[0] != ('bound', 2) or dims[1][0] != 'joint':
        raise InvalidStateError(f'bounds message: layout {dims} is not bound(2) x joint(n)')
    count = dims[1][1]
    if data.shape[0] != offset + 2 * count:
        raise InvalidStateError(
            f'bounds message: {data.shape[0]} values for offset {offset} + 2 x {count}')
    return data[offset:offset + count], data[offset + count:offset + 2 * count]


def diagnostics_to_dict(t: float, name: str, message: str, values: Iterable[Tuple[str, object]],
                        level: int = 0, hardware_id: str = '') -> dict:
    """``diagnostic_msgs/msg/DiagnosticArray`` with one status of key-value pairs.

    Values are written as text: floats with ``repr`` (round-trips exactly), others with ``str``.

    Raises:
        InvalidParameterError: a level other than 0-3 (OK, WARN, ERROR, STALE).
    """
    if level not in (0, 1, 2, 3):
        raise InvalidParameterError(f'diagnostic level {level!r}: must be 0, 1, 2 or 3')
    return {
        'header': _header(t, ''),
        'status': [{
            'level': level,
            'name': name,
            'message': message,
            'hardware_id': hardware_id,
            'values': [{'key': str(key), 'value': _text(value)} for key, value in values],
        }],
    }


def diagnostics_from_msg(msg) -> Dict[str, Dict[str, str]]:
    """``{status name: {key: value}}`` of a ``diagnostic_msgs/msg/DiagnosticArray``."""
    try:
        return {status.name: {kv.key: kv.value for kv in status.values} for status in msg.status}
    except AttributeError as err:
        raise InvalidStateError(f'not a diagnostic_msgs/msg/DiagnosticArray: {err}') from None


def plan_times_ns(plan: JointPlan, origin_ns: int = 0) -> Tuple[int, np.ndarray]:
    """``(stamp_ns, offsets_ns)``: the first knot's absolute time and each knot's from it, ns.

    The plan's times are seconds after ``origin_ns`` (an integer of nanoseconds, so that the
    plan's own float times stay exact to picoseconds whatever the clock reads).

    Raises:
        InvalidStateError: a first knot before time 0 or beyond int32 seconds, or knots that
            rounding to nanoseconds would merge.
    """
    times = np.asarray(plan.times, dtype=float)
    offsets = np.rint((times - times[0]) * 1e9).astype(np.int64)
    stamp_ns = int(origin_ns) + int(round(float(times[0]) * 1e9))
    if stamp_ns < 0 or stamp_ns // 1_000_000_000 > _MAX_SEC:
        raise InvalidStateError(f'plan starts at {stamp_ns} ns: outside a ROS time')
    if offsets.shape[0] > 1 and not (np.diff(offsets) > 0).all():
        raise InvalidStateError('plan knots closer than a nanosecond')
    return stamp_ns, offsets


def trajectory_to_dict(plan: JointPlan, joint_names, origin_ns: int = 0,
                       frame_id: str = '') -> dict:
    """``trajectory_msgs/msg/JointTrajectory`` fields of a plan (positions, velocities).

    Raises:
        InvalidStateError: as :func:`plan_times_ns`; a joint count that differs from the plan's.
    """
    names = list(joint_names)
    if len(names) != plan.positions.shape[1]:
        raise InvalidStateError(
            f'{len(names)} joint names for a plan of {plan.positions.shape[1]} joints')
    stamp_ns, offsets = plan_times_ns(plan, origin_ns)
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    points = []
    for offset, q, dq in zip(offsets.tolist(), plan.positions.tolist(),
                             plan.velocities.tolist(), strict=True):
        s_, ns_ = divmod(offset, 1_000_000_000)
        points.append({'positions': q, 'velocities': dq, 'accelerations': [], 'effort': [],
                       'time_from_start': {'sec': s_, 'nanosec': ns_}})
    return {'header': {'stamp': {'sec': sec, 'nanosec': nanosec}, 'frame_id': frame_id},
            'joint_names': names, 'points': points}


def plan_from_trajectory_msg(msg, joint_names, origin_ns: int = 0) -> JointPlan:
    """The :class:`JointPlan` of a ``trajectory_msgs/msg/JointTrajectory``, joints by name.

    Joints are matched by name (extra joints ignored); times are seconds after ``origin_ns``.
    Every point must have a position per joint; missing velocities are taken as zero.

    Raises:
        InvalidStateError: not a JointTrajectory, no points, a joint missing, arrays of
            another length than the names, or times that do not increase.
    """
    try:
        names = list(msg.joint_names)
        points = list(msg.points)
        stamp = msg.header.stamp
        stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    except AttributeError as err:
        raise InvalidStateError(f'not a trajectory_msgs/msg/JointTrajectory: {err}') from None
    if not points:
        raise InvalidStateError('JointTrajectory without points')
    try:
        index = [names.index(name) for name in joint_names]
    except ValueError:
        missing = [name for name in joint_names if name not in names]
        raise InvalidStateError(f'JointTrajectory lacks joints {missing}') from None
    m = len(points)
    times = np.empty(m)
    positions = np.empty((m, len(index)))
    velocities = np.zeros((m, len(index)))
    base = (stamp_ns - int(origin_ns)) * 1e-9
    for j, point in enumerate(points):
        try:
            duration = point.time_from_start
            offset = int(duration.sec) * 1_000_000_000 + int(duration.nanosec)
            q = _float_array(point.positions, f'JointTrajectory point {j} positions')
            dq = _float_array(point.velocities, f'JointTrajectory point {j} velocities')
        except AttributeError as err:
            raise InvalidStateError(f'JointTrajectory point {j}: {err}') from None
        if q.shape[0] != len(names) or dq.shape[0] not in (0, len(names)):
            raise InvalidStateError(
                f'JointTrajectory point {j}: {q.shape[0]} positions, {dq.shape[0]} velocities '
                f'for {len(names)} joints')
        times[j] = base + offset * 1e-9
        positions[j] = q[index]
        if dq.shape[0]:
            velocities[j] = dq[index]
    if m > 1 and not (np.diff(times) > 0.0).all():
        raise InvalidStateError('JointTrajectory times do not increase')
    return JointPlan(times, positions, velocities)


def _text(value) -> str:
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


#: JointOrder lives in :mod:`joint_limits_qp.interfaces.state`; it is exported here too for the
#: callers that take it with the conversions.
__all__ = ['bounds_from_msg', 'bounds_to_dict', 'command_from_msg', 'command_to_dict',
           'DIAGNOSTIC_LEVELS', 'diagnostics_from_msg', 'diagnostics_to_dict',
           'joint_state_from_msg', 'joint_state_to_dict', 'JointOrder', 'plan_from_trajectory_msg',
           'plan_times_ns', 'pose_goal_from_msg', 'pose_goal_to_dict', 'stamp_to_dict',
           'stamp_to_seconds', 'trajectory_to_dict', 'twist_command_from_msg']
