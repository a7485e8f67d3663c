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

r"""The Appendix of Testa et al. (HFR 2023), Fig. 4: where (35)/(36) are stricter than Alg. 4.

For the joint of Section 3 and each control period :math:`dt` in 1, 2, 4, 8, 16, 32 ms, the
position inequalities that keep the limit *inside* the step, (35) when the position peaks
within the step (33)-(34) and (36) otherwise
(:meth:`~joint_limits_qp.limits.ViabilityBounds.in_step_position_bounds`), are compared with the
bound of Algorithm 4, the root of the viability quadratic (25)/(27) over one step
(:meth:`~joint_limits_qp.limits.InvarianceBounds.position_bounds` without (26), which
Algorithm 4 as printed does not include). A state is *dominated* (blue in Fig. 4a) where the
position inequality is stricter than both Algorithm 4 and the acceleration limit, i.e. where it
removes accelerations that Algorithm 4 admits:

.. math::

    b^{pos}_u < \min(b^{Alg4}_u, \ddot q_M) \quad\text{or}\quad
    b^{pos}_l > \max(b^{Alg4}_l, \ddot q_m).

This is exactly where Algorithm 4 lets the position cross the limit inside the step (tested).

Fig. 4a: the dominated regions in the state space near each limit, with the viability boundary
:math:`q = q_M - \dot q^2 / (2 |\ddot q_m|)` (orange) and the limit (dashed). Fig. 4b: how many
of a uniform sample of the viable set (:meth:`JointLimits.is_viable`) are dominated, per
:math:`dt`, next to the count the exact area of the region predicts.

Near a limit the region is self-similar: in the coordinates
:math:`(q_M - q) / (|\ddot q_m| dt^2)` and :math:`\dot q / (|\ddot q_m| dt)` it does not depend
on :math:`dt` (while :math:`|\ddot q_m| dt` is below the velocity limit), so its area grows as
:math:`dt^3`.
"""

import json
import math
from pathlib import Path
import sys
import time
from typing import NamedTuple

import numpy as np

from ..errors import InvalidParameterError
from ..limits import InvarianceBounds, JointLimits, ViabilityBounds

JOINT = {'q_min': -0.31, 'q_max': 2.09, 'dq_max': 3.14, 'ddq_max': 20.0}
DT_MS = (1, 2, 4, 8, 16, 32)
SAMPLES = 1_000_000
SEED = 0
#: Absolute tolerance (rad/s^2) for "stricter": ignores rounding where the bounds coincide.
TOLERANCE = 1e-9
#: Window of Fig. 4a per dt, in units of |ddq| dt^2 (position) and |ddq| dt (velocity).
WINDOW_Q = (-2.0, 0.75)
WINDOW_DQ = (-0.25, 2.0)


class Dominance(NamedTuple):
    """Per state: where the position inequalities (35)/(36) take precedence.

    ``upper``/``lower``: stricter than Algorithm 4 and the acceleration limit at that limit;
    ``by_35``/``by_36``: which of the two did it; ``any``: either limit.
    """

    upper: np.ndarray
    lower: np.ndarray
    by_35: np.ndarray
    by_36: np.ndarray

    @property
    def any(self):  # noqa: A003 (mirrors numpy's any(); not the builtin)
        return self.upper | self.lower


def paper_limits() -> JointLimits:
    return JointLimits(**JOINT)


