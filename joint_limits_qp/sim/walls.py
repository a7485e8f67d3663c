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

"""``sim walls``: the pick-and-place of Section 4 with a virtual wall its motion would cross.

The first motion (home to pick) is not a straight line: with the conservative limit of
``shoulder_lift_joint`` the tool swings out to x = 0.513 m and the wrist to 0.515 m (measured
without a wall), though every goal has x <= 0.4919 m. The wall ``side``, ``x <= 0.5`` in
``base_link``, kept by ``tool0`` and ``wrist_2_link`` with a braking of 1 m/s^2 (checked
deliverable by the configuration over 1,500 configurations), cuts that swing off:
:data:`WALL_OVERRIDES`, applied over the configuration.

Outputs in ``--out DIR``: those of ``sim pick-and-place`` (the bag, its figure) and
``summary.json`` (the pick-and-place summary plus ``walls``: per wall
and point the least distance to the plane over every step's end and inside every step (the
commanded motion sampled at 16 instants of each step with the joint accelerations held, true
kinematics), the steps whose QP used a slack and the rows it was used on) and
``walls.png`` (the tool path seen from above and from the side with the wall, and the
distances over time).
"""

import argparse
from pathlib import Path

from ..cli import add_config_arguments

#: The scenario's wall, as configuration overrides (``(section, key, value)``).
WALL_OVERRIDES = (
    ('controller', 'walls', ['side']),
    ('controller', 'wall.side.normal', [1.0, 0.0, 0.0]),
    ('controller', 'wall.side.offset', 0.5),
    ('controller', 'wall.side.points', ['tool0', 'wrist_2_link']),
    ('controller', 'wall.side.braking', 1.0),
)
SUMMARY_NAME = 'summary.json'
FIGURE_NAME = 'walls.png'
#: Instants per step at which the motion inside the step is checked.
INSTANTS = 16


def add_scenario_arguments(parser: argparse.ArgumentParser, name: str):
    """The arguments of a constraint scenario (``sim walls``, ``sim collision``), out/NAME."""
    parser.add_argument('--method', default=None,
                        help="bound method (default: the configuration's)")
    add_config_arguments(parser, 'override a parameter over the scenario (repeatable)')
    parser.add_argument('--out', type=Path, default=Path('out') / name,
                        help=f'output folder (default: out/{name})')
    parser.add_argument('--no-figure', action='store_true', help='skip the PNG')


def add_arguments(parser: argparse.ArgumentParser):
    add_scenario_arguments(parser, 'walls')


def wall_distances(walls, q, dq, ddq, dt, instants=INSTANTS):
    """Per wall, per point: the least distance to the plane at the step ends and inside steps.

    ``q, dq`` are the commanded states at the start of each step, ``ddq`` the step's
    acceleration; inside a step the configuration is ``q + dq t + ddq t^2 / 2``.

    Returns:
        ``(ends, inside)``: dicts ``{label: array over steps}`` of the distance at each
        step's start state and the least distance inside each step.
    """
    import numpy as np
    ends = {}
    inside = {}
    times = np.linspace(0.0, dt, instants + 1)[1:]
    for wall in walls:
        at_ends = np.array([wall.distances(state) for state in q])
        within = np.full((len(q), wall.n_rows), np.inf)
        for k in range(len(q)):
            if not np.isfinite(ddq[k]).all():
                continue
            for t in times:
                within[k] = np.minimum(within[k], wall.distances(
                    q[k] + dq[k] * t + 0.5 * ddq[k] * t * t))
        for i, label in enumerate(wall.labels):
            ends[label] = at_ends[:, i]
            inside[label] = within[:, i]
    return ends, inside


class StepObserver:
    """Forwards to a :class:`~joint_limits_qp.control_loop.ControlLoop`; keeps each step's start.

    ``starts`` holds the commanded ``(q, dq)`` each step started from (``None`` before the
    first joint state) and ``results`` the step results.
    """

    def __init__(self, loop):
        self.loop = loop
        self.starts = []
        self.results = []

    def __getattr__(self, name):
        return getattr(self.loop, name)

    def step(self, t, measured=None, goal=None):
        self.starts.append(self.loop.commanded_state)
        result = self.loop.step(t, measured, goal)
        self.results.append(result)
        return result


