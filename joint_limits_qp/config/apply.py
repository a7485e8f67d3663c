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

"""A new configuration applied to a running :class:`~joint_limits_qp.control_loop.ControlLoop`.

The ROS node's ``ros2 param set`` (and anything else that changes parameters at run time):
:func:`~joint_limits_qp.config.update_config` validates the change against the configured
model, :func:`apply_to_loop` hands each changed section to the loop's setter (the method, the
gains, the regularisation, the splines; the tolerances and thresholds as attributes; the
walls as new constraint objects, swapped in at once by ``set_constraints``). The commanded
state carries over, so the command continues without a jump.

A wall changed or added must be keepable from the loop's commanded state
(:func:`check_walls_at_state`, before the change is accepted): a wall set behind a point it
keeps, or in front of one moving towards it faster than its braking can stop, is refused with
the reason (docs/walls.md, "Walls changed at run time").
"""

from typing import FrozenSet, List

from .controller import ControllerConfig
from ..errors import ConfigError
from ..limits import METHODS


def changed_keys(old: ControllerConfig, new: ControllerConfig) -> FrozenSet[str]:
    """The parameter keys whose values differ between two configurations."""
    before = old.parameters
    return frozenset(key for key, value in new.parameters.items() if before.get(key) != value)


def apply_to_loop(loop, old: ControllerConfig, new: ControllerConfig) -> FrozenSet[str]:
    """Apply ``new`` to ``loop`` (built from ``old``); returns the keys that changed.

    Raises:
        InvalidParameterError: from a setter; the loop keeps its previous value for that part
            (``new`` was validated by the same constructors, so this does not happen for a
            configuration from :func:`~joint_limits_qp.config.update_config`).
    """
    changed = changed_keys(old, new)
    if not changed:
        return changed
    sections = {key.split('.')[0] for key in changed}
    if 'method' in changed or sections & set(METHODS):
        loop.set_method(new.method, **new.params_for())
    if 'gains' in sections:
        loop.set_gains(new.gains.stiffness, new.gains.damping)
    if 'regularisation' in sections:
        loop.set_regularisation(new.regularisation)
    if 'trajectory' in sections:
        loop.set_spline_parameters(new.spline)
    if 'twist' in sections:
        loop.set_twist_parameters(new.twist)
    if tuple(new.walls) != tuple(old.walls):
        loop.set_constraints(constraints_with_walls(loop, new.walls))
    loop.position_tolerance = new.position_tolerance
    loop.orientation_tolerance = new.orientation_tolerance
    loop.resync_threshold = new.resync_threshold
    loop.joint_state_timeout = new.joint_state_timeout
    return changed


def constraints_with_walls(loop, walls) -> List:
    """The loop's constraints with its walls replaced by ``walls`` (``WallSpec``), built anew.

    The other constraints (torque limits, collision distances) are kept as they are; the walls
    come first, as :meth:`~joint_limits_qp.control_loop.ControlLoop.from_config` orders them.
    """
    from ..constraints import VirtualWall

    kept = [c for c in loop.constraints if not isinstance(c, VirtualWall)]
    return [spec.build(loop.model, loop.dt) for spec in walls] + kept


def check_walls_at_state(loop, old: ControllerConfig, new: ControllerConfig):
    """Refuse a changed or added wall that the loop's commanded state cannot keep.

    Each wall of ``new`` that ``old`` does not have is built and its rows evaluated at the
    commanded state: every point must be on the allowed side (``d - margin - s >= 0``) and
    able to stop before the plane braking with the wall's ``a`` (``ds <= 0`` or
    ``ds^2 <= 2 a (d - margin - s)``: the viable set of docs/walls.md). Unchanged walls are not
    judged (one the arm is still coming back behind keeps doing so). A loop without a
    commanded state yet (no joint state since configure or activate) is not judged: its
    first step starts from the measured state, as with a configured wall.

    Raises:
        ConfigError: naming the wall, the point, its distance and speed and what to do.
    """
    if not loop.initialised:
        return
    added = [spec for spec in new.walls if spec not in tuple(old.walls)]
    if not added:
        return
    q, dq = loop.commanded_state
    kinematics = loop.model.kinematics(q, dq)
    for spec in added:
        wall = spec.build(loop.model, loop.dt)
        rows = wall.rows(q, dq, kinematics)
        for i, label in enumerate(rows.labels):
            if rows.viable[i]:
                continue
            gap = float(rows.margin[i]) - wall.margin
            speed = float(rows.matrix[i].dot(dq))
            where = f'controller: wall {spec.name!r}: {label.split("/", 1)[1]}'
            if gap < 0.0:
                raise ConfigError(
                    f'{where} is {-gap:.4g} m beyond the plane (with its margin '
                    f'{wall.margin:g} m): refused, the rows would pull the arm back at its '
                    'acceleration limits; move the arm behind the plane first, or set the '
                    'wall behind the point'
                )
            raise ConfigError(
                f'{where} is {gap:.4g} m from the plane and approaches it at {speed:.3g} m/s: '
                f'braking at {wall.braking:g} m/s^2 takes {speed * speed / (2 * wall.braking):.4g}'
                ' m, so it would be passed: refused; set it when the arm is slower, or farther'
            )


__all__ = ['apply_to_loop', 'changed_keys', 'check_walls_at_state', 'constraints_with_walls']
