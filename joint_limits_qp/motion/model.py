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

r"""The robot model: pinocchio kinematics of the tool frame in the base frame, one call per step.

:class:`RobotModel` loads the URDF with pinocchio (``urdf/ur5e.urdf`` by default), orders the
joints as the UR driver does (``shoulder_pan_joint`` ... ``wrist_3_joint``, the order of the
``/forward_position_controller/commands`` array) and, in :meth:`RobotModel.kinematics`, gives
everything the Cartesian QP of eq. (31) needs from one forward pass:

- the pose of ``tool0`` in ``base_link`` (a ``pin.SE3``);
- the Jacobian ``J`` (6 x n, rows ``[v; \omega]``) in ``LOCAL_WORLD_ALIGNED``: the velocity of
  the frame's origin and its angular velocity, both in base-frame axes;
- the drift ``\dot J \dot q``: the tool's acceleration with ``\ddot q = 0``.

Which acceleration the drift is matters. With ``LOCAL_WORLD_ALIGNED`` the twist ``J \dot q`` is
``[\dot p; \omega]``, whose time derivative is the *classical* acceleration
``[\ddot p; \dot\omega]``; pinocchio's ``getFrameAcceleration`` is the *spatial* one, whose linear
part lacks ``\omega \times \dot p`` (the tests check both against finite differences of
``J \dot q``). So the drift is ``getFrameClassicalAcceleration`` after
``forwardKinematics(q, dq, 0)``.

:func:`serial_chain` builds longer arms (7, 12 DoF) in code for the benchmarks.
"""

import math
from pathlib import Path
from typing import NamedTuple, Optional, Sequence

import numpy as np
import pinocchio as pin

from ..errors import InvalidParameterError, InvalidStateError

#: The UR driver's joint order (the command array's order).
UR5E_JOINTS = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
               'wrist_2_joint', 'wrist_3_joint')

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def package_file(folder: str, name: str) -> Path:
    """``FOLDER/NAME`` of the package: next to it in a source tree, else in its ament share."""
    source = Path(__file__).resolve().parents[2] / folder / name
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('joint_limits_qp')) / folder / name
    except (ImportError, LookupError, ValueError):
        return source


def default_urdf_path() -> Path:
    """``urdf/ur5e.urdf``: next to the package in a source tree, else in its ament share."""
    return package_file('urdf', 'ur5e.urdf')


class TaskKinematics(NamedTuple):
    r"""The tool frame's kinematics at one state, all in the base frame's axes.

    Attributes:
        pose: ``tool0`` in ``base_link``.
        jacobian: ``J`` (6 x n), rows ``[linear; angular]``, LOCAL_WORLD_ALIGNED.
        drift: ``\dot J \dot q`` (6), the classical acceleration with ``ddq = 0``.
    """

    pose: pin.SE3
    jacobian: np.ndarray
    drift: np.ndarray


class PointKinematics(NamedTuple):
    r"""A point fixed on a link, at one state, in the base frame's axes.

    Attributes:
        position: ``p`` (3).
        jacobian: ``J_p`` (3 x n), ``\dot p = J_p \dot q``.
        drift: ``\dot J_p \dot q`` (3), the point's acceleration with ``ddq = 0``.
    """

    position: np.ndarray
    jacobian: np.ndarray
    drift: np.ndarray


