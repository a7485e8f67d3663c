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

r"""Section 3 of Testa et al. (HFR 2023): one joint tracking a sine through its limits.

One joint with :math:`q \in [-0.31, 2.09]` rad, :math:`|\dot q| \le 3.14` rad/s,
:math:`|\ddot q| \le 20` rad/s², starting at rest at :math:`q = 0`. At every step
:math:`k = 1 \dots K` (:math:`dt` = 1 ms, 10 s) the bounds of the method are evaluated at the
integrated state :math:`(q_{k-1}, \dot q_{k-1})`, the QP (28)

.. math::

    \min_{\ddot q} \|\ddot q - \ddot q_r\|^2 \quad \text{s.t.}\quad b_l \le \ddot q \le b_u

with the reference (29), :math:`\ddot q_r = K (q_d - q_{k-1}) - D \dot q_{k-1}`,
:math:`K = 5000`, :math:`D = 2 \sqrt{K}` and :math:`q_d = 3 \sin(k\,dt)` (30), is solved with
proxsuite (:class:`~joint_limits_qp.motion.qp.JointSpaceQP`, one warm-started solver per case), and
its solution is integrated with (1)-(2) (:func:`~joint_limits_qp.motion.integration.integrate`).

:func:`run_case` runs one case and returns its :class:`Trajectory` and metrics;
:func:`run_study` runs the paper's cases (:data:`CASES`); the command writes
``DIR/section3.json`` (schema: :func:`summary`), ``DIR/section3.md`` (our numbers next to
the paper's) and the figures ``fig1a_psap.png`` ... ``fig1d_tracking.png``, and ours,
``fig1e_jerk.png`` (position, velocity, acceleration and jerk with and without a jerk limit).
"""

import dataclasses
from dataclasses import dataclass
import json
import math
from pathlib import Path
import sys
import time
from typing import Dict, NamedTuple, Optional

import numpy as np

from ..errors import InvalidParameterError
from ..limits import JointLimits, make
from ..motion.integration import extreme_in_step, integrate

#: The joint of Section 3.
JOINT = {'q_min': -0.31, 'q_max': 2.09, 'dq_max': 3.14, 'ddq_max': 20.0}
DT = 0.001
DURATION = 10.0
STIFFNESS = 5000.0
AMPLITUDE = 3.0


@dataclass(frozen=True)
class Case:
    """One run of the study: a bound method with its parameters (and a jerk limit, rad/s^3)."""

    key: str
    method: str
    params: dict
    label: str
    dddq_max: Optional[float] = None


#: The jerk limits (rad/s^3) of the jerk-limited viability cases (not in the paper).
JERKS = (500, 2000, 10000)

#: The cases of Section 3, keyed as in ``section3.json``; ``viability_jerk_j*`` are ours.
CASES = tuple(
    [Case(f'psap_p{p}', 'psap', {'p': float(p)}, f'PSAP p = {p}') for p in (1, 10, 50, 100, 200)]
    + [Case(f'cbf_a{a}', 'cbf', {'alpha': float(a)}, f'CBF alpha = {a}')
       for a in (5, 10, 15, 30, 50)]
    + [Case('invariance_p1', 'invariance', {'p': 1.0}, 'Invariance (p = 1)'),
       Case('invariance_p2', 'invariance', {'p': 2.0}, 'PSAP-aided invariance (p = 2)'),
       Case('viability', 'viability', {}, 'Viability (Del Prete 2018)'),
       Case('naive', 'naive', {}, 'Naive, eqs. (3)-(5)')]
    + [Case(f'viability_jerk_j{j}', 'viability_jerk', {}, f'Jerk-limited viability, {j} rad/s^3',
            float(j)) for j in JERKS])
CASE_BY_KEY = {case.key: case for case in CASES}

#: What the paper reports (Section 3 text; the figures give no further numbers).
PAPER = {
    'psap_p100': {'violation_rad': 0.021,
                  'text': 'p = 100 leads to a constraint satisfaction of 0.021 rad'},
    'cbf_a15': {'violation_rad_at_most': 1e-4,
                'text': 'alpha = 15 leads to a constraint satisfaction <= 1e-4 rad'},
    'invariance_p1': {'chattering': True,
                      'text': 'chattering in the joint acceleration when hitting the limits'},
    'invariance_p2': {'violation_rad_at_most': 1e-4, 'chattering': False,
                      'text': 'p = 2 makes chattering disappear entirely, <= 1e-4 rad'},
    'tracking_order': {'best_to_worst': ['invariance_p2', 'cbf_a15', 'psap_p100'],
                       'text': 'Invariance tracks best, then CBF, PSAP worst'},
    'psap_oscillations': {'text': 'increasing p reduces the oscillations when the position '
                                  'bounds are exceeded, but deteriorates tracking'},
}

