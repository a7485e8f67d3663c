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

"""The ``robot_description`` node: publishes a URDF on ``/robot_description``, latched.

``ros2 run joint_limits_qp robot_description [--ros-args -p robot_description:="$(xacro ...)"]``

What robot_state_publisher does for the controller manager and the controller, and nothing
else (no TF): the parameter ``robot_description`` (a URDF string) - or, when it is empty, the
file ``urdf_file`` (empty: the package's ``urdf/ur5e.urdf``) - as ``std_msgs/msg/String`` on
``/robot_description``, reliable, transient local, depth 1, so every subscriber gets it
whenever it subscribes. For machines without robot_state_publisher; where it is installed it
does the same job.
"""

from pathlib import Path
import sys

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import String

from .conversions import DESCRIPTION_QOS, DESCRIPTION_TOPIC
from .runner import run_node
from ..errors import ConfigError
from ..motion.model import default_urdf_path


class DescriptionNode(Node):
    """Publishes the ``robot_description`` parameter once, latched.

    Args:
        node_name: the node's name.
        **kwargs: passed to ``rclpy.node.Node``.

    Raises:
        ConfigError: an empty ``robot_description``.
    """

    def __init__(self, node_name: str = 'robot_description_publisher', **kwargs):
        super().__init__(node_name, **kwargs)
        text = self.declare_parameter(
            'robot_description', '', ParameterDescriptor(
                description='the URDF to publish (empty: urdf_file)', read_only=True)).value
        path = self.declare_parameter(
            'urdf_file', '', ParameterDescriptor(
                description="the URDF file to publish when robot_description is empty "
                            "(empty: the package's urdf/ur5e.urdf)", read_only=True)).value
        if not text:
            path = Path(path) if path else default_urdf_path()
            try:
                text = path.read_text()
            except OSError as exc:
                raise ConfigError(f'urdf_file: cannot read {str(path)!r}: {exc}') from None
        if not text.strip():
            raise ConfigError('robot_description: the URDF is empty')
        # Reliable, transient local, depth 1: robot_state_publisher's profile.
        self._publisher = self.create_publisher(String, DESCRIPTION_TOPIC, DESCRIPTION_QOS)
        self._publisher.publish(String(data=text))
        self.get_logger().info(
            f'{len(text)} characters on {self.resolve_topic_name(DESCRIPTION_TOPIC)}')


def main(args=None):
    sys.exit(run_node(DescriptionNode, args))


if __name__ == '__main__':
    main()
