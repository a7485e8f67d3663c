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

"""driver_view: the driver's resampling, the step and second-difference ratios, the monitor."""

import json

from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from joint_limits_qp.errors import InvalidLimitsError, InvalidParameterError, InvalidStateError
from joint_limits_qp.harness.driver_view import (
    driver_view,
    DriverView,
    DriverViewMonitor,
    resample_newest,
)
import numpy as np
import pytest

pytestmark = pytest.mark.numpy_only

DT = 0.002


def monitored(positions, dq_max, ddq_max, dt=DT, tolerance=1e-6):
    monitor = DriverViewMonitor(dq_max, ddq_max, dt, tolerance)
    for q in positions:
        monitor.update(q)
    return monitor.view


def assert_same(a: DriverView, b: DriverView):
    assert a.samples == b.samples and a.non_finite == b.non_finite
    assert a.steps_over == b.steps_over
    assert a.second_differences_over == b.second_differences_over
    assert a.second_difference_samples == b.second_difference_samples
    np.testing.assert_array_equal(a.max_step_ratio, b.max_step_ratio)
    np.testing.assert_array_equal(a.max_second_difference_ratio, b.max_second_difference_ratio)


# -- hand-computed ---------------------------------------------------------------------------

def test_hand_computed_ratios_and_counts():
    # dq_max dt = 1 * 0.5 = 0.5; ddq_max dt^2 = 4 * 0.25 = 1.
    q = np.array([[0.0, 0.0], [0.25, 0.0], [1.0, 0.0], [1.0, 0.4], [1.0, 0.4]])
    view = driver_view(q, dq_max=1.0, ddq_max=4.0, dt=0.5)
    # steps: [0.25, 0.75, 0, 0] / 0.5 and [0, 0, 0.4, 0] / 0.5
    np.testing.assert_allclose(view.max_step_ratio, [1.5, 0.8])
    # second differences: joint 0: 0.5, -0.75, 0 ; joint 1: 0, 0.4, -0.4 (over 1)
    np.testing.assert_allclose(view.max_second_difference_ratio, [0.75, 0.4])
    assert view.samples == 5 and view.steps_over == 1 and view.second_differences_over == 0
    assert view.second_difference_samples == 3 and view.non_finite == 0
    assert view.worst_step_ratio == pytest.approx(1.5)
    assert view.worst_second_difference_ratio == pytest.approx(0.75)
    assert view.share_second_differences_over == 0.0
    strict = driver_view(q, dq_max=[1.0, 1.0], ddq_max=[1.0, 4.0], dt=0.5)
    # joint 0's second differences / 0.25: 2, 3, 0: over at two of three samples
    assert strict.second_differences_over == 2
    assert strict.share_second_differences_over == pytest.approx(2 / 3)
    assert_same(strict, monitored(q, [1.0, 1.0], [1.0, 4.0], dt=0.5))


def test_tolerance_decides_a_ratio_of_exactly_one():
    q = np.array([[0.0], [0.5], [1.0]])  # steps of exactly dq_max dt
    assert driver_view(q, 1.0, 1.0, 0.5).steps_over == 0
    assert driver_view(q * (1 + 1e-3), 1.0, 1.0, 0.5, tolerance=1e-6).steps_over == 2
    assert driver_view(q * (1 + 1e-3), 1.0, 1.0, 0.5, tolerance=1e-2).steps_over == 0


def test_few_samples_and_empty_views():
    for k in (0, 1, 2):
        view = driver_view(np.zeros((k, 3)), 1.0, 1.0, DT)
        assert view.samples == k and view.second_difference_samples == 0
        assert view.max_step_ratio.tolist() == [0.0] * 3
        assert view.share_second_differences_over == 0.0
        assert_same(view, monitored(np.zeros((k, 3)), [1.0] * 3, [1.0] * 3))
    empty = DriverViewMonitor(1.0, 1.0, DT).view
    assert empty.samples == 0 and empty.max_step_ratio.shape == (0,)
    assert empty.worst_step_ratio == 0.0


