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

"""What the tests of the bound methods share (numpy only: also runs under numpy 1.26).

Many states are checked at once by giving a method one "joint" per state: the limits are
replicated with :meth:`JointLimits.subset` and every method is vectorised over the joints.
"""

from hypothesis import strategies as st
from joint_limits_qp.limits import JointLimits, make
from joint_limits_qp.motion.integration import extreme_in_step, integrate
import numpy as np

#: The joint of Section 3 of the paper.
PAPER = {'q_min': -0.31, 'q_max': 2.09, 'dq_max': 3.14, 'ddq_max': 20.0}
PAPER_LIMITS = JointLimits(**PAPER)
#: The same joint with asymmetric velocity and acceleration limits.
ASYMMETRIC_LIMITS = JointLimits(q_min=-0.31, q_max=2.09, dq_min=-2.0, dq_max=3.14,
                                ddq_min=-20.0, ddq_max=35.0)

#: Every method, with the parameter values worth testing (the names are those of METHODS).
CONFIGS = (
    ('naive', {}),
    ('psap', {'p': 1.0}),
    ('psap', {'p': 100.0}),
    ('cbf', {'alpha': 15.0}),
    ('cbf', {'alpha1': 5.0, 'alpha2': 30.0, 'alpha3': 10.0}),
    ('invariance', {'p': 1.0}),
    ('invariance', {'p': 2.0}),
    ('viability', {}),
)
#: The methods that claim to keep a viable state viable.
GUARANTEED = (('invariance', {'p': 1.0}), ('viability', {}))
#: The control periods of the Appendix (Fig. 4b).
DT_STEPS = (0.001, 0.002, 0.004, 0.008, 0.016, 0.032)
#: Where to sample an acceleration in [lower, upper]: both ends and the inside.
FRACTIONS = (0.0, 0.1, 0.5, 0.9, 1.0)
#: Tolerance on the limits after a step.
TOL = 1e-9


def config_id(config):
    name, params = config
    return name + ''.join(f'-{k}{v:g}' for k, v in params.items())


def replicate(limits, count):
    """The limits of joint 0, once per state: to evaluate ``count`` states in one call."""
    return limits.subset(np.zeros(count, dtype=int))


def joint(limits, field):
    return float(getattr(limits, field)[0])


def fits_discrete_time(limits, dt):
    """Whether the continuous viable set can be kept in discrete time at ``dt``.

    One step of full braking must fit in the velocity range, ``dt |ddq| <= |dq|``, and the
    position range must hold the parabola of one step, ``q_M - q_m >= dt^2 max|ddq|^2 /
    min|ddq|`` (found by the property tests; the paper's joint satisfies both by far).
    """
    acc = np.maximum(limits.ddq_max, -limits.ddq_min)
    acc_min = np.minimum(limits.ddq_max, -limits.ddq_min)
    vel = np.minimum(limits.dq_max, -limits.dq_min)
    span = limits.q_max - limits.q_min
    return bool(np.all(dt * acc <= vel) and np.all(span >= dt * dt * acc * acc / acc_min))


def viable_states(limits, rng, count):
    """About ``count`` states of joint 0 in the viable set, many of them on its boundary.

    Returns ``(q, dq)`` arrays. Half: uniform positions, with a velocity a random fraction of
    the largest viable one towards either limit (30 % of those exactly on the viability
    boundary or at the velocity limit, 5 % at rest, 5 % at rest at a position limit). The
    other half: on or just inside the viability boundary, parametrised by the velocity
    (uniform and log-uniform down to 1e-6 rad/s), which reaches the states close to a limit
    that uniform positions almost never do.
    """
    q_m, q_M = joint(limits, 'q_min'), joint(limits, 'q_max')
    dq_m, dq_M = joint(limits, 'dq_min'), joint(limits, 'dq_max')
    ddq_m, ddq_M = joint(limits, 'ddq_min'), joint(limits, 'ddq_max')
    half = count // 2
    q = rng.uniform(q_m, q_M, half)
    up = rng.random(half) < 0.5
    fastest_up = np.minimum(dq_M, np.sqrt(-2.0 * ddq_m * (q_M - q)))
    fastest_down = np.minimum(-dq_m, np.sqrt(2.0 * ddq_M * (q - q_m)))
    fraction = rng.uniform(0.0, 1.0, half)
    fraction[rng.random(half) < 0.3] = 1.0
    fraction[rng.random(half) < 0.05] = 0.0
    dq = np.where(up, fraction * fastest_up, -fraction * fastest_down)
    at_limit = rng.random(half) < 0.05
    q[at_limit] = np.where(up[at_limit], q_M, q_m)
    dq[at_limit] = 0.0
    # On the boundary, by velocity: q = q_M - dq^2 / (2 |ddq_m|) (and its mirror), with a
    # margin of 0 (40 %) or up to 1e-3 of the braking distance.
    rest = count - half
    up = rng.random(rest) < 0.5
    top = np.where(up, dq_M, -dq_m)
    speed = np.where(rng.random(rest) < 0.5, rng.uniform(0.0, 1.0, rest) * top,
                     np.minimum(top, 10.0 ** rng.uniform(-6.0, 0.0, rest)))
    margin = np.where(rng.random(rest) < 0.4, 0.0, rng.uniform(0.0, 1e-3, rest))
    braking = speed * speed / np.where(up, -2.0 * ddq_m, 2.0 * ddq_M) * (1.0 + margin)
    q = np.concatenate([q, np.where(up, q_M - braking, q_m + braking)])
    dq = np.concatenate([dq, np.where(up, speed, -speed)])
    inside = (q >= q_m) & (q <= q_M)
    q, dq = q[inside], dq[inside]
    viable = replicate(limits, q.shape[0]).is_viable(q, dq)   # rounding may push a few out
    return q[viable], dq[viable]


