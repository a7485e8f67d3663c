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

"""What the numbers were measured on: CPU, cores, Python, library versions, BLAS, load.

The benchmarks run on whatever machine they are given, shared or not; the load average at the
start and the end of the run, and the BLAS kernel in use, belong next to the numbers.
``OPENBLAS_CORETYPE`` (and ``OPENBLAS_L2_SIZE``) may be set on some machines to work around
old OpenBLAS builds; they are recorded, never changed.
"""

import os
from pathlib import Path
import platform
from typing import Dict, Optional


def cpu_model(cpuinfo: Path = Path('/proc/cpuinfo')) -> str:
    """The ``model name`` of the first processor in ``/proc/cpuinfo`` (else the platform's)."""
    try:
        for line in cpuinfo.read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(module: str) -> Optional[str]:
    try:
        imported = __import__(module)
    except ImportError:
        return None
    return str(getattr(imported, '__version__', 'unknown'))


def blas_info() -> list:
    """The BLAS/OpenMP libraries numpy loaded and their kernels (threadpoolctl, if present)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return []
    import numpy  # noqa: F401  (loads its BLAS)
    return [{key: info.get(key) for key in
             ('internal_api', 'version', 'architecture', 'num_threads', 'filepath')}
            for info in threadpool_info()]


def load_average() -> Optional[list]:
    try:
        return [round(value, 2) for value in os.getloadavg()]
    except OSError:
        return None


def describe_machine() -> Dict[str, object]:
    """The machine and the software the benchmarks ran with."""
    return {
        'cpu': cpu_model(),
        'cores': os.cpu_count(),
        'platform': platform.platform(),
        'python': platform.python_version(),
        'python_implementation': platform.python_implementation(),
        'numpy': _version('numpy'),
        'pinocchio': _version('pinocchio'),
        'proxsuite': _version('proxsuite'),
        'environment': {name: os.environ.get(name) for name in
                        ('OPENBLAS_CORETYPE', 'OPENBLAS_L2_SIZE', 'OPENBLAS_NUM_THREADS',
                         'OMP_NUM_THREADS')},
        'blas': blas_info(),
        'load_average_start': load_average(),
    }


def one_line(machine: Dict[str, object]) -> str:
    """``CPU (N cores), Python x, numpy y, pinocchio z, proxsuite w`` for a table's caption."""
    env = ', '.join(f'{k}={v}' for k, v in machine['environment'].items() if v is not None)
    return (f"{machine['cpu']} ({machine['cores']} cores), Python {machine['python']}, "
            f"numpy {machine['numpy']}, pinocchio {machine['pinocchio']}, "
            f"proxsuite {machine['proxsuite']}" + (f'; {env}' if env else
                                                   '; OPENBLAS_CORETYPE not set'))


__all__ = ['blas_info', 'cpu_model', 'describe_machine', 'load_average', 'one_line']
