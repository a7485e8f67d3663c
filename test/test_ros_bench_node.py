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

"""bench-node's helpers that need rclpy: SIGTERM cleanup, the plans decoded after a run."""

import os
import signal
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from joint_limits_qp.ros import bench_node  # noqa: E402, I100 (after the importorskip)
from rclpy.serialization import serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402


def test_sigterm_ends_a_run_through_its_finally_blocks():
    # A killed bench must stop what it launched: SIGTERM raises as Ctrl-C does.
    previous = signal.getsignal(signal.SIGTERM)
    cleaned = []
    try:
        bench_node._interrupt_on_sigterm()
        with pytest.raises(KeyboardInterrupt):
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5.0)      # interrupted by the handler at once
            finally:
                cleaned.append(True)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert cleaned == [True]


def test_the_plans_kept_as_bytes_are_decoded_after_the_run():
    msg = JointTrajectory()
    msg.joint_names = ['a', 'b']
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    point = JointTrajectoryPoint()
    point.positions, point.velocities = [0.1, 0.2], [0.0, -1.5]
    point.time_from_start.nanosec = 2_000_000
    msg.points = [point]
    (decoded,) = bench_node.decode_plans([serialize_message(msg)])
    assert list(decoded.joint_names) == ['a', 'b'] and decoded.header.stamp.nanosec == 345
    assert list(decoded.points[0].velocities) == [0.0, -1.5]
    assert bench_node.decode_plans([]) == []


def test_the_status_timeline_collapses_repeats_and_is_relative_to_the_start():
    statuses = [(9.0, 'holding'), (10.0, 'tracking'), (10.5, 'tracking'), (12.25, 'reached')]
    assert bench_node.status_timeline(statuses, 10.0) == [
        [-1.0, 'holding'], [0.0, 'tracking'], [2.25, 'reached']]
