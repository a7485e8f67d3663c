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

"""Walls changed at run time: update_config, check_walls_at_state, apply_to_loop, the loop.

The loop runs against a perfect arm (each command is the next measurement); every command
across a swap of the walls is checked against the joint limits and for continuity.
"""

import math

from joint_limits_qp.config import config_from_parameters, load_config, update_config
from joint_limits_qp.config.apply import apply_to_loop, check_walls_at_state
from joint_limits_qp.constraints import TorqueLimits, VirtualWall
from joint_limits_qp.control_loop import ControlLoop
from joint_limits_qp.errors import ConfigError
from joint_limits_qp.interfaces.state import JointStateSample, PoseGoal
import numpy as np
import pytest

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
DOWN = (0.7071067811865476, -0.7071067811865476, 0.0, 0.0)
#: tool0 is at x = 0.4919 at home; the goal lies 10 cm beyond the wall x <= 0.5.
GOAL = (0.6, 0.133, 0.4879)
WALL = ['walls=[side]', 'wall.side.normal=[1.0, 0.0, 0.0]', 'wall.side.offset=0.5',
        'wall.side.points=[tool0, wrist_2_link]']
CONFIG = load_config(None, WALL)


class Arm:
    """A loop against a perfect arm, recording every command."""

    def __init__(self, config):
        self.config = config
        self.loop = ControlLoop.from_config(config, model=config.model)
        self.q = HOME.copy()
        self.k = 0
        self.commands = [HOME.copy()]
        self.results = []

    def run(self, steps, goal=None):
        for _ in range(steps):
            t = self.k * self.loop.dt
            sample = JointStateSample(t, self.loop.joint_names, self.q, np.zeros(6))
            sent = PoseGoal(t, 'base_link', goal, DOWN) if goal is not None else None
            result = self.loop.step(t, sample, sent)
            goal = None
            self.q = result.command.copy()
            self.commands.append(self.q)
            self.results.append(result)
            self.k += 1
        return self

    def change(self, changes, check=True):
        """``ros2 param set``: validate, judge at the commanded state, apply; the new config."""
        new = update_config(self.config, changes)
        if check:
            check_walls_at_state(self.loop, self.config, new)
        apply_to_loop(self.loop, self.config, new)
        self.config = new
        return new

    def tool_x(self):
        return float(self.loop.model.pose(self.q).translation[0])

    def tool_speed(self):
        q, dq = self.loop.commanded_state
        return float(self.loop.model.kinematics(q, dq).jacobian[:3].dot(dq)[0])


def check_commands(commands, limits, dt, tol=1e-9):
    """Within the position limits; steps within dq_max dt, second differences ddq_max dt^2."""
    q = np.array(commands)
    assert np.isfinite(q).all()
    assert (q >= limits.q_min - 1e-12).all() and (q <= limits.q_max + 1e-12).all()
    step = (np.abs(np.diff(q, axis=0)) / (limits.dq_max * dt)).max()
    assert step <= 1.0 + tol, f'a step of {step:.6g} x dq_max dt'
    second = (np.abs(np.diff(q, 2, axis=0)) / (limits.ddq_max * dt * dt)).max()
    assert second <= 1.0 + tol, f'a second difference of {second:.6g} x ddq_max dt^2'


@pytest.mark.parametrize('changes', [
    {'wall.side.offset': 0.6},
    {'wall.side.normal': [1.0, 1.0, 0.0], 'wall.side.braking': 0.5},
    {'wall.side.method': 'invariance', 'wall.side.margin': 0.01},
    {'wall.side.points': ['tool0'], 'wall.side.point_offsets': [0.0, 0.0, 0.05]},
    {'walls': ['side', 'top'], 'wall.top.normal': [0.0, 0.0, 1.0], 'wall.top.offset': 1.0},
    {'walls': []},
    {'walls': ['side'], 'method': 'viability', 'wall.side.offset': 0.45},
], ids=lambda c: ','.join(c))
def test_a_wall_update_is_the_full_validation_of_the_same_values(changes):
    updated = update_config(CONFIG, changes)
    values = dict(CONFIG.parameters, **changes)
    if changes.get('walls') == []:
        values = {k: v for k, v in values.items() if not k.startswith('wall.')}
    full = config_from_parameters(values, CONFIG.model)
    assert updated.walls == full.walls
    assert updated.parameters == full.parameters
    assert updated.method_parameters == full.method_parameters


