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

"""``sim pick-and-place``: the UR5e task of Section 4, simulated at 500 Hz and recorded.

The robot starts at home (``fake_hardware.initial_positions`` of the configuration) and is sent
the goals of the ``pick_and_place`` section in order (pick, a box 0.35 m below the base link;
intermediate; place; home), each once the previous one is reached. The controller enforces the
conservative task limits of ``config/ur5e.yaml``, chosen so that ``shoulder_lift_joint`` and
``elbow_joint`` (the paper's joints 2 and 3) reach their upper limits on the way, as in Fig. 3.

Outputs in ``--out DIR``:

- ``pick_and_place.mcap``: the ROS 2 bag (``ros2 bag info/play DIR/pick_and_place.mcap``,
  or open it in Foxglove);
- ``pick_and_place.png``: Fig. 3's layout, position, velocity and acceleration of joints 2 and 3
  against their limits (dashed);
- ``summary.json``: ``method``, ``goals_reached``, ``goals_total``, ``joints`` (per joint:
  ``q_min``, ``q_max``, ``max_violation_rad``, ``closest_to_upper_rad``,
  ``closest_to_lower_rad``, ``max_abs_velocity``, ``max_abs_acceleration``, ``max_abs_jerk``
  and ``max_jerk_over_limit``, the largest ``|ddq_k - ddq_{k-1}| / dt`` over
  ``limits.dddq_max``: :func:`~joint_limits_qp.harness.metrics.jerk_summary`), ``goals`` (the
  tracking error at each goal), ``step_time_us`` and ``qp_solve_time_us`` (``p50``, ``p99``,
  ``max``), and the run's ``path_error`` (largest distance between the reference and the
  commanded tool pose: the tracking cost of the limits and of the regularisation),
  ``driver_view`` (:meth:`~joint_limits_qp.harness.driver_view.DriverView.as_dict` of the positions
  the fake hardware applied at its 500 Hz updates, against the task's velocity and acceleration
  limits: ``steps_over`` counts updates whose step exceeds ``dq_max dt``, a UR's protective
  stop, ``second_differences_over`` those whose second difference exceeds ``ddq_max dt^2``;
  tolerance ``driver_view.tolerance``), ``limits_enforced``, ``constraints`` (the names of the
  QP's constraint rows: walls, torque limits) and ``slack_steps`` (steps whose QP used a row's
  slack), ``simulated_time_s``,
  ``wall_time_s`` and ``real_time_factor``.

``--command-interface position trajectory`` runs the task once with each command interface
(the controller section's ``command_interface``: positions held by the fake
forward_position_controller when late, or plans played on by the fake
joint_trajectory_controller, :mod:`joint_limits_qp.streaming`), each into ``DIR/<interface>/``,
and prints them side by side; ``--latency`` puts a
:class:`~joint_limits_qp.sim.latency.Latency` between the controller and the hardware (late,
lost and held messages, stalls of the controller, jitter of the updates). The summary then
also has ``command_interface``, ``latency``, ``hardware`` (the fake hardware's counters),
``steps_missed`` and ``stream`` (the plans' late takeovers and the plans taken over from).

``--ignore-task-limits`` enforces only the robot's own limits (+-2 pi, elbow +-pi) while the
summary still measures against the task limits: how far the same task would go past them.
"""

import argparse
from pathlib import Path

from ..cli import add_config_arguments

#: The paper's joints 2 and 3 (1-based), shown in the figure.
FIGURE_JOINTS = ('shoulder_lift_joint', 'elbow_joint')
BAG_NAME = 'pick_and_place.mcap'
FIGURE_NAME = 'pick_and_place.png'
SUMMARY_NAME = 'summary.json'

