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

"""Goal splines: endpoints, derivatives, continuity at replacement, speed limits."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.motion.trajectory import (
    CartesianReference,
    GoalSpline,
    left_jacobian_rate,
    QUINTIC_PEAK,
    SplineParameters,
)
import numpy as np
import pinocchio as pin
import pytest

PARAMS = SplineParameters(linear_speed=0.25, angular_speed=0.5, min_duration=0.5)


def random_pose(rng, scale=0.5):
    return pin.SE3(pin.exp3(rng.uniform(-2.0, 2.0, 3)), rng.uniform(-scale, scale, 3))


def numeric_derivatives(curve, t, h=1e-5):
    """Central differences of pose -> world twist, and of twist -> acceleration."""
    before, after = curve(t - h), curve(t + h)
    linear = (after.pose.translation - before.pose.translation) / (2 * h)
    angular = pin.log3(after.pose.rotation @ before.pose.rotation.T) / (2 * h)
    acceleration = (after.twist - before.twist) / (2 * h)
    return np.concatenate((linear, angular)), acceleration


def pose_distance(a, b):
    return (float(np.linalg.norm(a.translation - b.translation)),
            float(np.linalg.norm(pin.log3(a.rotation @ b.rotation.T))))


def test_endpoints_and_rest():
    rng = np.random.default_rng(0)
    start, goal = random_pose(rng), random_pose(rng)
    spline = GoalSpline(1.0, start, np.zeros(6), np.zeros(6), goal, PARAMS)
    first = spline.evaluate(1.0)
    assert pose_distance(first.pose, start) < (1e-12, 1e-12)
    assert np.allclose(first.twist, 0) and np.allclose(first.acceleration, 0)
    end = spline.evaluate(spline.t_end - 1e-9)
    assert max(pose_distance(end.pose, goal)) < 1e-9
    assert np.allclose(end.twist, 0, atol=1e-6)
    after = spline.evaluate(spline.t_end + 3.0)
    assert max(pose_distance(after.pose, goal)) < 1e-12
    assert not np.any(after.twist) and not np.any(after.acceleration)
    assert spline.finished(spline.t_end) and not spline.finished(spline.t_end - 0.1)


def test_rest_to_rest_rotation_is_the_geodesic():
    rng = np.random.default_rng(1)
    start, goal = random_pose(rng), random_pose(rng)
    spline = GoalSpline(0.0, start, np.zeros(6), np.zeros(6), goal, PARAMS)
    axis = pin.log3(goal.rotation @ start.rotation.T)
    for t in np.linspace(0.1, spline.duration - 0.1, 7):
        r = pin.log3(spline.evaluate(t).pose.rotation @ start.rotation.T)
        assert np.linalg.norm(np.cross(r, axis)) < 1e-9 * max(1.0, np.linalg.norm(axis))


def test_left_jacobian_rate_matches_finite_differences():
    rng = np.random.default_rng(2)
    h = 1e-6
    for scale in (1e-5, 1e-2, 1.0, 2.5):
        r = rng.normal(size=3)
        r *= scale / np.linalg.norm(r)
        dr = rng.normal(size=3)
        numeric = (pin.Jexp3(-(r + h * dr)) - pin.Jexp3(-(r - h * dr))) @ dr / (2 * h)
        assert np.allclose(left_jacobian_rate(r, dr), numeric, atol=1e-7), scale


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), moving=st.booleans())
def test_twist_and_acceleration_are_derivatives(seed, moving):
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(-0.1, 0.1, 6) if moving else np.zeros(6)
    a0 = rng.uniform(-0.3, 0.3, 6) if moving else np.zeros(6)
    spline = GoalSpline(0.0, random_pose(rng), v0, a0, random_pose(rng), PARAMS)
    for t in np.linspace(0.05, spline.duration - 0.05, 9):
        point = spline.evaluate(t)
        twist, acceleration = numeric_derivatives(spline.evaluate, t)
        assert np.allclose(point.twist, twist, atol=1e-6)
        assert np.allclose(point.acceleration, acceleration, atol=1e-5)


def test_duration_from_speeds_and_minimum():
    start = pin.SE3.Identity()
    far = pin.SE3(np.eye(3), np.array([0.6, 0.0, -0.3]))
    spline = GoalSpline(0.0, start, np.zeros(6), np.zeros(6), far, PARAMS)
    distance = float(np.linalg.norm(far.translation))
    assert spline.duration == pytest.approx(QUINTIC_PEAK * distance / PARAMS.linear_speed)
    turned = pin.SE3(pin.utils.rotate('y', 2.0), np.zeros(3))
    spline = GoalSpline(0.0, start, np.zeros(6), np.zeros(6), turned, PARAMS)
    assert spline.duration == pytest.approx(QUINTIC_PEAK * 2.0 / PARAMS.angular_speed)
    near = pin.SE3(np.eye(3), np.array([0.001, 0.0, 0.0]))
    spline = GoalSpline(0.0, start, np.zeros(6), np.zeros(6), near, PARAMS)
    assert spline.duration == PARAMS.min_duration


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_speeds_respected_also_when_starting_in_motion(seed):
    rng = np.random.default_rng(seed)
    v0 = np.concatenate((rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)))
    v0[:3] *= 0.9 * PARAMS.linear_speed / np.linalg.norm(v0[:3])
    v0[3:] *= 0.9 * PARAMS.angular_speed / np.linalg.norm(v0[3:])
    spline = GoalSpline(0.0, random_pose(rng), v0, np.zeros(6), random_pose(rng), PARAMS)
    times = np.linspace(0.0, spline.duration, 400)
    speeds = np.array([spline.evaluate(t).twist for t in times])
    assert np.max(np.linalg.norm(speeds[:, :3], axis=1)) <= PARAMS.linear_speed * 1.01
    assert np.max(np.linalg.norm(speeds[:, 3:], axis=1)) <= PARAMS.angular_speed * 1.01


def test_replacement_mid_motion_is_continuous():
    rng = np.random.default_rng(5)
    start = random_pose(rng)
    reference = CartesianReference(start, PARAMS, t=0.0)
    assert reference.goal is None and reference.finished(0.0)
    first = reference.set_goal(0.0, random_pose(rng))
    t_switch = 0.4 * first.duration
    before = reference.sample(t_switch)
    assert np.linalg.norm(before.twist) > 1e-3  # genuinely moving at the switch
    second_goal = random_pose(rng)
    second = reference.set_goal(t_switch, second_goal)
    after = reference.sample(t_switch)
    assert max(pose_distance(before.pose, after.pose)) < 1e-12
    assert np.allclose(before.twist, after.twist, atol=1e-12)
    assert np.allclose(before.acceleration, after.acceleration, atol=1e-12)
    # Just around the switch, the old and the new curves agree to first order.
    dt = 1e-4
    old_next = first.evaluate(t_switch + dt)
    new_next = second.evaluate(t_switch + dt)
    assert max(pose_distance(old_next.pose, new_next.pose)) < 1e-6
    assert np.allclose(old_next.twist, new_next.twist, atol=1e-3)
    end = reference.sample(second.t_end)
    assert max(pose_distance(end.pose, second_goal)) < 1e-12
    assert reference.goal is second.goal


def test_hold_and_parameters():
    pose = pin.SE3(np.eye(3), np.array([0.1, 0.2, 0.3]))
    reference = CartesianReference(pose)
    held = reference.sample(5.0)
    assert np.allclose(held.pose.translation, pose.translation) and not np.any(held.twist)
    reference.set_goal(0.0, pin.SE3.Identity())
    reference.hold(pose)
    assert reference.goal is None
    for bad in ({'linear_speed': 0.0}, {'angular_speed': -1.0}, {'min_duration': math.nan},
                {'linear_speed': 'fast'}):
        with pytest.raises(InvalidParameterError, match=next(iter(bad))):
            SplineParameters(**bad)
