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

"""The bench's constraint-rows section: each variant steps, with its rows counted (schema only)."""

from joint_limits_qp.bench.machine import describe_machine
from joint_limits_qp.bench.report import table
from joint_limits_qp.bench.rows import bench_rows


def test_every_variant_runs_interleaved_with_its_rows():
    result = bench_rows(300, log=lambda _: None)
    # none; 2 walls; 6 torque limits; both; the UR5e's 22 collision pairs; walls + collision
    assert [entry['rows'] for entry in result.values()] == [0, 2, 6, 8, 22, 24]
    for entry in result.values():
        assert entry['step']['count'] == 300 and entry['step_cpu']['count'] == 300
        assert entry['step']['p50_us'] > 0.0
        assert entry['slack_steps'] == 0 and entry['fallbacks'] == 0
        if entry['rows']:
            assert 0 <= entry['rows_sent']['max'] <= entry['rows']
        else:
            assert 'rows_sent' not in entry
    lines = table({'machine': describe_machine(), 'rows': result})
    assert any(line.startswith('  walls (sim walls') for line in lines)
    assert all(entry['collision']['pairs_evaluated_per_step'] == 22
               for name, entry in result.items() if 'collision' in name)
