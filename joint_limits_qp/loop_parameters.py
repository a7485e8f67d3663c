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
gains, the regularisation, the splines; the tolerances and thresholds as attributes). The
commanded state carries over, so the command continues without a jump.
"""

from typing import FrozenSet

from .config import ControllerConfig
from .limits import METHODS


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
    loop.position_tolerance = new.position_tolerance
    loop.orientation_tolerance = new.orientation_tolerance
    loop.resync_threshold = new.resync_threshold
    loop.joint_state_timeout = new.joint_state_timeout
    return changed


__all__ = ['apply_to_loop', 'changed_keys']
