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

"""Modified copies of the package's parameter file (``config/ur5e.yaml``), for the tests.

One helper for every test that needs a file with a key changed, added or removed: the tests
of the configuration, of bad input through the commands, of the nodes.
"""

import copy

from joint_limits_qp.config import default_config_path
import yaml

#: The default file, parsed once (copied before each change).
DOCUMENT = yaml.safe_load(default_config_path().read_text())


def parameters(section='controller', document=None) -> dict:
    """A copy of the ``ros__parameters`` of ``section`` (of the default file by default)."""
    return copy.deepcopy((DOCUMENT if document is None else document)[section]['ros__parameters'])


def config_file(folder, changes=None, section='controller', document=None, name='config.yaml'):
    """Write ``document`` (the default file) with ``changes`` in ``section`` into ``folder``.

    Args:
        folder: where to write it (a pytest ``tmp_path``).
        changes: ``{key: value}``; the value ``None`` deletes the key, a new key is added.
        section: ``controller``, ``fake_hardware`` or ``pick_and_place``.
        document: a whole parsed file to start from instead of the default one.
        name: the file name.

    Returns:
        The path of the written file.
    """
    document = copy.deepcopy(DOCUMENT if document is None else document)
    values = document[section]['ros__parameters']
    for key, value in (changes or {}).items():
        if value is None:
            values.pop(key)
        else:
            values[key] = value
    path = folder / name
    path.write_text(yaml.safe_dump(document))
    return path
