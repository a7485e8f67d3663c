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

"""Joint jogging: command checks, names, ramps, timeouts, and never past the position limits."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError, InvalidStateError
from joint_limits_qp.limits.base import JointLimits
from joint_limits_qp.teleop import CommandRefused, REASONS
from joint_limits_qp.teleop.jog import (
    JogParameters,
    JointJogCommand,
    JointJogReference,
    JointReference,
    REACHED,
    step_joint,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

NAMES = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
         'wrist_2_joint', 'wrist_3_joint')
LIMITS = JointLimits(q_min=[-2 * math.pi] * 2 + [-math.pi] + [-2 * math.pi] * 3,
                     q_max=[2 * math.pi] * 2 + [math.pi] + [2 * math.pi] * 3,
                     dq_max=math.pi, ddq_max=10.0, names=NAMES)
DT = 0.002
SLACK = 1e-9


def check_limits(reference, previous, point, h):
    """Inside every limit, and the acceleration the velocity's mean change over ``h``."""
    limits, margin = reference.limits, reference.parameters.position_margin
    scale = reference.parameters.velocity_scale
    a = reference.acceleration
    assert (point.q >= limits.q_min + margin).all() and (point.q <= limits.q_max - margin).all()
    assert (point.dq <= scale * limits.dq_max * (1 + SLACK)).all()
    assert (point.dq >= scale * limits.dq_min * (1 + SLACK)).all()
    assert (np.abs(point.ddq) <= a * (1 + SLACK)).all()
    np.testing.assert_allclose(previous.dq + point.ddq * h, point.dq, rtol=0, atol=1e-12)
    # Still able to stop before the limits (the braking curve).
    stop = point.q + point.dq * np.abs(point.dq) / (2 * a)
    assert (stop <= limits.q_max - margin + 1e-9).all()
    assert (stop >= limits.q_min + margin - 1e-9).all()


def run(reference, commands, t_end, period=DT, command_period=0.01, check=True):
    """Sample every ``period`` to ``t_end``, asking ``commands(t)`` every ``command_period``."""
    t0 = reference.t
    points = []
    next_command = t0
    previous = reference.sample(t0)
    for k in range(int(round((t_end - t0) / period)) + 1):
        t = t0 + k * period
        if t >= next_command - 1e-12:
            command = commands(t)
            if command is not None:
                reference.command(t, command)
            next_command += command_period
        point = reference.sample(t)
        if check and k:
            check_limits(reference, previous, point, period)
        points.append((t, point))
        previous = point
    return points


# -- the command ---------------------------------------------------------------------------


@pytest.mark.parametrize('kwargs, reason', [
    ({'joint_names': ['elbow_joint'], 'velocities': [math.nan]}, 'not_finite'),
    ({'joint_names': ['elbow_joint'], 'velocities': [math.inf]}, 'not_finite'),
    ({'joint_names': ['elbow_joint'], 'velocities': [0.1, 0.2]}, 'shape'),
    ({'joint_names': ['elbow_joint'], 'velocities': 'fast'}, 'type'),
    ({'joint_names': ['elbow_joint', 'elbow_joint'], 'velocities': [0.1, 0.1]},
     'duplicate_joint'),
    ({'joint_names': 'elbow_joint', 'velocities': [0.1]}, 'type'),
    ({'joint_names': [3], 'velocities': [0.1]}, 'type'),
    ({'joint_names': ['elbow_joint']}, 'mode'),
    ({'joint_names': ['elbow_joint'], 'velocities': [0.1], 'displacements': [0.1],
      'duration': 1.0}, 'mode'),
    ({'joint_names': ['elbow_joint'], 'displacements': [0.1]}, 'duration'),
    ({'joint_names': ['elbow_joint'], 'displacements': [0.1], 'duration': -1.0}, 'duration'),
    ({'joint_names': ['elbow_joint'], 'velocities': [0.1], 'duration': math.nan}, 'duration'),
])
def test_command_values_refused_with_a_reason(kwargs, reason):
    with pytest.raises(CommandRefused) as caught:
        JointJogCommand(0.0, **kwargs)
    assert caught.value.reason == reason and reason in REASONS
    assert isinstance(caught.value, InvalidStateError)


