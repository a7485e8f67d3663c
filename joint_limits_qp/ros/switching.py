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

"""Asking ros2_control's controller manager to activate the controller the commands go to.

What ``ros2 control switch_controllers --activate forward_position_controller --deactivate
scaled_joint_trajectory_controller`` does, from the controller's ``activate`` transition:
``controller_manager_msgs/srv/SwitchController`` (best effort: a controller already active is
no error), then ``ListControllers`` to see that the target *is* active and the others are not.
Only then does the callback say yes. A target not active yet (not loaded or configured: the
controller manager's spawner may still be at work) is asked again every ``RETRY_PERIOD`` s until
``SERVICE_TIMEOUT``. Every step is asynchronous (the executor that runs the transition must
keep spinning for the answers). Without ``controller_manager_msgs`` the
configuration fails with the package to install.
"""

from typing import Callable, List, Optional

from builtin_interfaces.msg import Duration

from ..errors import ConfigError

#: Seconds to wait for the controller manager's services before giving up.
SERVICE_TIMEOUT = 10.0
#: How often the service's readiness is polled, s.
POLL_PERIOD = 0.05
#: Seconds between two switches while the target is not active yet.
RETRY_PERIOD = 0.5


class ControllerSwitch:
    """Activates ``target`` (and deactivates ``deactivate``) through the controller manager.

    Args:
        node: the rclpy node the clients belong to.
        manager: the controller manager's node name (``/controller_manager``).
        target: the controller to activate (``forward_position_controller``).
        deactivate: controllers to deactivate in the same switch.

    Raises:
        ConfigError: controller_manager_msgs is not installed.
    """

    def __init__(self, node, manager: str, target: str, deactivate: List[str]):
        try:
            from controller_manager_msgs.srv import ListControllers, SwitchController
        except ImportError:
            raise ConfigError(
                'switch_controller needs controller_manager_msgs (ros-jazzy-controller-'
                'manager-msgs); without it, switch the controllers yourself') from None
        self._node = node
        self.manager = manager.rstrip('/') or '/controller_manager'
        self.target = target
        self.deactivate = list(deactivate)
        self._switch_type = SwitchController
        self._list_type = ListControllers
        self._switch = node.create_client(SwitchController, f'{self.manager}/switch_controller')
        self._list = node.create_client(ListControllers, f'{self.manager}/list_controllers')
        self._timer = None
        self._waited = 0.0
        self._callback: Optional[Callable[[bool, str], None]] = None
        self._generation = 0

    def request(self, callback: Callable[[bool, str], None]):
        """Start the switch; ``callback(ok, text)`` is called once, from the executor."""
        self.cancel()
        self._generation += 1
        self._callback = callback
        self._waited = 0.0
        self._timer = self._node.create_timer(POLL_PERIOD, self._poll)

    def _poll(self):
        if self._switch.service_is_ready() and self._list.service_is_ready():
            self._stop_timer()
            request = self._switch_type.Request()
            request.activate_controllers = [self.target]
            request.deactivate_controllers = self.deactivate
            request.strictness = self._switch_type.Request.BEST_EFFORT
            request.activate_asap = True
            request.timeout = Duration(sec=5)
            generation = self._generation
            self._switch.call_async(request).add_done_callback(
                lambda future: self._on_switch(generation, future))
            return
        self._waited += POLL_PERIOD
        if self._waited >= SERVICE_TIMEOUT:
            self._stop_timer()
            self._answer(self._generation, False,
                         f'no {self._switch.srv_name} service within {SERVICE_TIMEOUT:g} s')

    def _on_switch(self, generation, future):
        if future.cancelled() or future.exception() is not None:
            self._answer(generation, False, f'{self._switch.srv_name} failed: '
                         f'{future.exception()!r}')
            return
        generation_now = generation
        self._list.call_async(self._list_type.Request()).add_done_callback(
            lambda listed: self._on_list(generation_now, listed))

    def _on_list(self, generation, future):
        if future.cancelled() or future.exception() is not None:
            self._answer(generation, False, f'{self._list.srv_name} failed')
            return
        states = {c.name: c.state for c in future.result().controller}
        if states.get(self.target) != 'active':
            if generation == self._generation and self._waited + RETRY_PERIOD < SERVICE_TIMEOUT:
                self._waited += RETRY_PERIOD      # not loaded or configured yet: again
                self._timer = self._node.create_timer(RETRY_PERIOD, self._poll)
                return
            self._answer(generation, False,
                         f'{self.target} is {states.get(self.target, "not loaded")!r} after the '
                         f'switch (controllers: {states})')
            return
        still = [name for name in self.deactivate if states.get(name) == 'active']
        if still:
            self._answer(generation, False, f'{still} still active after the switch')
            return
        self._answer(generation, True, f'{self.target} is active')

    def _answer(self, generation, ok, text):
        if generation != self._generation or self._callback is None:
            return     # cancelled, or a newer request
        callback, self._callback = self._callback, None
        callback(ok, text)

    def _stop_timer(self):
        if self._timer is not None:
            self._timer.cancel()
            self._node.destroy_timer(self._timer)
            self._timer = None

    def cancel(self):
        """Forget a pending request (its answer is dropped)."""
        self._stop_timer()
        self._generation += 1
        self._callback = None

    def destroy(self):
        """Cancel and release the clients."""
        self.cancel()
        self._node.destroy_client(self._switch)
        self._node.destroy_client(self._list)


__all__ = ['ControllerSwitch', 'POLL_PERIOD', 'RETRY_PERIOD', 'SERVICE_TIMEOUT']
