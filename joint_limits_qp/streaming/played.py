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

r"""What joint_trajectory_controller played, judged against the plans that were published.

JTC writes, at each update, the running plan sampled at the update's clock time plus one
period; the mock hardware's next read reports it and joint_state_broadcaster stamps that read
with the next update's time. So joint state :math:`k` carries a plan sampled at about
:math:`s_{k-1} + dt` (:math:`s` the stamps), not at its own stamp, and the sample time is not
in the message: :func:`fit_sample_time` finds it, per state, as the time at which one of the
recent plans passes through the state's positions.

The fitted sample times tell the two causes of a large step between two updates apart
(:func:`played_view`):

- the plans jump (a controller bug): the sample times are a period apart, the positions not;
- the controller manager's own update came late (its thread stalled: a loaded machine without
  a real-time kernel, a virtual machine's stolen time): JTC samples by clock time, so the write
  after a stall of :math:`\tau` is :math:`\tau` further along the plan than the one before it,
  and the hardware gets :math:`\tau` of motion in one update. No command stream can prevent that
  (the plan is continuous; the sampler skipped ahead); it shows as two consecutive sample times
  more than 1.5 periods apart while the stamps are a period apart (the state read after the
  stall still carries the write from before it).
"""

from typing import Dict, NamedTuple, Sequence

import numpy as np

from .plan import hermite, JointPlan

#: Grid points per window of the coarse search.
_GRID = 41
#: Bisection steps of the refinement (a window of milliseconds to below a nanosecond).
_BISECTIONS = 40


class FittedSample(NamedTuple):
    """One state fitted to the plans.

    Attributes:
        residual: the largest joint distance between the state and the plan at ``time``, rad
            (``inf`` when no plan starts before ``latest``).
        time: the fitted sample time, s (``nan`` with no fit).
        plan: index of the plan that fits best (``-1`` with no fit).
    """

    residual: float
    time: float
    plan: int


