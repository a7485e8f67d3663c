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

"""``sim faults`` case ``obstacle_appearing``: a box appears in front of the moving wrist."""

from joint_limits_qp.sim.faults import (
    constraint_lines,
    OBSTACLE_AHEAD,
    OBSTACLE_NAME,
    run_faults,
)
import pytest


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    return run_faults(methods=(('viability', {}), ('invariance', {'p': 1.0})),
                      cases=['obstacle_appearing'],
                      out=tmp_path_factory.mktemp('obstacle_appearing'))


def test_the_box_appears_in_the_path_of_the_wrist_at_speed(report):
    for r in report['results']:
        box = r['obstacle']
        assert box['distance_m'] == pytest.approx(OBSTACLE_AHEAD, abs=1e-6)
        assert box['pair'].endswith('-' + OBSTACLE_NAME)
        # In its path: the pair closes at about the tool's speed (0.95 m/s at the worst moment).
        assert box['speed_mps'] > 0.5 and box['approach_mps'] > 0.8 * box['speed_mps']


def test_it_cannot_be_kept_and_the_rows_brake_as_hard_as_the_joints_allow(report):
    for r in report['results']:
        box = r['obstacle']
        # 0.1 m at ~0.95 m/s is far less than the rows' braking distance at 1 m/s^2 (0.45 m).
        assert box['least_distance_m'] < box['min_distance_m']
        assert r['slack_steps'] > 0 and box['slack_steps'] == r['slack_steps']
        kinds = [k for k in r['warnings'] if k.startswith('constraint rows not met')]
        assert kinds and 'obstacle/' in r['first_warnings'][kinds[0]]
        # Far harder than the 1 m/s^2 the rows plan with: a joint at its acceleration limit.
        assert box['braking_mps2'] > 3.0
        assert r['max_acceleration_ratio'] == pytest.approx(1.0, abs=1e-9)
        assert 0.0 < box['stopped_after_s'] < 0.5


def test_the_joint_limits_hold_and_the_arm_goes_home_clear_of_the_box(report):
    for r in report['results']:
        assert r['passed'] and r['max_violation_rad'] <= 1e-6
        assert r['max_velocity_ratio'] <= 1.0 + 1e-9
        assert r['command_velocity_ratio'] <= 1.0 + 1e-9
        assert r['driver_view']['steps_over'] == 0
        assert r['recovered'] and r['obstacle']['clear_at_end']


def test_the_command_prints_what_the_rows_did(report):
    lines = constraint_lines(report)
    assert len(lines) == len(report['results'])
    assert all('the box appeared 0.1000 m from obstacle/' in line and 'slack used in' in line
               for line in lines)
