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

"""The package's exceptions: one base class, so callers can catch everything we raise."""


class JointLimitsQPError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidLimitsError(JointLimitsQPError, ValueError):
    """Joint limits that are inconsistent, non-finite or of the wrong shape."""


class InvalidParameterError(JointLimitsQPError, ValueError):
    """A method parameter, gain or setting outside its valid range."""


class PreconditionError(InvalidParameterError):
    """Limits that do not fit the control period of a method that needs them to.

    Attributes:
        max_dt: the longest control period (s) at which every joint's limits fit.
    """

    def __init__(self, message, max_dt=None):
        super().__init__(message)
        self.max_dt = max_dt


class InvalidStateError(JointLimitsQPError, ValueError):
    """A joint state (or goal) that is non-finite, incomplete or of the wrong shape."""


class ConfigError(JointLimitsQPError, ValueError):
    """A configuration file that cannot be used; the message names the key."""


class BagError(JointLimitsQPError):
    """A bag that cannot be read, or lacks what a replay needs."""
