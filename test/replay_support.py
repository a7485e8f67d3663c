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

"""Bags for the replay tests, recorded from the simulator in ``tmp_path`` (no shipped data).

A short run to the pick pose of the pick-and-place (its first goal), long enough for
``elbow_joint`` to reach its upper task limit (the naive method passes it at 2.41 s).
"""

import textwrap

from joint_limits_qp.bag import McapRecorder
from joint_limits_qp.config import load_config, load_fake_hardware_config, load_task_config
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.harness.fake_hardware import FakeHardware
from joint_limits_qp.interfaces.state import PoseGoal
from joint_limits_qp.sim.closed_loop import Simulator
import numpy as np

#: Simulated seconds of a test bag: past the naive method's first violation (2.41 s).
DURATION = 2.6


def record_bag(path, method='invariance', overrides=(), duration=DURATION, waypoints=('pick',),
               command_interface='position'):
    """Record the simulator going to ``waypoints`` for ``duration`` s; returns the commands.

    ``command_interface='trajectory'``: the plans to a fake joint_trajectory_controller.

    Returns:
        ``(count, 6)`` array of the commands the loop sent, in order.
    """
    config = load_config(None, list(overrides) + [('controller', 'method', method)])
    hardware_config = load_fake_hardware_config()
    task = {w.name: w for w in load_task_config().waypoints}
    loop = ControlLoop.from_config(config)
    hardware = FakeHardware(hardware_config.joint_names, hardware_config.initial_positions,
                            hardware_config.dt, command_interface=command_interface)
    goals = [PoseGoal(0.0, 'base_link', task[name].position, task[name].quaternion_xyzw)
             for name in waypoints]
    commands = []
    with McapRecorder(path, metadata={'joint_limits_qp': {'method': method}}) as recorder:
        simulator = Simulator(loop, hardware, recorder, margin=config.latency_margin)
        steps = round(duration / simulator.dt)
        pending = list(goals)
        for _ in range(steps):
            goal = pending.pop(0) if pending and (
                simulator.k == 0 or loop.goal_reached) else None
            if goal is not None:
                goal = PoseGoal(simulator.t, goal.frame_id, goal.position, goal.quaternion_xyzw)
            result = simulator.tick(goal)
            if result.command is not None:
                commands.append(result.command.copy())
    return np.array(commands)


def as_rosbag2_folder(bag, folder):
    """Move ``bag`` into a rosbag2 folder with a ``metadata.yaml``; returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / 'session_0.mcap'
    bag.rename(target)
    (folder / 'metadata.yaml').write_text(textwrap.dedent("""\
        rosbag2_bagfile_information:
          version: 9
          storage_identifier: mcap
          relative_file_paths: [session_0.mcap]
          compression_mode: ''
        """))
    return folder


JOINTS = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
          'wrist_2_joint', 'wrist_3_joint')
HOME = (0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966,
        -1.5707963267948966, 0.0)


def pick_goal(t=0.0, frame_id='base_link'):
    """The pick pose of the task as a goal sent at ``t``."""
    pick = {w.name: w for w in load_task_config().waypoints}['pick']
    return PoseGoal(t, frame_id, pick.position, pick.quaternion_xyzw)


def write_bag(path, steps=200, dt=0.002, goal_topic='/controller/goal_pose', state=None,
              goal_at=(0,), states_topic='/joint_states'):
    """A hand-made bag: joint states at home every ``dt`` s and the pick goal at ``goal_at``.

    ``state(k, sample)`` may change the joint states: it returns a sample, a message dict for
    ``McapRecorder.write`` or ``None`` to leave the step's joint state out.
    """
    from joint_limits_qp.interfaces.messages import joint_state_to_dict
    from joint_limits_qp.interfaces.state import JointStateSample

    with McapRecorder(path, goal_topic=goal_topic) as bag:
        for k in range(steps):
            t = k * dt
            sample = JointStateSample(t, JOINTS, np.array(HOME), np.zeros(6))
            message = sample if state is None else state(k, sample)
            if isinstance(message, JointStateSample):
                message = joint_state_to_dict(message)
            if message is not None:
                bag.write(states_topic, 'sensor_msgs/msg/JointState', message, t)
            if k in goal_at:
                bag.write_goal(t, pick_goal(t))
    return path
