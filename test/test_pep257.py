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

import pytest

# Skipped where the ament linters are not installed (off ROS); ruff runs everywhere instead.
main = pytest.importorskip('ament_pep257.main', reason='ament_pep257 is not installed').main


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    # Google convention, without the missing-docstring checks (D100-D107), as ruff.toml has it.
    rc = main(argv=['.', 'test', '--convention', 'google', '--add-ignore',
                    'D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106', 'D107'])
    assert rc == 0, 'Found errors'
