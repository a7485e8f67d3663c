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

"""The Jazzy ``main()`` of the nodes: init, construct, spin, clean up, and the executor choice."""

import argparse
import gc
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
    argv = remove_ros_args(args=sys.argv if args is None else args)
    return parser.parse_args(argv[1:])


def run_node(factory, args=None) -> int:
    """The Jazzy ``main`` pattern: init, construct, spin, clean up; 1 on a bad configuration."""
    options = parse_arguments(args)
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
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


__all__ = ['make_executor', 'parse_arguments', 'run_node']