#: Relative tolerance of the driver's view (a ratio counts as over above 1 + it): the default
#: of :class:`~joint_limits_qp.harness.driver_view.DriverViewMonitor`, far above the rounding.
DRIVER_VIEW_TOLERANCE = 1e-6


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument('--method', default=None,
                        help='bound method (naive, psap, cbf, invariance, viability, '
                             'viability_jerk); '
                             "default: the configuration's (invariance, p = 2)")
    add_config_arguments(parser, 'override a parameter, e.g. invariance.p=1.0 or '
                                 'fake_hardware:noise_std=0.0001 (repeatable)')
    parser.add_argument('--out', type=Path, default=Path('out/pick_and_place'),
                        help='output folder (default: out/pick_and_place)')
    parser.add_argument('--ignore-task-limits', action='store_true',
                        help="enforce only the robot's own position limits and measure the "
                             'excursion past the task limits')
    parser.add_argument('--no-figure', action='store_true', help='skip the PNG')
    parser.add_argument('--command-interface', nargs='+', choices=('position', 'trajectory'),
                        default=None, metavar='INTERFACE',
                        help="position and/or trajectory (default: the configuration's); with "
                             'both, each run in a subfolder and a table side by side')
    parser.add_argument('--latency', default='', metavar='KEY=VALUE,...',
                        help='the controller output\'s faults, e.g. "late_every=20,'
                             'late_delay=0.005,drop_rate=0.01,hold=10:0.1,update_jitter=0.0001"'
                             ' (delay, jitter, late_every, late_delay, drop_rate, '
                             'stall=START:DURATION of the controller, hold=START:DURATION of '
                             'the transport, update_jitter, seed; default: lockstep)')


def run_pick_and_place(config_path=None, method=None, overrides=(), out=None,
                       ignore_task_limits=False, figure=True, wrap_loop=None,
                       command_interface=None, latency=None, margin=None):
    """Run the task; write the bag, the figure and the summary into ``out`` (if given).

    ``wrap_loop``, optional, is called with the :class:`ControlLoop` and returns what the
    simulator steps instead (an observer forwarding to it: ``sim walls``).

    Returns:
        ``(summary, trace, outcomes)``: the summary dict (as written to ``summary.json``), the
        :class:`~joint_limits_qp.sim.closed_loop.Trace` and the goal outcomes.

    Raises:
        ConfigError: a bad configuration or override.
        InvalidParameterError: an unknown method.
    """
    import dataclasses
    import json

    import numpy as np

    from .closed_loop import Simulator
    from ..bag import McapRecorder
    from ..config import load_config, load_fake_hardware_config, load_task_config
    from ..control_loop import ControlLoop
    from ..harness.fake_hardware import FakeHardware
    from ..harness.goal_sequence import ACCEPT_TIMEOUT, GoalSequence
    from ..harness.metrics import jerk_summary, joint_summary, percentiles
    from ..limits import make

    overrides = list(overrides)
    if method is not None:
        overrides.append(('controller', 'method', method))
    config = load_config(config_path, overrides)
    make(config.method, config.limits, config.dt, **config.params_for())  # fail early, named
    hardware_config = load_fake_hardware_config(config_path, overrides)
    task = load_task_config(config_path, overrides)
    enforced = config.with_limits(config.robot_q_min, config.robot_q_max) if (
        ignore_task_limits) else config
    loop = ControlLoop.from_config(enforced)
    if command_interface is None:
        command_interface = config.command_interface
    hardware = FakeHardware.from_config(hardware_config, limits=config.limits,
                                        command_interface=command_interface)
    # The pick_and_place node's sequencing (one data path): the same goals, timeouts and
    # settle time, and its accept timeout.
    sequence = GoalSequence(task.waypoints, task.frame_id, ACCEPT_TIMEOUT, task.goal_timeout,
                            task.settle_time, wait_for_ready=False)
    recorder = None
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        metadata = {'joint_limits_qp': {
            'task': 'pick_and_place', 'method': config.method,
            'method_parameters': json.dumps(config.params_for()),
            'limits_enforced': 'robot' if ignore_task_limits else 'task',
            'config': str(config_path or 'config/ur5e.yaml')}}
        recorder = McapRecorder(out / BAG_NAME, metadata=metadata)
    if wrap_loop is not None:
        loop = wrap_loop(loop)
    try:
        simulator = Simulator(loop, hardware, recorder, latency=latency,
                              margin=config.latency_margin if margin is None else margin)
        outcomes = simulator.run_sequence(sequence)
    finally:
        if recorder is not None:
            recorder.close()
    trace = simulator.trace()
    simulated = simulator.t
    joints = joint_summary(config.joint_names, trace.q, trace.dq, trace.ddq,
                           config.limits.q_min, config.limits.q_max)
    for name, jerk in jerk_summary(config.joint_names, trace.ddq, config.dt,
                                   config.limits.dddq_max).items():
        joints[name].update(jerk)
    summary = {
        'method': config.method,
        'method_parameters': config.params_for(),
        'goals_reached': sum(o.reached for o in outcomes),
        'goals_total': len(outcomes),
        'joints': joints,
        'goals': [{
            'name': o.name, 'reached': o.reached, 'sent_s': o.sent,
            'reached_s': o.reached_at, 'position_error_m': o.position_error,
            'orientation_error_rad': o.orientation_error} for o in outcomes],
        'path_error': {
            'position_max_m': float(np.nanmax(trace.position_error)),
            'orientation_max_rad': float(np.nanmax(trace.orientation_error))},
        'step_time_us': percentiles(trace.step_time_us),
        'qp_solve_time_us': percentiles(trace.solve_time_us),
        'driver_view': {**hardware.driver_view.as_dict(),
                        'tolerance': DRIVER_VIEW_TOLERANCE},
        'limits_enforced': 'robot' if ignore_task_limits else 'task',
        'command_interface': command_interface,
        'latency': dataclasses.asdict(latency) if latency is not None else None,
        'hardware': hardware.stats._asdict(),
        'steps_missed': simulator.steps_missed,
        'stream': {} if simulator.stream is None else {
            'latency_margin_s': simulator.stream.margin,
            'late_takeovers': simulator.stream.late_takeovers,
            'periods_late': simulator.stream.periods_late,
            'steps_ahead': simulator.stream.skipped,
            'late_seen': simulator.stream.late_seen,
            'diverged': simulator.stream.diverged},
        'constraints': [c.name for c in loop.constraints],
        'slack_steps': loop.slack_steps,
        'simulated_time_s': simulated,
        'wall_time_s': simulator.wall_time,
        'real_time_factor': simulated / simulator.wall_time if simulator.wall_time else 0.0,
    }
    if out is not None:
        (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + '\n')
        if figure:
            plot_figure(trace, config, outcomes, out / FIGURE_NAME,
                        title=_title(config, ignore_task_limits))
    return summary, trace, outcomes