class Payload(NamedTuple):
    r"""A payload on the tool, as UR robots are configured: mass, centre of mass, inertia.

    Attributes:
        mass: kg (>= 0).
        center_of_mass: m, in the tool frame's axes from its origin.
        inertia: the rotational inertia about the centre of mass in the tool frame's axes,
            ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (kg m^2), or ``None`` for a point mass.
    """

    mass: float
    center_of_mass: Sequence[float] = (0.0, 0.0, 0.0)
    inertia: Optional[Sequence[float]] = None

    def validated(self) -> 'Payload':
        """The payload as floats, checked.

        Raises:
            InvalidParameterError: a negative or non-finite mass, a centre of mass that is not
                3 finite numbers, an inertia that is not 6 finite numbers forming a positive
                semi-definite matrix.
        """
        try:
            mass = float(self.mass)
            com = np.array(self.center_of_mass, dtype=float)
            inertia = None if self.inertia is None else np.array(self.inertia, dtype=float)
        except (TypeError, ValueError):
            raise InvalidParameterError(f'payload must be numbers, got {self!r}') from None
        if not (math.isfinite(mass) and mass >= 0.0):
            raise InvalidParameterError(f'payload.mass must be finite and >= 0, got {self.mass!r}')
        if com.shape != (3,) or not np.isfinite(com).all():
            raise InvalidParameterError(
                f'payload.center_of_mass must be 3 finite numbers, got {self.center_of_mass!r}')
        if inertia is not None:
            if inertia.shape != (6,) or not np.isfinite(inertia).all():
                raise InvalidParameterError(
                    f'payload.inertia must be 6 finite numbers (Ixx Iyy Izz Ixy Ixz Iyz), got '
                    f'{self.inertia!r}')
            if np.linalg.eigvalsh(_inertia_matrix(inertia)).min() < -1e-12:
                raise InvalidParameterError(
                    f'payload.inertia {inertia.tolist()} is not positive semi-definite')
        # Tuples of floats: payloads compare equal by value.
        return Payload(mass, tuple(float(x) for x in com),
                       None if inertia is None else tuple(float(x) for x in inertia))


def _inertia_matrix(values):
    xx, yy, zz, xy, xz, yz = values
    return np.array(((xx, xy, xz), (xy, yy, yz), (xz, yz, zz)))


