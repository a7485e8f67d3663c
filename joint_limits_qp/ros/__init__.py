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

"""The ROS 2 Jazzy nodes: thin rclpy wrappers around the ROS-free core.

- :mod:`.controller_node`: :class:`~joint_limits_qp.control_loop.ControlLoop` on a timer, from
  ``/joint_states`` and a pose goal to ``/forward_position_controller/commands``;
- :mod:`.fake_hardware_node`: :class:`~joint_limits_qp.harness.fake_hardware.FakeHardware` behind
  the command topic, publishing ``/joint_states``, optionally recording an MCAP bag;
- :mod:`.pick_and_place_node`: plays the goals of the ``pick_and_place`` section;
- :mod:`.parameters`, :mod:`.conversions`: ROS parameters with descriptors from the core's
  tables, QoS profiles and rclpy message construction.

This package is the only place that imports rclpy; importing it (this file) does not.
"""
