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

"""FakeHardware: eq. (2) recovery + (1)-(2), driver-like rejection, order, noise, latency."""

from hypothesis import given, settings
from hypothesis import strategies as st
from joint_limits_qp.errors import InvalidLimitsError, InvalidParameterError, InvalidStateError
from joint_limits_qp.harness.driver_view import driver_view
from joint_limits_qp.harness.fake_hardware import FakeHardware, symmetric_limits
from joint_limits_qp.motion.integration import integrate
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

UR = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
      'wrist_2_joint', 'wrist_3_joint')
HOME = np.array([0.0, -1.57, 1.2, -1.57, -1.57, 0.0])
DT = 0.002


def controller_commands(q0, accelerations, dt=DT):
    """What the controller sends: its own double integration (1)-(2) of its accelerations."""
    q, dq = np.array(q0, dtype=float), np.zeros(len(q0))
    for ddq in accelerations:
        q, dq = integrate(q, dq, ddq, dt)
        yield q, dq


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.1, 50.0))
def test_position_is_the_command_and_velocity_the_mean_over_the_step(seed, scale):
    rng = np.random.default_rng(seed)
    accelerations = rng.normal(0.0, scale, (1500, 6))
    hw = FakeHardware(UR, HOME, DT)
    position_error = velocity_error = 0.0
    previous = np.zeros(6)
    for q_cmd, dq_cmd in controller_commands(HOME, accelerations):
        assert hw.command(q_cmd)
        assert hw.step()
        position_error = max(position_error, np.abs(hw.position - q_cmd).max())
        # The backward difference of eq. (1): the mean of the step's two velocities.
        velocity_error = max(velocity_error,
                             np.abs(hw.velocity - 0.5 * (previous + dq_cmd)).max())
        previous = dq_cmd
    assert position_error == 0.0 and velocity_error <= 1e-9
    assert hw.stats.commands_applied == 1500 and hw.stats.steps_without_command == 0


def test_after_a_hold_the_velocity_is_the_steps_difference_and_settles():
    # Cruising at 1 rad/s, one update without a command, then the commands go on: the update
    # after the hold moves two steps' worth (2 rad/s over it), the next ones 1 rad/s again.
    # The old eq. (2) recovery reported 4 rad/s there, then -2, 4, -2, ... for ever.
    hw = FakeHardware(UR, HOME, DT)
    commands = [HOME + 1.0 * DT * k for k in range(1, 8)]
    for q in commands[:3]:
        hw.command(q)
        hw.step()
    np.testing.assert_allclose(hw.velocity, np.ones(6), atol=1e-9)
    assert not hw.step()                       # commands[3] comes late: a hold
    assert hw.velocity.tolist() == [0.0] * 6
    velocities = []
    for q in commands[4:]:
        hw.command(q)
        hw.step()
        velocities.append(hw.velocity.copy())
    np.testing.assert_allclose(velocities, [np.full(6, 2.0), np.ones(6), np.ones(6)],
                               atol=1e-9)


def test_joint_states_come_in_alphabetical_order_by_name():
    hw = FakeHardware(UR, HOME, DT, initial_velocities=np.arange(6.0))
    sample = hw.joint_state(0.5)
    assert sample.names == tuple(sorted(UR)) == hw.state_names
    assert sample.names[0] == 'elbow_joint' and sample.stamp == 0.5
    for name, q, dq in zip(sample.names, sample.position, sample.velocity, strict=True):
        assert q == HOME[UR.index(name)] and dq == UR.index(name)


def test_wrong_length_deactivates_and_holds_until_activated():
    hw = FakeHardware(UR, HOME, DT)
    moving = list(controller_commands(HOME, [np.full(6, 20.0)] * 3))
    for q_cmd, _ in moving[:2]:
        hw.command(q_cmd)
        hw.step()
    held = hw.position.copy()
    assert np.any(hw.velocity != 0.0)
    assert not hw.command(np.zeros(7))
    assert not hw.active and 'command size (7)' in hw.deactivation_reason
    assert not hw.command(moving[2][0])  # ignored while inactive
    for _ in range(3):
        assert not hw.step()
        np.testing.assert_array_equal(hw.position, held)
        np.testing.assert_array_equal(hw.velocity, np.zeros(6))
    hw.activate()
    assert hw.active and hw.deactivation_reason is None
    assert hw.command(held + 1e-4) and hw.step()
    np.testing.assert_allclose(hw.position, held + 1e-4, atol=1e-12)
    assert hw.stats.deactivations == 1 and hw.stats.commands_rejected == 2


def test_empty_command_is_ignored_without_deactivating():
    hw = FakeHardware(UR, HOME, DT)
    assert not hw.command([]) and hw.active
    assert 'empty' in hw.last_rejection