def test_huge_values_and_nan_are_counted_not_crashing():
    q = np.zeros((7, 2))
    q[2, 0] = np.nan
    q[4, 1] = 1e308
    q[5, 1] = -1e308   # the difference overflows: an infinite step
    with np.errstate(over='raise', invalid='raise', divide='raise'):
        view = driver_view(q, 1.0, 1.0, DT)
        same = monitored(q, 1.0, 1.0)
    assert_same(view, same)
    assert view.non_finite == 1
    assert view.max_step_ratio[0] == 0.0   # the NaN joint's steps are left out
    assert view.max_step_ratio[1] == np.inf and view.steps_over == 3
    json.dumps(view.as_dict())
    inf = np.zeros((3, 1))
    inf[1] = np.inf
    assert driver_view(inf, 1.0, 1.0, DT).non_finite == 1
    assert driver_view(inf, 1.0, 1.0, DT).steps_over == 0


def test_as_dict_is_json_ready_and_merge_sums_separate_runs():
    rng = np.random.default_rng(3)
    a = driver_view(np.cumsum(rng.normal(0, 1e-3, (50, 6)), axis=0), np.pi, 10.0, DT)
    b = driver_view(np.cumsum(rng.normal(0, 5e-3, (30, 6)), axis=0), np.pi, 10.0, DT)
    merged = a.merge(b)
    assert merged.samples == 80 and merged.second_difference_samples == 48 + 28
    np.testing.assert_array_equal(merged.max_step_ratio,
                                  np.maximum(a.max_step_ratio, b.max_step_ratio))
    assert merged.second_differences_over == a.second_differences_over + (
        b.second_differences_over)
    assert merged.share_second_differences_over == pytest.approx(
        merged.second_differences_over / 76)
    data = json.loads(json.dumps(merged.as_dict()))
    assert data['samples'] == 80 and len(data['max_step_ratio']) == 6
    assert isinstance(data['worst_step_ratio'], float)
    empty = DriverViewMonitor(1.0, 1.0, DT).view
    assert_same(empty.merge(a), a)
    with pytest.raises(InvalidStateError, match='joints'):
        a.merge(driver_view(np.zeros((3, 2)), 1.0, 1.0, DT))


def test_invalid_arguments_are_named():
    with pytest.raises(InvalidStateError, match='shape'):
        driver_view(np.zeros(4), 1.0, 1.0, DT)
    with pytest.raises(InvalidLimitsError, match='dq_max'):
        driver_view(np.zeros((3, 2)), [1.0, 1.0, 1.0], 1.0, DT)
    with pytest.raises(InvalidLimitsError, match='ddq_max'):
        driver_view(np.zeros((3, 2)), 1.0, [1.0, -1.0], DT)
    with pytest.raises(InvalidLimitsError, match='dq_max'):
        DriverViewMonitor(np.nan, 1.0, DT)
    with pytest.raises(InvalidParameterError, match='dt'):
        driver_view(np.zeros((3, 2)), 1.0, 1.0, 0.0)
    with pytest.raises(InvalidParameterError, match='tolerance'):
        DriverViewMonitor(1.0, 1.0, DT, tolerance=-1.0)
    monitor = DriverViewMonitor([1.0, 1.0], 1.0, DT)
    with pytest.raises(InvalidStateError, match='3 values for 2 joints'):
        monitor.update([0.0, 0.0, 0.0])


# -- resampling ------------------------------------------------------------------------------