class RobotModel:
    """A pinocchio model with the joints in the controller's order and the task frames resolved.

    Args:
        model: a ``pin.Model`` with only 1-DoF joints (revolute or prismatic).
        joint_names: the controller's joint order (default: the model's own order).
        base_frame: frame the tool pose, J and the drift are expressed in. It must be fixed to
            the model's root (``base_link`` of the UR5e is the root itself).
        tool_frame: the controlled frame (``tool0``).
        payload: a :class:`Payload` carried by the tool frame, added to a copy of ``model``
            (the dynamics: the torque rows and the acceleration check; kinematics unchanged).

    Raises:
        InvalidParameterError: unknown joint or frame, a joint of more than one DoF, a base
            frame that moves with the joints, or an invalid payload.
    """

    def __init__(self, model: pin.Model, joint_names: Optional[Sequence[str]] = None,
                 base_frame: str = 'base_link', tool_frame: str = 'tool0',
                 payload: Optional[Payload] = None):
        if payload is not None:
            if not isinstance(payload, Payload):
                raise InvalidParameterError(f'payload must be a Payload, got {payload!r}')
            payload = payload.validated()
            if not model.existFrame(tool_frame):
                raise InvalidParameterError(f'frame {tool_frame!r} is not in the model')
            model = pin.Model(model)        # a copy: the caller's model is left as it was
            frame = model.frames[model.getFrameId(tool_frame)]
            rotation = (np.zeros((3, 3)) if payload.inertia is None
                        else _inertia_matrix(payload.inertia))
            body = pin.Inertia(payload.mass, np.zeros(3), rotation)
            model.appendBodyToJoint(frame.parentJoint, body, frame.placement * pin.SE3(
                np.eye(3), np.array(payload.center_of_mass)))
        #: The payload added to the model (validated), or ``None``.
        self.payload = payload
        if model.nq != model.nv:
            raise InvalidParameterError(
                f'the model has nq = {model.nq} != nv = {model.nv}: only 1-DoF joints supported')
        self.model = model
        self.data = model.createData()
        model_joints = tuple(model.names)[1:]
        if joint_names is None:
            joint_names = model_joints
        joint_names = tuple(joint_names)
        if len(joint_names) != model.nq or len(set(joint_names)) != len(joint_names):
            raise InvalidParameterError(
                f"joint_names {list(joint_names)} must name each of the model's {model.nq} "
                f'joints once: {list(model_joints)}')
        index = []
        for name in joint_names:
            if not model.existJointName(name):
                raise InvalidParameterError(
                    f'joint {name!r} is not in the model; it has {list(model_joints)}')
            joint = model.joints[model.getJointId(name)]
            if joint.nq != 1:
                raise InvalidParameterError(f'joint {name!r} has {joint.nq} DoF, expected 1')
            index.append(joint.idx_q)
        self.joint_names = joint_names
        self.n = len(joint_names)
        # Controller order -> pinocchio's q index; None when they agree (the UR5e), which saves
        # two gathers and a column permutation each step.
        self._index = np.array(index, dtype=int)
        self._identity_order = bool(np.array_equal(self._index, np.arange(self.n)))
        self.base_frame = base_frame
        self.tool_frame = tool_frame
        self.base_id = self._frame_id(base_frame)
        self.tool_id = self._frame_id(tool_frame)
        if model.frames[self.base_id].parentJoint != 0:
            raise InvalidParameterError(
                f'base frame {base_frame!r} moves with joint '
                f'{model.names[model.frames[self.base_id].parentJoint]!r}; it must be fixed')
        data = self.data
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        self._base_inverse = data.oMf[self.base_id].inverse()
        # World (model root) and base coincide for the UR5e's base_link: skip the rotations.
        self._base_is_root = bool(self._base_inverse.isIdentity(1e-15))
        self._base_rotation_t = self._base_inverse.rotation.copy()
        self._zero = np.zeros(model.nv)
        self.q_min = self._ordered(model.lowerPositionLimit)
        self.q_max = self._ordered(model.upperPositionLimit)
        self.dq_max = self._ordered(model.velocityLimit)
        self.effort_max = self._ordered(model.effortLimit)

    @classmethod
    def from_urdf(cls, path=None, joint_names: Optional[Sequence[str]] = None,
                  base_frame: str = 'base_link', tool_frame: str = 'tool0',
                  payload: Optional[Payload] = None) -> 'RobotModel':
        """Load a URDF with pinocchio (default ``urdf/ur5e.urdf``, UR driver joint order).

        Raises:
            InvalidParameterError: the file does not exist or does not parse.
        """
        if path is None:
            path = default_urdf_path()
            if joint_names is None:
                joint_names = UR5E_JOINTS
        path = Path(path)
        if not path.is_file():
            raise InvalidParameterError(f'URDF file {str(path)!r} does not exist')
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as error:
            raise InvalidParameterError(f'cannot parse URDF {str(path)!r}: {error}') from None
        return cls(model, joint_names, base_frame, tool_frame, payload)

    @classmethod
    def from_urdf_string(cls, text: str, joint_names: Optional[Sequence[str]] = None,
                         base_frame: str = 'base_link', tool_frame: str = 'tool0',
                         source: str = 'robot_description',
                         payload: Optional['Payload'] = None) -> 'RobotModel':
        """Parse a URDF given as text (``robot_description``) with pinocchio.

        Only the kinematic tree, the limits and the inertias are read; meshes (``package://``
        URIs) are not opened, so the description of the UR driver or robot_state_publisher
        loads as it is.

        Args:
            text: the URDF (XML).
            joint_names: the controller's joint order (default: the model's).
            base_frame: as for the constructor.
            tool_frame: as for the constructor.
            source: where the text came from, for the error messages.
            payload: as for the constructor.

        Raises:
            InvalidParameterError: empty text or a URDF that does not parse.
        """
        return cls(parse_urdf_string(text, source), joint_names, base_frame, tool_frame, payload)

    def _frame_id(self, name):
        if not self.model.existFrame(name):
            frames = [f.name for f in self.model.frames]
            raise InvalidParameterError(f'frame {name!r} is not in the model; it has {frames}')
        return self.model.getFrameId(name)

    def _ordered(self, model_vector):
        return np.array(model_vector, dtype=float)[self._index]

    def _to_model(self, vector):
        if self._identity_order:
            return vector
        out = np.empty(self.n)
        out[self._index] = vector
        return out

    def kinematics(self, q, dq) -> TaskKinematics:
        r"""Pose, ``J`` and ``\dot J \dot q`` of the tool frame at ``(q, dq)``, one forward pass.

        ``q`` and ``dq`` are in the controller's joint order, as float arrays of shape ``(n,)``
        (not validated here: this is the hot path; :class:`ControlLoop` validates its inputs).
        """
        model, data = self.model, self.data
        qm = self._to_model(q)
        pin.forwardKinematics(model, data, qm, self._to_model(dq), self._zero)
        pin.computeJointJacobians(model, data)
        pose = pin.updateFramePlacement(model, data, self.tool_id)
        jacobian = pin.getFrameJacobian(model, data, self.tool_id, _LWA)
        drift = pin.getFrameClassicalAcceleration(model, data, self.tool_id, _LWA).vector
        if not self._identity_order:
            jacobian = jacobian[:, self._index]
        if not self._base_is_root:
            pose = self._base_inverse * pose
            rotation = self._base_rotation_t
            jacobian = np.vstack((rotation @ jacobian[:3], rotation @ jacobian[3:]))
            drift = np.concatenate((rotation @ drift[:3], rotation @ drift[3:]))
        else:
            pose = pin.SE3(pose)
        return TaskKinematics(pose, jacobian, drift)

    def frame_index(self, name) -> int:
        """The pinocchio index of frame ``name``.

        Raises:
            InvalidParameterError: no such frame (the message lists the model's frames).
        """
        return self._frame_id(name)

    def point_kinematics(self, frame_id, offset=None) -> PointKinematics:
        r"""Position, ``J`` and ``\dot J \dot q`` of a point on a frame, from the last pass.

        Uses the forward pass of the latest :meth:`kinematics` call (its ``(q, dq)``): call
        that first in the same step. For the point ``p = p_f + r`` with ``r = R_f offset``
        (``offset`` in the frame's axes), from the frame's ``[v; \omega]`` Jacobian and its
        classical acceleration ``[a_f; \alpha]`` at ``ddq = 0``:

        .. math::

            J_p = J_v - [r]_\times J_\omega, \qquad
            \dot J_p \dot q = a_f + \alpha \times r + \omega \times (\omega \times r)

        (rigid-body kinematics; test/test_model.py checks both by finite differences).
        """
        model, data = self.model, self.data
        placement = pin.updateFramePlacement(model, data, frame_id)
        jacobian = pin.getFrameJacobian(model, data, frame_id, _LWA)
        acceleration = pin.getFrameClassicalAcceleration(model, data, frame_id, _LWA)
        position = placement.translation.copy()
        linear = jacobian[:3]
        drift = acceleration.linear
        if offset is not None:
            r = placement.rotation.dot(offset)
            omega = pin.getFrameVelocity(model, data, frame_id, _LWA).angular
            position += r
            # [r]x as a matrix (np.cross costs ~10x more for 3-vectors).
            skew = np.array(((0.0, -r[2], r[1]), (r[2], 0.0, -r[0]), (-r[1], r[0], 0.0)))
            linear = linear - skew.dot(jacobian[3:])
            # alpha x r = -[r]x alpha.
            omega_r = -skew.dot(omega)                       # omega x r
            drift = drift - skew.dot(acceleration.angular) + np.array((
                omega[1] * omega_r[2] - omega[2] * omega_r[1],
                omega[2] * omega_r[0] - omega[0] * omega_r[2],
                omega[0] * omega_r[1] - omega[1] * omega_r[0]))   # omega x (omega x r)
        if not self._identity_order:
            linear = linear[:, self._index]
        if not self._base_is_root:
            rotation = self._base_rotation_t
            position = self._base_inverse.act(position)
            linear = rotation @ linear
            drift = rotation @ drift
        return PointKinematics(position, np.array(linear), np.array(drift))

    def pose(self, q) -> pin.SE3:
        """The tool frame's pose in the base frame at ``q`` (controller order)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise InvalidStateError(f'q has shape {q.shape}, expected ({self.n},)')
        pin.forwardKinematics(self.model, self.data, self._to_model(q))
        pose = pin.updateFramePlacement(self.model, self.data, self.tool_id)
        return self._base_inverse * pose

    def frame_pose(self, q, frame) -> pin.SE3:
        """Any frame's pose in the base frame at ``q`` (for tests and diagnostics)."""
        frame_id = self._frame_id(frame)
        pin.forwardKinematics(self.model, self.data, self._to_model(np.asarray(q, float)))
        return self._base_inverse * pin.updateFramePlacement(self.model, self.data, frame_id)


