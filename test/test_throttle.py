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

"""MessageThrottle: one message of each kind per period."""

from joint_limits_qp.errors import InvalidParameterError
from joint_limits_qp.supervision.throttle import message_kind, MessageThrottle
import pytest

pytestmark = pytest.mark.numpy_only


def test_one_message_of_a_kind_per_period():
    throttle = MessageThrottle(1.0)
    assert throttle.allow('no valid joint state for 0.12 s (> 0.1)', 0.0)
    assert not throttle.allow('no valid joint state for 0.14 s (> 0.1)', 0.5)
    assert throttle.allow('goal refused: out of reach', 0.5)          # another kind
    assert throttle.allow('no valid joint state for 1.2 s (> 0.1)', 1.0)
    assert not throttle.allow('no valid joint state for 1.3e2 s (> 0.1)', 1.9)


def test_numbers_of_every_form_are_one_kind():
    assert message_kind('a -1.5e-3 b 2 c .5 d nan e inf') == 'a # b # c # d # e #'


def test_distinct_messages_cannot_grow_it_without_bound():
    throttle = MessageThrottle(1.0, max_kinds=8)
    for i in range(100):
        assert throttle.allow(f'kind {chr(65 + i % 26)}{chr(65 + i // 26)}', 0.0)
    assert len(throttle._last) <= 8


def test_a_bad_period_is_refused():
    with pytest.raises(InvalidParameterError):
        MessageThrottle(0.0)
