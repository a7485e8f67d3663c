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

"""``sim faults`` case ``wall_live``: a wall appears 1 mm in front of the tool at full speed."""

from joint_limits_qp.sim.faults import run_faults
import pytest


@pytest.fixture(scope='module')
def results(tmp_path_factory):
    report = run_faults(methods=(('viability', {}), ('invariance', {'p': 1.0})),
                        cases=['wall_live'], out=tmp_path_factory.mktemp('wall_live'))
    return report['results']


def test_the_wall_cannot_be_kept_and_says_so(results):
    for r in results:
        wall = r['wall']
        # Not viable: at ~0.9 m/s, 1 mm is far less than any braking distance.
        assert wall['speed_mps'] > 0.5 and wall['ahead_m'] == 1e-3
        assert wall['penetration_m'] > wall['ahead_m']
        assert r['slack_steps'] > 0
        kinds = [k for k in r['warnings'] if k.startswith('constraint rows not met')]
        assert kinds and 'live/tool0' in r['first_warnings'][kinds[0]]


def test_it_brakes_hard_and_comes_back_behind_the_wall(results):
    for r in results:
        wall = r['wall']
        # Far harder than the 1 m/s^2 the wall plans with: as hard as the joint bounds allow.
        assert wall['braking_mps2'] > 2.0
        assert wall['behind_at_end']


def test_the_joint_limits_still_win(results):
    for r in results:
        assert r['passed'] and r['max_violation_rad'] <= 1e-6
        assert r['max_velocity_ratio'] <= 1.0 + 1e-9
        assert r['max_acceleration_ratio'] <= 1.0 + 1e-9
        assert r['driver_view']['steps_over'] == 0
        assert r['recovered']