def test_non_finite_command_dropped_or_deactivating_by_policy():
    bad = HOME.copy()
    bad[2] = np.nan
    hw = FakeHardware(UR, HOME, DT)
    assert not hw.command(bad) and hw.active and 'non-finite' in hw.last_rejection
    assert not hw.step()  # nothing was accepted: holds
    np.testing.assert_array_equal(hw.position, HOME)
    strict = FakeHardware(UR, HOME, DT, non_finite='deactivate')
    bad[2] = np.inf
    assert not strict.command(bad) and not strict.active
    with pytest.raises(InvalidStateError, match='not numbers'):
        hw.command(['a'] * 6)


def test_steps_without_command_hold_the_last_command_at_rest():
    hw = FakeHardware(UR, HOME, DT)
    (q1, _), (q2, dq2) = controller_commands(HOME, [np.full(6, 30.0)] * 2)
    hw.command(q1)
    hw.step()
    hw.command(q2)
    hw.step()
    np.testing.assert_allclose(hw.velocity, (q2 - q1) / DT, atol=1e-9)
    for _ in range(4):
        assert not hw.step()
        np.testing.assert_allclose(hw.position, q2, atol=1e-12)
        assert hw.velocity.tolist() == [0.0] * 6
    assert hw.stats.steps_without_command == 4


def test_a_repeated_command_is_a_command_that_stops_the_joint():
    hw = FakeHardware(UR, HOME, DT)
    ((q1, _),) = controller_commands(HOME, [np.full(6, 30.0)])
    hw.command(q1)
    hw.step()
    hw.command(q1)  # stay on the point: applied, and the difference is zero
    assert hw.step()
    np.testing.assert_array_equal(hw.position, q1)
    assert hw.velocity.tolist() == [0.0] * 6
    assert hw.stats.commands_applied == 2


def test_latest_command_of_a_step_wins_and_is_copied():
    hw = FakeHardware(UR, HOME, DT)
    first, second = HOME + 1e-4, HOME - 1e-4
    assert hw.command(first) and hw.command(second)
    second[:] = 0.0  # the caller reusing its buffer changes nothing
    hw.step()
    np.testing.assert_allclose(hw.position, HOME - 1e-4, atol=1e-12)
    assert hw.stats.commands_overwritten == 1
    with pytest.raises(ValueError):
        hw.position[0] = 1.0


def test_latency_delays_measurements_by_whole_steps():
    hw = FakeHardware(UR, HOME, DT, latency_steps=3)
    truth = [hw.position[0]]
    for k, (q_cmd, _) in enumerate(controller_commands(HOME, [np.full(6, 5.0)] * 8)):
        hw.command(q_cmd)
        hw.step()
        truth.append(hw.position[0])
        measured = hw.joint_state(k * DT).position[hw.state_names.index(UR[0])]
        assert measured == truth[max(0, len(truth) - 1 - 3)]


def test_noise_is_seeded_gaussian_on_the_measurement_only():
    def run(seed):
        hw = FakeHardware(UR, HOME, DT, noise_std=1e-3, seed=seed, velocity_noise_std=0.1)
        return hw, np.array([hw.joint_state(0.0).position for _ in range(3000)])

    hw, a = run(7)
    _, b = run(7)
    _, c = run(8)
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)
    order = [UR.index(n) for n in hw.state_names]
    errors = a - HOME[order]
    assert abs(errors.mean()) < 1e-4 and abs(errors.std() - 1e-3) < 5e-5
    np.testing.assert_array_equal(hw.position, HOME)
    assert np.std(hw.joint_state(0.0).velocity) > 0.0
    quiet = FakeHardware(UR, HOME, DT)
    assert quiet.joint_state(0.0).position.tolist() == HOME[order].tolist()


@pytest.mark.parametrize('kwargs, error, needle', [
    ({'joint_names': ()}, InvalidParameterError, 'joint names'),
    ({'joint_names': UR[:5] + UR[:1]}, InvalidParameterError, 'duplicate'),
    ({'dt': 0.0}, InvalidParameterError, 'dt=0.0'),
    ({'dt': float('nan')}, InvalidParameterError, 'dt=nan'),
    ({'noise_std': -1.0}, InvalidParameterError, 'noise_std=-1.0'),
    ({'latency_steps': 1.5}, InvalidParameterError, 'latency_steps=1.5'),
    ({'latency_steps': -1}, InvalidParameterError, 'latency_steps=-1'),
    ({'non_finite': 'ignore'}, InvalidParameterError, "non_finite='ignore'"),
    ({'initial_positions': np.zeros(5)}, InvalidStateError, '5 values for 6 joints'),
    ({'initial_positions': np.full(6, np.nan)}, InvalidStateError, 'not finite'),
    ({'dq_max': np.pi}, InvalidParameterError, 'both dq_max and ddq_max'),
    ({'dq_max': np.pi, 'ddq_max': [1.0] * 5}, InvalidLimitsError, 'ddq_max'),
    ({'start_time': float('inf')}, InvalidParameterError, 'start_time=inf'),
])
def test_constructor_validates(kwargs, error, needle):
    args = {'joint_names': UR, 'initial_positions': HOME, 'dt': DT, **kwargs}
    with pytest.raises(error, match=needle):
        FakeHardware(**args)


