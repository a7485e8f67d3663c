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

"""ROS 2 bags in MCAP: a recorder that loses nothing, a reader that survives damage.

- :mod:`~joint_limits_qp.bag.writer`: :class:`McapRecorder`, what ``ros2 bag record -s mcap``
  writes (a ``.mcap`` file or a bag folder), chunks written out every 50 ms of recorded time;
- :mod:`~joint_limits_qp.bag.reader`: :class:`BagReader`, :func:`read_messages`, bounded in time
  and memory on hostile files (:class:`ReadLimits`), with a :class:`BagReadReport` of what was
  lost;
- :mod:`~joint_limits_qp.bag.recover`: ``bag recover``, a valid, indexed MCAP of what is
  readable;
- :mod:`~joint_limits_qp.bag.info`: ``bag info``, what ``ros2 bag info`` prints, damage
  included;
- :mod:`~joint_limits_qp.bag.layouts`: the CDR layouts of the messages, in one place;
- :mod:`~joint_limits_qp.bag.rosbag2`: rosbag2's metadata, QoS profiles and ``metadata.yaml``.
"""

import importlib

#: Where each public name lives. They are imported on first use: the command line imports
#: ``bag.info`` and ``bag.recover`` to build its parser, and the reader's and writer's
#: dependencies (mcap, zstandard, lz4, numpy, mcap_ros2, yaml) take 0.2-0.4 s to import
#: (``python -X importtime -c 'import joint_limits_qp.bag.writer'`` here).
_EXPORTS = {
    'bag_info': 'info', 'format_info': 'info',
    'BagMessage': 'reader', 'BagReader': 'reader', 'BagReadReport': 'reader',
    'MAX_ERRORS': 'reader', 'RawMessage': 'reader', 'read_messages': 'reader',
    'ReadLimits': 'reader',
    'recover': 'recover', 'Recovery': 'recover',
    'LATCHED': 'rosbag2', 'OFFERED_QOS': 'rosbag2', 'QosProfile': 'rosbag2',
    'RELIABLE': 'rosbag2',
    'CHUNK_SIZE': 'writer', 'FLUSH_PERIOD': 'writer', 'McapRecorder': 'writer',
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'.{module}', __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
