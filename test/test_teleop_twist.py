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

"""Twist teleoperation: command checks, bounded ramps, timeouts, exact poses, hostile streams."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError, InvalidStateError
from joint_limits_qp.motion.trajectory import GoalSpline, SplineParameters, TrajectoryPoint
from joint_limits_qp.teleop import CommandRefused, REASONS
from joint_limits_qp.teleop.twist import (
    TwistCommand,
    TwistParameters,
    TwistReference,
)
import numpy as np
import pinocchio as pin
import pytest

DT = 0.002
#: Relative slack of the bounds checks (rounding only).
SLACK = 1e-9


def random_pose(rng, scale=0.5):
    return pin.SE3(pin.exp3(rng.uniform(-2.0, 2.0, 3)), rng.uniform(-scale, scale, 3))


def unit(rng):
    x = rng.normal(size=3)
    return x / np.linalg.norm(x)


def rotation_distance(a, b):
    return float(np.linalg.norm(pin.log3(a @ b.T)))


def pose_distance(a, b):
    return (float(np.linalg.norm(a.translation - b.translation)),
            rotation_distance(a.rotation, b.rotation))


def same_pose(a, b):
    return np.array_equal(a.homogeneous, b.homogeneous)


def speeds(twist):
    return float(np.linalg.norm(twist[:3])), float(np.linalg.norm(twist[3:]))


def check_bounds(parameters, previous, point, h):
    """The acceleration within its bounds and equal to the twist's mean change over ``h``."""
    linear, angular = speeds(point.acceleration)
    assert linear <= parameters.max_linear_acceleration * (1 + SLACK)
    assert angular <= parameters.max_angular_acceleration * (1 + SLACK)
    np.testing.assert_allclose(previous.twist + point.acceleration * h, point.twist,
                               rtol=0, atol=1e-12)
    rotation = point.pose.rotation
    assert np.abs(rotation.T @ rotation - np.eye(3)).max() < 1e-12


# -- the command and the parameters --------------------------------------------------------


@pytest.mark.parametrize('linear, angular, frame, reason', [
    ([math.nan, 0, 0], [0, 0, 0], 'base', 'not_finite'),
    ([0, 0, 0], [0, math.inf, 0], 'base', 'not_finite'),
    ([0, 0], [0, 0, 0], 'base', 'shape'),
    ([[0], [0], [0]], [0, 0, 0], 'base', 'shape'),
    ([0, 0, 0], 'abc', 'base', 'type'),
    ([0, 0, 0], [0, 0, 0], 'world', 'frame'),
    ([0, 0, 0], [0, 0, 0], None, 'frame'),
])
def test_command_values_refused_with_a_reason(linear, angular, frame, reason):
    with pytest.raises(CommandRefused) as caught:
        TwistCommand(0.0, linear, angular, frame)
    assert caught.value.reason == reason
    assert reason in REASONS
    assert isinstance(caught.value, InvalidStateError)


@pytest.mark.parametrize('stamp, reason', [(math.nan, 'not_finite'), (math.inf, 'not_finite'),
                                           ('now', 'type'), (None, 'type')])
def test_command_stamp_refused(stamp, reason):
    with pytest.raises(CommandRefused) as caught:
        TwistCommand(stamp, [0, 0, 0], [0, 0, 0])
    assert caught.value.reason == reason


def test_too_fast_named_with_the_maximum():
    parameters = TwistParameters(max_linear_speed=0.5, max_angular_speed=1.0)
    with pytest.raises(CommandRefused, match=r'^twist linear speed 1e\+300 m/s above '
                       r'twist\.max_linear_speed 0\.5 m/s$') as caught:
        TwistCommand.create(0.0, [1e300, 0, 0], [0, 0, 0], parameters=parameters)
    assert caught.value.reason == 'too_fast'
    # No overflow to inf: the norm of (1e300, 1e300, 0) is still a number.
    with pytest.raises(CommandRefused, match=r'linear speed 1\.41421e\+300 m/s'):
        TwistCommand.create(0.0, [1e300, 1e300, 0], [0, 0, 0], parameters=parameters)
    with pytest.raises(CommandRefused, match=r'^twist angular speed 2 rad/s above '
                       r'twist\.max_angular_speed 1 rad/s$'):
        TwistCommand.create(0.0, [0, 0, 0], [0, 0, -2.0], 'tool', parameters)
    # At the maximum is allowed, and without parameters speeds are not checked.
    TwistCommand.create(0.0, [0.3, 0.4, 0], [0, 0, 1.0], parameters=parameters)
    assert TwistCommand.create(0.0, [5, 0, 0], [0, 0, 0]).linear_speed == 5.0
    command = TwistCommand(0.0, [1, 2, 3], [0, 0, 0])
    with pytest.raises(ValueError):
        command.linear[0] = 7.0      # the command's arrays are read-only