def run_walls(config_path=None, method=None, overrides=(), out=None, figure=True):
    """The scenario; returns ``(summary, trace, outcomes, observer)``; writes into ``out``."""
    import json

    import numpy as np

    from .pick_and_place import run_pick_and_place

    overrides = list(WALL_OVERRIDES) + list(overrides)
    observers = []

    def observe(loop):
        observers.append(StepObserver(loop))
        return observers[0]

    summary, trace, outcomes = run_pick_and_place(config_path, method, overrides, out=out,
                                                  figure=figure, wrap_loop=observe)
    observer = observers[0]
    loop = observer.loop
    walls = loop.constraints
    kept = [k for k, start in enumerate(observer.starts)
            if start is not None and observer.results[k].acceleration is not None]
    q = np.array([observer.starts[k][0] for k in kept])
    dq = np.array([observer.starts[k][1] for k in kept])
    ddq = np.array([observer.results[k].acceleration for k in kept])
    ends, inside = wall_distances(walls, q, dq, ddq, loop.dt)
    summary['walls'] = {
        'points': {label: {'min_distance_step_ends_m': float(np.min(ends[label])),
                           'min_distance_inside_steps_m': float(np.min(inside[label]))}
                   for label in ends},
        'slack_steps': loop.slack_steps,
        'slack_rows': loop.slack_rows,
    }
    if out is not None:
        out = Path(out)
        (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + '\n')
        if figure:
            plot_walls(trace.t[kept], q, loop, walls, ends, out / FIGURE_NAME)
    return summary, trace, outcomes, observer


def plot_walls(t, q, loop, walls, ends, path):
    """The tool path (top and side views) with the wall planes, and the distances over time."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    model = loop.model
    points = {}
    for wall in walls:
        for point, frame_id in zip(wall.points, wall._frame_ids, strict=True):
            if point.frame in points:
                continue
            positions = []
            for state in q[::5]:
                model.kinematics(state, np.zeros(model.n))
                positions.append(model.point_kinematics(frame_id, point.offset).position)
            points[point.frame] = np.array(positions)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    for frame, path_xyz in points.items():
        axes[0].plot(path_xyz[:, 0], path_xyz[:, 1], lw=1.0, label=frame)
        axes[1].plot(path_xyz[:, 0], path_xyz[:, 2], lw=1.0, label=frame)
    for wall in walls:
        n, d = wall.normal, wall.offset
        for ax, (i, j) in zip(axes[:2], ((0, 1), (0, 2)), strict=True):
            # The plane's trace in this view (where it is perpendicular to it).
            if abs(n[i]) > 1e-9 and abs(n[j]) < 1e-9:
                ax.axvline(d / n[i], color='tab:red', lw=1.5, label=f'wall {wall.name}')
            elif abs(n[j]) > 1e-9 and abs(n[i]) < 1e-9:
                ax.axhline(d / n[j], color='tab:red', lw=1.5, label=f'wall {wall.name}')
    for ax, labels in zip(axes[:2], (('x [m]', 'y [m]'), ('x [m]', 'z [m]')), strict=True):
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title('from above (base_link)')
    axes[1].set_title('from the side')
    for label, distance in ends.items():
        axes[2].plot(t, distance * 1e3, lw=1.0, label=label)
    axes[2].axhline(0.0, color='tab:red', lw=1.0)
    axes[2].set_yscale('symlog', linthresh=1e-3)
    axes[2].set_xlabel('t [s]')
    axes[2].set_ylabel('distance to the wall [mm]')
    axes[2].set_title('distance at each step (symlog)')
    axes[2].grid(alpha=0.3)
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args) -> int:
    summary, _, _, _ = run_walls(args.config, args.method, args.overrides, args.out,
                                 figure=not args.no_figure)
    walls = summary['walls']
    print(f'pick-and-place with a wall, {summary["method"]}: '
          f'{summary["goals_reached"]}/{summary["goals_total"]} goals reached')
    for label, entry in walls['points'].items():
        print(f'  {label}: least distance {entry["min_distance_step_ends_m"]:.3g} m at the '
              f'step ends, {entry["min_distance_inside_steps_m"]:.3g} m inside steps')
    print(f'  slack used in {walls["slack_steps"]} steps ({walls["slack_rows"]} rows)')
    worst = max(j['max_violation_rad'] for j in summary['joints'].values())
    steps = summary['step_time_us']
    print(f'  largest joint-limit violation {worst:.3g} rad; step p50 {steps["p50"]:.0f} us, '
          f'p99 {steps["p99"]:.0f} us')
    return 0 if summary['goals_reached'] == summary['goals_total'] else 1
