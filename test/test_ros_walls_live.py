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

"""Walls changed, added and removed with ``ros2 param set``; tf_prefix on the collision model.

The controller and the driver stand-in of test_ros_lifecycle.py; parameters are set through
the node's ``set_parameters`` service, as ``ros2 param set`` does (so the callbacks run on the
executor, between two steps).
"""

import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy', reason='rclpy is not available (no ROS 2)')

from joint_limits_qp.constraints import CollisionDistance  # noqa: E402, I100
from joint_limits_qp.motion.model import default_urdf_path, RobotModel, UR5E_JOINTS  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from test_ros_lifecycle import check_commands, prefixed_urdf, System  # noqa: E402

pytestmark = pytest.mark.ros

#: tool0 pointing down, as at home; home has tool0 at x = 0.4919, z = 0.4879.
DOWN = (0.7071067811865476, -0.7071067811865476, 0.0, 0.0)
SIDE = ("walls:=['side']", 'wall.side.normal:=[1.0, 0.0, 0.0]', 'wall.side.offset:=0.5',
        "wall.side.points:=['tool0']")


@pytest.fixture
def system():
    made = System('autostart:=true', *SIDE)
    made.client = made.helper.create_client(SetParameters, '/controller/set_parameters')
    made.driver.follow = True
    made.driver.description_pub.publish(String(data=default_urdf_path().read_text()))
    made.driver.wait_status(('holding',))
    yield made
    made.close()


def param_set(system, **values):
    """``ros2 param set /controller KEY VALUE`` for each item; the results (success, reason)."""
    assert system.client.wait_for_service(timeout_sec=20.0)
    parameters = [(value if isinstance(value, rclpy.parameter.Parameter) else
                   rclpy.parameter.Parameter(key.replace('__', '.'), value=value))
                  .to_parameter_msg() for key, value in values.items()]
    future = system.client.call_async(SetParameters.Request(parameters=parameters))
    system.driver.wait(future.done, 20.0, 'the set_parameters answer')
    return [(r.successful, r.reason) for r in future.result().results]


def walls_of(system):
    return [(c.name, c.offset) for c in system.controller.loop.constraints]


def test_a_wall_is_changed_added_and_removed_live(system):
    assert walls_of(system) == [('side', 0.5)]
    # Behind tool0 (x = 0.4919): refused with the reason, nothing changes.
    (result,) = param_set(system, wall__side__offset=0.45)
    assert not result[0] and "wall 'side': tool0 is 0.04" in result[1]
    assert 'beyond the plane' in result[1]
    assert walls_of(system) == [('side', 0.5)]
    assert system.controller.get_parameter('wall.side.offset').value == 0.5
    # Loosened: accepted, new constraint objects from the next step on.
    assert param_set(system, wall__side__offset=0.55) == [(True, '')]
    assert walls_of(system) == [('side', 0.55)]
    assert system.controller.config.walls[0].offset == 0.55
    # A new wall: its keys first (kept for later), then walls.
    assert param_set(system, wall__top__normal=[0.0, 0.0, 1.0],
                     wall__top__offset=0.3) == [(True, '')] * 2
    assert walls_of(system) == [('side', 0.55)]
    (result,) = param_set(system, walls=['side', 'top'])
    assert not result[0] and "wall 'top': tool0 is 0.18" in result[1]   # z = 0.4879 > 0.3
    assert param_set(system, wall__top__offset=0.8) == [(True, '')]
    assert param_set(system, walls=['side', 'top']) == [(True, '')]
    assert walls_of(system) == [('side', 0.55), ('top', 0.8)]
    assert [w.name for w in system.controller.config.walls] == ['side', 'top']
    # Bad input, named.
    (result,) = param_set(system, wall__top__normal='up')
    assert not result[0] and 'wall.top.normal must be a list' in result[1]
    (result,) = param_set(system, wall__later__normal='up')   # a wall not in use: type too
    assert not result[0] and 'wall.later.normal must be a list' in result[1]
    (result,) = param_set(system, wall__top__colour='red')
    assert not result[0] and "unknown key 'wall.top.colour'" in result[1]
    (result,) = param_set(system, bogus=1.0)
    assert not result[0] and "unknown parameter 'bogus'" in result[1]
    # Removed: the rows go; the arm holds, commands within the limits all along.
    # As ros2 param set sends "[]": a bool array, taken as the empty string array.
    assert param_set(system, walls=rclpy.parameter.Parameter(
        'walls', rclpy.parameter.Parameter.Type.BOOL_ARRAY, [])) == [(True, '')]
    assert walls_of(system) == [] and system.controller.config.walls == ()
    time.sleep(0.3)
    check_commands(system.driver.commands_since(0.0))
    # The configured walls are what configure reads again (deactivate, cleanup, configure).
    assert system.controller.config.parameters['walls'] == []


def test_a_wall_moved_while_the_arm_presses_on_it_keeps_the_commands_continuous(system):
    driver = system.driver
    t0 = time.monotonic()
    driver.send_goal((0.6, 0.133, 0.4879), DOWN)            # 10 cm beyond the wall
    driver.wait_status(('tracking',))
    model = RobotModel.from_urdf()

    def tool_x():
        q = driver.commands_since(t0)
        return model.pose(q[-1]).translation[0] if len(q) else 0.0
    driver.wait(lambda: tool_x() > 0.4999, 40.0, 'the tool at the wall')
    assert param_set(system, wall__side__offset=0.53) == [(True, '')]
    driver.wait(lambda: tool_x() > 0.5299, 40.0, 'the tool at the moved wall')
    time.sleep(1.0)
    q = driver.commands_since(t0)
    check_commands(q)
    x = np.array([model.pose(qk).translation[0] for qk in q[::5]])
    assert x.max() <= 0.53 + 1e-6
    assert system.controller.loop.slack_steps == 0


def test_the_collision_model_takes_the_tf_prefix_of_the_description():
    names = ['ur_' + name for name in UR5E_JOINTS]
    made = System('autostart:=true', 'tf_prefix:=ur_', 'collision.enabled:=true', names=names)
    try:
        made.driver.follow = True
        made.driver.description_pub.publish(String(data=prefixed_urdf('ur_')))
        made.driver.wait_status(('holding',))
        (collision,) = [c for c in made.controller.loop.constraints
                        if isinstance(c, CollisionDistance)]
        assert 'collision/ur_forearm_link-pedestal' in collision.labels
        assert made.controller.loop.joint_names == tuple(names)
        time.sleep(0.3)
        assert made.controller.loop.slack_steps == 0
        check_commands(made.driver.commands_since(0.0))
    finally:
        made.close()