def viable_state(limits, position, speed, towards_upper):
    """A viable state from three numbers in [0, 1], for hypothesis.

    ``speed = 1`` is on the boundary of the viable set (or at the velocity limit).
    """
    q_m, q_M = joint(limits, 'q_min'), joint(limits, 'q_max')
    q = q_m + position * (q_M - q_m)
    if towards_upper:
        fastest = min(joint(limits, 'dq_max'),
                      np.sqrt(-2.0 * joint(limits, 'ddq_min') * (q_M - q)))
        return q, speed * fastest
    fastest = min(-joint(limits, 'dq_min'), np.sqrt(2.0 * joint(limits, 'ddq_max') * (q - q_m)))
    return q, -speed * fastest


#: Inputs of :func:`viable_state`; hypothesis favours the ends 0 and 1, the interesting cases.
unit = st.floats(0.0, 1.0)


def step_outcome(limits, q, dq, ddq, dt):
    """One step of (1)-(2) from ``(q, dq)`` with ``ddq``: how far it leaves the limits.

    Returns:
        dict with ``excursion`` (beyond the position or velocity limits at the end of the
        step, 0 inside), ``in_step`` (largest position excursion within the step, eq. (33)),
        ``viable`` (the next state is in the viable set, to :data:`TOL`) and the next state.
    """
    q_next, dq_next = integrate(q, dq, ddq, dt)
    highest, lowest = extreme_in_step(q, dq, ddq, dt)
    zero = np.zeros_like(q_next)
    excursion = np.maximum.reduce([
        q_next - limits.q_max, limits.q_min - q_next, dq_next - limits.dq_max,
        limits.dq_min - dq_next, zero])
    in_step = np.maximum.reduce([highest - limits.q_max, limits.q_min - lowest, zero])
    viable = limits.is_viable(q_next, dq_next, tol=TOL)
    return {'excursion': excursion, 'in_step': in_step, 'q': q_next, 'dq': dq_next,
            'viable': viable}


def worst_step_from(limits, method, q, dq, dt):
    """Worst outcome over :data:`FRACTIONS` of the bounds, from the states ``(q, dq)``."""
    lower, upper = method.bounds(q, dq)
    worst = {'excursion': 0.0, 'in_step': 0.0, 'non_viable': 0,
             'conflicts': int(np.sum(lower > upper))}
    for fraction in FRACTIONS:
        ddq = lower + fraction * (upper - lower)
        outcome = step_outcome(limits, q, dq, ddq, dt)
        worst['excursion'] = max(worst['excursion'], float(outcome['excursion'].max()))
        worst['in_step'] = max(worst['in_step'], float(outcome['in_step'].max()))
        worst['non_viable'] += int(np.sum(~outcome['viable']))
    return worst


def greedy_push(limits, name, params, dt, q, dq, steps):
    """Always take the upper bound (a reference infinitely far beyond ``q_max``).

    Returns:
        dict of arrays per start state: ``end`` the largest excursion beyond ``q_max`` at the
        end of a step, ``in_step`` the largest within a step, ``speed`` and ``acceleration``
        the largest ``|dq|`` and ``|ddq|`` seen.
    """
    count = q.shape[0]
    stacked = replicate(limits, count)
    method = make(name, stacked, dt, **params)
    q_max = stacked.q_max
    end = np.zeros(count)
    in_step = np.zeros(count)
    speed = np.abs(dq)
    acceleration = np.zeros(count)
    for _ in range(steps):
        upper = method.bounds(q, dq).upper
        highest, _ = extreme_in_step(q, dq, upper, dt)
        np.maximum(in_step, highest - q_max, out=in_step)
        q, dq = integrate(q, dq, upper, dt)
        np.maximum(end, q - q_max, out=end)
        np.maximum(speed, np.abs(dq), out=speed)
        np.maximum(acceleration, np.abs(upper), out=acceleration)
    return {'end': end, 'in_step': in_step, 'speed': speed, 'acceleration': acceleration}


def push_starts(limits, count):
    """Start states for :func:`greedy_push`.

    At rest anywhere in the limits, or at the fastest viable speed towards ``q_max``.
    """
    q_m, q_M = joint(limits, 'q_min'), joint(limits, 'q_max')
    q = np.linspace(q_m, q_M, count, endpoint=False)
    fastest = np.minimum(joint(limits, 'dq_max'),
                         np.sqrt(-2.0 * joint(limits, 'ddq_min') * (q_M - q)))
    return np.concatenate([q, q]), np.concatenate([np.zeros(count), fastest])
