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

r"""Goal splines in SE(3): from the current reference to a new goal, smooth and speed-limited.

A new goal (a pose of ``tool0`` in ``base_link``) starts a spline from the *current reference*
(its pose, twist and acceleration at that instant), so that the reference stays continuous in
position, velocity and acceleration also when a goal replaces another mid-motion: the
velocity at the switch carries over. The spline ends at rest on the goal.

Translation: one quintic per component, :math:`p(0) = p_0, \dot p(0) = v_0, \ddot p(0) = a_0`,
:math:`p(T) = p_1, \dot p(T) = \ddot p(T) = 0`.

Rotation: in world-aligned (base-frame) axes, :math:`R(t) = \exp_3(r(t))\,R_0` with one quintic
per component of :math:`r`, from :math:`r(0) = 0` to :math:`r(T) = \log_3(R_1 R_0^T)` (pinocchio's
``log3``/``exp3``). The angular velocity and acceleration are

.. math::

    \omega = J_l(r)\,\dot r, \qquad
    \dot\omega = J_l(r)\,\ddot r + \tfrac{d}{dt}J_l(r)\,\dot r

with :math:`J_l` the left Jacobian of SO(3) (pinocchio's ``Jexp3(-r)``). At :math:`r = 0`,
:math:`J_l = I` and its derivative term vanishes, so :math:`\dot r(0) = \omega_0` and
:math:`\ddot r(0) = \dot\omega_0` carry the reference's angular velocity and acceleration over.
With the arm at rest :math:`r(t)` stays on the axis of :math:`\log_3(R_1 R_0^T)` and the
rotation is the geodesic, as for a single time-scaled slerp.

Duration: a rest-to-rest quintic over distance :math:`h` peaks at :math:`\tfrac{15}{8} h / T`,
so :math:`T = \max(T_{min}, \tfrac{15}{8} \|\Delta p\| / v_{max},
\tfrac{15}{8} \theta / \omega_{max})`; when the spline starts in motion it is lengthened (by
10 % at a time, at most 40 times) until the sampled speeds respect :math:`v_{max}` and
:math:`\omega_{max}`; if none does, the candidate whose largest speed is the least over its
limit is taken (with a start acceleration the longest spline is not the slowest: the quintic
then overshoots by :math:`a_0 T C(u)`). The search costs the same for every goal (a step that
carries a goal must cost what any step costs): with :math:`u = s / T`, the quintic's velocity
is

.. math::

    \dot p(uT) = \frac{h}{T} A(u) + v_0 B(u) + a_0 T\, C(u), \quad
    A = 30u^2 - 60u^3 + 30u^4,\ B = 1 - 18u^2 + 32u^3 - 15u^4,\
    C = u - \tfrac92 u^2 + 6u^3 - \tfrac52 u^4,

so all 40 candidate durations are checked at 64 samples each in one vectorised evaluation. For
the rotation the bound is on :math:`\|\dot r\|`, which bounds :math:`\|\omega\| = \|J_l(r)\dot
r\|` from above (the singular values of :math:`J_l` are 1 and :math:`|\mathrm{sinc}(\theta/2)|
\le 1`). A goal whose duration is not a finite number of seconds below :data:`MAX_DURATION`
(speeds of ~1e-300, distances of ~1e300) is refused with :class:`InvalidParameterError`.
Twists and accelerations are ``[linear; angular]``, like the rows of the Jacobian.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional

import numpy as np
import pinocchio as pin

from ..checks.validation import positive_number
from ..errors import InvalidParameterError

#: Peak speed of a rest-to-rest quintic, as a multiple of the mean speed ``h / T``.
QUINTIC_PEAK = 15.0 / 8.0

#: Longest spline accepted, s (a day: far beyond any task, far below where time loses digits).
MAX_DURATION = 86400.0

#: Candidate durations ``T0 * 1.1**k`` tried for a spline that starts in motion.
_GROWTH = 1.1 ** np.arange(40)
#: The samples ``u = s / T`` at which speeds are checked, and the velocity basis there.
_U = np.linspace(0.0, 1.0, 64)
_BASIS_H = 30.0 * _U**2 - 60.0 * _U**3 + 30.0 * _U**4
_BASIS_V = 1.0 - 18.0 * _U**2 + 32.0 * _U**3 - 15.0 * _U**4
_BASIS_A = _U - 4.5 * _U**2 + 6.0 * _U**3 - 2.5 * _U**4
#: The products of the basis that ``|p'|^2`` combines: A^2, B^2, C^2, AB, AC, BC (6, 64).
_BASIS_PRODUCTS = np.stack((_BASIS_H * _BASIS_H, _BASIS_V * _BASIS_V, _BASIS_A * _BASIS_A,
                            _BASIS_H * _BASIS_V, _BASIS_H * _BASIS_A, _BASIS_V * _BASIS_A))
#: Which dot products (of h, v0, a0) multiply them, the factor 2 of the cross terms, and the
#: power of T in each.
_PAIR_ROWS = np.array([0, 1, 2, 0, 0, 1])
_PAIR_COLUMNS = np.array([0, 1, 2, 1, 2, 2])
_PAIR_FACTORS = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
_T_EXPONENTS = np.array([-2.0, 0.0, 2.0, -1.0, 0.0, 1.0])


def _square_limits(parameters):
    return np.array((parameters.linear_speed, parameters.angular_speed)) ** 2


@dataclass(frozen=True)
class SplineParameters:
    """Speed parameters of the goal splines.

    The defaults are the configuration's (``trajectory.*`` in
    :data:`~joint_limits_qp.config.CONTROLLER_PARAMETERS` reads them from here).

    Attributes:
        linear_speed: peak Cartesian speed of the tool, m/s.
        angular_speed: peak angular speed of the tool, rad/s.
        min_duration: shortest spline, s (a goal next to the current pose still gets a smooth
            start and stop).
    """

    linear_speed: float = 0.25
    angular_speed: float = 0.5
    min_duration: float = 1.0

    def __post_init__(self):
        for name in ('linear_speed', 'angular_speed', 'min_duration'):
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))


class TrajectoryPoint(NamedTuple):
    """The reference at one instant: pose, twist ``[v; w]`` and acceleration ``[a; dw]``."""

    pose: pin.SE3
    twist: np.ndarray
    acceleration: np.ndarray


def _cross(a, b):
    """``a x b`` for 3-vectors (``np.cross`` costs ~40 us a call; this ~1 us)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def left_jacobian_rate(r, dr):
    r"""``d/dt J_l(r(t))`` applied to ``dr``: the term of :math:`\dot\omega` beyond ``J_l ddr``.

    With :math:`J_l = I + a(\theta)[r]_\times + b(\theta)[r]_\times^2`,
    :math:`a = (1 - \cos\theta)/\theta^2`, :math:`b = (\theta - \sin\theta)/\theta^3`:

    .. math::

        \tfrac{d}{dt}J_l\,\dot r = \frac{a'}{\theta}(r\cdot\dot r)\,r\times\dot r
          + \frac{b'}{\theta}(r\cdot\dot r)\,r\times(r\times\dot r)
          + b\,\dot r\times(r\times\dot r)

    (the :math:`a\,\dot r\times\dot r` term vanishes), with Taylor series near
    :math:`\theta = 0`.
    """
    theta2 = float(r.dot(r))
    if theta2 < 1e-6:
        a_rate = -1.0 / 12.0 + theta2 / 180.0
        b = 1.0 / 6.0 - theta2 / 120.0
        b_rate = -1.0 / 60.0 + theta2 / 1260.0
    else:
        theta = math.sqrt(theta2)
        s, c = math.sin(theta), math.cos(theta)
        b = (theta - s) / (theta2 * theta)
        a_rate = (theta * s - 2.0 * (1.0 - c)) / (theta2 * theta2)
        b_rate = (3.0 * s - 2.0 * theta - theta * c) / (theta2 * theta2 * theta)
    r_dot_dr = float(r.dot(dr))
    r_x_dr = _cross(r, dr)
    return (a_rate * r_dot_dr) * r_x_dr + (b_rate * r_dot_dr) * _cross(r, r_x_dr) + b * (
        _cross(dr, r_x_dr))


