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

"""The Jazzy ``main()`` of the nodes: init, construct, spin, shut down, clean up, the executor.

Ctrl-C, SIGINT and SIGTERM (``ros2 launch`` ending: SIGINT, then SIGTERM after its
``sigterm_timeout``) end the spin, not the process: rclpy's own signal handlers (what
``rclpy.init`` installs by default) shut the context down the moment a signal arrives, from a
thread of their own, after which nothing can be published, so a controller could not bring
the arm to rest. :class:`ShutdownSignals` takes their place
(``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``): the signal ends the spin,
then the node shuts down with the context still up. A lifecycle node goes through its
``shutdown`` transition (the controller's ``on_shutdown`` brakes from the commanded state to
rest within the acceleration limits, a bounded number of periods, then stops publishing); a
node with ``keep_spinning_after_stop()`` spins on while that says so (the fake hardware, while
commands still arrive: it applies the controller's braking), at most :data:`DRAIN_TIMEOUT`
seconds; then the node is destroyed and the context shut down. Signals during that are noted
on stderr and otherwise ignored: braking is not cut short (SIGKILL still ends the process).

Two more options for a robot PC: ``--realtime-priority N`` runs every thread of the process
(the executor's and the DDS threads, which receive the joint states) SCHED_FIFO at priority
``N``, and ``--cpus 1`` (or ``1,3``) pins them to those cores. Both need the permission
(root, or ``CAP_SYS_NICE`` / an ``rtprio`` limit in ``/etc/security/limits.conf`` for
SCHED_FIFO); without it the node warns and runs on unchanged.
"""

import argparse
import gc
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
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


#: The signals that stop a node: Ctrl-C, ``kill``, ``ros2 launch`` ending.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Seconds a node's ``keep_spinning_after_stop()`` may keep it spinning after a stop signal.
DRAIN_TIMEOUT = 15.0


class ShutdownSignals:
    """SIGINT and SIGTERM as a request to stop, with the context left up (see the module).

    The Python-level handler runs only once the main thread is back in Python, and the
    executor waits in C until something is ready (an unconfigured controller has no timer):
    so the signal module's wakeup file descriptor is a pipe, and a thread of this class waits on
    it and completes :attr:`stopped` (a Future with the signal's number), which wakes the
    executor's ``spin_until_future_complete``. The handlers themselves do nothing (no
    ``KeyboardInterrupt``, no default termination). Use it as a context manager, in the main
    thread; leaving it restores the previous handlers.

    Attributes:
        stopped: completed with the first signal's number (or by :meth:`stop`).
        received: every signal number received, in order.
    """

    def __init__(self):
        self.stopped = Future()
        self.received = []
        self._previous = {}
        self._previous_fd = -1
        self._read = self._write = -1
        self._thread = None

    def __enter__(self):
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)      # the C handler must never block on it
        self._previous_fd = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        for number in STOP_SIGNALS:
            self._previous[number] = signal.signal(number, _ignore_signal)
        self._thread = threading.Thread(target=self._wait, name='stop signals', daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc_info):
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        signal.set_wakeup_fd(self._previous_fd)
        os.close(self._write)                    # ends the thread's read
        self._thread.join(timeout=1.0)
        os.close(self._read)
        return False

    def stop(self, reason=None):
        """Complete :attr:`stopped` (without a signal: a node that is done)."""
        if not self.stopped.done():
            self.stopped.set_result(reason)

    def _wait(self):
        while True:
            try:
                data = os.read(self._read, 16)
            except OSError:
                return
            if not data:
                return
            for number in data:
                if number not in STOP_SIGNALS:
                    continue
                self.received.append(number)
                if self.stopped.done():
                    print(f'{signal.Signals(number).name} received while shutting down: '
                          'carrying on (SIGKILL ends the process at once)', file=sys.stderr,
                          flush=True)
                else:
                    self.stop(number)


def _ignore_signal(number, frame):
    """The Python-level handler: the wakeup pipe carries the signal (see ShutdownSignals)."""


def shut_down_node(node, deadline: float = DRAIN_TIMEOUT, executor=None):
    """The node's own shutdown, with the context still up (see the module).

    A lifecycle node takes its ``shutdown`` transition (unless it is finalized already);
    a node with ``keep_spinning_after_stop()`` is spun with ``executor`` while that returns
    true, at most ``deadline`` seconds.
    """
    if not node.context.ok():
        return
    if isinstance(node, LifecycleNode):
        try:
            node.trigger_shutdown()
        except _rclpy.RCLError:
            pass    # finalized already (``ros2 lifecycle set ... shutdown``)
    keep_spinning = getattr(node, 'keep_spinning_after_stop', None)
    if keep_spinning is not None and executor is not None:
        end = time.monotonic() + deadline
        while node.context.ok() and time.monotonic() < end and keep_spinning():
            executor.spin_once(timeout_sec=0.01)


def init_without_signal_handlers(args=None) -> ShutdownSignals:
    """``rclpy.init`` without rclpy's signal handlers, and :class:`ShutdownSignals` instead.

    Returns the (entered) :class:`ShutdownSignals`; the caller leaves it after shutting down.
    """
    signals = ShutdownSignals().__enter__()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except BaseException:
        signals.__exit__(None, None, None)
        raise
    return signals


def run_node(factory, args=None, until=None, exit_code=None) -> int:
    """The Jazzy ``main`` pattern: init, construct, spin, shut down, clean up.

    Args:
        factory: builds the node (its class).
        args: the command line (``sys.argv`` when ``None``).
        until: ``until(node)`` returns a Future that ends the spin too when done (the
            pick-and-place sequence), or ``None``.
        exit_code: ``exit_code(node)`` is the code after the spin ended (``None``: 0).

    Returns:
        The exit code: 1 on a bad configuration.
    """
    options = parse_arguments(args)
    signals = init_without_signal_handlers(args)
    node = None
    executor = None
    code = 0
    try:
        node = factory()
        for warning in apply_scheduling(options.realtime_priority, options.cpus):
            node.get_logger().warning(warning)
        gc.collect()
        gc.freeze()   # the model and the QP are permanent: keep the collector off them
        executor = make_executor(options.executor)
        executor.add_node(node)
        if until is not None:
            until(node).add_done_callback(lambda _: signals.stop())
        executor.spin_until_future_complete(signals.stopped)
        shut_down_node(node, executor=executor)
        if exit_code is not None:
            code = exit_code(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (JointLimitsQPError, ParameterException) as exc:
        print(f'{factory.__name__}: {exc}', file=sys.stderr)
        code = 1
    finally:
        gc.unfreeze()   # let the interpreter's shutdown free the frozen objects
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        signals.__exit__(None, None, None)
    return code


__all__ = ['apply_scheduling', 'DRAIN_TIMEOUT', 'init_without_signal_handlers',
           'make_executor', 'parse_arguments', 'run_node', 'shut_down_node', 'ShutdownSignals',
           'STOP_SIGNALS']
