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

"""The ``--method all`` table: one row per method, and the recorded commands' line.

For a bag of the trajectory interface the rows' command difference and driver's view are the
plans' (what joint_trajectory_controller plays), and the line is on the recorded plans.
"""

from typing import Any, Dict, List, Optional


def _plans(report: Dict[str, Any]) -> bool:
    return report.get('command_interface') == 'trajectory'


def _view_figure(report: Dict[str, Any], key: str) -> Optional[float]:
    view = report['driver_view']['replayed_plans' if _plans(report) else 'replayed_commands']
    return None if view is None else view[key]


def recorded_driver_view_line(report: Dict[str, Any]) -> Optional[str]:
    """One line on the bag's own commands as the driver applied them, or ``None``."""
    if 'driver_view' not in report:   # --method all: the first method's (the same bag)
        report = next(iter(report['methods'].values()))
    plans = _plans(report)
    view = report['driver_view']['recorded_plans' if plans else 'recorded_commands']
    if view is None:
        return None
    how = ('as joint_trajectory_controller plays them' if plans else 'newest by log time')
    return (f"recorded {'plans' if plans else 'commands'}, driver's view ({view['samples']} "
            f"updates at {report['rate_hz']:g} Hz, {how}): worst step "
            f"{view['worst_step_ratio']:.3g} x dq_max dt, {view['steps_over']} over; worst "
            f"second difference {view['worst_second_difference_ratio']:.3g} x ddq_max dt^2, "
            f"{view['share_second_differences_over']:.2%} over")


def table_rows(reports: Dict[str, Dict[str, Any]]) -> List[Dict[str, Any]]:
    """One row per method: the numbers of the ``--method all`` table."""
    rows = []
    for name, rep in reports.items():
        commands = rep['recorded_plans'] if _plans(rep) else rep['recorded_commands']
        rows.append({
            'method': name,
            'max_violation_rad': rep['max_violation_rad'],
            'closest_approach_rad': rep['closest_approach_rad'],
            'max_abs_velocity': rep['max_abs_velocity'],
            'max_abs_acceleration': rep['max_abs_acceleration'],
            'velocity_limit_ratio': rep['velocity_limit_ratio'],
            'acceleration_limit_ratio': rep['acceleration_limit_ratio'],
            'max_abs_jerk': rep['max_abs_jerk'],
            'jerk_limit_ratio': rep['jerk_limit_ratio'],
            'chattering_index': rep['chattering_index'],
            'step_p50_us': rep['step_time_us']['p50'],
            'step_p99_us': rep['step_time_us']['p99'],
            'goals_reached': rep['goals_reached'],
            'goals_sent': rep['goals_sent'],
            'command_difference_rad': None if commands is None
            else commands['max_abs_difference_rad'],
            'driver_step_ratio': _view_figure(rep, 'worst_step_ratio'),
            'driver_share_over': _view_figure(rep, 'share_second_differences_over'),
        })
    return rows


def format_table(rows: List[Dict[str, Any]]) -> str:
    """The rows of :func:`table_rows` as aligned text.

    ``max|dq|`` and ``max|ddq|`` are the peaks over the joints, with in brackets the largest
    share of its own limit that any joint used (the joints' limits differ). ``drv step`` and
    ``drv ddq>1`` are the driver's view of the replayed commands (resampled at the rate; a
    trajectory bag's: the replayed plans as joint_trajectory_controller plays them): the
    largest step over ``dq_max dt`` and the share of updates whose second difference exceeds
    ``ddq_max dt^2``. ``jerk`` is the peak ``|ddq_k - ddq_{k-1}| / dt`` of the commanded
    accelerations: over the configured jerk limit (``x lim``) when every row has one, else in
    rad/s^3.
    """
    ratios = bool(rows) and all(row.get('jerk_limit_ratio') is not None for row in rows)
    width = max([11] + [len(row['method']) + 1 for row in rows])    # the method's column
    header = (f'{"method":<{width}}{"violation":>10}{"closest":>10}{"max|dq|":>13}'
              f'{"max|ddq|":>13}{"jerk":>9}{"chatter":>10}{"p50":>6}{"p99":>6}{"goals":>7}'
              f'{"cmd diff":>10}{"drv step":>10}{"drv ddq>1":>11}')
    units = (f'{"":<{width}}{"rad":>10}{"rad":>10}{"rad/s (lim)":>13}{"rad/s2 (lim)":>13}'
             f'{"x lim" if ratios else "rad/s3":>9}{"rad/s2":>10}{"us":>6}{"us":>6}{"":>7}'
             f'{"rad":>10}{"x dq dt":>10}{"updates":>11}')
    lines = [header, units]
    for row in rows:
        diff = row['command_difference_rad']
        velocity = f'{row["max_abs_velocity"]:.3g} ({row["velocity_limit_ratio"]:.0%})'
        acceleration = (f'{row["max_abs_acceleration"]:.3g} '
                        f'({row["acceleration_limit_ratio"]:.0%})')
        goals = f'{row["goals_reached"]}/{row["goals_sent"]}'
        lines.append(
            f'{row["method"]:<{width}}{row["max_violation_rad"]:>10.3g}'
            f'{row["closest_approach_rad"]:>10.3g}{velocity:>13}{acceleration:>13}'
            f'{row["jerk_limit_ratio"] if ratios else row["max_abs_jerk"]:>9.3g}'
            f'{row["chattering_index"]:>10.4g}{row["step_p50_us"]:>6.0f}'
            f'{row["step_p99_us"]:>6.0f}{goals:>7}'
            f'{"-" if diff is None else format(diff, ".3g"):>10}'
            f'{_cell(row.get("driver_step_ratio"), ".3g"):>10}'
            f'{_cell(row.get("driver_share_over"), ".2%"):>11}')
    return '\n'.join(lines)


def _cell(value, spec: str) -> str:
    return '-' if value is None else format(value, spec)
