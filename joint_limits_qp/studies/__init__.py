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

"""The paper's studies, reproduced: each module is a command of ``python -m joint_limits_qp``.

- :mod:`.section3`: ``reproduce section3``, the one-joint comparison of Section 3 (Fig. 1).
- :mod:`.appendix`: ``reproduce appendix``, where the in-step position bounds (35)-(36)
  dominate Algorithm 4 (Fig. 4).

Both are also libraries: :func:`.section3.run_case` runs one case and returns its trajectory
and metrics, :func:`.appendix.dominance` evaluates the Appendix's comparison on any states.
"""