def _quintic_coefficients(h, v0, a0, T):
    """Coefficients (rows c0..c5) of quintics from (0, v0, a0) to (h, 0, 0) over ``T``."""
    T2 = T * T
    return np.array([
        np.zeros_like(h),
        v0,
        0.5 * a0,
        (20.0 * h - 12.0 * v0 * T - 3.0 * a0 * T2) / (2.0 * T2 * T),
        (-30.0 * h + 16.0 * v0 * T + 3.0 * a0 * T2) / (2.0 * T2 * T2),
        (12.0 * h - 6.0 * v0 * T - a0 * T2) / (2.0 * T2 * T2 * T),
    ])


_VELOCITY_POWERS = np.arange(1, 6, dtype=float)
_ACCELERATION_POWERS = np.array([2.0, 6.0, 12.0, 20.0])


class GoalSpline:
    """One spline from a start state of the reference to a goal pose, at rest at the end.

    Args:
        t0: start time, s.
        start: the reference pose at ``t0``.
        start_twist: the reference twist ``[v; w]`` at ``t0`` (world-aligned).
        start_acceleration: the reference acceleration at ``t0``.
        goal: the goal pose.
        parameters: the speed parameters.
    """

    def __init__(self, t0, start: pin.SE3, start_twist, start_acceleration, goal: pin.SE3,
                 parameters: SplineParameters):
        self.t0 = float(t0)
        self.start = pin.SE3(start)
        self.goal = pin.SE3(goal)
        self.parameters = parameters
        v0 = np.array(start_twist, dtype=float)
        a0 = np.array(start_acceleration, dtype=float)
        self._rotation0 = self.start.rotation.copy()
        h = np.concatenate((
            self.goal.translation - self.start.translation,
            pin.log3(self.goal.rotation @ self._rotation0.T)))
        self._h = h
        self._p0 = self.start.translation.copy()
        T = max(parameters.min_duration,
                QUINTIC_PEAK * float(np.linalg.norm(h[:3])) / parameters.linear_speed,
                QUINTIC_PEAK * float(np.linalg.norm(h[3:])) / parameters.angular_speed)
        if not (np.isfinite(v0).all() and np.isfinite(a0).all()):
            raise InvalidParameterError(
                f'spline start not finite: twist {v0.tolist()}, acceleration {a0.tolist()}')
        if np.any(v0) or np.any(a0):
            T = self._shortest_duration(h, v0, a0, T, parameters)
        if not T <= MAX_DURATION:
            raise InvalidParameterError(
                f'spline duration {T:.4g} s exceeds {MAX_DURATION:g} s (distance '
                f'{float(np.linalg.norm(h[:3])):.4g} m, {float(np.linalg.norm(h[3:])):.4g} rad at '
                f'{parameters.linear_speed:g} m/s, {parameters.angular_speed:g} rad/s)')
        self._set_duration(h, v0, a0, T)

    @staticmethod
    def _shortest_duration(h, v0, a0, T0, parameters):
        r"""The first of ``T0 * 1.1**k`` whose sampled speeds respect the limits (see module).

        :math:`\|\dot p\|^2` expands into six products of the start vectors (``h.h``,
        ``v0.v0``, ...) times products of the basis polynomials, so all candidates cost two
        (40, 64) sums of six outer products: ~20 us, whatever the goal.
        """
        # The first candidate alone first: most goals from motion pass at once (~5 us).
        if GoalSpline._worst_speed_ratio(h, v0, a0, np.array([T0]), parameters)[0] <= 1.0:
            return float(T0)
        T = T0 * _GROWTH
        worst = GoalSpline._worst_speed_ratio(h, v0, a0, T, parameters)
        passing = np.flatnonzero(worst <= 1.0)
        if passing.size:
            return float(T[passing[0]])
        # None does: a start acceleration makes long splines overshoot (the a0 T C(u) term
        # grows with T), so the longest is not the slowest. Take the least fast.
        return float(T[int(np.argmin(worst))])

    @staticmethod
    def _worst_speed_ratio(h, v0, a0, T, parameters):
        """Per duration in ``T``, the largest sampled speed over its limit, squared (tolerant).

        ``|p'|^2 = h.h A^2 / T^2 + v.v B^2 + a.a T^2 C^2 + 2 h.v AB / T + 2 h.a AC + 2 v.a T BC``
        at the 64 samples: per part and duration six coefficients times the (6, 64) table of
        basis products, one matrix product for all of them.
        """
        with np.errstate(over='ignore', invalid='ignore'):   # an overflow fails the check
            vectors = np.concatenate((h, v0, a0)).reshape(3, 2, 3)      # (h|v|a, part, xyz)
            gram = np.einsum('ipk,jpk->pij', vectors, vectors)          # (part, 3, 3)
            pairs = gram[:, _PAIR_ROWS, _PAIR_COLUMNS]                   # (part, 6)
            scale = np.power.outer(T, _T_EXPONENTS) * _PAIR_FACTORS   # (m, 6)
            speed2 = (pairs[:, None, :] * scale[None, :, :]).dot(_BASIS_PRODUCTS)  # (2, m, 64)
            worst = (speed2.max(axis=2) / _square_limits(parameters)[:, None]).max(axis=0)
        worst[~np.isfinite(worst)] = np.inf
        return worst / (1.0 + 1e-9) ** 2

    def _set_duration(self, h, v0, a0, T):
        self.duration = T
        self.t_end = self.t0 + T
        coefficients = _quintic_coefficients(h, v0, a0, T)
        self._c = coefficients
        self._dc = coefficients[1:] * _VELOCITY_POWERS[:, None]
        self._ddc = coefficients[2:] * _ACCELERATION_POWERS[:, None]
        # Started at rest in rotation, r(t) stays on the axis of log3(R_1 R_0^T): then
        # J_l(r) r' = r' and the rate term vanishes (the geodesic), which saves their cost.
        self._on_axis = not (np.any(v0[3:]) or np.any(a0[3:]))

    def finished(self, t) -> bool:
        return t >= self.t_end

    def evaluate(self, t) -> TrajectoryPoint:
        """The reference at time ``t``; the start before ``t0``, the goal at rest after."""
        s = float(t) - self.t0
        if s >= self.duration:
            return TrajectoryPoint(pin.SE3(self.goal), np.zeros(6), np.zeros(6))
        return self._evaluate(max(s, 0.0))

    def _evaluate(self, s):
        s2 = s * s
        powers = np.array((1.0, s, s2, s2 * s, s2 * s2, s2 * s2 * s))
        # ndarray.dot: the same BLAS products as @ (bit for bit), ~0.3 us less each.
        x = powers.dot(self._c)
        dx = powers[:5].dot(self._dc)
        ddx = powers[:4].dot(self._ddc)
        r = x[3:]
        rotation = pin.exp3(r).dot(self._rotation0)
        if self._on_axis:
            twist, acceleration = dx, ddx
        else:
            dr = dx[3:]
            left = pin.Jexp3(-r)
            twist = np.concatenate((dx[:3], left.dot(dr)))
            acceleration = np.concatenate((ddx[:3],
                                           left.dot(ddx[3:]) + left_jacobian_rate(r, dr)))
        return TrajectoryPoint(pin.SE3(rotation, self._p0 + x[:3]), twist, acceleration)