@pytest.mark.parametrize('name', ['max_linear_speed', 'max_angular_speed', 'timeout',
                                  'max_linear_acceleration', 'max_angular_acceleration'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, math.inf, 'fast'])
def test_parameters_validated(name, value):
    with pytest.raises(InvalidParameterError, match=f'twist.{name}'):
        TwistParameters(**{name: value})


def test_stamp_tolerance_may_be_zero_not_negative():
    assert TwistParameters(stamp_tolerance=0.0).stamp_tolerance == 0.0
    with pytest.raises(InvalidParameterError, match='twist.stamp_tolerance'):
        TwistParameters(stamp_tolerance=-0.1)


def test_reference_arguments_validated():
    bad_rotation = pin.SE3(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    nan_pose = pin.SE3(np.eye(3), np.array([math.nan, 0, 0]))
    for pose in (bad_rotation, nan_pose, 'pose'):
        with pytest.raises(InvalidParameterError):
            TwistReference(pose)
    with pytest.raises(InvalidParameterError, match='start time'):
        TwistReference(pin.SE3.Identity(), t=math.nan)
    with pytest.raises(InvalidParameterError):
        TwistReference(pin.SE3.Identity(), SplineParameters())
    reference = TwistReference(pin.SE3.Identity())
    with pytest.raises(InvalidStateError):
        reference.hold(nan_pose)
    with pytest.raises(InvalidStateError, match='twist'):
        reference.take_over(0.0, TrajectoryPoint(pin.SE3.Identity(), np.zeros(5), np.zeros(6)))
    with pytest.raises(InvalidStateError, match='acceleration'):
        reference.take_over(0.0, TrajectoryPoint(pin.SE3.Identity(), np.zeros(6),
                                                 np.full(6, math.nan)))


# -- the ramps -----------------------------------------------------------------------------


def stream(reference, commands, t_end, period=DT, command_period=0.01):
    """Sample every ``period`` from the reference's time to ``t_end``, commanding first.

    ``commands(t)`` gives a command or ``None``; it is asked every ``command_period``.
    Returns ``[(t, point)]``.
    """
    t0 = reference.t
    points = []
    next_command = t0
    for k in range(int(round((t_end - t0) / period)) + 1):
        t = t0 + k * period
        if t >= next_command - 1e-12:
            command = commands(t)
            if command is not None:
                reference.command(t, command)
            next_command += command_period
        points.append((t, reference.sample(t)))
    return points


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       acceleration=st.floats(0.2, 5.0),
       period=st.sampled_from([0.001, 0.002, 0.004, 0.008]))
def test_step_of_a_quarter_metre_per_second_is_a_ramp(seed, acceleration, period):
    rng = np.random.default_rng(seed)
    parameters = TwistParameters(max_linear_acceleration=acceleration)
    reference = TwistReference(random_pose(rng), parameters)
    direction = unit(rng)
    speed = 0.25
    points = stream(reference, lambda t: TwistCommand(t, speed * direction, np.zeros(3)),
                    t_end=speed / acceleration + 3 * period, period=period)
    ramp = speed / acceleration
    # Not an impulse: after one period, at most a * period.
    first = speeds(points[1][1].twist)[0]
    assert first <= acceleration * period * (1 + SLACK)
    assert first >= min(speed, acceleration * period) * (1 - SLACK)
    reached = [t for t, point in points if speeds(point.twist)[0] >= 0.95 * speed]
    assert reached and reached[0] <= ramp + period + 1e-9
    # The speed never falls during the ramp, and never exceeds the command.
    linear = [speeds(point.twist)[0] for _, point in points]
    assert all(b >= a - 1e-12 for a, b in zip(linear, linear[1:], strict=False))
    assert max(linear) <= speed * (1 + SLACK)
    for (t0, before), (t1, after) in zip(points, points[1:], strict=False):
        check_bounds(parameters, before, after, t1 - t0)
        np.testing.assert_allclose(np.cross(after.twist[:3], direction), 0.0, atol=1e-12)