def test_command_stamp_refused():
    for stamp in (math.nan, math.inf, 'now'):
        with pytest.raises(CommandRefused):
            JointJogCommand(stamp, ['elbow_joint'], velocities=[0.1])


def test_parameters_validated():
    for name in ('timeout', 'velocity_scale', 'acceleration_scale'):
        for value in (0.0, -1.0, math.nan, 'x'):
            with pytest.raises(InvalidParameterError, match=f'jog.{name}'):
                JogParameters(**{name: value})
    for name in ('velocity_scale', 'acceleration_scale'):
        with pytest.raises(InvalidParameterError, match=f'jog.{name} must be <= 1'):
            JogParameters(**{name: 1.5})
    for name in ('stamp_tolerance', 'position_margin'):
        assert getattr(JogParameters(**{name: 0.0}), name) == 0.0
        with pytest.raises(InvalidParameterError, match=f'jog.{name}'):
            JogParameters(**{name: -0.1})


def test_reference_arguments_validated():
    with pytest.raises(InvalidParameterError, match='JointLimits'):
        JointJogReference({'q_min': 0}, np.zeros(6))
    with pytest.raises(InvalidParameterError, match='no joint names'):
        JointJogReference(JointLimits(q_min=-1.0, q_max=1.0, dq_max=1.0, ddq_max=1.0),
                          [0.0])
    with pytest.raises(InvalidParameterError, match='5 joint names for 6'):
        JointJogReference(LIMITS, np.zeros(6), names=NAMES[:5])
    with pytest.raises(InvalidParameterError, match='positions'):
        JointJogReference(LIMITS, [0.0] * 5)
    with pytest.raises(InvalidParameterError, match='positions'):
        JointJogReference(LIMITS, [0.0] * 5 + [math.nan])
    with pytest.raises(InvalidParameterError, match='leaves no range for elbow_joint'):
        JointJogReference(LIMITS, np.zeros(6), parameters=JogParameters(position_margin=4.0))
    reference = JointJogReference(LIMITS, np.zeros(6))
    with pytest.raises(InvalidStateError):
        reference.hold([0.0] * 7)
    with pytest.raises(InvalidStateError, match='dq'):
        reference.take_over(0.0, JointReference(np.zeros(6), np.full(6, math.nan), np.zeros(6)))


def test_names_matched_by_name_and_unnamed_joints_rest():
    reference = JointJogReference(LIMITS, np.zeros(6), parameters=JogParameters(timeout=1.0))
    reference.take_over(0.0, JointReference(np.zeros(6), np.full(6, 0.5), np.zeros(6)))
    command = JointJogCommand(0.0, ['wrist_3_joint', 'shoulder_pan_joint'],
                              velocities=[-0.3, 0.2])
    reference.command(0.0, command)
    point = reference.sample(0.5)
    expected = np.zeros(6)
    expected[5], expected[0] = -0.3, 0.2
    np.testing.assert_array_equal(point.dq, expected)
    # No names: every joint to rest.
    reference.command(0.5, JointJogCommand(0.5, [], velocities=[]))
    assert not reference.sample(1.0).dq.any() and reference.finished(1.0)


