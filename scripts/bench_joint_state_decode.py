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

"""A UR5e joint state's CDR bytes to a sample: rclpy's path against the raw decoder.

    python scripts/bench_joint_state_decode.py [--calls 20000]

(in a shell with ROS 2 Jazzy sourced and the package importable). One 6-joint JointState is
serialised once with rclpy; then, in one run, each path turns those bytes into a
``JointStateSample`` ``--calls`` times (after 1,000 warm-up calls): rclpy's
``deserialize_message`` plus ``joint_state_from_msg`` (what the controller does with
``raw_joint_states: false``; in the node rclpy's executor deserialises), the deserialisation
alone, and ``JointStateDecoder.decode`` (``raw_joint_states: true``). Prints p50 and p99 of
``time.perf_counter_ns`` per call, us.
"""

import argparse
import time

from joint_limits_qp.bag.layouts import JointStateDecoder
from joint_limits_qp.interfaces.messages import joint_state_from_msg
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

NAMES = ['elbow_joint', 'shoulder_lift_joint', 'shoulder_pan_joint', 'wrist_1_joint',
         'wrist_2_joint', 'wrist_3_joint']


def timed(call, calls: int):
    for _ in range(1000):
        call()
    samples = np.empty(calls)
    clock = time.perf_counter_ns
    for k in range(calls):
        start = clock()
        call()
        samples[k] = clock() - start
    return np.percentile(samples * 1e-3, (50.0, 99.0))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=20000)
    args = parser.parse_args()
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1766650000, 123456789
    msg.name = NAMES
    msg.position = [0.1, -1.57, 1.2, -1.57, -1.57, 0.0]
    msg.velocity = [0.2] * 6
    msg.effort = [0.3] * 6
    data = serialize_message(msg)
    decoder = JointStateDecoder()
    paths = (
        ('deserialize_message + joint_state_from_msg',
         lambda: joint_state_from_msg(deserialize_message(data, JointState))),
        ('deserialize_message alone', lambda: deserialize_message(data, JointState)),
        ('JointStateDecoder.decode', lambda: decoder.decode(data)),
    )
    print(f'{"path":<46}{"p50 us":>9}{"p99 us":>9}')
    for name, call in paths:
        p50, p99 = timed(call, args.calls)
        print(f'{name:<46}{p50:>9.1f}{p99:>9.1f}')


if __name__ == '__main__':
    main()
