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

"""ControlLoop with constraint rows: walls from the configuration, live, slack reported."""

import math

from joint_limits_qp.config import load_config
from joint_limits_qp.constraints import VirtualWall
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import ConfigError, InvalidParameterError
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
import numpy as np
import pytest

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
#: tool0 pointing down, as at home (config/ur5e.yaml).
DOWN = (0.7071067811865476, -0.7071067811865476, 0.0, 0.0)
WALL = ['walls=[side]', 'wall.side.normal=[1.0, 0.0, 0.0]', 'wall.side.offset=0.5',
        'wall.side.points=[tool0, wrist_2_link]']


def state(loop, t, q):
    return JointStateSample(t, loop.joint_names, np.array(q), np.zeros(6))


def run(loop, goal_position, steps, start=0, q=HOME):
    """The loop against a perfect arm (the command is the next measurement)."""
    results = []
    for k in range(start, start + steps):
        t = k * loop.dt
        goal = PoseGoal(t, 'base_link', goal_position, DOWN) if k == start + 1 else None
        result = loop.step(t, state(loop, t, q), goal)
        q = result.command
        results.append(result)
    return results


def test_walls_come_from_the_configuration():
    config = load_config(None, WALL)
    loop = ControlLoop.from_config(config)
    (wall,) = loop.constraints
    assert isinstance(wall, VirtualWall) and wall.name == 'side'
    assert wall.labels == ('side/tool0', 'side/wrist_2_link')
    assert config.parameters['wall.side.offset'] == 0.5
    assert ControlLoop.from_config(load_config()).constraints == ()


def test_without_walls_the_step_has_no_rows():
    loop = ControlLoop.from_config(load_config())
    results = run(loop, (0.6, 0.133, 0.4879), 50)
    assert all(r.rows == () and r.slack_used == 0 for r in results)
    assert loop.slack_steps == 0


def test_a_wall_in_the_way_is_kept_and_the_rows_reported():
    loop = ControlLoop.from_config(load_config(None, WALL))
    # Home is at x = 0.4919; the goal 10 cm beyond the wall at x = 0.5.
    results = run(loop, (0.6, 0.133, 0.4879), 1500)
    margins = np.array([r.rows[0].margin for r in results if r.rows])
    assert margins.min() >= -1e-9
    assert margins.min() < 1e-3          # it went up to the wall
    assert loop.slack_steps == 0 and all(r.slack_used == 0 for r in results)


def test_a_wall_added_live_in_front_of_the_moving_tool_is_reported():
    loop = ControlLoop.from_config(load_config())
    q = run(loop, (0.8, 0.133, 0.4879), 400)[-1].command     # moving towards +x at speed
    x = loop.model.pose(q).translation[0]
    speed = (loop.model.kinematics(q, loop.commanded_state[1]).jacobian
             @ loop.commanded_state[1])[0]
    assert speed > 0.05
    wall = VirtualWall(loop.model, loop.dt, [1, 0, 0], x + 0.0005, name='live')
    loop.set_constraints([wall])
    used = []
    distances = []
    for k in range(400, 700):
        t = k * loop.dt
        result = loop.step(t, state(loop, t, q))
        q = result.command
        used.append(result.slack_used)
        distances.append(wall.distances(q)[0])
        if result.slack_used:
            assert any('live/tool0' in w and 'joint bounds win' in w for w in result.warnings)
    assert used[0] == 1 and loop.slack_steps >= 1 and loop.slack_rows == loop.slack_steps
    # Not viable: it crossed, braked as hard as the bounds allow, and came back behind it.
    assert min(distances) < 0 and distances[-1] >= -1e-9
    assert all(not u for u in used[-50:])


def test_set_constraints_refuses_what_is_not_a_constraint():
    loop = ControlLoop.from_config(load_config())
    with pytest.raises(InvalidParameterError, match='not a constraint'):
        loop.set_constraints(['a wall'])
    assert loop.constraints == ()


@pytest.mark.parametrize('overrides, match', [
    (['walls=[side]', 'wall.side.offset=0.5'], "missing required key 'wall.side.normal'"),
    (['walls=[side]', 'wall.side.normal=[1.0, 0.0]', 'wall.side.offset=0.5'], '3 values'),
    (['walls=[side]', 'wall.side.normal=[0.0, 0.0, 0.0]', 'wall.side.offset=0.5'],
     'not all zero'),
    (WALL + ['wall.side.braking=50.0'], r'braking 50 m/s\^2 exceeds'),
    (WALL + ['wall.side.points=[nope]'], "frame 'nope'"),
    (WALL + ['wall.side.point_offsets=[0.0, 0.1]'], '3 values per point'),
    (WALL + ['wall.side.method=cbf'], 'method'),
    (WALL + ['wall.side.brakng=1.0'], "did you mean 'wall.side.braking'"),
    (['walls=[a, a]', 'wall.a.normal=[1.0, 0.0, 0.0]', 'wall.a.offset=0.5'], 'distinct'),
    (['wall.side.offset=0.5'], 'unknown key'),
])
def test_bad_walls_in_the_configuration_are_refused_by_key(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(None, overrides)


def test_point_offsets_are_read_per_point():
    config = load_config(None, WALL + ['wall.side.point_offsets=[0.0, 0.0, 0.0, 0.0, 0.0, 0.1]'])
    loop = ControlLoop.from_config(config)
    assert loop.constraints[0].labels == ('side/tool0', 'side/wrist_2_link+0,0,0.1')
