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

"""Checks over the whole test session.

Every bag that the package's controller made during the session (the simulator's, the fake
hardware node's recordings, the bags the replay tests record: those carrying the
``joint_limits_qp`` metadata record) is read at the end, and its position commands must be
continuous as the driver sees them: no step above ``dq_max dt``, no second difference above
``ddq_max dt^2`` (:mod:`command_support`). Hand-made bags (the recorder's and the reader's
tests) have no such record and are not checked; nor are bags damaged in the middle (their
commands have a gap); a bag cut at its end is checked (what was read is a prefix).
"""

from pathlib import Path

from command_support import continuity_ratios, TOLERANCE
import pytest

COMMAND_TOPIC = '/forward_position_controller/commands'


def controller_bags(folder: Path):
    """``(path, commands, rate)`` of the bags under ``folder`` that the controller made.

    ``rate`` is the bag's ``joint_limits_qp.rate`` metadata (the fake hardware node's: a node
    test may run at another rate than the configuration's), else ``None``.
    """
    from joint_limits_qp.bag import BagReader
    from joint_limits_qp.errors import BagError
    import numpy as np

    for path in sorted(folder.rglob('*.mcap')):
        try:
            reader = BagReader(path, [COMMAND_TOPIC])
            commands = [np.array(message.data, dtype=float) for _, _, _, message in reader]
        except (BagError, OSError, ValueError):
            continue     # a crafted, cut or corrupt file: the reader's tests judge those
        report = reader.report
        if 'joint_limits_qp' not in report.metadata or len(commands) < 3:
            continue
        if report.errors and not report.truncated:
            continue     # a corrupt chunk in the middle: the commands read have a gap
        if len({c.shape for c in commands}) != 1:
            continue
        rate = report.metadata['joint_limits_qp'].get('rate')
        yield path, np.array(commands), None if rate is None else float(rate)


@pytest.fixture(scope='session', autouse=True)
def every_controller_bag_is_continuous(tmp_path_factory):
    yield
    try:
        from joint_limits_qp.bag import BagReader  # noqa: F401 (mcap is there)
        from joint_limits_qp.config import load_config
    except ImportError:
        return       # the numpy-only run: no bags made, no reader to read them
    limits = load_config().limits
    dt = load_config().dt
    bad = []
    for path, commands, rate in controller_bags(tmp_path_factory.getbasetemp()):
        step, second = continuity_ratios(commands, limits.dq_max, limits.ddq_max,
                                         dt if rate is None else 1.0 / rate)
        if step > 1.0 + TOLERANCE or second > 1.0 + TOLERANCE:
            bad.append(f'{path}: step {step:.4g} x dq_max dt, second difference '
                       f'{second:.4g} x ddq_max dt^2')
    assert not bad, 'commands that jump:\n' + '\n'.join(bad)