def command_strategy():
    """A command: offsets of its stamp and arrival, speeds as fractions, frame."""
    return st.tuples(
        st.floats(0.0, 0.03),                       # gap before it arrives, s
        st.floats(-0.02, 0.12),                     # age of its stamp at arrival (some stale)
        st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
        st.sampled_from(['base', 'tool']),
        st.integers(0, 5),                          # samples until the next command
    )


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), events=st.lists(command_strategy(), max_size=40),
       acceleration=st.tuples(st.floats(0.1, 10.0), st.floats(0.1, 10.0)))
def test_any_command_sequence_keeps_the_acceleration_bounds(seed, events, acceleration):
    rng = np.random.default_rng(seed)
    parameters = TwistParameters(max_linear_acceleration=acceleration[0],
                                 max_angular_acceleration=acceleration[1])
    reference = TwistReference(random_pose(rng), parameters)
    previous = reference.sample(0.0)
    t = 0.0
    accepted = refused = 0
    for gap, age, fractions, frame, samples in events:
        t += gap
        linear = np.array(fractions[:3]) * parameters.max_linear_speed / math.sqrt(3)
        angular = np.array(fractions[3:]) * parameters.max_angular_speed / math.sqrt(3)
        try:
            reference.command(t, TwistCommand(t - age, linear, angular, frame))
            accepted += 1
        except CommandRefused as error:
            assert error.reason in ('stamp_backward', 'stale', 'future')
            refused += 1
        previous = reference.sample(t)
        for _ in range(samples + 1):
            t_next = t + float(rng.uniform(1e-4, 0.02))
            point = reference.sample(t_next)
            check_bounds(parameters, previous, point, t_next - t)
            linear_speed, angular_speed = speeds(point.twist)
            assert linear_speed <= parameters.max_linear_speed * (1 + SLACK)
            assert angular_speed <= parameters.max_angular_speed * (1 + SLACK)
            previous, t = point, t_next
    assert reference.counts.accepted == accepted
    assert reference.counts.total_refused == refused


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), speed=st.floats(0.01, 1.0),
       acceleration=st.floats(0.2, 5.0), timeout=st.floats(0.02, 0.5),
       stop_at=st.floats(0.0, 1.0), tool=st.booleans())
def test_a_stream_that_stops_ends_at_rest_in_time(seed, speed, acceleration, timeout, stop_at,
                                                   tool):
    rng = np.random.default_rng(seed)
    parameters = TwistParameters(max_linear_speed=1.5, max_angular_speed=1.5, timeout=timeout,
                                 max_linear_acceleration=acceleration,
                                 max_angular_acceleration=acceleration)
    reference = TwistReference(random_pose(rng), parameters)
    linear, angular = speed * unit(rng), speed * unit(rng)
    frame = 'tool' if tool else 'base'
    command_period = min(0.01, timeout / 2)
    last = []

    def commands(t):
        if t > stop_at:
            return None
        last.append(t)
        return TwistCommand(t, linear, angular, frame)

    rest_by = stop_at + command_period + timeout + speed / acceleration + DT
    points = stream(reference, commands, rest_by + 0.05, command_period=command_period)
    stale_at = last[-1] + timeout
    for t, point in points:
        if t >= stale_at + speed / acceleration + DT:
            assert not point.twist.any(), f'moving at {t} s, stale at {stale_at} s'
            assert reference.finished(t)
        elif last[0] + speed / acceleration + DT <= t < stale_at:
            # Not stopped early: the command's speeds until it goes stale. (In the tool frame
            # the linear part turns with the tool and catches up later: see the body
            # exponential's test.)
            np.testing.assert_allclose(speeds(point.twist)[tool:], (speed, speed)[tool:],
                                       rtol=1e-9)