def parse_urdf_string(text: str, source: str = 'robot_description') -> pin.Model:
    """The ``pin.Model`` of a URDF given as text (kinematics, limits, inertias; no meshes).

    Raises:
        InvalidParameterError: empty text or a URDF that does not parse, naming ``source``.
    """
    if not isinstance(text, str) or not text.strip():
        raise InvalidParameterError(f'the URDF from {source} is empty')
    try:
        return pin.buildModelFromXML(text)
    except (RuntimeError, ValueError) as error:
        raise InvalidParameterError(f'cannot parse the URDF from {source}: {error}') from None


def prefixed(tf_prefix: str, names: Sequence[str]) -> tuple:
    """``names`` with the UR driver's ``tf_prefix`` in front (``ur_`` + ``shoulder_pan_joint``).

    The driver's description prefixes every joint and link with ``tf_prefix``; the controller
    takes the names of its parameter file unprefixed and adds the prefix to each.
    """
    return tuple(tf_prefix + name for name in names)


def serial_chain(n: int, link_length: float = 0.3, q_limit: float = 2.0 * math.pi,
                 dq_limit: float = math.pi, effort_limit: float = 100.0) -> RobotModel:
    """A programmatic ``n``-DoF revolute arm (7 and 12 DoF for the benchmarks), with limits.

    Joint ``i`` (``joint_1`` ... ``joint_n``) turns about z for even ``i`` and about y for odd
    ``i``, each link ``link_length`` long along z, so that the arm spans 6 task dimensions from
    ``n = 6`` on and is redundant beyond. Each link carries a 1 kg rod inertia. The frames are
    ``base_link`` (the root) and ``tool0`` (at the end of the last link).

    Raises:
        InvalidParameterError: ``n < 1`` or a non-positive length or limit.
    """
    if int(n) != n or n < 1:
        raise InvalidParameterError(f'a serial chain needs n >= 1 joints, got {n}')
    for name, value in (('link_length', link_length), ('q_limit', q_limit),
                        ('dq_limit', dq_limit), ('effort_limit', effort_limit)):
        if not (math.isfinite(value) and value > 0.0):
            raise InvalidParameterError(f'{name} must be positive and finite, got {value}')
    model = pin.Model()
    model.name = f'serial_chain_{n}'
    model.addFrame(pin.Frame('base_link', 0, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    parent = 0
    offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))
    rod = pin.Inertia.FromCylinder(1.0, 0.03, link_length)
    rod = pin.Inertia(rod.mass, np.array([0.0, 0.0, link_length / 2]), rod.inertia)
    for i in range(int(n)):
        joint_model = pin.JointModelRZ() if i % 2 == 0 else pin.JointModelRY()
        limits = np.array([q_limit])
        joint = model.addJoint(
            parent, joint_model, offset, f'joint_{i + 1}', np.array([effort_limit]),
            np.array([dq_limit]), -limits, limits)
        model.appendBodyToJoint(joint, rod, pin.SE3.Identity())
        model.addFrame(pin.Frame(f'link_{i + 1}', joint, 0, pin.SE3.Identity(),
                                 pin.FrameType.BODY))
        parent = joint
        offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, link_length]))
    model.addFrame(pin.Frame('tool0', parent, 0, offset, pin.FrameType.OP_FRAME))
    return RobotModel(model, base_frame='base_link', tool_frame='tool0')


__all__ = ['Payload', 'PointKinematics', 'RobotModel', 'TaskKinematics', 'UR5E_JOINTS',
           'default_urdf_path', 'parse_urdf_string', 'prefixed', 'serial_chain']