def test_time_and_stats():
    hw = FakeHardware(UR, HOME, DT)
    for _ in range(5):
        hw.step()
    assert hw.time == pytest.approx(5 * DT) and hw.stats.steps == 5
    assert hw.joint_names == UR and hw.dt == DT


# -- the driver's clock and view -------------------------------------------------------------

DQ_MAX, DDQ_MAX = np.pi, 20.0


def test_updates_apply_the_newest_command_and_hold_when_none_arrived():
    hw = FakeHardware(UR, HOME, DT, dq_max=DQ_MAX, ddq_max=DDQ_MAX)
    commands = [q for q, _ in controller_commands(HOME, [np.full(6, 15.0)] * 40)]
    applied = [HOME]
    k = 0
    # Out of phase: the controller's commands 3 and 4 arrive within one update period and
    # none arrives in the next: the update holds, then jumps two commands ahead.
    while k < len(commands):
        if k == 3:
            assert hw.command(commands[3]) and hw.command(commands[4])
            assert hw.step()
            assert not hw.step()       # nothing new: the previous command holds
            applied += [commands[4], commands[4]]
            k = 5
            continue
        hw.command(commands[k])
        hw.step()
        applied.append(commands[k])
        k += 1
    np.testing.assert_allclose(hw.position, commands[-1], atol=1e-12)
    assert hw.stats.commands_overwritten == 1 and hw.stats.steps_without_command == 1
    view = hw.driver_view
    assert view.samples == len(applied) == hw.stats.steps + 1   # the initial state too
    # The batch function on the applied positions agrees; the jump is what the driver sees.
    batch = driver_view(np.array(applied), DQ_MAX, DDQ_MAX, DT)
    np.testing.assert_allclose(view.max_second_difference_ratio,
                               batch.max_second_difference_ratio, rtol=1e-6)
    assert view.second_differences_over >= 2     # the hold and the jump
    lockstep = FakeHardware(UR, HOME, DT, dq_max=DQ_MAX, ddq_max=DDQ_MAX)
    for q_cmd in commands:
        lockstep.command(q_cmd)
        lockstep.step()
    assert lockstep.driver_view.second_differences_over == 0
    assert lockstep.driver_view.steps_over == 0
    assert lockstep.driver_view.worst_second_difference_ratio == pytest.approx(15.0 / 20.0)


def test_a_jump_to_a_far_command_is_a_step_over_dq_max_dt():
    hw = FakeHardware(UR, HOME, DT, dq_max=DQ_MAX, ddq_max=DDQ_MAX)
    target = HOME.copy()
    target[1] += 0.1          # 0.1 rad in 2 ms: 50 rad/s, 15.9 times pi rad/s
    hw.command(target)
    hw.step()
    view = hw.driver_view
    assert view.steps_over == 1 and view.worst_step_ratio == pytest.approx(0.1 / (np.pi * DT))
    assert FakeHardware(UR, HOME, DT).driver_view is None


def test_joint_states_are_stamped_with_the_sampling_time():
    hw = FakeHardware(UR, HOME, DT, start_time=10.0, latency_steps=2)
    assert hw.sample_time == 10.0 and hw.joint_state().stamp == 10.0
    for _ in range(3):
        hw.step()
    assert hw.joint_state().stamp == pytest.approx(10.0 + 3 * DT)
    hw.step(at=12.5)          # an update at an instant of a caller's clock (a ROS timer)
    assert hw.sample_time == 12.5 and hw.joint_state().stamp == 12.5
    assert hw.joint_state(1.0).stamp == 1.0      # an explicit stamp still wins
    assert hw.time == pytest.approx(4 * DT)


def test_from_config_monitors_the_configured_limits():
    # The configuration loads the URDF (pinocchio): skipped in the numpy-only run.
    config_module = pytest.importorskip('joint_limits_qp.config',
                                        reason='the configuration needs pinocchio')
    load_config, load_fake_hardware_config = (config_module.load_config,
                                              config_module.load_fake_hardware_config)
    config = load_config()
    hardware = FakeHardware.from_config(load_fake_hardware_config(), limits=config.limits)
    dq_max, ddq_max = symmetric_limits(config.limits)
    np.testing.assert_array_equal(dq_max, np.abs(config.limits.dq_max))
    assert hardware.driver_view.samples == 1 and hardware.driver_view.steps_over == 0
    assert FakeHardware.from_config(load_fake_hardware_config()).driver_view is None