# -- the pose integrates the twist ---------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), period=st.floats(0.0005, 0.05))
def test_constant_twist_pose_is_the_exponential_of_the_integrated_twist(seed, period):
    rng = np.random.default_rng(seed)
    parameters = TwistParameters(timeout=10.0)
    start = random_pose(rng)
    reference = TwistReference(start, parameters)
    v = 0.4 * unit(rng)
    w = 0.9 * unit(rng)
    reference.command(0.0, TwistCommand(0.0, v, w))
    ramp_v = 0.4 / parameters.max_linear_acceleration
    ramp_w = 0.9 / parameters.max_angular_acceleration
    t = 0.0
    while t < 2.0:
        t = min(t + period * float(rng.uniform(0.5, 1.5)), 2.0)
        point = reference.sample(t)
        # From rest, each part ramps along its own axis: the integrated twist is
        # v (t - T_v / 2) and w (t - T_w / 2) once ramped, and a t^2 / 2 during the ramp.
        distance_v = 0.5 * parameters.max_linear_acceleration * t * t if t < ramp_v else (
            0.4 * (t - 0.5 * ramp_v))
        angle = 0.5 * parameters.max_angular_acceleration * t * t if t < ramp_w else (
            0.9 * (t - 0.5 * ramp_w))
        expected = pin.SE3(pin.exp3(w / 0.9 * angle) @ start.rotation,
                           start.translation + v / 0.4 * distance_v)
        assert pose_distance(point.pose, expected) < (1e-12, 1e-12)
    # Once ramped, a constant world-aligned twist over s: exp3(w s) R and p + v s.
    first = reference.sample(2.0).pose
    later = reference.sample(3.5).pose
    expected = pin.SE3(pin.exp3(w * 1.5) @ first.rotation, first.translation + v * 1.5)
    assert pose_distance(later, expected) < (1e-12, 1e-12)


def test_tool_frame_twist_follows_the_body_exponential():
    """A constant tool-frame twist: the pose follows ``M1 exp6(nu_b s)``, to one period's lag.

    The command is rotated with the reference's rotation at the start of each interval, so the
    linear velocity turns one interval late: at most ``|w| |v| dt`` per second of motion.
    """
    rng = np.random.default_rng(7)
    v_b, w_b = np.array([0.2, 0.0, 0.05]), np.array([0.0, 0.0, 0.8])
    errors = []
    for period in (0.004, 0.002, 0.001):
        reference = TwistReference(random_pose(rng), TwistParameters(timeout=10.0))
        reference.command(0.0, TwistCommand(0.0, v_b, w_b, 'tool'))
        steps = int(round(1.0 / period))
        for k in range(1, steps + 1):
            reference.sample(k * period)
        first = reference.sample(1.0)
        R1 = first.pose.rotation
        np.testing.assert_allclose(R1.T @ first.twist[3:], w_b, atol=1e-12)
        # The linear part turns with the tool one interval late, at |w| |v| dt.
        np.testing.assert_allclose(R1.T @ first.twist[:3], v_b,
                                   atol=np.linalg.norm(w_b) * np.linalg.norm(v_b) * period)
        duration = 2.0
        for k in range(1, int(round(duration / period)) + 1):
            point = reference.sample(1.0 + k * period)
        expected = first.pose * pin.exp6(pin.Motion(v_b, w_b) * duration)
        error = pose_distance(point.pose, expected)
        bound = np.linalg.norm(w_b) * np.linalg.norm(v_b) * period * duration
        assert error[0] <= bound and error[1] < 1e-9
        errors.append(error[0])
    # The lag is first order in the period: halving it halves the error.
    assert errors[1] < 0.6 * errors[0] and errors[2] < 0.6 * errors[1]


def test_ramp_between_non_parallel_angular_velocities_is_fourth_order():
    parameters = TwistParameters(max_angular_speed=3.0, max_angular_acceleration=2.0,
                                 timeout=10.0)
    w0, w1 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    alpha = (w1 - w0) / np.linalg.norm(w1 - w0) * parameters.max_angular_acceleration
    for h in (0.3, 0.15):
        reference = TwistReference(pin.SE3.Identity(), parameters)
        reference.take_over(0.0, TrajectoryPoint(pin.SE3.Identity(), np.r_[0, 0, 0, w0],
                                                 np.zeros(6)))
        reference.command(0.0, TwistCommand(0.0, np.zeros(3), w1))
        rotation = reference.sample(h).pose.rotation       # one interval, inside the ramp
        fine = np.eye(3)
        n = 4000
        for k in range(n):
            fine = pin.exp3((w0 + alpha * (k + 0.5) * h / n) * h / n) @ fine
        error = rotation_distance(rotation, fine)
        # Without the commutator term the error would be |w0 x alpha| h^3 / 12.
        assert error < 0.05 * np.linalg.norm(np.cross(w0, alpha)) * h**3 / 12


