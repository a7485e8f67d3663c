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

"""What the node and launch tests share (no rclpy here: the modules import it after a skip)."""

import os
import random


def domain_id() -> int:
    """The run's DDS domain: ``ROS_DOMAIN_ID`` when set (one per test process), else random.

    The random one is in 0-101, the IDs whose ports Linux allows for every participant.
    """
    given = os.environ.get('ROS_DOMAIN_ID', '')
    return int(given) if given.isdigit() else random.randint(0, 101)


def loaded_machine_parameters(share, folder):
    """The package's ``config/ur5e.yaml`` with a joint-state timeout of 0.5 s, in ``folder``.

    For the launch tests: with a one-core CPU hog beside them the nodes stall for longer than
    the 0.1 s default now and then, the loop brakes and drops the goal (as it must), and the goal
    sender gives up. The launch tests check the wiring, the limits and the driver's view; the
    timeout's braking is tested in the core and in test_ros_controller.py.

    Returns:
        The written file's path.
    """
    from pathlib import Path

    path = Path(folder) / 'ur5e.yaml'
    text = (Path(share) / 'config' / 'ur5e.yaml').read_text()
    assert 'state.timeout: 0.1' in text
    path.write_text(text.replace('state.timeout: 0.1', 'state.timeout: 0.5', 1))
    return path


def goal_sender(share):
    """The ``pick_and_place`` node action of the launch tests, with the package's parameters."""
    from pathlib import Path

    import launch_ros.actions

    return launch_ros.actions.Node(
        package='joint_limits_qp', executable='pick_and_place', name='pick_and_place',
        parameters=[str(Path(share) / 'config' / 'ur5e.yaml')], output='screen')


def spin_in_background(context, nodes):
    """``nodes`` in a SingleThreadedExecutor on a daemon thread; returns ``stop()``.

    ``stop()`` shuts the executor down, destroys the nodes and the context's rclpy, and joins
    the thread (the node tests' teardown).
    """
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()

    def stop():
        executor.shutdown(timeout_sec=2.0)
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)
        thread.join(timeout=2.0)
    return stop