def dominance(q, dq, limits, dt, reference='algorithm4', tolerance=TOLERANCE) -> Dominance:
    """Where (35)/(36) are stricter than ``reference`` and the acceleration limits.

    Args:
        q: positions (an array of any shape), of joint 0 of ``limits``.
        dq: velocities, of the same shape.
        limits: the joint limits (joint 0 is used).
        dt: control period in seconds.
        reference: ``'algorithm4'`` (the roots of (25)/(27), as the paper compares) or
            ``'invariance'`` (Algorithm 4 with (26), as
            :class:`~joint_limits_qp.limits.InvarianceBounds` implements it).
        tolerance: how much stricter (rad/s^2) counts; rounding where the bounds coincide
            does not.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    q_m, q_M = float(limits.q_min[0]), float(limits.q_max[0])
    ddq_m, ddq_M = float(limits.ddq_min[0]), float(limits.ddq_max[0])
    if reference not in ('algorithm4', 'invariance'):
        raise InvalidParameterError(
            f"reference must be 'algorithm4' or 'invariance', got {reference!r}")
    joint = limits.subset([0])
    ref_low, ref_high = InvarianceBounds(joint, dt).position_bounds(
        q, dq, end_of_step=reference == 'invariance')
    pos_low, pos_high = ViabilityBounds(joint, dt).in_step_position_bounds(q, dq)
    upper = pos_high < np.minimum(ref_high, ddq_M) - tolerance
    lower = pos_low > np.maximum(ref_low, ddq_m) + tolerance
    # (35) is the branch where the extreme falls inside the step (33)-(34).
    peak_up = (q_M - q > 0.0) & (2.0 * (q_M - q) < dt * dq)
    peak_down = (q - q_m > 0.0) & (2.0 * (q - q_m) < -dt * dq)
    by_35 = (upper & peak_up) | (lower & peak_down)
    by_36 = (upper & ~peak_up) | (lower & ~peak_down)
    return Dominance(upper, lower, by_35, by_36)


def sample_viable(limits, count=SAMPLES, seed=SEED):
    """Uniform samples of the box of position and velocity limits, kept where viable."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(float(limits.q_min[0]), float(limits.q_max[0]), count)
    dq = rng.uniform(float(limits.dq_min[0]), float(limits.dq_max[0]), count)
    viable = limits.subset(np.zeros(count, dtype=int)).is_viable(q, dq)
    return q[viable], dq[viable]


def viable_area(limits) -> float:
    """Area (rad * rad/s) of the viable set of joint 0: the box minus the braking regions.

    Exact while the braking distance from the velocity limit is shorter than the range.
    """
    span = float(limits.q_max[0] - limits.q_min[0])
    up, down = float(limits.dq_max[0]), -float(limits.dq_min[0])
    brake_up, brake_down = -float(limits.ddq_min[0]), float(limits.ddq_max[0])
    if up * up / (2 * brake_up) > span or down * down / (2 * brake_down) > span:
        raise InvalidParameterError('the braking distance exceeds the range of the joint')
    return span * (up + down) - up ** 3 / (6 * brake_up) - down ** 3 / (6 * brake_down)


def region_grid(limits, dt, side='upper', resolution=600):
    """Fig. 4a for one dt and one limit: a grid over the window near the limit.

    Returns ``(q, dq, dominated, viable, cell_area)``: 2-D arrays of the states, where (35)/
    (36) dominate Algorithm 4 at that limit, where the state is viable, and the area of one
    cell (rad * rad/s).
    """
    if side == 'upper':
        brake = -float(limits.ddq_min[0])
        q_axis = float(limits.q_max[0]) + brake * dt * dt * np.linspace(*WINDOW_Q, resolution)
        dq_axis = brake * dt * np.linspace(*WINDOW_DQ, resolution)
    elif side == 'lower':
        brake = float(limits.ddq_max[0])
        q_axis = float(limits.q_min[0]) - brake * dt * dt * np.linspace(*WINDOW_Q, resolution)
        dq_axis = -brake * dt * np.linspace(*WINDOW_DQ, resolution)
    else:
        raise InvalidParameterError(f"side must be 'upper' or 'lower', got {side!r}")
    q, dq = np.meshgrid(q_axis, dq_axis)
    result = dominance(q, dq, limits, dt)
    dominated = result.upper if side == 'upper' else result.lower
    flat = limits.subset(np.zeros(q.size, dtype=int))
    viable = flat.is_viable(q.ravel(), dq.ravel()).reshape(q.shape)
    cell = abs((q_axis[1] - q_axis[0]) * (dq_axis[1] - dq_axis[0]))
    return q, dq, dominated, viable, cell