#: Acceleration total variation (rad/s^2 summed over the run) above which we call it chattering:
#: ten times the largest of the cases that visibly do not chatter (all below ~1200).
CHATTER_TV = 1e4


class Trajectory(NamedTuple):
    """One run, sampled at the steps ``k = 0 ... K`` (index 0 is the initial state).

    ``ddq``, ``lower``, ``upper``, ``q_ref`` and ``highest``/``lowest`` (the extremes within
    each step, eq. (33)) belong to the step ending at ``t[k]``; their index 0 is NaN.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    q_ref: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    highest: np.ndarray
    lowest: np.ndarray
    qp_deviation: np.ndarray
    qp_iterations: np.ndarray


class CaseResult(NamedTuple):
    case: Case
    trajectory: Trajectory
    metrics: Dict[str, float]


def paper_limits() -> JointLimits:
    return JointLimits(**JOINT)


def run_case(method, params=None, *, duration=DURATION, dt=DT, limits=None,
             stiffness=STIFFNESS, amplitude=AMPLITUDE, solver='proxsuite') -> CaseResult:
    """Run one case of the study and return its trajectory and :func:`metrics`.

    Args:
        method: a bound method name, or a :class:`Case` (then ``params`` is ignored).
        params: the method's parameters (``p``, ``alpha``, ...).
        duration: simulated time in seconds (the paper: 10 s).
        dt: control period (the paper: 1 ms).
        limits: the joint limits (default: the paper's joint).
        stiffness: ``K`` of (29); ``D = 2 sqrt(K)``.
        amplitude: of the reference (30), ``q_d = amplitude * sin(k dt)``.
        solver: ``'proxsuite'`` (the QP (28)) or ``'clip'`` (its closed form, for checks).

    Raises:
        InvalidParameterError: bad duration, solver or method parameters.
    """
    case = method if isinstance(method, Case) else Case(
        str(method), str(method), dict(params or {}), str(method))
    if solver not in ('proxsuite', 'clip'):
        raise InvalidParameterError(f"solver must be 'proxsuite' or 'clip', got {solver!r}")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise InvalidParameterError(f'duration must be a positive number of seconds, got '
                                    f'{duration!r}')
    limits = paper_limits() if limits is None else limits
    if case.dddq_max is not None:
        limits = dataclasses.replace(limits, dddq_max=case.dddq_max)
    if limits.n != 1:
        raise InvalidParameterError(f'the study is for one joint, got {limits.n}')
    bounds = make(case.method, limits, dt, **case.params).bounds
    steps = int(round(duration / dt))
    if steps < 1:
        raise InvalidParameterError(f'duration {duration} s is shorter than one step of {dt} s')
    damping = 2.0 * math.sqrt(stiffness)

    t = np.arange(steps + 1) * dt
    q = np.empty(steps + 1)
    dq = np.empty(steps + 1)
    columns = {name: np.full(steps + 1, np.nan)
               for name in ('ddq', 'q_ref', 'lower', 'upper', 'qp_deviation')}
    iterations = np.zeros(steps + 1, dtype=int)
    q[0] = dq[0] = 0.0
    q_ref = amplitude * np.sin(t)                                  # (30), at step k
    columns['q_ref'][1:] = q_ref[1:]
    qp = None
    if solver == 'proxsuite':
        from ..motion.qp import JointSpaceQP
        qp = JointSpaceQP(1)
    state_q = np.zeros(1)
    state_dq = np.zeros(1)
    previous = np.zeros(1)                                         # ddq_{k-1}, at rest
    ddq_col, lower_col, upper_col = columns['ddq'], columns['lower'], columns['upper']
    deviation = columns['qp_deviation']
    for k in range(1, steps + 1):
        lower, upper = bounds(state_q, state_dq, previous)   # at (q_{k-1}, dq_{k-1}, ddq_{k-1})
        reference = stiffness * (q_ref[k] - state_q) - damping * state_dq          # (29)
        exact = np.minimum(np.maximum(reference, lower), upper)
        if qp is None:
            ddq = exact
        else:
            solution = qp.solve(reference, lower, upper)                            # (28)
            if not solution.solved:
                raise InvalidParameterError(
                    f'{case.key}: the QP failed at step {k} ({solution.status})')
            ddq = solution.x
            iterations[k] = solution.iterations
            deviation[k] = abs(ddq[0] - exact[0])
        state_q, state_dq = integrate(state_q, state_dq, ddq, dt)                   # (1)-(2)
        previous = ddq
        q[k], dq[k] = state_q[0], state_dq[0]
        ddq_col[k], lower_col[k], upper_col[k] = ddq[0], lower[0], upper[0]
    highest = np.full(steps + 1, np.nan)
    lowest = np.full(steps + 1, np.nan)
    highest[1:], lowest[1:] = extreme_in_step(q[:-1], dq[:-1], ddq_col[1:], dt)
    trajectory = Trajectory(t=t, q=q, dq=dq, highest=highest, lowest=lowest,
                            qp_iterations=iterations, **columns)
    return CaseResult(case, trajectory, metrics(trajectory, limits))


def metrics(trajectory: Trajectory, limits: Optional[JointLimits] = None) -> Dict[str, float]:
    """The numbers of one run.

    - ``violation_rad``: largest excursion of ``q_k`` beyond ``[q_min, q_max]`` (0 inside);
      ``violation_upper_rad`` / ``violation_lower_rad`` per limit; ``violation_in_step_rad``
      the same for the extremes within the steps (eq. (33)).
    - ``excursions``: how many times ``q`` leaves the limits (the "oscillations" of Fig. 1a).
    - ``rms_error_rad``: RMS of ``q_k`` minus the reference clipped into the limits.
    - ``max_abs_velocity``, ``max_abs_acceleration``.
    - ``acceleration_total_variation``: ``sum |ddq_k - ddq_{k-1}|``, a chattering index.
    - ``max_abs_jerk``: ``max |ddq_k - ddq_{k-1}| / dt`` (rad/s^3), from rest (``ddq_0 = 0``).
    - ``qp_max_deviation``: largest ``|ddq_qp - clip(ddq_r, b_l, b_u)|`` (0 for the clip).
    """
    limits = paper_limits() if limits is None else limits
    q_min, q_max = float(limits.q_min[0]), float(limits.q_max[0])
    traj = trajectory
    q = traj.q
    ddq = traj.ddq[1:]
    upper = max(0.0, float(q.max()) - q_max)
    lower = max(0.0, q_min - float(q.min()))
    in_step = max(0.0, float(np.max(traj.highest[1:])) - q_max,
                  q_min - float(np.min(traj.lowest[1:])))
    error = q[1:] - np.clip(traj.q_ref[1:], q_min, q_max)
    deviation = traj.qp_deviation[1:]
    outside = (q > q_max) | (q < q_min)
    return {
        'violation_rad': max(upper, lower),
        'violation_upper_rad': upper,
        'violation_lower_rad': lower,
        'violation_in_step_rad': in_step,
        'excursions': int(np.count_nonzero(outside[1:] & ~outside[:-1])),
        'rms_error_rad': float(np.sqrt(np.mean(error * error))),
        'max_abs_velocity': float(np.max(np.abs(traj.dq))),
        'max_abs_acceleration': float(np.max(np.abs(ddq))),
        'acceleration_total_variation': float(np.sum(np.abs(np.diff(ddq)))),
        'max_abs_jerk': float(np.max(np.abs(jerk_of(traj)[1:]))),
        'qp_max_deviation': (float(np.max(deviation)) if np.isfinite(deviation).any()
                             else 0.0),
        'qp_mean_iterations': float(np.mean(traj.qp_iterations[1:])),
    }


def jerk_of(trajectory: Trajectory) -> np.ndarray:
    """``(ddq_k - ddq_{k-1}) / dt`` per step (index 0 NaN), from rest: ``ddq_0 = 0``."""
    ddq = trajectory.ddq.copy()
    ddq[0] = 0.0
    jerk = np.full(ddq.shape, np.nan)
    jerk[1:] = np.diff(ddq) / np.diff(trajectory.t)
    return jerk


def select_cases(keys=None):
    """The :data:`CASES` named in ``keys`` (all when None), in the study's order."""
    if not keys:
        return CASES
    unknown = [key for key in keys if key not in CASE_BY_KEY]
    if unknown:
        raise InvalidParameterError(
            f'unknown case {unknown[0]!r}; choose from {", ".join(CASE_BY_KEY)}')
    return tuple(case for case in CASES if case.key in keys)


def run_study(cases=None, *, duration=DURATION, solver='proxsuite', progress=None):
    """Run ``cases`` (:class:`Case` objects or keys; default all of :data:`CASES`).

    Returns ``{key: CaseResult}`` in the order given. ``progress``, if given, is called with
    ``(index, count, result, seconds)`` after each case.
    """
    if cases is None:
        cases = CASES
    cases = tuple(case if isinstance(case, Case) else select_cases([case])[0] for case in cases)
    results = {}
    for index, case in enumerate(cases):
        start = time.perf_counter()
        results[case.key] = run_case(case, duration=duration, solver=solver)
        if progress is not None:
            progress(index, len(cases), results[case.key], time.perf_counter() - start)
    return results


def comparison(results) -> list:
    """Each claim of the paper next to our number, and whether they agree."""
    cases = {key: result.metrics for key, result in results.items()}
    checks = []

    def add(claim, paper, ours, agrees):
        checks.append({'claim': claim, 'paper': paper, 'ours': ours, 'agrees': bool(agrees)})

    if 'psap_p100' in cases:
        value = cases['psap_p100']['violation_rad']
        # The paper prints three decimals: 0.021 means [0.0205, 0.0215).
        add('PSAP p = 100 exceeds the limit by', '0.021 rad', f'{value:.4f} rad',
            abs(value - 0.021) <= 5e-4)
    for key, label in (('cbf_a15', 'CBF alpha = 15'), ('invariance_p2', 'invariance p = 2')):
        if key in cases:
            value = cases[key]['violation_rad']
            add(f'{label} stays within', '<= 1e-4 rad', f'{value:.2e} rad', value <= 1e-4)
    if 'invariance_p1' in cases and 'invariance_p2' in cases:
        tv1 = cases['invariance_p1']['acceleration_total_variation']
        tv2 = cases['invariance_p2']['acceleration_total_variation']
        add('invariance p = 1 chatters at the limit, p = 2 does not',
            'chattering (p = 1), none (p = 2)',
            f'acceleration total variation {tv1:.0f} vs {tv2:.0f} rad/s^2',
            tv1 > CHATTER_TV > tv2)
    order = PAPER['tracking_order']['best_to_worst']
    if all(key in cases for key in order):
        rms = [cases[key]['rms_error_rad'] for key in order]
        add('tracking: invariance best, then CBF, PSAP worst', ' < '.join(order),
            ' < '.join(f'{value:.4f}' for value in rms) + ' rad RMS',
            rms[0] < rms[1] < rms[2])
    psap = [key for key in ('psap_p1', 'psap_p10', 'psap_p50', 'psap_p100', 'psap_p200')
            if key in cases]
    if len(psap) == 5:
        # Marked where the numbers show it: p = 1 (the naive bounds) does not ring, it
        # overshoots once by ~0.25 rad; the ringing the paper means starts at p = 10.
        counts = [cases[key]['excursions'] for key in psap]
        add('PSAP: larger p, fewer oscillations beyond the limits (p = 10 to 200)',
            'fewer with p', ', '.join(str(c) for c in counts[1:]) + ' excursions',
            all(a > b for a, b in zip(counts[1:], counts[2:], strict=False)))
        add('PSAP: larger p, fewer oscillations beyond the limits (p = 1 to 10)',
            'fewer with p', f'{counts[0]}, {counts[1]} excursions', counts[0] > counts[1])
        rms = [cases[key]['rms_error_rad'] for key in psap[2:]]
        add('PSAP: larger p, worse tracking', 'worse with p',
            ', '.join(f'{v:.4f}' for v in rms) + ' rad RMS (p = 50, 100, 200)',
            rms[0] < rms[1] < rms[2])
    return checks


def summary(results, *, duration=DURATION, solver='proxsuite', runtime_s=None):
    """The content of ``section3.json``.

    ``{"setup": {...}, "cases": {key: {"method", "params", "label", <metrics>}},
    "paper": PAPER, "comparison": [{"claim", "paper", "ours", "agrees"}], "runtime_s"}``.
    """
    return {
        'setup': {
            'joint': dict(JOINT), 'dt_s': DT, 'duration_s': duration,
            'steps': int(round(duration / DT)), 'stiffness': STIFFNESS,
            'damping': 2.0 * math.sqrt(STIFFNESS),
            'reference': f'q_d = {AMPLITUDE:g} sin(k dt), eq. (30)', 'initial_state': [0.0, 0.0],
            'qp': ('eq. (28) with reference (29), proxsuite via JointSpaceQP (warm-started)'
                   if solver == 'proxsuite' else 'eq. (28) in closed form (clip)'),
            'integration': 'eqs. (1)-(2), bounds at the integrated state (q_{k-1}, dq_{k-1})',
        },
        'cases': {key: {'method': r.case.method, 'params': r.case.params, 'label': r.case.label,
                        **({'dddq_max': r.case.dddq_max} if r.case.dddq_max else {}),
                        **r.metrics} for key, r in results.items()},
        'paper': PAPER,
        'comparison': comparison(results),
        'runtime_s': runtime_s,
    }


def markdown_table(data) -> str:
    """Our numbers per case, and the paper's claims next to ours, as Markdown."""
    lines = ['| case | violation (rad) | RMS error (rad) | max abs dq (rad/s) | '
             'max abs ddq (rad/s^2) | ddq total variation (rad/s^2) | '
             'max abs jerk (rad/s^3) | paper |',
             '|---|---|---|---|---|---|---|---|']
    for key, case in data['cases'].items():
        paper = data['paper'].get(key, {})
        reported = ('%g rad' % paper['violation_rad'] if 'violation_rad' in paper else
                    '<= %g rad' % paper['violation_rad_at_most']
                    if 'violation_rad_at_most' in paper else '')
        if paper.get('chattering') is not None:
            reported += (', ' if reported else '') + (
                'chatters' if paper['chattering'] else 'no chattering')
        lines.append(
            f'| {key} | {case["violation_rad"]:.2e} | {case["rms_error_rad"]:.4f} | '
            f'{case["max_abs_velocity"]:.3f} | {case["max_abs_acceleration"]:.2f} | '
            f'{case["acceleration_total_variation"]:.0f} | {case["max_abs_jerk"]:.0f} | '
            f'{reported} |')
    lines += ['', '| paper says | paper | ours | agrees |', '|---|---|---|---|']
    for check in data['comparison']:
        lines.append(f'| {check["claim"]} | {check["paper"]} | {check["ours"]} | '
                     f'{"yes" if check["agrees"] else "no"} |')
    return '\n'.join(lines) + '\n'


# --- figures ----------------------------------------------------------------------------------

def _limit_lines(axes, low, high):
    for value in (low, high):
        axes.axhline(value, color='k', linestyle='--', linewidth=0.8)


def _state_figure(results, keys, title, path, zoom=None, zoom_acceleration=None):
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    first = results[keys[0]].trajectory
    axes[0].plot(first.t[1:], first.q_ref[1:], color='0.6', linewidth=0.8, label='reference')
    for key in keys:
        traj = results[key].trajectory
        label = results[key].case.label
        axes[0].plot(traj.t, traj.q, linewidth=1.0, label=label)
        axes[1].plot(traj.t, traj.dq, linewidth=1.0, label=label)
        axes[2].plot(traj.t[1:], traj.ddq[1:], linewidth=0.8, label=label)
    _limit_lines(axes[0], JOINT['q_min'], JOINT['q_max'])
    _limit_lines(axes[1], -JOINT['dq_max'], JOINT['dq_max'])
    _limit_lines(axes[2], -JOINT['ddq_max'], JOINT['ddq_max'])
    axes[0].set_ylim(-1.0, 2.8)
    axes[0].set_ylabel('q (rad)')
    axes[1].set_ylabel('dq (rad/s)')
    axes[2].set_ylabel('ddq (rad/s$^2$)')
    axes[2].set_xlabel('t (s)')
    axes[0].legend(loc='lower left', fontsize=7, ncol=3)
    axes[0].set_title(title)
    for box, axis_index in ((zoom, 0), (zoom_acceleration, 2)):
        if box is None:
            continue
        (t0, t1), (y0, y1) = box
        inset = axes[axis_index].inset_axes([0.62, 0.55, 0.36, 0.42])
        for key in keys:
            traj = results[key].trajectory
            series = traj.q if axis_index == 0 else traj.ddq
            inset.plot(traj.t, series, linewidth=0.8)
        limit = JOINT['q_max'] if axis_index == 0 else JOINT['ddq_max']
        inset.axhline(limit, color='k', linestyle='--', linewidth=0.8)
        if axis_index == 2:
            inset.axhline(-limit, color='k', linestyle='--', linewidth=0.8)
        inset.set_xlim(t0, t1)
        inset.set_ylim(y0, y1)
        inset.tick_params(labelsize=6)
        axes[axis_index].indicate_inset_zoom(inset, edgecolor='0.4')
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _tracking_figure(results, keys, path):
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for key in keys:
        traj = results[key].trajectory
        error = traj.q[1:] - np.clip(traj.q_ref[1:], JOINT['q_min'], JOINT['q_max'])
        rms = results[key].metrics['rms_error_rad']
        label = f'{results[key].case.label} (RMS {rms:.4f} rad)'
        axes[0].plot(traj.t[1:], error, linewidth=1.0, label=label)
        axes[1].semilogy(traj.t[1:], np.maximum(np.abs(error), 1e-9), linewidth=0.8)
    axes[0].set_ylabel('q - clip(q_d) (rad)')
    axes[1].set_ylabel('|q - clip(q_d)| (rad)')
    axes[1].set_xlabel('t (s)')
    axes[0].legend(fontsize=8)
    axes[0].set_title('Fig. 1d: tracking error of the reference clipped into the limits')
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


#: Fig. 1e (ours): the methods that guarantee the limits, with and without a jerk limit, next
#: to the smooth one that does not guarantee them.
JERK_FIGURE = ('viability', 'invariance_p2') + tuple(f'viability_jerk_j{j}' for j in JERKS)


def _jerk_figure(results, keys, path):
    """Fig. 1e: q, dq, ddq and the jerk; the whole run left, the first hit of q_max right."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(4, 2, figsize=(12, 10), sharex='col',
                                gridspec_kw={'width_ratios': (2, 1)})
    hit = _first_hit(results[keys[0]].trajectory)
    window = (hit - 0.15, hit + 0.35)
    first = results[keys[0]].trajectory
    for column in range(2):
        axes[0, column].plot(first.t[1:], first.q_ref[1:], color='0.6', linewidth=0.8,
                             label='reference')
    for key in keys:
        traj = results[key].trajectory
        m = results[key].metrics
        label = (f'{results[key].case.label}: RMS {m["rms_error_rad"]:.4f} rad, ddq TV '
                 f'{m["acceleration_total_variation"]:,.0f} rad/s$^2$')
        # Viability's chattering would cover the others: drawn first, and faint.
        style = ({'linewidth': 1.2} if key.startswith('viability_jerk') else
                 {'linewidth': 0.6, 'alpha': 0.45} if key == 'viability' else
                 {'linewidth': 0.9})
        for column in range(2):
            series = (traj.q, traj.dq, traj.ddq, jerk_of(traj))
            for row, values in enumerate(series):
                axes[row, column].plot(traj.t, values, **style,
                                       label=label if row == 0 and column == 0 else None)
    for column in range(2):
        _limit_lines(axes[0, column], JOINT['q_min'], JOINT['q_max'])
        _limit_lines(axes[1, column], -JOINT['dq_max'], JOINT['dq_max'])
        _limit_lines(axes[2, column], -JOINT['ddq_max'], JOINT['ddq_max'])
        axes[3, column].set_yscale('symlog', linthresh=100.0)
        axes[3, column].set_xlabel('t (s)')
    axes[0, 0].set_ylim(-1.0, 2.8)
    axes[0, 1].set_ylim(1.8, 2.15)
    for column in (0, 1):
        axes[0, column].set_ylabel('q (rad)')
        axes[1, column].set_ylabel('dq (rad/s)')
        axes[2, column].set_ylabel('ddq (rad/s$^2$)')
        axes[3, column].set_ylabel('jerk (rad/s$^3$)')
    axes[0, 1].set_xlim(*window)
    axes[0, 0].legend(loc='lower left', fontsize=7)
    axes[0, 0].set_title('Fig. 1e: viability, PSAP-aided invariance and jerk-limited viability')
    axes[0, 1].set_title('the first arrival at q_max')
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def figures(results, out) -> list:
    """Write the available figures of Fig. 1a-1e into ``out``; returns their paths."""
    out = Path(out)
    have = set(results)
    written = []
    psap = [k for k in ('psap_p1', 'psap_p10', 'psap_p50', 'psap_p100', 'psap_p200') if k in have]
    cbf = [k for k in ('cbf_a5', 'cbf_a10', 'cbf_a15', 'cbf_a30', 'cbf_a50') if k in have]
    # Viability chatters like invariance p = 1 and would hide it: its numbers are in the JSON.
    invariance = [k for k in ('invariance_p1', 'invariance_p2') if k in have]
    tracking = [k for k in ('psap_p100', 'cbf_a15', 'invariance_p2') if k in have]
    first_hit = ((0.7, 1.7), (1.85, 2.35))
    if psap:
        written.append(_state_figure(results, psap, 'Fig. 1a: PSAP for different p',
                                     out / 'fig1a_psap.png', zoom=first_hit))
    if cbf:
        written.append(_state_figure(results, cbf, 'Fig. 1b: CBF for different alpha',
                                     out / 'fig1b_cbf.png', zoom=first_hit))
    if invariance:
        hit = _first_hit(results[invariance[0]].trajectory)
        written.append(_state_figure(
            results, invariance, 'Fig. 1c: invariance (p = 1), PSAP-aided invariance (p = 2)',
            out / 'fig1c_invariance.png', zoom=((hit - 0.02, hit + 0.06), (2.07, 2.095)),
            zoom_acceleration=((hit - 0.02, hit + 0.06), (-22.0, 22.0))))
    if tracking:
        written.append(_tracking_figure(results, tracking, out / 'fig1d_tracking.png'))
    jerk = [k for k in JERK_FIGURE if k in have]
    if any(k.startswith('viability_jerk') for k in jerk):
        written.append(_jerk_figure(results, jerk, out / 'fig1e_jerk.png'))
    return [str(path) for path in written]


def _first_hit(trajectory, margin=1e-3):
    near = np.flatnonzero(trajectory.q >= JOINT['q_max'] - margin)
    return float(trajectory.t[near[0]]) if near.size else 1.0


# --- the command ------------------------------------------------------------------------------

def add_arguments(parser):
    parser.add_argument('--out', default='out/section3', metavar='DIR',
                        help='output directory (default: %(default)s)')
    parser.add_argument('--duration', type=float, default=DURATION, metavar='S',
                        help='simulated seconds per case (the paper: %(default)g)')
    parser.add_argument('--cases', default=None, metavar='KEYS',
                        help='comma-separated case keys (default: all: '
                             + ', '.join(CASE_BY_KEY) + ')')
    parser.add_argument('--solver', choices=('proxsuite', 'clip'), default='proxsuite',
                        help='solve eq. (28) with proxsuite (default) or its closed form')
    parser.add_argument('--no-figures', action='store_true', help='write the JSON only')


def run(args) -> int:
    start = time.perf_counter()
    keys = [key.strip() for key in args.cases.split(',') if key.strip()] if args.cases else None
    cases = select_cases(keys)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def progress(index, count, result, seconds):
        m = result.metrics
        print(f'section3 [{index + 1}/{count}] {result.case.key:14s} {seconds:5.2f} s  '
              f'violation {m["violation_rad"]:.2e} rad  RMS {m["rms_error_rad"]:.4f} rad  '
              f'ddq TV {m["acceleration_total_variation"]:.0f}', file=sys.stderr, flush=True)

    results = run_study(cases, duration=args.duration, solver=args.solver, progress=progress)
    written = [] if args.no_figures else figures(results, out)
    data = summary(results, duration=args.duration, solver=args.solver)
    data['figures'] = [Path(p).name for p in written]
    data['runtime_s'] = round(time.perf_counter() - start, 3)
    (out / 'section3.json').write_text(json.dumps(data, indent=2) + '\n')
    table = markdown_table(data)
    (out / 'section3.md').write_text(
        '# Section 3, reproduced\n\nGenerated by `python -m joint_limits_qp reproduce section3'
        f' --out {args.out}` in {data["runtime_s"]:.1f} s ({args.duration:g} s per case).\n\n'
        + table)
    print(table)
    print(f'wrote {out / "section3.json"}, {out / "section3.md"}'
          + ''.join(f', {p}' for p in written) + f' in {data["runtime_s"]:.1f} s',
          file=sys.stderr)
    return 0
