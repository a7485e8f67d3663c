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

"""The jerk-limited viable set of the Section 3 joint in the ``(q, dq)`` plane, for a few ``ddq``.

>>> from joint_limits_qp.studies.jerk_viable_set import viable_set_figure
>>> viable_set_figure('jerk_viable_set.png')                       # doctest: +SKIP

The set is that of :mod:`~joint_limits_qp.limits.viability_jerk` (the states from which the
braking policy stops inside the limits), drawn as its boundary per previous acceleration, next
to the boundary without a jerk limit, ``q + dq^2 / (2 |ddq_m|) = q_M`` and its mirror.
"""

import numpy as np

from .section3 import JOINT
from ..limits import JointLimits
from ..limits.viability_jerk import viable


def viable_set_grid(dddq_max=2000.0, dt=0.001, accelerations=(-20.0, 0.0, 20.0),
                    resolution=(481, 401)):
    """``(q, dq, {ddq: mask})``: the viable set on a grid of the joint's limits."""
    q = np.linspace(JOINT['q_min'], JOINT['q_max'], resolution[0])
    dq = np.linspace(-JOINT['dq_max'], JOINT['dq_max'], resolution[1])
    grid_q, grid_dq = np.meshgrid(q, dq)
    flat_q, flat_dq = grid_q.ravel(), grid_dq.ravel()
    limits = JointLimits(**JOINT, dddq_max=dddq_max).subset(np.zeros(flat_q.size, dtype=int))
    masks = {a: viable(limits, dt, flat_q, flat_dq, np.full(flat_q.size, a)).reshape(grid_q.shape)
             for a in accelerations}
    return q, dq, masks


def viable_set_figure(path, dddq_max=500.0, dt=0.001,
                      accelerations=(-20.0, -10.0, 0.0, 10.0, 20.0)):
    """Write the figure to ``path`` (PNG) and return ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    q, dq, masks = viable_set_grid(dddq_max, dt, accelerations)
    figure, axes = plt.subplots(figsize=(7.5, 4.8))
    colors = plt.cm.viridis(np.linspace(0.0, 0.9, len(accelerations)))
    for color, (a, mask) in zip(colors, masks.items(), strict=True):
        axes.contour(q, dq, mask.astype(float), levels=[0.5], colors=[color], linewidths=1.2)
        axes.plot([], [], color=color, label=f'ddq_prev = {a:g} rad/s$^2$')
    speed = np.linspace(0.0, JOINT['dq_max'], 200)
    brake = JOINT['ddq_max']
    axes.plot(JOINT['q_max'] - speed ** 2 / (2 * brake), speed, 'k--', linewidth=0.8,
              label='no jerk limit')
    axes.plot(JOINT['q_min'] + speed ** 2 / (2 * brake), -speed, 'k--', linewidth=0.8)
    axes.set_xlabel('q (rad)')
    axes.set_ylabel('dq (rad/s)')
    axes.set_title(f'Jerk-limited viable set, dddq_max = {dddq_max:g} rad/s$^3$, '
                   f'dt = {dt * 1e3:g} ms')
    axes.legend(fontsize=7, loc='lower left')
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path


__all__ = ['viable_set_figure', 'viable_set_grid']