def run_study(samples=SAMPLES, seed=SEED, dt_ms=DT_MS, resolution=600):
    """The numbers of Fig. 4a/4b for the paper's joint; returns the content of the JSON."""
    limits = paper_limits()
    q, dq = sample_viable(limits, samples, seed)
    area = viable_area(limits)
    rows = []
    for ms in dt_ms:
        dt = ms * 1e-3
        result = dominance(q, dq, limits, dt)
        with_26 = dominance(q, dq, limits, dt, reference='invariance')
        region_area = 0.0
        outside_area = 0.0
        for side in ('upper', 'lower'):
            _, _, dominated, viable, cell = region_grid(limits, dt, side, resolution)
            region_area += float(np.count_nonzero(dominated & viable)) * cell
            outside_area += float(np.count_nonzero(dominated & ~viable)) * cell
        fraction = region_area / area
        rows.append({
            'dt_ms': ms,
            'dominated': int(np.count_nonzero(result.any)),
            'dominated_upper': int(np.count_nonzero(result.upper)),
            'dominated_lower': int(np.count_nonzero(result.lower)),
            'by_35': int(np.count_nonzero(result.by_35)),
            'by_36': int(np.count_nonzero(result.by_36)),
            'dominated_vs_invariance_with_26': int(np.count_nonzero(with_26.any)),
            'fraction': float(np.count_nonzero(result.any)) / q.shape[0],
            'region_area_viable': region_area,
            'region_area_beyond_viable_in_window': outside_area,
            'expected_fraction': fraction,
            'expected_dominated': fraction * q.shape[0],
        })
    return {
        'setup': {
            'joint': dict(JOINT), 'samples_drawn': int(samples), 'seed': int(seed),
            'viable_samples': int(q.shape[0]), 'viable_area': area,
            'sampling': 'uniform in [q_min, q_max] x [-dq_max, dq_max], kept if viable',
            'dominated': 'position inequality (35)/(36) stricter than Algorithm 4 (the root of '
                         '(25)/(27)) and than the acceleration limit, at either limit',
            'tolerance_rad_s2': TOLERANCE, 'grid_resolution': int(resolution),
        },
        'dt': rows,
    }


# --- figures ----------------------------------------------------------------------------------

