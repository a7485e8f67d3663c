#!/usr/bin/env python3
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

"""``viability_jerk``'s bounds alone, near and away from the limits, for two source trees.

    python scripts/ab_jerk_bounds.py /path/to/other/checkout . [--rounds 2] [--steps 3000]

The states are those of the bench's jerk-limited joint-space loop (``run_joint_space`` with
``viability_jerk``, a jerk limit of 50 ``ddq_max``, dt 2 ms) at n = 6 and n = 100, made once by
the first tree. Each round times ``bounds(q, dq, ddq_prev)`` on every state once per tree, in
turn, each in a fresh Python process with that tree first on ``sys.path``, and prints the p50
over all states, over the calls that search (some row fails the quick test at the cap: counted
with the first tree's ``_far``) and over the others. Compare the trees within a round.
"""

import argparse
import os
import subprocess
import sys
import tempfile

MAKE_STATES = r"""
import sys
import numpy as np
from joint_limits_qp.bench.workload import run_joint_space
from joint_limits_qp.limits import make
for n in (6, 100):
    run = run_joint_space(n, int(sys.argv[2]), 0.002, method='viability_jerk', params={},
                          jerk_per_acceleration=50.0)
    method = make('viability_jerk', run.limits, 0.002)
    near = []
    far = method._far
    def counting(x, v, c):
        result = far(x, v, c)
        near.append(not result.all())
        return result
    method._far = counting
    for state in zip(run.q, run.dq, run.ddq_prev, strict=True):
        method.bounds(*state)
    lim = run.limits
    np.savez(sys.argv[1] % n, q=run.q, dq=run.dq, ddq=run.ddq_prev, near=np.array(near),
             q_min=lim.q_min, q_max=lim.q_max, dq_min=lim.dq_min, dq_max=lim.dq_max,
             ddq_min=lim.ddq_min, ddq_max=lim.ddq_max, dddq_max=lim.dddq_max)
"""

ONE_RUN = r"""
import sys
import time
import numpy as np
import joint_limits_qp
from joint_limits_qp.limits import JointLimits, make
assert joint_limits_qp.__file__.startswith(sys.argv[2]), joint_limits_qp.__file__
for n in (6, 100):
    data = np.load(sys.argv[1] % n)
    limits = JointLimits(**{name: data[name] for name in (
        'q_min', 'q_max', 'dq_min', 'dq_max', 'ddq_min', 'ddq_max', 'dddq_max')})
    method = make('viability_jerk', limits, 0.002)
    states = list(zip(data['q'], data['dq'], data['ddq'], strict=True))
    for state in states:                                        # warm-up
        method.bounds(*state)
    times = []
    for state in states:
        start = time.perf_counter_ns()
        method.bounds(*state)
        times.append(time.perf_counter_ns() - start)
    times = np.array(times) / 1e3
    near = data['near']
    print(f'  n = {n:3d}: p50 {np.median(times):6.1f} us; searching ({100 * near.mean():.0f} %)'
          f' {np.median(times[near]) if near.any() else np.nan:6.1f}; others'
          f' {np.median(times[~near]) if (~near).any() else np.nan:6.1f}')
"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('trees', nargs='+', help='source trees (a checkout, or .)')
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--steps', type=int, default=3000)
    args = parser.parse_args()
    trees = [os.path.abspath(tree) for tree in args.trees]
    with tempfile.TemporaryDirectory() as tmp:
        pattern = os.path.join(tmp, 'states_%d.npz')

        def run(tree, code, *extra):
            # From the temporary directory: ``python -c`` puts the working directory first on
            # sys.path, before PYTHONPATH.
            env = dict(os.environ, PYTHONPATH=tree)
            subprocess.run([sys.executable, '-c', code, pattern, *extra], env=env, check=True,
                           cwd=tmp)

        run(trees[0], MAKE_STATES, str(args.steps))
        for round_ in range(args.rounds):
            for tree in trees:
                print(f'round {round_ + 1}, {tree}', flush=True)
                run(tree, ONE_RUN, tree)


if __name__ == '__main__':
    main()