def test_reference_refusals_named_and_counted():
    parameters = JogParameters(velocity_scale=0.5)
    reference = JointJogReference(LIMITS, np.zeros(6), parameters=parameters)
    twin = JointJogReference(LIMITS, np.zeros(6), parameters=parameters)
    for r in (reference, twin):
        r.command(1.0, JointJogCommand(1.0, ['elbow_joint'], velocities=[0.5]))
    cases = [
        (JointJogCommand(1.0, ['elbow_joint', 'gripper'], velocities=[0.1, 0.1]),
         'unknown_joint', r"unknown joint\(s\) \['gripper'\]"),
        (JointJogCommand(1.0, ['elbow_joint'], velocities=[1e300]), 'too_fast',
         r'jog velocity 1e\+300 rad/s of elbow_joint above its maximum 1\.5708 rad/s'),
        (JointJogCommand(1.0, ['wrist_1_joint'], velocities=[-2.0]), 'too_fast',
         r'below its minimum -1\.5708'),
        (JointJogCommand(1.0, ['elbow_joint'], displacements=[1e300], duration=1e-300),
         'too_fast', r'displacement 1e\+300 rad of elbow_joint in 1e-300 s'),
        (JointJogCommand(0.99, ['elbow_joint'], velocities=[0.1]), 'stamp_backward',
         r'0\.99 s is before'),
        (JointJogCommand(1.0, ['elbow_joint'], velocities=[0.1]), 'stale', 'old'),
        (JointJogCommand(2.0, ['elbow_joint'], velocities=[0.1]), 'future', 'ahead'),
        ('jog', 'type', 'JointJogCommand'),
    ]
    for command, reason, message in cases:
        with pytest.raises(CommandRefused, match=message) as caught:
            reference.command(1.2 if reason == 'stale' else 1.01, command)
        assert caught.value.reason == reason
    with pytest.raises(CommandRefused) as caught:
        reference.command(math.nan, JointJogCommand(1.01, ['elbow_joint'], velocities=[0.1]))
    assert caught.value.reason == 'not_finite'
    assert reference.counts.accepted == 1
    assert reference.counts.refused == {'unknown_joint': 1, 'too_fast': 3, 'stamp_backward': 1,
                                        'stale': 1, 'future': 1, 'type': 1, 'not_finite': 1}
    for t in (1.05, 1.2, 1.5):
        a, b = reference.sample(t), twin.sample(t)
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.dq, b.dq)


# -- the ramps and the timeout -------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(speed=st.floats(0.05, 3.0), acceleration=st.floats(1.0, 30.0),
       period=st.sampled_from([0.001, 0.002, 0.004]), joint=st.integers(0, 5),
       sign=st.sampled_from([-1.0, 1.0]))
def test_step_is_a_ramp_to_the_commanded_velocity(speed, acceleration, period, joint, sign):
    limits = JointLimits(q_min=-100.0, q_max=100.0, dq_max=math.pi, ddq_max=acceleration,
                         names=NAMES)
    reference = JointJogReference(limits, np.zeros(6))
    velocity = sign * speed
    points = run(reference, lambda t: JointJogCommand(t, [NAMES[joint]], velocities=[velocity]),
                 speed / acceleration + 3 * period, period)
    first = abs(points[1][1].dq[joint])
    assert first <= acceleration * period * (1 + SLACK)
    assert first >= min(speed, acceleration * period) * (1 - SLACK)
    reached = [t for t, p in points if abs(p.dq[joint]) >= 0.95 * speed]
    assert reached and reached[0] <= speed / acceleration + period + 1e-9
    assert points[-1][1].dq[joint] == velocity


@settings(max_examples=40, deadline=None)
@given(speed=st.floats(0.05, 3.0), acceleration=st.floats(1.0, 30.0),
       timeout=st.floats(0.02, 0.5), stop_at=st.floats(0.0, 0.5))
def test_a_stream_that_stops_ends_at_rest_in_time(speed, acceleration, timeout, stop_at):
    limits = JointLimits(q_min=-100.0, q_max=100.0, dq_max=math.pi, ddq_max=acceleration,
                         names=NAMES)
    reference = JointJogReference(limits, np.zeros(6), parameters=JogParameters(timeout=timeout))
    velocities = speed * np.array([1.0, -1.0, 0.5, -0.5, 0.25, 1.0])
    period = min(0.01, timeout / 2)
    last = []

    def commands(t):
        if t > stop_at:
            return None
        last.append(t)
        return JointJogCommand(t, NAMES, velocities=velocities)

    points = run(reference, commands, stop_at + period + timeout + speed / acceleration + 0.05,
                 command_period=period)
    stale_at = last[-1] + timeout
    for t, point in points:
        if t >= stale_at + speed / acceleration + DT:
            assert not point.dq.any() and reference.finished(t)
        elif last[0] + speed / acceleration + DT <= t < stale_at:
            np.testing.assert_array_equal(point.dq, velocities)


