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

"""Test support: is a command sequence continuous, as a 500 Hz driver applying it sees it?

An oracle of its own (not the package's code): the largest position step over ``dq_max dt`` and
the largest second difference over ``ddq_max dt^2``, per joint, of consecutive commands. A UR
answers a step above ``dq_max dt`` with a protective stop; the second difference of commands
integrated with eqs. (1)-(2) is ``(ddq_k + ddq_(k-1)) dt^2 / 2``, within ``ddq_max dt^2`` when
every acceleration is within its limit.
"""

import numpy as np

#: Rounding allowed on both ratios.
TOLERANCE = 1e-6


def continuity_ratios(commands, dq_max, ddq_max, dt):
    """``(worst step ratio, worst second-difference ratio)`` over all joints and samples."""
    commands = np.asarray(commands, dtype=float)
    step = np.abs(np.diff(commands, axis=0)) / (np.asarray(dq_max) * dt)
    second = np.abs(np.diff(commands, n=2, axis=0)) / (np.asarray(ddq_max) * dt * dt)
    return (float(step.max()) if step.size else 0.0,
            float(second.max()) if second.size else 0.0)


def assert_continuous(commands, dq_max, ddq_max, dt, tolerance=TOLERANCE):
    """Fail, with the ratios, if any step or second difference exceeds its limit."""
    assert np.isfinite(np.asarray(commands, dtype=float)).all(), 'non-finite command'
    step, second = continuity_ratios(commands, dq_max, ddq_max, dt)
    assert step <= 1.0 + tolerance and second <= 1.0 + tolerance, (
        f'largest step {step:.6g} x dq_max dt, second difference {second:.6g} x ddq_max dt^2')
    return step, second
