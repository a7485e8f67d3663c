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

"""``sim collision``: the pick-and-place of Section 4 with collision distances on.

The collision model (``urdf/ur5e_collision.yaml``: a capsule per link; the table, the pedestal
and the box picked, its top 5 cm below the pick pose) with the configuration's ``collision.*``
keys (:data:`COLLISION_OVERRIDES` turns them on; ``--set`` changes them). Without the rows
the forearm's capsule passes within 7 mm of the pedestal on the way from the pick to the
intermediate pose (measured with the same model: below the 2 cm minimum); with them it keeps
the minimum, and the wrist stays 3.5 cm above the box at the pick.

Outputs in ``--out DIR``: those of ``sim pick-and-place`` (the bag, its figure) and
``summary.json`` (the pick-and-place summary plus ``collision``: per pair the least distance
over every step's end and inside every step (the commanded motion sampled at 16 instants of
each step with the joint accelerations held, coal's distances at each), the configured
minimum, the pairs evaluated per step and the most active at once, the steps whose QP used a
slack) and ``collision.png`` (the distances of the closest pairs over time).
"""

import argparse
from pathlib import Path

from .walls import add_scenario_arguments

#: The scenario, as configuration overrides (``(section, key, value)``).
COLLISION_OVERRIDES = (
    ('controller', 'collision.enabled', True),
)
SUMMARY_NAME = 'summary.json'
FIGURE_NAME = 'collision.png'
#: Instants per step at which the motion inside the step is checked.
INSTANTS = 16


def add_arguments(parser: argparse.ArgumentParser):
    add_scenario_arguments(parser, 'collision')


def collision_distances(constraint, q, dq, ddq, dt, instants=INSTANTS):
    """Per pair: the distance at each step's start and the least one inside each step.

    ``q, dq`` are the commanded states at the start of each step, ``ddq`` the step's
    acceleration; inside a step the configuration is ``q + dq t + ddq t^2 / 2``.

    Returns:
        ``(ends, inside)``: arrays (steps x pairs) in m.
    """
    import numpy as np
    times = np.linspace(0.0, dt, instants + 1)[1:]
    ends = np.array([constraint.distances(state) for state in q])
    inside = np.full(ends.shape, np.inf)
    for k in range(len(q)):
        if not np.isfinite(ddq[k]).all():
            continue
        for t in times:
            inside[k] = np.minimum(inside[k], constraint.distances(
                q[k] + dq[k] * t + 0.5 * ddq[k] * t * t))
    return ends, inside


class ActiveCounter:
    """Forwards to a :class:`~joint_limits_qp.control_loop.ControlLoop`; records each step.

    Per step: the commanded start state, the result and the collision rows active.
    """

    def __init__(self, loop, constraint):
        self.loop = loop
        self.constraint = constraint
        self.starts = []
        self.results = []
        self.active = []

    def __getattr__(self, name):
        return getattr(self.loop, name)

    def step(self, t, measured=None, goal=None):
        self.starts.append(self.loop.commanded_state)
        self.constraint.active = 0
        result = self.loop.step(t, measured, goal)
        self.results.append(result)
        self.active.append(self.constraint.active)
        return result


