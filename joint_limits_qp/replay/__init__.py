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

"""Offline replay of ROS 2 MCAP bags: the controller on a recording.

``python -m joint_limits_qp replay BAG --method NAME|all --out DIR`` reads a bag (a bare
``.mcap`` or a rosbag2 folder with ``metadata.yaml``, :class:`~joint_limits_qp.bag.BagReader`)
and runs :class:`~joint_limits_qp.control_loop.ControlLoop` on it, in one of two
modes:

- ``open-loop`` (default): the recorded joint states and goals are fed to the loop at their
  recorded times. The loop steps at the controller's rate on the grid ``t_k = k dt`` from the
  first joint state; each step gets the newest joint state and goal logged since the previous
  step (``None`` when none arrived), as the ROS node's timer does. What the loop commands does
  not change what the robot did, so this replays what the controller *would have commanded*
  (re-synchronising when the recording drifts away from its command). ``--timing commands``
  steps instead at each recorded command's log time, as the recording controller stepped
  (its timer's jitter and missed ticks included): the closer reproduction of a live bag.
- ``closed-loop``: the recorded goals, at their recorded times, drive
  :class:`~joint_limits_qp.harness.fake_hardware.FakeHardware` started at the first recorded joint
  state, through :class:`~joint_limits_qp.sim.closed_loop.Simulator`, as the simulator does.

Both modes run for the recording's duration (first to last joint state). The report
(``DIR/replay.json``, :func:`summarise`) gives per joint the largest violation, the closest
approach to each limit and the peak ``|dq|`` and ``|ddq|`` of the replayed trajectory (the
command in open loop, the fake hardware in closed loop), the number of steps, the step time,
what the bag reader got and lost, and, when the bag holds commands, the largest difference
between the recorded and the replayed command at matching times (the replayed command of the
last step at or before the recorded command's log time). It also gives the driver's view
(``driver_view``, :func:`commands_driver_view`): the recorded commands and the replayed loop's
commands resampled at the controller's rate the way the UR driver's 500 Hz controller manager
applies them (the newest command by log time at each update, the previous one held when none
arrived), with the updates whose step exceeds ``dq_max dt`` (a protective stop on a UR) and
whose second difference exceeds ``ddq_max dt^2``. ``--method all`` replays every method of
:data:`~joint_limits_qp.limits.METHODS` on the same bag (``viability_jerk`` with the previous
acceleration, as the loop passes it; left out, with the reason in ``skipped``, when the
configuration sets no jerk limit) and prints a table (``drv step``,
``drv ddq>1``: the replayed commands' driver's view) and a line on the recorded commands'.

A bag of the trajectory interface (plans on the trajectory topic) is replayed with it: each
step through :class:`~joint_limits_qp.streaming.PlanStream`, the recorded plans compared with
the replayed ones at their knots (``recorded_plans``), and the driver's view of both as
joint_trajectory_controller plays them (``driver_view.recorded_plans`` / ``replayed_plans``).

The package: :mod:`~joint_limits_qp.replay.loading` (the bag's messages, checked),
:mod:`~joint_limits_qp.replay.engine` (the loop on them, :func:`replay_bag`),
:mod:`~joint_limits_qp.replay.report` (``replay.json``), :mod:`~joint_limits_qp.replay.table`,
:mod:`~joint_limits_qp.replay.figure` and :mod:`~joint_limits_qp.replay.cli`.

Replay is deterministic: the same bag, method and parameters give bit-identical commands (the
loop, the QP and the fake hardware have no hidden state across runs). Replaying a bag of the
simulator with the method and parameters that produced it reproduces its commands exactly, in
both modes: positions and velocities are float64 in the bag, times are exact nanoseconds.

Bad input gets a one-line :class:`~joint_limits_qp.errors.BagError` naming the problem: a
missing path, an empty or non-MCAP file (from the reader), no joint states or no goals on the
topics, a topic with messages of another type, joint states without names, lacking one of the
controller's joints or holding non-finite values, non-finite goals. A truncated or corrupt bag
is replayed with what could be read, and the report's ``bag_read`` says what was lost; the
command then ends with a one-line error on stderr and exit code 1 (0 with ``--allow-damaged``),
so that a CI job notices. A file without summary whose data are complete (a recorder that was
not finalised after its last chunk) is not damaged.
"""

import importlib

MODES = ('open-loop', 'closed-loop')
TIMINGS = ('rate', 'commands')
REPORT_NAME = 'replay.json'
FIGURE_NAME = 'replay.png'

#: Where each public name lives. They are imported on first use: the command line imports
#: ``replay.cli`` to build its parser, and the engine loads pinocchio and proxsuite (about
#: 0.8 s: ``python -X importtime -c 'import joint_limits_qp.control_loop'``).
_EXPORTS = {
    'DEFAULT_TOPICS': 'loading', 'load_session': 'loading', 'Session': 'loading',
    'Topics': 'loading',
    'replay': 'engine', 'replay_bag': 'engine', 'ReplayResult': 'engine',
    'ReplayRun': 'engine', 'method_config': 'engine',
    'command_difference': 'report', 'commands_driver_view': 'report', 'damaged': 'report',
    'summarise': 'report',
    'format_table': 'table', 'recorded_driver_view_line': 'table', 'table_rows': 'table',
}

__all__ = sorted(_EXPORTS) + ['FIGURE_NAME', 'MODES', 'REPORT_NAME', 'TIMINGS']


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'.{module}', __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