def test_resample_newest_on_time_commands_is_the_identity():
    times = 1.0 + DT * np.arange(10)
    commands = np.arange(20.0).reshape(10, 2)
    instants, applied = resample_newest(times, commands, DT)
    np.testing.assert_allclose(instants, times, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(applied, commands)


def test_resample_late_dropped_duplicated_and_reordered_commands():
    p = 1.0
    # 0: on time; 1: late by 0.4 (applied at 2); 2: dropped (never sent);
    # 3 sent twice at the same time (the second, 33, wins); 4 arrives before 3 in the list;
    # 5 and 5b within one period: only the newer (55) is ever applied.
    times = [0.0, 1.4, 3.0, 3.0, 2.9, 5.0, 5.5]
    values = [0.0, 1.0, 3.0, 33.0, 4.0, 5.0, 55.0]
    instants, applied = resample_newest(times, np.array(values)[:, None], p, end=7.0)
    assert instants.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    # at 1: the command of 1.4 has not arrived, 0 holds; at 2: 1 (late, applied once);
    # at 3: 33 (the later of equal times; 4 arrived at 2.9 and is overwritten); 4: hold.
    assert applied[:, 0].tolist() == [0.0, 0.0, 1.0, 33.0, 33.0, 5.0, 55.0, 55.0]


def test_resample_drops_instants_before_the_first_command_and_honours_start():
    instants, applied = resample_newest([0.01, 0.02], [[1.0], [2.0]], 0.004, start=0.0)
    np.testing.assert_allclose(instants, [0.012, 0.016, 0.02])
    assert applied[:, 0].tolist() == [1.0, 1.0, 2.0]
    instants, _ = resample_newest([0.0, 1.0], [[1.0], [2.0]], 0.5, start=0.3, end=0.2)
    assert instants.size == 0
    instants, applied = resample_newest([], np.zeros((0, 6)), DT)
    assert instants.shape == (0,) and applied.shape == (0, 6)


def test_resample_rejects_bad_shapes_and_times():
    with pytest.raises(InvalidStateError, match='commands of shape'):
        resample_newest([0.0, 1.0], np.zeros((3, 2)), DT)
    with pytest.raises(InvalidStateError, match='commands of shape'):
        resample_newest([0.0, 1.0], np.zeros(2), DT)
    with pytest.raises(InvalidStateError, match='times must be 1-D'):
        resample_newest(np.zeros((2, 1)), np.zeros((2, 2)), DT)
    with pytest.raises(InvalidStateError, match='non-finite'):
        resample_newest([0.0, np.nan], np.zeros((2, 2)), DT)
    with pytest.raises(InvalidStateError, match='end'):
        resample_newest([0.0, 1.0], np.zeros((2, 2)), DT, end=np.inf)
    with pytest.raises(InvalidParameterError, match='period'):
        resample_newest([0.0, 1.0], np.zeros((2, 2)), -DT)


def test_a_controller_out_of_phase_shows_the_hold_and_jump():
    # A smooth ramp at 0.6 of the velocity limit, commanded every 2 ms but arriving with a
    # jitter that sometimes puts two commands (or more) into one driver period.
    rng = np.random.default_rng(0)
    k = np.arange(2000)
    ramp = (0.6 * np.pi * DT * k)[:, None]
    on_time = driver_view(resample_newest(k * DT, ramp, DT)[1], np.pi, 50.0, DT)
    assert on_time.steps_over == 0 and on_time.second_differences_over == 0
    arrival = k * DT + 0.001 + rng.uniform(-0.0012, 0.0012, k.size)
    _, applied = resample_newest(arrival, ramp, DT, start=0.0)
    jittered = driver_view(applied, np.pi, 50.0, DT)
    assert jittered.second_differences_over > 0      # hold one period, jump the next
    assert jittered.steps_over > 0                   # a double step: 1.2 dq_max dt
    assert jittered.worst_step_ratio >= 1.2 - 1e-9


# -- the monitor agrees with the batch function exactly --------------------------------------

positions = st.integers(1, 4).flatmap(lambda n: hnp.arrays(
    float, st.tuples(st.integers(0, 40), st.just(n)),
    elements=st.one_of(st.floats(-10.0, 10.0), st.floats(allow_nan=True, allow_infinity=True,
                                                         width=64))))


@settings(max_examples=150, deadline=None)
@given(positions, st.floats(0.1, 10.0), st.floats(1.0, 100.0), st.floats(1e-4, 0.1),
       st.sampled_from([0.0, 1e-6, 0.5]))
def test_monitor_equals_driver_view(q, dq_max, ddq_max, dt, tolerance):
    n = q.shape[1]
    dq = np.linspace(dq_max, 2 * dq_max, n)
    with np.errstate(over='raise', invalid='raise', divide='raise'):
        batch = driver_view(q, dq, ddq_max, dt, tolerance)
        incremental = monitored(q, dq, ddq_max, dt, tolerance)
    assert_same(batch, incremental)
    assert batch.non_finite == int((~np.isfinite(q)).any(axis=1).sum())
    assert (batch.max_step_ratio >= 0.0).all()


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(-5.0, 5.0)), min_size=1,
                max_size=30), st.floats(0.01, 0.3))
def test_resample_agrees_with_a_loop_over_instants(pairs, period):
    times = np.array([t for t, _ in pairs])
    values = np.array([[v] for _, v in pairs])
    instants, applied = resample_newest(times, values, period)
    assert instants[0] == times.min() and instants[-1] <= times.max() + 1e-9
    for t, got in zip(instants, applied[:, 0], strict=True):
        arrived = [i for i in range(len(times)) if times[i] <= t]
        newest = max(arrived, key=lambda i: (times[i], i))
        assert got == values[newest, 0]
