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

"""The controller's configuration: one ROS 2 parameter file for the node and the simulator.

``config/ur5e.yaml`` is a ROS 2 parameter file (``<node>: ros__parameters: {flat keys}``), so the
ROS node loads it unchanged (``--params-file``); :func:`load_config` reads the same file into a
validated, typed :class:`ControllerConfig`. Every key, its type, default and meaning is in
:data:`CONTROLLER_PARAMETERS` (the ROS node declares its parameters from this table too).

Validation happens at load and names the key: unknown keys (with the closest known one
suggested), missing required keys (the limits), wrong types, wrong array lengths, ``q_min >=
q_max``, task limits outside the robot's, non-positive rates, gains or thresholds, and method
parameters that the method refuses; against the URDF (loaded with ``joint_names``,
``base_frame`` and ``tool_frame``, which must exist in it): robot limits beyond its position
limits and velocity limits above its own (the signs of degrees where radians are meant), and a
rate below 1 Hz (a period given for the rate). Values that would overflow the step's arithmetic
or make it meaningless are refused with the bound and its reason (:func:`_check_numerics`:
gains against the rate, K dt^2 < 1 for the stability of (32) through (1)-(2); regularisation
against the task weights and the QP's tolerance; spline durations the time resolves; the
highest rate; docs/faults.md derives each), and so is a rate at which the configured method's
precondition fails (the Appendix's viability conditions,
:func:`~joint_limits_qp.limits.base.check_fits_control_period`). The fake hardware's start, noise
and rate are checked against the URDF, the task's goals against the arm's reach. Types are those
of ROS parameters: a ``double`` must be written with a decimal point (``500.0``, not ``500``),
as rclpy would refuse an integer for a declared double; command-line overrides
(:func:`parse_override`) are converted instead.

Sections: ``controller`` (:class:`ControllerConfig`), ``fake_hardware``
(:class:`FakeHardwareConfig`) and ``pick_and_place`` (:class:`TaskConfig`, the goals of the
Section 4 task). Other nodes' sections are left alone.
"""

from .controller import (
    ACCELERATION_CHECK_SAMPLES,
    config_from_parameters,
    ControllerConfig,
    load_config,
    max_rate,
    WALL_CHECK_SAMPLES,
)
from .fake_hardware import (
    fake_hardware_from_parameters,
    FakeHardwareConfig,
    load_fake_hardware_config,
)
from .reading import default_config_path, parse_override, wall_parameters
from .schema import (
    CONTROLLER_PARAMETERS,
    EPS,
    FAKE_HARDWARE_PARAMETERS,
    FIXED_KEYS,
    is_wall_key,
    Parameter,
    RUNTIME_SECTIONS,
    TASK_PARAMETERS,
    wall_name,
    waypoint_parameters,
)
from .task import load_task_config, task_from_parameters, TaskConfig, Waypoint
from .updates import check_wall_value, update_config

__all__ = ['ACCELERATION_CHECK_SAMPLES', 'CONTROLLER_PARAMETERS', 'ControllerConfig', 'EPS',
           'FAKE_HARDWARE_PARAMETERS', 'FIXED_KEYS', 'FakeHardwareConfig', 'Parameter',
           'RUNTIME_SECTIONS', 'TASK_PARAMETERS', 'TaskConfig', 'WALL_CHECK_SAMPLES', 'Waypoint',
           'check_wall_value', 'config_from_parameters', 'default_config_path',
           'fake_hardware_from_parameters', 'is_wall_key', 'load_config',
           'load_fake_hardware_config', 'load_task_config', 'max_rate', 'parse_override',
           'task_from_parameters', 'update_config', 'wall_name', 'wall_parameters',
           'waypoint_parameters']