# -- the position limits -------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       events=st.lists(st.tuples(st.floats(0.0, 0.05), st.integers(0, 63),
                                 st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
                                 st.booleans(), st.integers(0, 8)), max_size=30),
       margin=st.sampled_from([0.0, 0.05]))
def test_any_command_sequence_stays_inside_every_limit(seed, events, margin):
    rng = np.random.default_rng(seed)
    low = rng.uniform(-3.0, -0.05, 6)
    limits = JointLimits(q_min=low, q_max=low + rng.uniform(0.2, 4.0, 6),
                         dq_max=rng.uniform(0.2, 3.5, 6), ddq_max=rng.uniform(0.5, 40.0, 6),
                         dq_min=-rng.uniform(0.2, 3.5, 6), ddq_min=-rng.uniform(0.5, 40.0, 6),
                         names=NAMES)
    q0 = rng.uniform(limits.q_min + margin, limits.q_max - margin)
    reference = JointJogReference(limits, q0, parameters=JogParameters(
        timeout=0.2, position_margin=margin))
    previous = reference.sample(0.0)
    t = 0.0
    for gap, mask, fractions, displacement, samples in events:
        t += gap
        names = [name for i, name in enumerate(NAMES) if mask & (1 << i)]
        values = [fractions[i] * (limits.dq_max[i] if fractions[i] > 0 else -limits.dq_min[i])
                  for i in range(6) if mask & (1 << i)]
        if displacement:
            command = JointJogCommand(t, names, displacements=np.array(values) * 0.5,
                                      duration=0.5)
        else:
            command = JointJogCommand(t, names, velocities=values)
        reference.command(t, command)
        previous = reference.sample(t)
        for _ in range(samples + 1):
            t_next = t + float(rng.uniform(1e-4, 0.05))
            point = reference.sample(t_next)
            check_limits(reference, previous, point, t_next - t)
            previous, t = point, t_next


@settings(max_examples=100, deadline=None)
@given(position=st.floats(0.0, 1.0), velocity=st.floats(-1.0, 1.0),
       h=st.floats(1e-5, 0.1), target=st.floats(-3.0, 3.0), a=st.floats(0.1, 50.0))
def test_step_joint_keeps_a_stoppable_state_stoppable(position, velocity, h, target, a):
    q_lo, q_hi, v_lo, v_hi = -0.5, 0.7, -2.0, 2.5
    q = q_lo + position * (q_hi - q_lo)
    # A state from which the joint stops before both limits at a.
    v_top = min(v_hi, math.sqrt(2 * a * (q_hi - q)))
    v_bottom = max(v_lo, -math.sqrt(2 * a * (q - q_lo)))
    v = v_bottom + (velocity + 1.0) / 2.0 * (v_top - v_bottom)
    q1, v1 = step_joint(q, v, h, target, q_lo, q_hi, v_lo, v_hi, a)
    assert q_lo <= q1 <= q_hi
    assert v_lo <= v1 <= v_hi and abs(v1 - v) <= a * h * (1 + SLACK)
    assert q1 + v1 * abs(v1) / (2 * a) <= q_hi + 1e-9
    assert q1 + v1 * abs(v1) / (2 * a) >= q_lo - 1e-9
    # Not overcautious: a target allowed everywhere on the way is reached or ramped to.
    if v_bottom <= target <= v_top and abs(target - v) <= a * h and (
            q + h * max(abs(v), abs(target)) + target * abs(target) / (2 * a) < q_hi - 1e-6) and (
            q - h * max(abs(v), abs(target)) + target * abs(target) / (2 * a) > q_lo + 1e-6):
        assert v1 == target