@pytest.mark.parametrize('changes, match', [
    ({'walls': ['side', 'top']}, "missing required key 'wall.top.normal'"),
    ({'wall.top.offset': 1.0}, r"unknown key 'wall.top.offset'; 'top' is not in walls"),
    ({'wall.side.normal': [0.0, 0.0]}, 'wall.side.normal needs 3 values'),
    ({'wall.side.normal': [0.0, 0.0, 0.0]}, 'not all zero'),
    ({'wall.side.braking': 50.0}, 'braking 50 m/s.2 exceeds what the joints can deliver'),
    ({'wall.side.points': ['nope']}, "frame 'nope' is not in the model"),
    ({'wall.side.method': 'cbf'}, 'method must be one of viability, invariance'),
    ({'wall.side.margin': -0.1}, 'margin must be finite and >= 0'),
    ({'wall.side.offset': 'far'}, 'wall.side.offset must be a double'),
    ({'walls': ['side', 'side']}, 'walls must be distinct'),
], ids=lambda c: c if isinstance(c, str) else ','.join(c))
def test_a_bad_wall_update_is_refused_naming_the_key(changes, match):
    with pytest.raises(ConfigError, match=match):
        update_config(CONFIG, changes)


def test_an_unchanged_wall_is_not_checked_again(monkeypatch):
    # Adding a wall checks the new wall's braking, not the side wall's again.
    import joint_limits_qp.constraints as constraints
    checked = []
    original = constraints.check_braking

    def spy(wall, *args, **kwargs):
        checked.append(wall.name)
        return original(wall, *args, **kwargs)
    monkeypatch.setattr(constraints, 'check_braking', spy)
    update_config(CONFIG, {'walls': ['side', 'top'], 'wall.top.normal': [0.0, 0.0, 1.0],
                           'wall.top.offset': 1.0})
    assert checked == ['top']


def test_a_wall_moved_while_the_arm_rides_it_is_followed_without_a_jump():
    arm = Arm(CONFIG).run(1500, GOAL)
    assert abs(arm.tool_x() - 0.5) < 1e-4                 # riding the wall
    side = arm.loop.constraints[0]
    arm.change({'wall.side.offset': 0.55})                 # loosened: the arm follows
    assert arm.loop.constraints[0] is not side and arm.loop.constraints[0].offset == 0.55
    arm.run(1500)
    assert abs(arm.tool_x() - 0.55) < 1e-4
    margins = np.array([r.rows[0].margin[0] for r in arm.results[1500:]])
    assert margins.min() >= -1e-9
    check_commands(arm.commands, CONFIG.limits, CONFIG.dt)
    assert arm.loop.slack_steps == 0


def test_a_wall_moved_behind_the_tool_is_refused_with_the_reason():
    arm = Arm(CONFIG).run(1500, GOAL)
    before = arm.loop.constraints
    with pytest.raises(ConfigError, match=r"wall 'side': tool0 is 0.03\d* m beyond the plane.*"
                                          'move the arm behind the plane first'):
        arm.change({'wall.side.offset': 0.47})
    with pytest.raises(ConfigError, match='beyond the plane'):
        arm.change({'wall.side.margin': 0.01})             # the margin moves it too
    assert arm.loop.constraints is before and arm.config.walls == CONFIG.walls
    arm.change({'wall.side.offset': 0.5005})               # just in front: accepted
    arm.run(200)
    check_commands(arm.commands, CONFIG.limits, CONFIG.dt)