def fit_sample_time(plans: Sequence[JointPlan], starts: np.ndarray, q, earliest: float,
                    latest: float, candidates: int = 30,
                    good_enough: float = 0.0) -> FittedSample:
    """The plan and sample time in ``[earliest, latest]`` that best reproduce the positions ``q``.

    Among the last ``candidates`` plans starting before ``latest``, per plan the time at which
    its fastest joint passes ``q`` (a coarse grid, then bisection to below a nanosecond; a plan
    is monotone per joint over so short a window), then every joint's distance there; a plan at
    rest over the window fits at any time.

    Args:
        plans: the published plans, in order.
        starts: each plan's first knot time, s (``plan.times[0]``).
        q: ``(n,)`` the positions the hardware got.
        earliest: the window's start, s.
        latest: its end, s.
        candidates: how many recent plans to try.
        good_enough: a fit with a residual at or below this (rad) ends the search (0: every
            candidate is tried).
    """
    q = np.asarray(q, dtype=float)
    last = int(np.searchsorted(starts, latest, side='right')) - 1
    best = FittedSample(np.inf, float('nan'), -1)
    if last < 0 or not latest > earliest:
        return best
    times = np.linspace(earliest, latest, _GRID)
    for index in range(last, max(-1, last - candidates), -1):
        plan = plans[index]
        positions, velocities, _ = hermite(plan, times)
        joint = int(np.argmax(np.abs(velocities).max(axis=0)))
        error = positions[:, joint] - q[joint]
        if np.abs(velocities[:, joint]).max() < 1e-9:
            found = [(float(np.abs(positions[_GRID // 2] - q).max()), float(times[_GRID // 2]))]
        else:
            found = []
            crossing = np.flatnonzero((np.sign(error[:-1]) != np.sign(error[1:]))
                                      | (error[:-1] == 0.0))
            for i in crossing:
                low, high = float(times[i]), float(times[i + 1])
                side = np.sign(error[i])
                for _ in range(_BISECTIONS):
                    middle = 0.5 * (low + high)
                    if np.sign(hermite(plan, middle)[0][joint] - q[joint]) == side:
                        low = middle
                    else:
                        high = middle
                at = 0.5 * (low + high)
                found.append((float(np.abs(hermite(plan, at)[0] - q).max()), at))
        for residual, at in found:
            if residual < best.residual:
                best = FittedSample(residual, at, index)
        if best.residual <= good_enough:
            break
    return best


def _window(stamps: np.ndarray, k: int, dt: float, window: float):
    """Where state ``k``'s sample time lies: the previous stamp plus a period, up to its own."""
    if k == 0:
        return stamps[0] - dt - window, stamps[0] + window
    expected = stamps[k - 1] + dt
    return expected - window, max(expected, stamps[k]) + window


def fit_states(plans: Sequence[JointPlan], stamps, positions, dt: float, every: int = 1,
               window: float = 1e-3, candidates: int = 30) -> np.ndarray:
    """The fit residuals of every ``every``-th state (rad; ``inf`` where no plan started).

    Each state in the window :func:`played_view` uses: a state read after a stall of the
    controller manager carries the write from before it, up to the stall before its stamp.
    """
    stamps = np.asarray(stamps, dtype=float)
    q = np.asarray(positions, dtype=float).reshape(len(stamps), -1)
    starts = np.array([plan.times[0] for plan in plans])
    return np.array([
        fit_sample_time(plans, starts, q[k], *_window(stamps, k, dt, window), candidates).residual
        for k in range(0, len(stamps), every)])


def jitter_explained(plans: Sequence[JointPlan], stamps, positions, ddq_max, dt: float,
                     window: float = 1e-3, tolerance: float = 1e-6,
                     candidates: int = 30) -> Dict[str, int]:
    r"""How many second differences over the limit by update index the sampler's jitter explains.

    By index, :math:`|q_{k+1} - 2 q_k + q_{k-1}| / (\ddot q_{max} dt^2)` over 1 (three states
    a period apart by their stamps) says the hardware got more than the acceleration limit
    *if* the updates were exactly a period apart. JTC samples the plan at each update's clock
    time, and the updates jitter: with each state's fitted sample time :math:`s_k`
    (:func:`fit_sample_time`) the divided difference

    .. math::

        \frac{2}{h_k + h_{k-1}}\left(\frac{q_{k+1} - q_k}{h_k}
            - \frac{q_k - q_{k-1}}{h_{k-1}}\right), \quad h_k = s_{k+1} - s_k,

    is what the plan itself asks; one within the limit means the excess by index was the
    jitter's, not the plan's.

    Returns:
        ``second_differences_over`` (by index), ``explained_by_jitter`` (of those, within the
        limit at the fitted sample times) and ``unexplained``.
    """
    stamps = np.asarray(stamps, dtype=float)
    q = np.asarray(positions, dtype=float).reshape(len(stamps), -1)
    ddq_max = np.asarray(ddq_max, dtype=float)
    if len(stamps) < 3:
        return {'second_differences_over': 0, 'explained_by_jitter': 0, 'unexplained': 0}
    starts = np.array([plan.times[0] for plan in plans])
    spacing = np.diff(stamps)
    regular = (spacing[1:] <= 1.5 * dt) & (spacing[:-1] <= 1.5 * dt)
    ratio = (np.abs(np.diff(q, 2, axis=0)) / (ddq_max * dt * dt)).max(axis=1)
    over = np.flatnonzero(regular & (ratio > 1.0 + tolerance)) + 1    # the middle state
    fits: Dict[int, float] = {}

    def sample_time(k: int) -> float:
        if k not in fits:
            fits[k] = fit_sample_time(plans, starts, q[k], *_window(stamps, k, dt, window),
                                      candidates, good_enough=1e-9).time
        return fits[k]

    explained = 0
    for k in over:
        s0, s1, s2 = sample_time(int(k) - 1), sample_time(int(k)), sample_time(int(k) + 1)
        h0, h1 = s1 - s0, s2 - s1
        if not (h0 > 0.0 and h1 > 0.0):
            continue
        divided = 2.0 / (h0 + h1) * ((q[k + 1] - q[k]) / h1 - (q[k] - q[k - 1]) / h0)
        if (np.abs(divided) <= ddq_max * (1.0 + tolerance) + 1e-6).all():
            explained += 1
    return {'second_differences_over': int(len(over)), 'explained_by_jitter': explained,
            'unexplained': int(len(over)) - explained}


def play_plans(times_ns, plans: Sequence[JointPlan], period_ns: int,
               origin_ns: int = 0) -> np.ndarray:
    """The positions joint_trajectory_controller writes at updates every ``period_ns``.

    Updates at ``t_k = times_ns[0] + k period_ns`` up to the last plan's end: at each the running
    plan is the newest whose arrival time is at or before ``t_k`` (a message replaces the
    running plan at the next update), sampled at ``t_k`` plus one period (JTC's command for the
    next cycle); what the hardware applies at each update.

    Args:
        times_ns: ``(m,)`` arrival times of the plans, ns (sorted).
        plans: the plans, times in s after ``origin_ns``.
        period_ns: the update period, ns.
        origin_ns: the plans' time origin on the arrival times' clock, ns.

    Returns:
        ``(k, n)`` positions, one per update.
    """
    times_ns = np.asarray(times_ns, dtype=np.int64)
    if not len(plans):
        return np.zeros((0, 0))
    end_ns = max(int(times_ns[-1]), origin_ns + int(round(plans[-1].times[-1] * 1e9)))
    updates = np.arange(int(times_ns[0]), end_ns + 1, int(period_ns), dtype=np.int64)
    running = np.searchsorted(times_ns, updates, side='right') - 1
    out = np.empty((updates.shape[0], plans[0].positions.shape[1]))
    sample = (updates - origin_ns + int(period_ns)) * 1e-9
    for k in range(updates.shape[0]):
        out[k] = hermite(plans[int(running[k])], float(sample[k]))[0]
    return out


#: Steps over ``dq_max dt`` that :func:`played_view` describes one by one.
DETAILS = 20


def played_view(plans: Sequence[JointPlan], stamps, positions, dq_max, dt: float,
                window: float = 1e-3, tolerance: float = 1e-6,
                candidates: int = 30) -> Dict[str, float]:
    """The steps over ``dq_max dt`` between updates, told apart by their fitted sample times.

    Every step between two states whose stamps are at most 1.5 periods apart (as
    :func:`~joint_limits_qp.harness.timing.applied_motion` judges them) with a ratio
    ``max_j |q_k - q_(k-1)| / (dq_max dt)`` above ``1 + tolerance`` is fitted
    (:func:`fit_sample_time`, state ``k`` in ``[s_(k-1) + dt - window, max(s_(k-1) + dt, s_k)
    + window]``: the previous state's stamp plus a period, widened up to its own stamp after a
    stall) and counted as a late update of the controller manager when the two sample times
    are more than 1.5 periods apart, else as a jump of what was played.

    Args:
        plans: the published plans, in order, on the stamps' time base.
        stamps: ``(k,)`` the joint states' stamps, s.
        positions: ``(k, n)`` their positions, rad, in the plans' joint order.
        dq_max: ``(n,)`` velocity limits, rad/s.
        dt: the update period, s.
        window: slack around the expected sample time, s (the update's wake-up jitter).
        tolerance: a ratio counts as over above ``1 + tolerance``.
        candidates: plans tried per state.

    Returns:
        ``steps_over``, ``steps_over_late_update`` (the controller manager's late updates),
        ``steps_over_in_plans`` (the others), ``worst_late_update`` (the largest sample-time
        spacing of a late update, s), ``worst_fit_residual`` (rad, over the states fitted) and
        ``over``: the first :data:`DETAILS` steps over, each with its state's stamp, its ratio,
        the two sample times' spacing and the two fits' residuals (a residual above the
        tolerance: the state is on none of the plans tried).
    """
    stamps = np.asarray(stamps, dtype=float)
    q = np.asarray(positions, dtype=float).reshape(len(stamps), -1)
    dq_max = np.asarray(dq_max, dtype=float)
    starts = np.array([plan.times[0] for plan in plans])
    spacing = np.diff(stamps)
    ratio = (np.abs(np.diff(q, axis=0)) / (dq_max * dt)).max(axis=1)
    over = np.flatnonzero((ratio > 1.0 + tolerance) & (spacing <= 1.5 * dt))
    fits: Dict[int, FittedSample] = {}

    def fitted(k: int) -> FittedSample:
        if k not in fits:
            fits[k] = fit_sample_time(plans, starts, q[k], *_window(stamps, k, dt, window),
                                      candidates)
        return fits[k]

    late = 0
    worst_late = 0.0
    details = []
    for i in over:
        before, after = fitted(int(i)), fitted(int(i) + 1)
        gap = after.time - before.time
        if gap > 1.5 * dt:
            late += 1
            worst_late = max(worst_late, float(gap))
        if len(details) < DETAILS:
            details.append({'stamp': float(stamps[i + 1]), 'ratio': float(ratio[i]),
                            'sample_gap': float(gap), 'late_update': bool(gap > 1.5 * dt),
                            'fit_residuals': [float(before.residual), float(after.residual)]})
    residuals = [fit.residual for fit in fits.values()]
    return {'steps_over': int(len(over)), 'steps_over_late_update': late,
            'steps_over_in_plans': int(len(over)) - late, 'worst_late_update': worst_late,
            'worst_fit_residual': float(max(residuals)) if residuals else 0.0,
            'over': details}


__all__ = ['fit_sample_time', 'fit_states', 'FittedSample', 'jitter_explained', 'play_plans',
           'played_view']
