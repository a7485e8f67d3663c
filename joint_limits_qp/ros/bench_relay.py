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

"""What ``bench-node`` puts beside the controller: faults at its output, and the echo floor.

:class:`FaultyRelay` sits between the controller and the controller manager: it takes the
controller's commands (remapped to a topic of its own) as CDR bytes and forwards them to the
controller manager's topic, late, in order, or not at all, as a
:class:`~joint_limits_qp.sim.latency.Latency` says (every ``late_every``-th message
``late_delay`` later, the ones after it queued behind; ``drop_rate`` of them lost; during a
*transport* stall ``(start, duration)``, counted from the first message, nothing passes and
then the newest of the backlog does: the publisher's and joint_trajectory_controller's
keep-last-1 queues collapse a backlog to its newest, and so does the relay: of the messages due
at once only the newest is forwarded). Its own hop (a subscription, a thread, a publish) adds
about a tenth of a millisecond to every message.

:class:`EchoNode` answers each ``/joint_states`` with a position command and does nothing
else: the state's positions plus a fixed small velocity on one joint (so that an update that
got no new command shows as a hold), the floor of the position interface's chain on this
machine (broadcaster -> DDS -> rclpy -> DDS -> the controller manager) without any step.
"""

import heapq
import math
import threading
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ..sim.latency import Latency


class FaultyRelay(Node):
    """Forwards raw messages from ``source`` to ``target`` with a latency model's faults.

    Args:
        msg_type: the message class of both topics.
        source: the topic the controller publishes on (remapped).
        target: the controller manager's topic.
        latency: the faults (``stalls`` are transport stalls, from the first message).
        qos: the publisher's and the subscription's profile.
    """

    def __init__(self, msg_type, source: str, target: str, latency: Latency, qos=None, **kwargs):
        super().__init__('bench_faulty_relay', **kwargs)
        qos = qos or QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.latency = latency
        self._rng = np.random.default_rng(latency.seed)
        self._publisher = self.create_publisher(msg_type, target, qos)
        self.create_subscription(msg_type, source, self._on_message, qos, raw=True)
        self._queue = []
        self._condition = threading.Condition()
        self._last_due = -math.inf
        self._first = None
        self.received = self.forwarded = self.dropped = self.delayed = self.superseded = 0
        #: The bytes of every message forwarded, in order (what the target got).
        self.forwarded_data = []
        self._running = True
        self._thread = threading.Thread(target=self._forward, daemon=True)
        self._thread.start()

    def _on_message(self, data: bytes):
        now = time.monotonic()
        if self._first is None:
            self._first = now
        self.received += 1
        latency = self.latency
        if latency.drop_rate and self._rng.random() < latency.drop_rate:
            self.dropped += 1
            return
        due = now + latency.delay
        if latency.late_every and self.received % latency.late_every == 0:
            due += latency.late_delay
            self.delayed += 1
        since = now - self._first
        for start, duration in latency.stalls:
            if start <= since < start + duration:
                due = max(due, self._first + start + duration)
        due = max(due, self._last_due)          # in order: a late message holds the rest
        self._last_due = due
        with self._condition:
            heapq.heappush(self._queue, (due, self.received, data))
            self._condition.notify()

    def _forward(self):
        while self._running:
            with self._condition:
                while self._running and not self._queue:
                    self._condition.wait(0.1)
                if not self._running:
                    return
                due, _, data = self._queue[0]
                now = time.monotonic()
                wait = due - now
                if wait > 0.0:
                    self._condition.wait(wait)
                    continue
                heapq.heappop(self._queue)
                while self._queue and self._queue[0][0] <= now:     # keep-last-1: the newest
                    data = heapq.heappop(self._queue)[2]
                    self.superseded += 1
            try:
                self._publisher.publish(data)
                self.forwarded += 1
                self.forwarded_data.append(data)
            except Exception:   # noqa: BLE001 (the context went down at the end of a run)
                return

    def close(self):
        """Stop the forwarding thread."""
        self._running = False
        with self._condition:
            self._condition.notify()
        self._thread.join(timeout=1.0)

    def counts(self) -> dict:
        return {'received': self.received, 'forwarded': self.forwarded,
                'dropped': self.dropped, 'delayed': self.delayed,
                'superseded': self.superseded}


class EchoNode(Node):
    """Answers each joint state with a position command (see the module).

    Args:
        joint_names: the command's joints, in the driver's order.
        step: rad added a state to the first joint's position, reversing every ``swing`` s.
        swing: s.
    """

    def __init__(self, joint_names, step: float = 2e-4, swing: float = 2.0, **kwargs):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from .conversions import COMMAND_QOS, COMMAND_TOPIC, JOINT_STATE_SUBSCRIPTION_QOS

        super().__init__('bench_echo', **kwargs)
        self._names = list(joint_names)
        self._order = None
        self._seen = None
        self._msg = Float64MultiArray()
        self._step = step
        self._swing = swing
        self._start = time.monotonic()
        self._publisher = self.create_publisher(Float64MultiArray, COMMAND_TOPIC, COMMAND_QOS)
        self.create_subscription(JointState, '/joint_states', self._on_state,
                                 JOINT_STATE_SUBSCRIPTION_QOS)
        self.echoed = 0

    def _on_state(self, msg):
        names = list(msg.name)
        if names != self._seen:
            self._seen = names
            try:
                self._order = [names.index(name) for name in self._names]
            except ValueError:
                self._order = None
        if self._order is None:
            return
        position = [msg.position[i] for i in self._order]
        direction = 1.0 if int((time.monotonic() - self._start) / self._swing) % 2 == 0 else -1.0
        position[0] += direction * self._step
        self._msg.data = position
        self._publisher.publish(self._msg)
        self.echoed += 1


def echo_main(args=None):
    """Run the echo node in a process of its own (what ``bench-node --echo`` starts)."""
    import rclpy

    from ..config import load_config

    rclpy.init(args=args)
    node = EchoNode(load_config().joint_names)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


__all__ = ['echo_main', 'EchoNode', 'FaultyRelay']
