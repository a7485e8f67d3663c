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

"""``python -m joint_limits_qp bench``: per-step cost against the 2 ms budget, growth, peers.

Run ``python -m joint_limits_qp bench --out DIR`` (``--quick`` for a short run): it writes
``DIR/bench.json`` and ``DIR/bench.png`` and prints a table; docs/bench.md explains every number.
Benchmarks are commands that print numbers, not timed tests. This module only parses the
arguments: the measurements live in :mod:`~joint_limits_qp.bench.runner` and load only when
the command runs.
"""

import argparse
from pathlib import Path
import shlex
import sys

from ..cli import add_config_arguments


def _sizes(text):
    try:
        values = tuple(int(v) for v in text.split(',') if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'expected comma-separated integers, got {text!r}') from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f'sizes must be >= 1, got {text!r}')
    return values


def _positive(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def add_arguments(parser: argparse.ArgumentParser):
    from_sections = ('ur5e', 'rows', 'hostile', 'growth', 'chains', 'sim', 'replay', 'pink',
                     'tsid')
    parser.add_argument('--out', type=Path, default=Path('out/bench'),
                        help='output folder for bench.json and bench.png (default: out/bench)')
    parser.add_argument('--quick', action='store_true',
                        help='a short run (3000 steps, the first goal only): for a smoke test')
    parser.add_argument('--steps', type=_positive, default=None,
                        help='timed calls per distribution (default 100000; --quick 3000)')
    parser.add_argument('--growth-steps', type=_positive, default=None,
                        help='timed calls per size in the growth (default: --steps; '
                             '--quick 1000)')
    parser.add_argument('--sizes', type=_sizes, default=None,
                        help='joint counts of the growth (default 1,6,12,30,100)')
    parser.add_argument('--chains', type=_sizes, default=None,
                        help='serial chains for the Cartesian growth (default 7,12)')
    parser.add_argument('--skip', action='append', default=[], choices=from_sections,
                        help='leave a section out (repeatable)')
    parser.add_argument('--only', action='append', default=[], choices=from_sections,
                        help='run only this section (repeatable; the others are skipped)')
    add_config_arguments(parser)
    parser.add_argument('--tsid-python', default=None,
                        help='interpreter of the TSID environment (default: $JLQP_TSID_PYTHON)')


def run(args) -> int:
    from . import report
    from .runner import CHAINS, run_benchmarks, SECTIONS, SIZES

    command = 'python -m joint_limits_qp bench ' + ' '.join(
        shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ['bench'] else ''
    result = run_benchmarks(
        args.out, quick=args.quick, steps=args.steps, growth_steps=args.growth_steps,
        sizes=args.sizes or SIZES, chains=args.chains or CHAINS,
        skip=args.skip if not args.only else [s for s in SECTIONS if s not in args.only],
        config_path=args.config, tsid_python=args.tsid_python, command=command,
        log=lambda text: print(text, file=sys.stderr, flush=True))
    print('\n'.join(report.table(result)))
    print(f'\nwrote {Path(args.out) / report.JSON_NAME} and {Path(args.out) / report.PLOT_NAME}')
    return 0