def _title(config, ignore_task_limits):
    params = ', '.join(f'{k} = {v:g}' for k, v in config.params_for().items())
    method = f'{config.method} ({params})' if params else config.method
    limits = 'task limits ignored (robot limits enforced)' if ignore_task_limits else (
        'task limits enforced')
    return f'UR5e pick-and-place, {method}: {limits}'


def plot_figure(trace, config, outcomes, path, title=''):
    """Fig. 3's layout: q, dq, ddq of joints 2 and 3 with their limits dashed."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    limits = config.limits
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    rows = (('q [rad]', trace.q, limits.q_min, limits.q_max),
            ('dq [rad/s]', trace.dq, limits.dq_min, limits.dq_max),
            ('ddq [rad/s$^2$]', trace.ddq, limits.ddq_min, limits.ddq_max))
    for column, name in enumerate(FIGURE_JOINTS):
        i = config.joint_names.index(name)
        for row, (label, values, low, high) in enumerate(rows):
            ax = axes[row, column]
            ax.plot(trace.t, values[:, i], lw=1.0, color='tab:blue')
            for bound in (low[i], high[i]):
                ax.axhline(bound, ls='--', lw=1.0, color='tab:red')
            if row == 0:
                span = high[i] - low[i]
                top = max(high[i], np.max(values[:, i]))
                bottom = min(np.min(values[:, i]), high[i] - 0.3 * span)
                ax.set_ylim(bottom - 0.05 * (top - bottom), top + 0.1 * (top - bottom))
                ax.set_title(f'joint {i + 1}: {name}')
            for outcome in outcomes:
                ax.axvline(outcome.sent, color='0.7', lw=0.6, zorder=0)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[-1, column].set_xlabel('t [s]')
    for outcome in outcomes:
        axes[0, 0].annotate(outcome.name, (outcome.sent, 1.0), xycoords=('data', 'axes fraction'),
                            fontsize=7, color='0.4', va='top', ha='left', rotation=90)
    fig.suptitle(title + "\n(dashed: the task's conservative joint limits; grey: goals sent)"
                 if title else '')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: The rows of the side-by-side table: label, and how to read it from a summary.
COMPARISON = (
    ('goals reached', lambda s: f"{s['goals_reached']}/{s['goals_total']}"),
    ('largest violation, rad', lambda s: f"{max(j['max_violation_rad'] for j in s['joints'].values()):.3g}"),  # noqa: E501
    ('updates > dq_max dt', lambda s: str(s['driver_view']['steps_over'])),
    ('worst step / dq_max dt', lambda s: f"{s['driver_view']['worst_step_ratio']:.3g}"),
    ('updates > ddq_max dt^2', lambda s: str(s['driver_view']['second_differences_over'])),
    ('worst / ddq_max dt^2', lambda s: f"{s['driver_view']['worst_second_difference_ratio']:.3g}"),  # noqa: E501
    ('updates without a command', lambda s: str(s['hardware']['steps_without_command'])),
    ('steps not run', lambda s: str(s['steps_missed'])),
    ('late takeovers', lambda s: str(s['stream'].get('late_takeovers', '-'))),
    ("taken over from JTC's plan", lambda s: str(s['stream'].get('diverged', '-'))),
    ('step p50 / max, us', lambda s: f"{s['step_time_us']['p50']:.0f} / {s['step_time_us']['max']:.0f}"),  # noqa: E501
)


def run(args) -> int:
    from .latency import Latency

    latency = Latency.parse(args.latency) if args.latency else None
    interfaces = args.command_interface or [None]
    if len(interfaces) > 1:
        summaries = []
        for interface in interfaces:
            summary, _, _ = run_pick_and_place(
                args.config, args.method, args.overrides, args.out / interface,
                args.ignore_task_limits, figure=not args.no_figure,
                command_interface=interface, latency=latency)
            summaries.append(summary)
        print(f'pick-and-place with {summaries[0]["method"]}, '
              f'{"latency " + args.latency if args.latency else "lockstep"}:')
        print(f'{"":<30}' + ''.join(f'{s["command_interface"]:>16}' for s in summaries))
        for label, read in COMPARISON:
            print(f'{label:<30}' + ''.join(f'{read(s):>16}' for s in summaries))
        print(f'  bags and summaries: {args.out}/<interface>/')
        return 0
    out = args.out
    summary, _, _ = run_pick_and_place(args.config, args.method, args.overrides, out,
                                       args.ignore_task_limits, figure=not args.no_figure,
                                       command_interface=interfaces[0], latency=latency)
    print(f'pick-and-place with {summary["method"]} '
          f'({summary["limits_enforced"]} limits enforced): '
          f'{summary["goals_reached"]}/{summary["goals_total"]} goals reached')
    for name in FIGURE_JOINTS:
        joint = summary['joints'][name]
        print(f'  {name}: q_max {joint["q_max"]:.4g} rad, closest to it '
              f'{joint["closest_to_upper_rad"]:.3g} rad, max violation '
              f'{joint["max_violation_rad"]:.3g} rad')
    worst = max(j['max_violation_rad'] for j in summary['joints'].values())
    ratios = [j['max_jerk_over_limit'] for j in summary['joints'].values()]
    if None not in ratios:
        jerk = max(summary['joints'].items(), key=lambda item: item[1]['max_jerk_over_limit'])
        print(f'  largest jerk over its limit: {jerk[1]["max_jerk_over_limit"]:.6g} x dddq_max '
              f'({jerk[0]}: {jerk[1]["max_abs_jerk"]:.4g} rad/s^3)')
    print(f'  largest limit violation over all joints: {worst:.3g} rad; largest path error '
          f'{summary["path_error"]["position_max_m"] * 1e3:.3g} mm, '
          f'{summary["path_error"]["orientation_max_rad"]:.3g} rad')
    view = summary['driver_view']
    print(f"  driver's view ({view['samples']} updates at 500 Hz): worst step "
          f"{view['worst_step_ratio']:.6g} x dq_max dt, {view['steps_over']} over; worst "
          f"second difference {view['worst_second_difference_ratio']:.6g} x ddq_max dt^2, "
          f"{view['second_differences_over']} over "
          f"({view['share_second_differences_over']:.2%})")
    if summary['constraints']:
        print(f"  constraint rows ({', '.join(summary['constraints'])}): slack used in "
              f"{summary['slack_steps']} steps")
    steps = summary['step_time_us']
    print(f'  controller step: p50 {steps["p50"]:.0f} us, p99 {steps["p99"]:.0f} us, max '
          f'{steps["max"]:.0f} us; {summary["simulated_time_s"]:.1f} s simulated in '
          f'{summary["wall_time_s"]:.1f} s (real-time factor '
          f'{summary["real_time_factor"]:.1f})')
    print(f'  bag:     {out / BAG_NAME}  (ros2 bag info {out / BAG_NAME}; '
          f'ros2 bag play {out / BAG_NAME}; or open it in Foxglove)')
    if not args.no_figure:
        print(f'  figure:  {out / FIGURE_NAME}')
    print(f'  summary: {out / SUMMARY_NAME}')
    return 0