def run_collision(config_path=None, method=None, overrides=(), out=None, figure=True):
    """The scenario; returns ``(summary, trace, outcomes, observer)``; writes into ``out``."""
    import json

    import numpy as np

    from .pick_and_place import run_pick_and_place
    from ..constraints import CollisionDistance

    overrides = list(COLLISION_OVERRIDES) + list(overrides)
    observers = []

    def observe(loop):
        (constraint,) = [c for c in loop.constraints if isinstance(c, CollisionDistance)]
        observers.append(ActiveCounter(loop, constraint))
        return observers[0]

    summary, trace, outcomes = run_pick_and_place(config_path, method, overrides, out=out,
                                                  figure=figure, wrap_loop=observe)
    observer = observers[0]
    loop, constraint = observer.loop, observer.constraint
    kept = [k for k, start in enumerate(observer.starts)
            if start is not None and observer.results[k].acceleration is not None]
    q = np.array([observer.starts[k][0] for k in kept])
    dq = np.array([observer.starts[k][1] for k in kept])
    ddq = np.array([observer.results[k].acceleration for k in kept])
    ends, inside = collision_distances(constraint, q, dq, ddq, loop.dt)
    summary['collision'] = {
        'min_distance_m': constraint.min_distance,
        'detection_distance_m': constraint.detection,
        'braking': constraint.braking,
        'obstacles': list(constraint.obstacles),
        'pairs_evaluated_per_step': constraint.n_rows,
        'most_active_pairs': int(max(observer.active, default=0)),
        'steps_with_active_pairs': int(np.count_nonzero(observer.active)),
        'least_distance_step_ends_m': float(ends.min()),
        'least_distance_inside_steps_m': float(inside.min()),
        'pairs': {label: {'min_distance_step_ends_m': float(ends[:, i].min()),
                          'min_distance_inside_steps_m': float(inside[:, i].min())}
                  for i, label in enumerate(constraint.labels)},
        'slack_steps': loop.slack_steps,
        'slack_rows': loop.slack_rows,
    }
    if out is not None:
        out = Path(out)
        (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2) + '\n')
        if figure:
            plot_distances(trace.t[kept], constraint, ends, outcomes, out / FIGURE_NAME)
    return summary, trace, outcomes, observer


def plot_distances(t, constraint, ends, outcomes, path, shown=6):
    """The distances of the ``shown`` closest pairs over time, with ``d_min`` and detection."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(10, 4.8))
    for i in np.argsort(ends.min(axis=0))[:shown]:
        ax.plot(t, ends[:, i], lw=1.0, label=constraint.labels[i].split('/', 1)[1])
    ax.axhline(constraint.min_distance, color='tab:red', lw=1.2, label='min distance')
    ax.axhline(constraint.detection, color='0.5', ls='--', lw=1.0, label='detection')
    for outcome in outcomes:
        ax.axvline(outcome.sent, color='0.8', lw=0.6, zorder=0)
    ax.set_ylim(0.0, max(0.5, 1.2 * constraint.detection))
    ax.set_xlabel('t [s]')
    ax.set_ylabel('distance [m]')
    ax.set_title(f'pick-and-place with collision distances: the {shown} closest pairs '
                 '(grey: goals sent)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args) -> int:
    summary, _, _, _ = run_collision(args.config, args.method, args.overrides, args.out,
                                     figure=not args.no_figure)
    entry = summary['collision']
    print(f'pick-and-place with collision distances, {summary["method"]}: '
          f'{summary["goals_reached"]}/{summary["goals_total"]} goals reached')
    print(f'  {entry["pairs_evaluated_per_step"]} pairs evaluated per step (obstacles '
          f'{", ".join(entry["obstacles"])}), at most {entry["most_active_pairs"]} within the '
          f'detection distance {entry["detection_distance_m"]:g} m at once, in '
          f'{entry["steps_with_active_pairs"]} steps')
    print(f'  least distance {entry["least_distance_step_ends_m"]:.7f} m at the step ends, '
          f'{entry["least_distance_inside_steps_m"]:.7f} m inside steps (min distance '
          f'{entry["min_distance_m"]:g} m)')
    closest = sorted(entry['pairs'].items(), key=lambda item: item[1][
        'min_distance_inside_steps_m'])[:4]
    for label, pair in closest:
        print(f'    {label}: {pair["min_distance_inside_steps_m"]:.5f} m')
    print(f'  slack used in {entry["slack_steps"]} steps ({entry["slack_rows"]} rows)')
    steps = summary['step_time_us']
    print(f'  path error {summary["path_error"]["position_max_m"] * 1e3:.3g} mm; step p50 '
          f'{steps["p50"]:.0f} us, p99 {steps["p99"]:.0f} us')
    return 0 if summary['goals_reached'] == summary['goals_total'] else 1