def test_base_frame_result_does_not_depend_on_the_sampling():
    rng = np.random.default_rng(3)
    start = random_pose(rng)
    parameters = TwistParameters(timeout=0.3)
    commands = [(0.0, 0.3 * unit(rng), 0.5 * unit(rng)), (0.4, 0.2 * unit(rng), np.zeros(3))]
    results = []
    for period in (0.002, 0.0005, 0.0137):
        reference = TwistReference(start, parameters)
        pending = list(commands)
        t = 0.0
        while t < 1.2:
            if pending and pending[0][0] <= t:
                stamp, v, w = pending.pop(0)
                reference.command(stamp, TwistCommand(stamp, v, w))
            t = min(t + period, 1.2)
            if pending and t > pending[0][0]:
                t = pending[0][0]
            reference.sample(t)
        results.append(reference.sample(1.2))
    for other in results[1:]:
        assert pose_distance(other.pose, results[0].pose) < (1e-12, 1e-12)
        np.testing.assert_allclose(other.twist, results[0].twist, atol=1e-12)


# -- hostile input -------------------------------------------------------------------------


def test_hostile_commands_refused_with_reasons_and_counted():
    parameters = TwistParameters()
    reference = TwistReference(pin.SE3.Identity(), parameters)
    twin = TwistReference(pin.SE3.Identity(), parameters)
    good = TwistCommand(1.0, [0.1, 0, 0], [0, 0, 0])
    for r in (reference, twin):
        r.command(1.0, good)
    cases = [
        (1.01, TwistCommand(0.99, [0.1, 0, 0], [0, 0, 0]), 'stamp_backward',
         r'stamp 0\.99 s is before the last accepted one \(1 s\)'),
        (1.5, TwistCommand(1.2, [0.1, 0, 0], [0, 0, 0]), 'stale', r'0\.3 s old'),
        (1.02, TwistCommand(2.0, [0.1, 0, 0], [0, 0, 0]), 'future', r'ahead'),
        (1.02, TwistCommand(1.02, [1e300, 0, 0], [0, 0, 0]), 'too_fast', r'1e\+300 m/s'),
        (math.nan, TwistCommand(1.02, [0.1, 0, 0], [0, 0, 0]), 'not_finite', 'time'),
        (1.02, {'linear': [0, 0, 0]}, 'type', 'TwistCommand'),
    ]
    for t, command, reason, message in cases:
        with pytest.raises(CommandRefused, match=message) as caught:
            reference.command(t, command)
        assert caught.value.reason == reason
    with pytest.raises(CommandRefused) as caught:
        reference.command(1.02, TwistCommand(1.02, [0.1, 0, 0], [0, 0, 0]),
                          tool_pose=pin.SE3(np.eye(3), np.array([0, math.nan, 0])))
    assert caught.value.reason == 'tool_pose'
    assert reference.counts.accepted == 1
    assert reference.counts.refused == {'stamp_backward': 1, 'stale': 1, 'future': 1,
                                        'too_fast': 1, 'not_finite': 1, 'type': 1,
                                        'tool_pose': 1}
    # The refusals changed nothing (they advanced the reference at most to their time).
    for t in (1.05, 1.2, 1.4):
        a, b = reference.sample(t), twin.sample(t)
        assert same_pose(a.pose, b.pose)
        np.testing.assert_array_equal(a.twist, b.twist)
    # A command built from hostile values is refused before it reaches the reference; its
    # refusal can still be counted.
    try:
        TwistCommand(1.5, [math.nan, 0, 0], [0, 0, 0])
    except CommandRefused as error:
        reference.counts.refuse(error)
    assert reference.counts.refused['not_finite'] == 2
    assert reference.counts.as_dict()['accepted'] == 1