def figures(data, out, resolution=300) -> list:
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from matplotlib.colors import ListedColormap

    out = Path(out)
    limits = paper_limits()
    brake = -float(limits.ddq_min[0])
    dts = [row['dt_ms'] for row in data['dt']]
    columns = 3
    rows = math.ceil(len(dts) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4 * columns, 3.4 * rows), squeeze=False)
    shade = ListedColormap(['#ffffff', '#fde2c8', '#4a7bd1', '#4a7bd1'])
    for index, ms in enumerate(dts):
        axis = axes[index // columns][index % columns]
        dt = ms * 1e-3
        q, dq, dominated, viable, _ = region_grid(limits, dt, 'upper', resolution)
        # 0 viable, 1 beyond the viability boundary, 2/3 dominated (blue).
        code = np.where(dominated, 2, np.where(viable, 0, 1))
        gap = q - JOINT['q_max']
        axis.pcolormesh(gap, dq, code, cmap=shade, vmin=0, vmax=3, shading='auto',
                        rasterized=True)
        axis.contour(gap, dq, dominated.astype(float), levels=[0.5], colors='#1f3f8f',
                     linewidths=0.8)
        speeds = dq[:, 0]
        boundary = -np.maximum(speeds, 0.0) ** 2 / (2 * brake)
        axis.plot(np.where(speeds >= 0, boundary, np.nan), speeds, color='#ff7f0e',
                  linewidth=1.5, label='viability boundary')
        axis.axvline(0.0, color='k', linestyle='--', linewidth=1.0, label='q_M = 2.09 rad')
        axis.set_title(f'dt = {ms} ms', fontsize=9)
        axis.set_xlabel('q - q_M (rad)', fontsize=8)
        axis.set_ylabel('dq (rad/s)', fontsize=8)
        axis.tick_params(labelsize=7)
        axis.ticklabel_format(axis='x', style='sci', scilimits=(-2, 2))
        if index == 0:
            axis.legend(fontsize=7, loc='upper left')
    for index in range(len(dts), rows * columns):
        axes[index // columns][index % columns].axis('off')
    figure.suptitle('Fig. 4a: where (35)/(36) are stricter than Algorithm 4 (blue), near q_M; '
                    'axes scale with dt (velocity ~ dt, position ~ dt$^2$)', fontsize=9)
    figure.tight_layout()
    path_a = out / 'fig4a_regions.png'
    figure.savefig(path_a, dpi=110)
    plt.close(figure)

    figure, axis = plt.subplots(figsize=(6.5, 4))
    counts = [row['dominated'] for row in data['dt']]
    expected = [row['expected_dominated'] for row in data['dt']]
    positions = np.arange(len(dts))
    bars = np.array(counts, dtype=float)
    axis.bar(positions, np.where(bars > 0, bars, np.nan), color='#4a7bd1',
             label='sampled states')
    axis.plot(positions, expected, 'o--', color='k', label='expected from the region area')
    floor = min(min(e for e in expected if e > 0), 1.0) / 3
    for x, count in zip(positions, counts, strict=True):
        axis.text(x, max(count, floor) * 1.15, str(count), ha='center', fontsize=8)
    axis.set_ylim(floor / 2, 3.0 * max(max(counts), max(expected), 1.0))
    axis.set_yscale('log')
    axis.set_xticks(positions)
    axis.set_xticklabels([f'{ms}' for ms in dts])
    axis.set_xlabel('dt (ms)')
    axis.set_ylabel('dominated states')
    axis.set_title(f'Fig. 4b: of {data["setup"]["viable_samples"]} viable states sampled, '
                   'where (35)/(36) dominate', fontsize=9)
    axis.legend(fontsize=8)
    figure.tight_layout()
    path_b = out / 'fig4b_counts.png'
    figure.savefig(path_b, dpi=110)
    plt.close(figure)
    return [str(path_a), str(path_b)]


# --- the command ------------------------------------------------------------------------------

def add_arguments(parser):
    parser.add_argument('--out', default='out/appendix', metavar='DIR',
                        help='output directory (default: %(default)s)')
    parser.add_argument('--samples', type=int, default=SAMPLES, metavar='N',
                        help='states drawn uniformly before keeping the viable ones '
                             '(default: %(default)s)')
    parser.add_argument('--seed', type=int, default=SEED, help='of the sampling')
    parser.add_argument('--no-figures', action='store_true', help='write the JSON only')


def run(args) -> int:
    if args.samples < 1:
        raise InvalidParameterError(f'--samples must be positive, got {args.samples}')
    start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f'appendix: sampling {args.samples} states, dt = '
          + ', '.join(f'{ms}' for ms in DT_MS) + ' ms', file=sys.stderr, flush=True)
    data = run_study(args.samples, args.seed)
    written = [] if args.no_figures else figures(data, out)
    data['figures'] = [Path(p).name for p in written]
    data['runtime_s'] = round(time.perf_counter() - start, 3)
    (out / 'appendix.json').write_text(json.dumps(data, indent=2) + '\n')
    print(f'{"dt (ms)":>8} {"dominated":>10} {"by (35)":>8} {"by (36)":>8} {"expected":>10}')
    for row in data['dt']:
        print(f'{row["dt_ms"]:>8} {row["dominated"]:>10} {row["by_35"]:>8} {row["by_36"]:>8} '
              f'{row["expected_dominated"]:>10.2f}')
    print(f'of {data["setup"]["viable_samples"]} viable states; wrote {out / "appendix.json"}'
          + ''.join(f', {p}' for p in written) + f' in {data["runtime_s"]:.1f} s',
          file=sys.stderr)
    return 0
