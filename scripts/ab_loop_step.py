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

"""The UR5e control-loop step of two or more commits, interleaved in one session.

    python scripts/ab_loop_step.py 9a8a285 HEAD [--rounds 3] [--steps 15000]

Each commit is checked out once into a temporary ``git worktree`` (``HEAD`` and the other
names are resolved first; the working tree itself with ``.``), then each round runs the
pick-and-place loop of ``bench.workload`` once per commit, in turn, each in a fresh Python
process with that checkout first on ``sys.path``, and prints the p50 / p99 of the step's wall
clock and thread CPU time. On a shared machine compare the commits within a round: the load
falls on all alike.
"""

import argparse
import os
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

ONE_RUN = r"""
import sys
import numpy as np
from joint_limits_qp.bench import workload
config, loop, hardware, goals, task = workload.ur5e_setup()
run = workload.run_loop(loop, hardware, goals, int(sys.argv[1]), task.goal_timeout,
                        task.settle_time)
wall = np.asarray(run.step_ns) / 1e3
cpu = np.asarray(run.step_cpu_ns) / 1e3
print('wall p50 %7.1f p99 %7.1f  cpu p50 %7.1f p99 %7.1f us  goals reached %d' % (
    np.percentile(wall, 50), np.percentile(wall, 99), np.percentile(cpu, 50),
    np.percentile(cpu, 99), run.goals_reached))
"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('commits', nargs='+', help="commits to compare ('.': the working tree)")
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--steps', type=int, default=15000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix='ab_loop_step_') as scratch:
        trees = []
        try:    # the worktrees made are removed also when a later commit cannot be had
            for index, commit in enumerate(args.commits):
                if commit == '.':
                    trees.append((commit, REPO))
                    continue
                sha = subprocess.run(['git', '-C', REPO, 'rev-parse', '--short', commit],
                                     check=True, capture_output=True, text=True).stdout.strip()
                tree = os.path.join(scratch, f'{index}-{sha}')
                subprocess.run(['git', '-C', REPO, 'worktree', 'add', '--detach', '-q', tree,
                                sha], check=True)
                trees.append((f'{commit} ({sha})', tree))
            for round_index in range(args.rounds):
                print(f'round {round_index + 1}')
                for label, tree in trees:
                    env = dict(os.environ, PYTHONPATH=tree)
                    out = subprocess.run([sys.executable, '-c', ONE_RUN, str(args.steps)],
                                         env=env, cwd=scratch, check=True,
                                         capture_output=True, text=True).stdout.strip()
                    print(f'  {label:24s} {out}', flush=True)
        finally:
            for _label, tree in trees:
                if tree != REPO:
                    subprocess.run(['git', '-C', REPO, 'worktree', 'remove', '--force', tree],
                                   check=False)


if __name__ == '__main__':
    main()
