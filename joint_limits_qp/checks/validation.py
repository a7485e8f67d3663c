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

"""Argument checks shared by the constructors, raising the package's own exceptions."""

import math

from ..errors import InvalidParameterError


def positive_number(name, value, minimum=0.0, inclusive=False) -> float:
    """Return ``value`` as a float if it is a finite number above ``minimum``.

    The one check of a positive (or at-least-``minimum``) scalar parameter in the package: the
    bound methods' ``dt``, ``p`` and gains, the loop's tolerances and timeouts, the splines'
    speeds, and the configuration's values (which re-raise it as a ``ConfigError``).

    Args:
        name: the parameter's name, for the message.
        value: anything ``float()`` accepts.
        minimum: the lower limit.
        inclusive: accept ``value == minimum``.

    Raises:
        InvalidParameterError: naming ``name`` and the value: not a number, not finite, or
            below (or at) ``minimum``.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(number):
        raise InvalidParameterError(f'{name} must be finite, got {number}')
    if number < minimum or (number == minimum and not inclusive):
        relation = '>=' if inclusive else '>'
        raise InvalidParameterError(f'{name} must be {relation} {minimum:g}, got {number:g}')
    return number
