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

"""TSID's ``TaskJointPosVelAccBounds`` on given states, run in TSID's own environment.

``python tsid_peer.py REQUEST.npz ANSWER.npz [urdf|model]`` with the interpreter of an
environment that has ``tsid`` (its wheel brings its own pinocchio, which is why it does not go
into the project's .venv). It imports nothing from this package. It prints one JSON line per
stage (``import``, ``robot_wrapper``, ``task``, ``compute``) before attempting it, so that when
the process dies inside a C++ call (an abort, a segfault) the caller knows where; on success it
writes the bounds and the per-call times to ANSWER.npz and prints a last JSON line with the
versions.

The robot comes from the URDF (``RobotWrapper(filename, package_dirs, verbose)``, the
documented constructor) or, with ``model``, from a pinocchio model built from it.
"""

import json
import sys
import time


def _say(**fields):
    print(json.dumps(fields), flush=True)


def main(argv) -> int:
    import numpy as np

    request_path, answer_path = argv[1], argv[2]
    source = argv[3] if len(argv) > 3 else 'urdf'
    request = np.load(request_path)
    q_all, dq_all = request['q'], request['dq']
    dt = float(request['dt'])
    urdf = str(request['urdf'])
    _say(stage='import')
    try:
        import pinocchio as pin
        import tsid
    except Exception as error:  # report whatever the import raises
        _say(stage='import', error=f'{type(error).__name__}: {error}')
        return 1
    versions = {'tsid': getattr(tsid, '__version__', None) or _dist_version('tsid'),
                'pinocchio': pin.__version__, 'numpy': np.__version__,
                'python': sys.version.split()[0]}
    _say(stage='robot_wrapper', source=source, versions=versions)
    try:
        if source == 'model':
            robot = tsid.RobotWrapper(pin.buildModelFromUrdf(urdf), False)
        else:
            robot = tsid.RobotWrapper(urdf, pin.StdVec_StdString(), False)
    except Exception as error:
        _say(stage='robot_wrapper', error=f'{type(error).__name__}: {error}',
             versions=versions)
        return 1
    _say(stage='task', versions=versions)
    try:
        task = tsid.TaskJointPosVelAccBounds('joint_bounds', robot, dt, False)
        task.setPositionBounds(request['q_min'], request['q_max'])
        task.setVelocityBounds(request['dq_max'])
        task.setAccelerationBounds(request['ddq_max'])
        data = robot.data()
    except Exception as error:
        _say(stage='task', error=f'{type(error).__name__}: {error}', versions=versions)
        return 1
    _say(stage='compute', versions=versions)
    count = q_all.shape[0]
    lower = np.empty_like(q_all)
    upper = np.empty_like(q_all)
    step_ns = np.empty(count, dtype=np.int64)
    clock = time.perf_counter_ns
    for k in range(count):
        q, v = q_all[k], dq_all[k]
        start = clock()
        constraint = task.compute(0.0, q, v, data)
        step_ns[k] = clock() - start
        lower[k] = constraint.lowerBound
        upper[k] = constraint.upperBound
    np.savez(answer_path, lower=lower, upper=upper, step_ns=step_ns)
    _say(stage='done', versions=versions,
         note='TaskJointPosVelAccBounds.compute per state; bounds on the joint accelerations')
    return 0


def _dist_version(name):
    try:
        from importlib.metadata import version
        return version(name)
    except Exception:  # metadata missing
        return None


if __name__ == '__main__':
    sys.exit(main(sys.argv))