@settings(max_examples=40, deadline=None)
@given(speed_fraction=st.floats(0.2, 1.0), acceleration=st.floats(1.0, 30.0),
       period=st.sampled_from([0.001, 0.002, 0.008, 0.0137]), upward=st.booleans(),
       margin=st.sampled_from([0.0, 0.1]))
def test_jogging_into_a_limit_stops_at_it(speed_fraction, acceleration, period, upward,
                                          margin):
    limits = JointLimits(q_min=-0.5, q_max=0.6, dq_max=math.pi, ddq_max=acceleration,
                         names=NAMES)
    reference = JointJogReference(limits, np.zeros(6), parameters=JogParameters(
        timeout=10.0, position_margin=margin))
    velocity = (1.0 if upward else -1.0) * speed_fraction * math.pi
    stop = (0.6 - margin) if upward else (-0.5 + margin)
    points = run(reference, lambda t: JointJogCommand(t, ['elbow_joint'],
                                                      velocities=[velocity]),
                 0.6 / abs(velocity) + abs(velocity) / acceleration + 0.1, period)
    final = points[-1][1]
    # At rest at the limit, not before it: the reference rides the braking curve.
    assert final.dq[2] == 0.0 and abs(final.q[2] - stop) < 1e-9
    # It brakes no earlier than it must: at the commanded speed until the braking distance.
    braking = velocity * velocity / (2 * acceleration)
    for _, point in points:
        if abs(point.q[2] - stop) > braking + 2 * abs(velocity) * period and (
                abs(point.dq[2]) > 0.0 and abs(point.q[2]) > abs(velocity) ** 2 / acceleration):
            assert point.dq[2] == velocity
    # The other joints never moved.
    assert not np.delete(final.q, 2).any()


def test_start_outside_the_limits_may_only_move_back():
    reference = JointJogReference(LIMITS, np.zeros(6), parameters=JogParameters(timeout=10.0))
    q = np.zeros(6)
    q[2] = math.pi + 0.01
    dq = np.zeros(6)
    dq[2] = 1.0                                    # outwards, and outside
    reference.take_over(0.0, JointReference(q, dq, np.zeros(6)))
    reference.command(0.0, JointJogCommand(0.0, ['elbow_joint'], velocities=[1.0]))
    previous = reference.sample(0.0)
    for k in range(1, 200):
        point = reference.sample(k * DT)
        assert point.q[2] <= q[2]                 # never further out than it started
        assert abs(point.ddq[2]) <= reference.acceleration[2] * (1 + SLACK)
        previous = point
    assert previous.dq[2] == 0.0
    reference.command(0.4, JointJogCommand(0.4, ['elbow_joint'], velocities=[-0.5]))
    assert reference.sample(1.0).q[2] < math.pi    # back inside


def test_take_over_too_fast_brakes_within_the_acceleration_bound():
    reference = JointJogReference(LIMITS, np.zeros(6))
    q, dq = np.zeros(6), np.zeros(6)
    q[0], dq[0] = 2 * math.pi - 0.05, 3.0          # cannot stop in 0.05 rad at 10 rad/s^2
    reference.take_over(0.0, JointReference(q, dq, np.zeros(6)))
    previous = reference.sample(0.0)
    for k in range(1, 400):
        point = reference.sample(k * DT)
        assert abs(point.ddq[0]) <= reference.acceleration[0] * (1 + SLACK)
        assert point.q[0] <= 2 * math.pi
        np.testing.assert_allclose(previous.dq + point.ddq * DT, point.dq, atol=1e-12)
        previous = point
    assert previous.dq[0] == 0.0


# -- displacements -------------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(displacement=st.floats(-2.0, 2.0).filter(lambda d: abs(d) > 1e-3),
       duration=st.floats(0.7, 2.0), period=st.sampled_from([0.001, 0.002, 0.005]))
