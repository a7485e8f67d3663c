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

"""The replay figure: each joint's replayed position against its limits, one line per method."""

import math
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from .engine import ReplayResult
from .loading import Session
from ..errors import InvalidStateError
from ..interfaces.messages import JointOrder

matplotlib.use('Agg')


def _recorded_positions(session: Session, names) -> np.ndarray:
    order = JointOrder(names)
    rows = np.full((len(session.states), len(names)), math.nan)
    for k, sample in enumerate(session.states):
        try:
            rows[k] = order.order(sample, check_finite=False)[0]
        except (InvalidStateError, AttributeError):
            pass  # an unusable state kept by allow_bad: a gap in the line
    return rows


def plot(result: ReplayResult, config, path):
    """Each joint's replayed position against its limits (dashed), one line per method.

    Two rows of the six joints, and a third that zooms on the three joints that come closest
    to a limit: the signed distance past the nearest limit (positive: a violation).
    """
    limits = config.limits
    names = config.joint_names
    fig, axes = plt.subplots(3, 3, figsize=(13, 9), sharex=True)
    session = result.session
    recorded = None
    if result.report.get('mode') == 'open-loop':
        recorded = _recorded_positions(session, names)
    state_t = session.state_times * 1e-9
    for i, (ax, name) in enumerate(zip(axes[:2].ravel(), names, strict=False)):
        if recorded is not None:
            ax.plot(state_t, recorded[:, i], color='0.6', lw=2.5, label='recorded', zorder=1)
        for method, run in result.runs.items():
            ax.plot(run.t, run.q[:, i], lw=1.0, label=method, zorder=2)
        for bound in (limits.q_min[i], limits.q_max[i]):
            ax.axhline(bound, ls='--', lw=1.0, color='black')
        ax.set_title(f'joint {i + 1}: {name}', fontsize=9)
        ax.set_ylabel('q [rad]')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc='best')

    def past_limit(q, i):
        return np.maximum(q - limits.q_max[i], limits.q_min[i] - q)

    closest = {}
    for run in result.runs.values():
        for i in range(len(names)):
            closest[i] = max(closest.get(i, -math.inf), float(np.nanmax(past_limit(run.q[:, i],
                                                                                   i))))
    for ax, i in zip(axes[2], sorted(closest, key=closest.get, reverse=True)[:3],
                     strict=False):
        if recorded is not None:
            ax.plot(state_t, past_limit(recorded[:, i], i), color='0.6', lw=2.5, zorder=1)
        for run in result.runs.values():
            ax.plot(run.t, past_limit(run.q[:, i], i), lw=1.0, zorder=2)
        ax.axhline(0.0, ls='--', lw=1.0, color='black')
        top = max(closest[i], 0.0)
        ax.set_ylim(-max(0.05, 2.0 * top), 1.3 * top + 0.005)
        ax.set_title(f'{names[i]}: past its nearest limit (zoom)', fontsize=9)
        ax.set_ylabel('rad')
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('t [s] from the first joint state')
    mode = result.report.get('mode')
    fig.suptitle(f'replay of {Path(session.bag).name} ({mode}): joints against their '
                 'limits (dashed)')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
