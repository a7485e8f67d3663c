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

"""The outputs of a benchmark run: ``bench.json``, ``bench.png`` and the printed table."""

import json
import math
from pathlib import Path
from typing import List

from .machine import one_line

JSON_NAME = 'bench.json'
PLOT_NAME = 'bench.png'


def _json_default(value):
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        raise TypeError(repr(value)) from None
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f'{type(value).__name__} is not JSON serialisable')


def write(result: dict, out: Path):
    """``out/bench.json`` and ``out/bench.png`` (the plot is skipped without matplotlib)."""
    out = Path(out)
    (out / JSON_NAME).write_text(json.dumps(result, indent=2, default=_json_default) + '\n')
    try:
        plot(result, out / PLOT_NAME)
        result['plot'] = str(out / PLOT_NAME)
    except ImportError:
        result['plot'] = None


def _fmt(value, digits=1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    return f'{value:.{digits}f}'


def _row(name, dist, width=44) -> str:
    return (f'{name:<{width}} {_fmt(dist["p50_us"]):>8} {_fmt(dist["p99_us"]):>8} '
            f'{_fmt(dist["p999_us"]):>8} {_fmt(dist["max_us"]):>9}')


def table(result: dict) -> List[str]:
    """The readable summary, line by line (also the table of docs/bench.md)."""
    lines = [f'machine: {one_line(result["machine"])}',
             f'load average at start {result["machine"].get("load_average_start")}, '
             f'at end {result["machine"].get("load_average_end")}']
    header = f'{"per-step time, us":<44} {"p50":>8} {"p99":>8} {"p99.9":>8} {"max":>9}'
    ur5e = result.get('ur5e')
    if ur5e:
        lines += ['', f'UR5e, {ur5e["method"]} {ur5e["method_parameters"]}, '
                      f'{ur5e["loop"]["steps"]} steps of the pick-and-place '
                      f'({ur5e["loop"]["goals_reached"]} goals reached)', header]
        lines.append(_row('control-loop step (msg conversion + step)', ur5e['loop']['step']))
        lines.append(_row('  same, thread CPU time', ur5e['loop']['step_cpu']))
        names = {'cartesian_step': 'Cartesian step (bounds+kin+QP+integration)',
                 'CartesianController.solve': '  CartesianController.solve',
                 'BoxQP.solve': '    BoxQP.solve',
                 'RobotModel.kinematics': '    RobotModel.kinematics',
                 'bounds': f'  bounds ({ur5e["method"]})',
                 'joint_state_from_msg': 'joint_state_from_msg'}
        for key, label in names.items():
            lines.append(_row(label, ur5e['parts'][key]))
        library = ur5e['library']
        lines.append(_row('library: pinocchio kinematics (5 calls)',
                          library['pinocchio_kinematics']))
        lines.append(_row('library: proxsuite update + solve', library['proxsuite_update_solve']))
        lines.append(f'{"library floor (sum of p50s)":<44} {_fmt(library["floor_p50_us"]):>8}')
        lines += ['', 'bounds alone, UR5e task limits, states of the run', header]
        for name, dist in ur5e['bounds'].items():
            lines.append(_row(f'  {name}', dist))
    growth = result.get('growth', {})
    if 'bounds' in growth:
        sizes = growth['joint_space_qp']['n']
        lines += ['', 'growth with n (p50 us; exponent k of t ~ n^k overall / between the two '
                      'largest n)',
                  f'{"n":<28}' + ''.join(f'{n:>8}' for n in sizes) + f'{"k":>8}{"k_last":>8}']
        entries = [(f'bounds {name}', e) for name, e in growth['bounds'].items()]
        entries += [('joint-space QP (proxsuite)', growth['joint_space_qp']),
                    ('clipping (closed form)', growth['clip'])]
        for label, entry in entries:
            lines.append(f'{label:<28}' + ''.join(f'{_fmt(v):>8}' for v in entry['p50_us'])
                         + f'{_fmt(entry["exponent"], 2):>8}'
                         + f'{_fmt(entry["exponent_largest"], 2):>8}')
    if 'cartesian' in growth:
        cart = growth['cartesian']
        lines += ['', f'Cartesian step by robot (exponent {_fmt(cart["exponent"], 2)})',
                  header]
        for robot in cart['robots']:
            lines.append(_row(f'  {robot["robot"]} (n = {robot["n"]}) Cartesian step',
                              robot['cartesian_step']))
            lines.append(_row(f'  {robot["robot"]} (n = {robot["n"]}) loop step',
                              robot['loop_step']))
    rows = result.get('rows')
    if rows:
        lines += ['', 'constraint rows in the QP: the loop step (msg conversion + step), '
                  'interleaved variants', header + '  rows slack goals']
        for name, entry in rows.items():
            lines.append(_row(f'  {name}', entry['step']) + f'{entry["rows"]:>6}'
                         f'{entry["slack_steps"]:>6}{entry["goals_reached"]:>6}')
            lines.append(_row('    same, thread CPU time', entry['step_cpu']))
            if 'collision' in entry:
                pairs = entry['collision']
                lines.append(f'    collision: {pairs["pairs_evaluated_per_step"]} pairs '
                             f'evaluated per step, within detection: at most '
                             f'{pairs["active_pairs_max"]}, mean '
                             f'{pairs["active_pairs_mean"]:.2f}, in '
                             f'{pairs["steps_with_active_pairs"]} steps')
    hostile = result.get('hostile')
    if hostile:
        lines += ['', 'hostile input: the step (us), the fallbacks and refusals it counted, and '
                  'the continuity of its commands', header + '  fallbk refused  step  ddq']
        for name, entry in hostile.items():
            if not isinstance(entry, dict):
                continue
            extra = ''
            if 'step_ratio' in entry:
                extra = (f'{entry["fallbacks"]:>8}{entry["states_refused"]:>8}'
                         f'{_fmt(entry["step_ratio"], 2):>6}'
                         f'{_fmt(entry["second_difference_ratio"], 2):>6}')
            elif 'max_iterations' in entry:
                extra = f'  iterations <= {entry["max_iterations"]} (cap {entry["iteration_cap"]})'
            lines.append(_row(f'  {name}', entry) + extra)
        lines.append(f'  worst step {_fmt(hostile["worst_step_us"])} us; commands: step '
                     f'{_fmt(hostile["worst_step_ratio"], 3)} x dq_max dt, second difference '
                     f'{_fmt(hostile["worst_second_difference_ratio"], 3)} x ddq_max dt^2')
    through = result.get('throughput', {})
    if through:
        lines.append('')
    sim = through.get('simulator')
    if sim:
        lines.append(f'simulator: {sim["simulated_s"]:.1f} s simulated in {sim["wall_s"]:.2f} s '
                     f'wall: real-time factor {sim["real_time_factor"]:.1f} '
                     f'({sim["real_time_factor_cpu"]:.1f} on CPU time), goals '
                     f'{sim["goals_reached"]}/{len(sim["goals"])}')
    rep = through.get('replay')
    if rep:
        rate = rep.get('messages_per_s')
        lines.append(f'replay: {rep.get("messages")} messages, {_fmt(rate, 0)} messages/s '
                     f'({_fmt(rep.get("messages_per_cpu_s"), 0)} per CPU s) via {rep["api"]}')
        if rep.get('note'):
            lines.append(f'  note: {rep["note"]}')
    lines += _peer_lines(result.get('peers', {}), header)
    targets = result.get('targets', [])
    if targets:
        lines += ['', 'targets (docs/bench.md)']
        for target in targets:
            state = {True: 'met', False: 'MISSED', None: 'not measured'}[target['met']]
            lines.append(f'  {target["description"]:<48} {_fmt(target["value"]):>8} '
                         f'{target["unit"]:<2} limit {target["limit"]:g}: {state}')
    return lines


def _peer_lines(section: dict, header: str) -> List[str]:
    lines = []
    if not section:
        return lines
    ours, pink = section.get('ours'), section.get('pink')
    bare = section.get('pink_velocity_limits_only')
    if ours and pink:
        lines += ['', 'pick-and-place once through: ours vs pink (velocity-level IK)',
                  f'{"":<30}{"step p50":>10}{"p99":>9}{"pos exc":>10}{"vel exc":>10}'
                  f'{"acc exc":>10}{"chatter/s":>11}{"goals":>7}']
        rows = [('ours (invariance p=2)', ours)]
        if 'skipped' not in pink:
            rows.append((f'pink {pink.get("version")} Conf+Vel+Acc', pink))
        if bare:
            rows.append((f'pink {bare.get("version")} Conf+Vel', bare))
        for label, entry in rows:
            rep = entry['limits_report']
            lines.append(f'{label:<30}{_fmt(entry["step"]["p50_us"]):>10}'
                         f'{_fmt(entry["step"]["p99_us"]):>9}'
                         f'{rep["position_excursion_rad"]:>10.2e}'
                         f'{rep["velocity_excursion_rad_s"]:>10.2e}'
                         f'{rep["acceleration_excursion_rad_s2"]:>10.2e}'
                         f'{rep["chattering_per_s"]:>11.1f}'
                         f'{entry["goals_reached"]:>7}')
        if 'skipped' in pink:
            lines.append(f'pink: skipped ({pink["skipped"]})')
        else:
            lines.append(f'  pink with AccelerationLimit: '
                         f'{pink["fallbacks_without_acceleration_limit"]} of {pink["steps"]} '
                         f'QPs infeasible (solved again without it), {pink["failures"]} '
                         'unsolved')
    clip = section.get('clipping')
    if clip:
        lines.append('joint-space box QP: proxsuite vs clipping, p50 us: ' + ', '.join(
            f'n={n}: {_fmt(a)} vs {_fmt(b)}' for n, a, b in
            zip(clip['n'], clip['joint_space_qp_p50_us'], clip['clip_p50_us'],
                strict=True)))
    tsid = section.get('tsid')
    if tsid:
        if 'step' in tsid:
            lines.append(
                f'TSID TaskJointPosVelAccBounds: p50 {_fmt(tsid["step"]["p50_us"])} us vs ours '
                f'(viability) {_fmt(tsid["ours_viability_step"]["p50_us"])} us; on '
                f'{tsid["viable_states"]} viable states max |difference| '
                f'{tsid["max_abs_difference_viable"]:.3g}')
        else:
            lines.append(f'TSID: {"skipped" if "skipped" in tsid else "failed"}: '
                         f'{tsid.get("skipped") or tsid.get("failed")}')
    return lines


def plot(result: dict, path: Path):
    """Four panels: the UR5e breakdown, the growth of the bounds/QP, the Cartesian step, CDF."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ur5e = result.get('ur5e')
    ax = axes[0, 0]
    if ur5e:
        items = [('loop step', ur5e['loop']['step']),
                 ('Cartesian step', ur5e['parts']['cartesian_step']),
                 ('Cartesian solve', ur5e['parts']['CartesianController.solve']),
                 ('BoxQP.solve', ur5e['parts']['BoxQP.solve']),
                 ('proxsuite upd+solve', ur5e['library']['proxsuite_update_solve']),
                 ('RobotModel.kinematics', ur5e['parts']['RobotModel.kinematics']),
                 ('pinocchio (5 calls)', ur5e['library']['pinocchio_kinematics']),
                 (f'bounds ({ur5e["method"]})', ur5e['parts']['bounds']),
                 ('joint_state_from_msg', ur5e['parts']['joint_state_from_msg'])]
        labels = [label for label, _ in items]
        y = range(len(items))
        ax.barh([i + 0.2 for i in y], [d['p99_us'] for _, d in items], height=0.4,
                label='p99', color='tab:orange')
        ax.barh([i - 0.2 for i in y], [d['p50_us'] for _, d in items], height=0.4,
                label='p50', color='tab:blue')
        ax.set_yticks(list(y))
        ax.set_yticklabels(labels)
        ax.invert_yaxis()
        ax.axvline(60.0, color='tab:blue', ls='--', lw=0.8)
        ax.axvline(150.0, color='tab:orange', ls='--', lw=0.8)
        ax.set_xlabel('us per call')
        ax.set_title('UR5e: the step and its parts (dashed: p50/p99 targets)')
        ax.legend(loc='lower right')
    growth = result.get('growth', {})
    ax = axes[0, 1]
    if 'bounds' in growth:
        for name, entry in growth['bounds'].items():
            ax.loglog(entry['n'], entry['p50_us'], 'o-', label=f'bounds {name} '
                      f'(k={entry["exponent"]:.2f})')
        for key, style in (('joint_space_qp', 's-'), ('clip', 'x--')):
            entry = growth[key]
            ax.loglog(entry['n'], entry['p50_us'], style,
                      label=f'{key} (k={entry["exponent"]:.2f})')
        ax.axhline(15.0, color='0.5', ls=':', lw=0.8)
        ax.axhline(30.0, color='0.5', ls=':', lw=0.8)
        ax.set_xlabel('joints n')
        ax.set_ylabel('p50 us')
        ax.set_title('growth with n (dotted: 15 / 30 us targets)')
        ax.legend(fontsize=7)
    ax = axes[1, 0]
    if 'cartesian' in growth:
        robots = growth['cartesian']['robots']
        ns = [r['n'] for r in robots]
        for key, label in (('cartesian_step', 'Cartesian step'), ('loop_step', 'loop step')):
            ax.plot(ns, [r[key]['p50_us'] for r in robots], 'o-', label=f'{label} p50')
            ax.plot(ns, [r[key]['p99_us'] for r in robots], 'o--', label=f'{label} p99')
        for r in robots:
            ax.annotate(r['robot'], (r['n'], r['cartesian_step']['p50_us']), fontsize=7)
        ax.set_xlabel('joints n')
        ax.set_ylabel('us')
        ax.set_title(f'Cartesian step by robot (k={growth["cartesian"]["exponent"]:.2f})')
        ax.legend(fontsize=7)
    ax = axes[1, 1]
    lines = []
    peers = result.get('peers', {})
    if ur5e:
        lines.append(('ours, loop step', ur5e['loop']['step']))
    for key in ('pink', 'pink_velocity_limits_only'):
        pink = peers.get(key, {})
        if 'step' in pink:
            limits = '+'.join(name.replace('Limit', '') for name in pink['limits'])
            lines.append((f'pink {pink.get("version")} ({limits}), step', pink['step']))
    if lines:
        labels = ['p50', 'p99', 'p99.9', 'max']
        keys = ['p50_us', 'p99_us', 'p999_us', 'max_us']
        width = 0.8 / len(lines)
        for i, (label, dist) in enumerate(lines):
            ax.bar([j + i * width for j in range(4)], [dist[k] for k in keys], width=width,
                   label=label)
        ax.set_xticks([j + 0.4 - width / 2 for j in range(4)])
        ax.set_xticklabels(labels)
        ax.set_yscale('log')
        ax.axhline(2000.0, color='tab:red', ls='--', lw=0.8)
        ax.set_ylabel('us (log)')
        ax.set_title('per-step time at 500 Hz (dashed: the 2 ms budget)')
        ax.legend(fontsize=8)
    fig.suptitle('joint_limits_qp bench: ' + one_line(result['machine']), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


__all__ = ['JSON_NAME', 'PLOT_NAME', 'plot', 'table', 'write']