def test_flood_with_one_stamp_cannot_keep_the_reference_moving():
    parameters = TwistParameters(max_linear_acceleration=2.0)
    reference = TwistReference(pin.SE3.Identity(), parameters)
    speed, stamp, rate = 0.25, 0.0, 10000.0
    expected_accepted = 0
    previous = reference.sample(0.0)
    last_sample = 0.0
    for k in range(int(rate)):            # one second of 10 kHz commands, one stamp
        t = k / rate
        command = TwistCommand(stamp, [speed, 0, 0], [0, 0, 0])
        if t - stamp <= parameters.timeout:
            expected_accepted += 1
            reference.command(t, command)
        else:
            with pytest.raises(CommandRefused, match='old'):
                reference.command(t, command)
        if t - last_sample >= DT - 1e-12:
            point = reference.sample(t)
            check_bounds(parameters, previous, point, t - last_sample)
            previous, last_sample = point, t
            if t >= stamp + parameters.timeout + speed / 2.0 + DT:
                assert not point.twist.any() and reference.finished(t)
    assert reference.counts.accepted == expected_accepted
    assert reference.counts.refused == {'stale': int(rate) - expected_accepted}


def test_alternating_frames_keep_the_bounds():
    rng = np.random.default_rng(11)
    parameters = TwistParameters()
    reference = TwistReference(random_pose(rng), parameters)
    v, w = 0.3 * unit(rng), 0.6 * unit(rng)
    previous = reference.sample(0.0)
    for k in range(1, 1001):
        t = k * DT / 2
        reference.command(t, TwistCommand(t, v, w, 'tool' if k % 2 else 'base'))
        if k % 2 == 0:
            point = reference.sample(t)
            check_bounds(parameters, previous, point, DT)
            previous = point
    assert reference.counts.accepted == 1000 and not reference.counts.refused


def test_tool_frame_command_is_rotated_with_the_reference_rotation():
    rng = np.random.default_rng(5)
    pose = random_pose(rng)
    parameters = TwistParameters(timeout=10.0)
    reference = TwistReference(pose, parameters)
    reference.command(0.0, TwistCommand(0.0, [0.2, 0, 0], [0, 0, 0], 'tool'))
    point = reference.sample(1.0)
    np.testing.assert_allclose(point.twist[:3], 0.2 * pose.rotation[:, 0], atol=1e-12)
    np.testing.assert_allclose(point.pose.rotation, pose.rotation, atol=1e-12)


def test_time_going_backwards_in_sample_changes_nothing():
    reference = TwistReference(pin.SE3.Identity(), TwistParameters(timeout=1.0))
    reference.command(0.0, TwistCommand(0.0, [0.2, 0, 0], [0, 0, 0.3]))
    latest = reference.sample(0.5)
    for t in (0.4, 0.5, math.nan, -1e300):
        assert reference.sample(t) is latest
    # A command at a time before the reference's applies from the reference's time.
    reference.command(0.45, TwistCommand(0.45, [0, 0, 0], [0, 0, 0]))
    assert reference.t == 0.5 and reference.expiry == 0.45 + 1.0
    # Its stamp counts from when it was sent: a stamp older than the arrival shortens it.
    reference.command(0.6, TwistCommand(0.52, [0, 0, 0], [0, 0, 0]))
    assert reference.expiry == 0.52 + 1.0


# -- continuity, holding, the interface ----------------------------------------------------


def test_take_over_from_a_goal_spline_is_continuous():
    rng = np.random.default_rng(2)
    parameters = TwistParameters()
    spline = GoalSpline(0.0, random_pose(rng), np.zeros(6), np.zeros(6), random_pose(rng),
                        SplineParameters(linear_speed=0.25, angular_speed=0.5))
    t = 0.4 * spline.duration
    point = spline.evaluate(t)
    reference = TwistReference(pin.SE3.Identity(), parameters)
    reference.take_over(t, point)
    at_switch = reference.sample(t)
    assert same_pose(at_switch.pose, point.pose)
    np.testing.assert_array_equal(at_switch.twist, point.twist)
    np.testing.assert_array_equal(at_switch.acceleration, point.acceleration)
    # The stream's command; the twist moves to it within the bounds, the pose continuously.
    linear, angular = np.array([0.0, 0.1, 0.0]), np.array([0.0, 0.0, -0.2])
    ramp = max(np.linalg.norm(point.twist[:3] - linear) / parameters.max_linear_acceleration,
               np.linalg.norm(point.twist[3:] - angular) / parameters.max_angular_acceleration)
    points = stream(reference, lambda now: TwistCommand(now, linear, angular),
                    t + ramp + 2 * DT)
    previous = at_switch
    for _, sample in points[1:]:
        check_bounds(parameters, previous, sample, DT)
        linear_step, angular_step = pose_distance(sample.pose, previous.pose)
        assert linear_step <= (speeds(previous.twist)[0] + parameters.max_linear_acceleration
                               * DT) * DT * (1 + SLACK)
        assert angular_step <= (speeds(previous.twist)[1] + parameters.max_angular_acceleration
                                * DT) * DT * (1 + SLACK)
        previous = sample
    # The command is reached as soon as the bounds allow, not sooner.
    reached = [now for now, sample in points
               if np.array_equal(sample.twist, np.r_[linear, angular])]
    assert reached and t + ramp - 1e-9 <= reached[0] <= t + ramp + DT


