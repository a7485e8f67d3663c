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

from .errors import InvalidParameterError


def positive_number(name, value) -> float:
    """Return ``value`` as a float if it is a finite number above zero.

    Raises:
        InvalidParameterError: naming ``name`` and the value.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f'{name} must be a number, got {value!r}') from None
    if not (math.isfinite(number) and number > 0.0):
        raise InvalidParameterError(f'{name} must be positive and finite, got {value!r}')
    return number
