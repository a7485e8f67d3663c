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

"""Joint-limit bound methods: one module each, one interface, selected by name.

>>> import numpy as np
>>> from joint_limits_qp.limits import JointLimits, make
>>> limits = JointLimits(q_min=-0.31, q_max=2.09, dq_max=3.14, ddq_max=20.0)
>>> method = make('invariance', limits, dt=0.001, p=2)
>>> lower, upper = method.bounds(np.array([2.0]), np.array([1.0]))
>>> bool(lower[0] <= upper[0])
True

The names are those of the ROS ``method`` parameter: see :data:`METHODS`.
"""

import inspect

from .base import (
    AccelerationBounds,
    BoundMethod,
    check_flipping_bounds,
    JointLimits,
    prioritized_bounds,
)
from .cbf import CBFBounds
from .invariance import InvarianceBounds
from .naive import NaiveBounds
from .psap import PSAPBounds
from .viability import ViabilityBounds
from .viability_jerk import JerkViabilityBounds
from ..errors import InvalidParameterError

#: Every method by the name that :func:`make` and the ROS ``method`` parameter take.
METHODS = {
    cls.name: cls
    for cls in (NaiveBounds, PSAPBounds, CBFBounds, InvarianceBounds, ViabilityBounds,
                JerkViabilityBounds)
}


def accepted_parameters(name):
    """The keyword parameters that method ``name`` accepts, in order."""
    cls = _method_class(name)
    signature = inspect.signature(cls.__init__)
    return tuple(p for p in signature.parameters if p not in ('self', 'limits', 'dt'))


def _method_class(name):
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise InvalidParameterError(
            f'unknown method {name!r}; choose one of {", ".join(METHODS)}') from None


def make(name, limits, dt, **params) -> BoundMethod:
    """Build the bound method ``name`` for ``limits`` at control period ``dt``.

    Args:
        name: one of :data:`METHODS` (``naive``, ``psap``, ``cbf``, ``invariance``,
            ``viability``, ``viability_jerk``; the last needs ``limits.dddq_max``).
        limits: a :class:`JointLimits`.
        dt: control period in seconds.
        **params: the method's parameters (``p`` for psap and invariance; ``alpha`` or
            ``alpha1``-``alpha3`` for cbf).

    Raises:
        InvalidParameterError: unknown method or parameter, or a value out of range.
        InvalidLimitsError: inconsistent limits.
    """
    cls = _method_class(name)
    accepted = accepted_parameters(name)
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise InvalidParameterError(
            f'unknown parameter {unknown[0]!r} for method {name!r}; accepted: '
            + (', '.join(accepted) if accepted else 'none'))
    return cls(limits, dt, **params)


__all__ = [
    'AccelerationBounds', 'BoundMethod', 'CBFBounds', 'InvarianceBounds', 'JerkViabilityBounds',
    'JointLimits',
    'METHODS', 'NaiveBounds', 'PSAPBounds', 'ViabilityBounds', 'accepted_parameters',
    'check_flipping_bounds', 'make', 'prioritized_bounds',
]