def test_a_wall_the_moving_tool_cannot_stop_for_is_refused():
    arm = Arm(load_config()).run(400, (0.8, 0.133, 0.4879))
    speed = arm.tool_speed()
    assert speed > 0.1                                    # towards +x
    ahead = arm.tool_x() + 1e-3
    changes = {'walls': ['live'], 'wall.live.normal': [1.0, 0.0, 0.0], 'wall.live.offset': ahead}
    with pytest.raises(ConfigError, match=r"wall 'live': tool0 is 0.001 m from the plane and "
                                          r'approaches it at 0.\d+ m/s.*would be passed'):
        arm.change(changes)
    assert arm.loop.constraints == ()
    # Far enough for the braking (1 m/s^2): accepted, and kept.
    changes['wall.live.offset'] = arm.tool_x() + speed * speed / 2.0 + 0.01
    arm.change(changes)
    arm.run(1500)
    margins = np.array([r.rows[0].margin[0] for r in arm.results[400:]])
    assert margins.min() >= -1e-9 and arm.loop.slack_steps == 0
    check_commands(arm.commands, arm.config.limits, arm.config.dt)


def test_a_wall_swapped_in_behind_the_tool_unchecked_brings_it_back_continuously():
    # What the check prevents, forced (a race, or a loop with no state when it was set): the
    # rows' slack is used, the joint bounds win, the command stays continuous and within the
    # joint limits, and the tool comes back behind the plane.
    arm = Arm(CONFIG).run(1500, GOAL)
    arm.change({'wall.side.offset': 0.47}, check=False)
    arm.run(1500)
    assert arm.loop.slack_steps > 0
    assert arm.tool_x() <= 0.47 + 1e-6
    check_commands(arm.commands, CONFIG.limits, CONFIG.dt)


def test_walls_added_and_removed_keep_the_other_constraints():
    config = load_config(None, WALL + ['torque_limits.enabled=true'])
    arm = Arm(config).run(300, GOAL)
    torque = arm.loop.constraints[-1]
    assert isinstance(torque, TorqueLimits)
    arm.change({'walls': ['side', 'top'], 'wall.top.normal': [0.0, 0.0, 1.0],
                'wall.top.offset': 0.6})
    assert [c.name for c in arm.loop.constraints] == ['side', 'top', torque.name]
    assert arm.loop.constraints[-1] is torque
    arm.run(300)
    assert len(arm.results[-1].rows) == 3
    arm.change({'walls': []})
    assert arm.loop.constraints == (torque,)
    assert all(key == 'walls' or not key.startswith('wall') for key in arm.config.parameters)
    arm.run(300)
    check_commands(arm.commands, config.limits, config.dt)


def test_a_loop_without_a_commanded_state_is_not_judged():
    loop = ControlLoop.from_config(CONFIG, model=CONFIG.model)
    new = update_config(CONFIG, {'wall.side.offset': -1.0})
    check_walls_at_state(loop, CONFIG, new)                # no state yet: nothing to judge
    apply_to_loop(loop, CONFIG, new)
    assert isinstance(loop.constraints[0], VirtualWall) and loop.constraints[0].offset == -1.0


def test_a_moved_wall_is_checked_again_without_a_forward_pass(monkeypatch):
    # What keeps a live change of a wall's offset or normal off the executor's time (ms).
    from joint_limits_qp.constraints import wall as wall_module
    limits, model = CONFIG.limits, CONFIG.model
    args = (limits.ddq_min, limits.ddq_max, limits.q_min, limits.q_max, 400, 0, 0.3)
    first = VirtualWall(model, CONFIG.dt, [1.0, 0.0, 0.0], 0.5, ['tool0', 'wrist_2_link'])
    wall_module.braking_capacity(first, *args)
    calls = []
    kinematics = type(model).kinematics
    monkeypatch.setattr(type(model), 'kinematics',
                        lambda self, *a: calls.append(1) or kinematics(self, *a))
    moved = VirtualWall(model, CONFIG.dt, [1.0, 0.2, 0.0], 0.45, ['tool0', 'wrist_2_link'],
                        braking=0.5)
    cached = wall_module.braking_capacity(moved, *args)
    assert calls == []
    wall_module._SAMPLED.clear()
    fresh = wall_module.braking_capacity(moved, *args)
    assert len(calls) == 400
    assert cached.deceleration == fresh.deceleration and cached.point == fresh.point
    np.testing.assert_array_equal(cached.q, fresh.q)