def test_interface_goal_finished_hold_restart():
    rng = np.random.default_rng(9)
    pose = random_pose(rng)
    reference = TwistReference(pose, TwistParameters(), t=1.0)
    assert reference.goal is None and reference.finished(1.0)
    assert same_pose(reference.sample(1.0).pose, pose)
    reference.command(1.0, TwistCommand(1.0, [0.1, 0, 0], [0, 0, 0]))
    assert not reference.finished(1.0)
    reference.sample(1.05)
    assert not reference.finished(1.05)
    other = random_pose(rng)
    reference.hold(other)
    held = reference.sample(1.06)
    assert reference.finished(1.06) and not held.twist.any()
    assert same_pose(held.pose, other)
    # A zero command is no motion.
    reference.command(1.07, TwistCommand(1.07, [0, 0, 0], [0, 0, 0]))
    assert reference.finished(1.07)
    reference.restart(1.1, pose, np.r_[0.1, 0, 0, 0, 0, 0])
    moving = reference.sample(1.1)
    np.testing.assert_array_equal(moving.twist, [0.1, 0, 0, 0, 0, 0])
    assert not reference.finished(1.1)
    # stop() drops the command and the twist ramps to rest.
    reference.command(1.1, TwistCommand(1.1, [0.1, 0, 0], [0, 0, 0]))
    reference.stop(1.1)
    assert not reference.sample(1.1 + 0.1 / 1.0 + DT).twist.any()


def test_tool_pose_restarts_an_idle_reference_only():
    rng = np.random.default_rng(4)
    reference = TwistReference(random_pose(rng), TwistParameters())
    measured = random_pose(rng)
    command = TwistCommand(0.0, [0.1, 0, 0], [0, 0, 0])
    reference.command(0.0, command, tool_pose=measured)
    assert same_pose(reference.sample(0.0).pose, measured)
    before = reference.sample(0.05)
    assert before.twist.any()
    elsewhere = random_pose(rng)
    reference.command(0.05, TwistCommand(0.05, [0.1, 0, 0], [0, 0, 0]), tool_pose=elsewhere)
    # Moving: the pose stays continuous, the measured pose is ignored.
    assert same_pose(reference.sample(0.05).pose, before.pose)


def test_set_parameters_drops_a_command_now_too_fast():
    reference = TwistReference(pin.SE3.Identity(), TwistParameters())
    reference.command(0.0, TwistCommand(0.0, [0.4, 0, 0], [0, 0, 0]))
    reference.set_parameters(TwistParameters(max_linear_speed=0.3))
    assert reference.finished(0.0)
    with pytest.raises(InvalidParameterError):
        reference.set_parameters(SplineParameters())


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_deterministic_given_the_times(seed):
    def run():
        rng = np.random.default_rng(seed)
        reference = TwistReference(random_pose(rng), TwistParameters())
        t, out = 0.0, []
        for _ in range(60):
            t += float(rng.uniform(0.0, 0.02))
            if rng.uniform() < 0.5:
                try:
                    reference.command(t, TwistCommand(t - float(rng.uniform(-0.01, 0.05)),
                                                      0.2 * unit(rng), 0.5 * unit(rng),
                                                      'tool' if rng.uniform() < 0.5 else 'base'))
                except CommandRefused:
                    pass
            point = reference.sample(t)
            out.append(np.r_[point.pose.homogeneous.ravel(), point.twist, point.acceleration])
        return np.array(out), reference.counts.as_dict()
    first, second = run(), run()
    np.testing.assert_array_equal(first[0], second[0])
    assert first[1] == second[1]
