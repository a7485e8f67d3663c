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

"""The Jazzy ``main()`` of the nodes: init, construct, spin, clean up, and the executor choice.

Two more options for a robot PC: ``--realtime-priority N`` runs every thread of the process
(the executor's and the DDS threads, which receive the joint states) SCHED_FIFO at priority
``N``, and ``--cpus 1`` (or ``1,3``) pins them to those cores. Both need the permission
(root, or ``CAP_SYS_NICE`` / an ``rtprio`` limit in ``/etc/security/limits.conf`` for
SCHED_FIFO); without it the node warns and runs on unchanged.
"""

import argparse
import gc
import os
import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.utilities import remove_ros_args

from ..errors import JointLimitsQPError


def make_executor(name: str, context=None):
    """``single`` (SingleThreadedExecutor) or ``events`` (rclpy's EventsExecutor, if any)."""
    if name == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            print('EventsExecutor is not available in this rclpy: using the '
                  'SingleThreadedExecutor', file=sys.stderr)
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def parse_arguments(args=None):
    """The non-ROS command-line arguments of a node's ``main``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--executor', choices=('single', 'events'), default='single',
                        help='rclpy executor (default: single, the SingleThreadedExecutor)')
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                        help='run the threads SCHED_FIFO at priority N (1-99; 0: no)')
    parser.add_argument('--cpus', default='', metavar='LIST',
                        help='pin the threads to these cores (comma-separated; empty: no)')
    argv = remove_ros_args(args=sys.argv if args is None else args)
    return parser.parse_args(argv[1:])


def apply_scheduling(priority: int = 0, cpus: str = '') -> list:
    """SCHED_FIFO at ``priority`` and the affinity ``cpus`` for every thread of this process.

    Returns:
        Warnings (a missing permission, an invalid value); empty when all was applied.
    """
    warnings = []
    threads = [int(tid) for tid in os.listdir('/proc/self/task')] if (
        priority or cpus) and os.path.isdir('/proc/self/task') else []
    if cpus:
        try:
            cores = {int(c) for c in cpus.split(',') if c.strip()}
            for tid in threads:
                os.sched_setaffinity(tid, cores)
        except (OSError, ValueError) as exc:
            warnings.append(f'--cpus {cpus}: {exc}')
    if priority:
        try:
            for tid in threads:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, ValueError, AttributeError) as exc:
            warnings.append(f'--realtime-priority {priority}: {exc} (needs root, CAP_SYS_NICE '
                            'or an rtprio limit)')
    return warnings


def run_node(factory, args=None) -> int:
    """The Jazzy ``main`` pattern: init, construct, spin, clean up; 1 on a bad configuration."""
    options = parse_arguments(args)
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        for warning in apply_scheduling(options.realtime_priority, options.cpus):
            node.get_logger().warning(warning)
        gc.collect()
        gc.freeze()   # the model and the QP are permanent: keep the collector off them
        rclpy.spin(node, executor=make_executor(options.executor))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (JointLimitsQPError, ParameterException) as exc:
        print(f'{factory.__name__}: {exc}', file=sys.stderr)
        code = 1
    finally:
        gc.unfreeze()   # let the interpreter's shutdown free the frozen objects
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


__all__ = ['apply_scheduling', 'make_executor', 'parse_arguments', 'run_node']