class CartesianReference:
    """The reference the controller tracks: holds a pose, or follows the latest goal's spline.

    Args:
        pose: the pose to hold until the first goal (the measured tool pose at start-up).
        parameters: the speed parameters of the splines.
        t: the current time.
    """

    def __init__(self, pose: pin.SE3, parameters: Optional[SplineParameters] = None, t=0.0):
        self.parameters = parameters if parameters is not None else SplineParameters()
        self._hold = TrajectoryPoint(pin.SE3(pose), np.zeros(6), np.zeros(6))
        self.spline: Optional[GoalSpline] = None
        self.t_goal = float(t)

    @property
    def goal(self) -> Optional[pin.SE3]:
        """The pose of the latest goal, or ``None`` while holding."""
        return None if self.spline is None else self.spline.goal

    def set_goal(self, t, goal: pin.SE3, start: Optional[TrajectoryPoint] = None) -> GoalSpline:
        """Start a spline at ``t`` to ``goal``; replaces any other.

        It starts from the reference at ``t``, or from ``start`` (another reference's state
        at ``t``, e.g. a twist stream's: pose, twist and acceleration carry over).
        """
        current = self.sample(t) if start is None else start
        self.spline = GoalSpline(t, current.pose, current.twist, current.acceleration, goal,
                                 self.parameters)
        self.t_goal = float(t)
        return self.spline

    def hold(self, pose: pin.SE3):
        """Drop the goal and hold ``pose`` at rest (e.g. after a re-synchronisation)."""
        self.spline = None
        self._hold = TrajectoryPoint(pin.SE3(pose), np.zeros(6), np.zeros(6))

    def restart(self, t, pose: pin.SE3, twist=None):
        """Restart from another state (a re-synchronisation): re-plan to the goal, or hold.

        With a goal, a new spline starts at ``t`` from ``pose`` moving at ``twist`` (default at
        rest) with zero acceleration; without one, ``pose`` is held.
        """
        if self.spline is None:
            self.hold(pose)
            return
        twist = np.zeros(6) if twist is None else np.asarray(twist, dtype=float)
        self.spline = GoalSpline(t, pose, twist, np.zeros(6), self.spline.goal, self.parameters)
        self.t_goal = float(t)

    def set_parameters(self, parameters: SplineParameters):
        """New speed parameters; they apply from the next goal on."""
        self.parameters = parameters

    def finished(self, t) -> bool:
        """Whether the reference is at rest (no goal, or the spline has ended)."""
        return self.spline is None or self.spline.finished(t)

    def sample(self, t) -> TrajectoryPoint:
        if self.spline is None:
            return self._hold
        return self.spline.evaluate(t)


__all__ = ['CartesianReference', 'GoalSpline', 'MAX_DURATION', 'QUINTIC_PEAK', 'SplineParameters',
           'TrajectoryPoint', 'left_jacobian_rate']