def test_displacement_ends_at_its_goal_at_rest(displacement, duration, period):
    reference = JointJogReference(LIMITS, np.zeros(6))
    reference.command(0.0, JointJogCommand(0.0, ['elbow_joint'], displacements=[displacement],
                                           duration=duration))
    cap = abs(displacement) / duration
    points = run(reference, lambda t: None, duration + cap / 10.0 + 3 * period, period)
    final = points[-1][1]
    assert abs(final.q[2] - displacement) < REACHED and final.dq[2] == 0.0
    assert reference.finished(points[-1][0])
    assert max(abs(p.dq[2]) for _, p in points) <= cap * (1 + SLACK)
    # Not there before the cruise at the cap could take it (no time-out for a displacement).
    arrived = [t for t, p in points if abs(p.q[2] - displacement) < REACHED]
    assert arrived[0] >= duration - period


def test_displacement_past_a_limit_stops_at_it():
    reference = JointJogReference(LIMITS, np.zeros(6))
    reference.command(0.0, JointJogCommand(0.0, ['elbow_joint', 'wrist_2_joint'],
                                           displacements=[4.0, -0.2], duration=2.0))
    points = run(reference, lambda t: None, 3.0)
    final = points[-1][1]
    assert abs(final.q[2] - math.pi) < 1e-9 and abs(final.q[4] + 0.2) < REACHED
    assert reference.finished(3.0)


# -- hostile streams, and the interface ----------------------------------------------------


def test_flood_with_one_stamp_cannot_keep_the_joints_moving():
    parameters = JogParameters()
    reference = JointJogReference(LIMITS, np.zeros(6), parameters=parameters)
    rate, stamp = 10000.0, 0.0
    accepted = 0
    previous = reference.sample(0.0)
    last_sample = 0.0
    for k in range(int(rate)):
        t = k / rate
        command = JointJogCommand(stamp, NAMES, velocities=[0.5] * 6)
        if t - stamp <= parameters.timeout:
            reference.command(t, command)
            accepted += 1
        else:
            with pytest.raises(CommandRefused):
                reference.command(t, command)
        if t - last_sample >= DT - 1e-12:
            point = reference.sample(t)
            check_limits(reference, previous, point, t - last_sample)
            previous, last_sample = point, t
            if t >= stamp + parameters.timeout + 0.5 / 10.0 + DT:
                assert not point.dq.any() and reference.finished(t)
    assert reference.counts.accepted == accepted
    assert reference.counts.refused == {'stale': int(rate) - accepted}


def test_interface_finished_hold_stop():
    reference = JointJogReference(LIMITS, np.zeros(6), t=1.0)
    assert reference.finished(1.0) and reference.names == NAMES
    reference.command(1.0, JointJogCommand(1.0, ['elbow_joint'], velocities=[0.3]))
    assert not reference.finished(1.0)
    reference.sample(1.05)
    reference.stop(1.05)
    point = reference.sample(1.05 + 0.3 / 10.0 + DT)
    assert not point.dq.any() and reference.finished(1.1)
    q = np.linspace(-0.1, 0.1, 6)
    reference.hold(q)
    held = reference.sample(1.2)
    np.testing.assert_array_equal(held.q, q)
    assert not held.dq.any() and reference.finished(1.2)
    latest = reference.sample(1.3)
    for t in (1.2, 1.3, math.nan):
        assert reference.sample(t) is latest


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_deterministic_given_the_times(seed):
    def go():
        rng = np.random.default_rng(seed)
        reference = JointJogReference(LIMITS, rng.uniform(-1, 1, 6))
        t, out = 0.0, []
        for _ in range(60):
            t += float(rng.uniform(0.0, 0.02))
            if rng.uniform() < 0.5:
                try:
                    reference.command(t, JointJogCommand(
                        t - float(rng.uniform(-0.01, 0.05)), NAMES,
                        velocities=rng.uniform(-1, 1, 6)))
                except CommandRefused:
                    pass
            point = reference.sample(t)
            out.append(np.r_[point.q, point.dq, point.ddq])
        return np.array(out), reference.counts.as_dict()
    first, second = go(), go()
    np.testing.assert_array_equal(first[0], second[0])
    assert first[1] == second[1]
