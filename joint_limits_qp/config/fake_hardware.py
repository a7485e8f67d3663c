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

"""The fake hardware section: start, noise and rate against the URDF."""

from dataclasses import dataclass
from typing import Any, Mapping, Tuple

import numpy as np

from .reading import (
    _above,
    _check_type,
    _fill,
    _group_overrides,
    _positive,
    _read_file,
    _section,
    _urdf_model,
)
from .schema import EPS, FAKE_HARDWARE_PARAMETERS
from ..errors import ConfigError


@dataclass(frozen=True)
class FakeHardwareConfig:
    joint_names: Tuple[str, ...]
    initial_positions: np.ndarray
    rate: float
    noise_std: float
    latency_steps: int
    seed: int

    @property
    def dt(self) -> float:
        return 1.0 / self.rate


def _check_fake_hardware_against_urdf(node, names, v):
    """The fake hardware's start, noise and rate within what the simulated arm can be.

    Against the package's URDF (skipped for joints it does not have): the initial positions
    within its position limits; the noise below the narrowest position range (noise as wide
    as a joint's range is no measurement of it, and 1e154 rad of it overflows the bounds);
    the rate below ``min dq_max / (eps max|q|)``: the reported velocity is one step's position
    change, ``(q_cmd - q) / dt``, whose rounding ``eps |q| / dt`` would reach the velocity limit
    (2.2e15 Hz for the UR5e).
    """
    model = _urdf_model(joint_names=names)
    if model is None:
        return
    low, high = np.asarray(model.q_min, dtype=float), np.asarray(model.q_max, dtype=float)
    limited = np.isfinite(low) & np.isfinite(high) & (low < high)
    q0 = np.asarray(v['initial_positions'], dtype=float)
    for i, name in enumerate(names):
        if limited[i] and not low[i] <= q0[i] <= high[i]:
            raise ConfigError(
                f"{node}: initial_positions of {name!r} is {q0[i]:g} rad, outside the URDF's "
                f'position limits [{low[i]:g}, {high[i]:g}]')
    if limited.any():
        narrowest = float(np.min((high - low)[limited]))
        _above(node, 'noise_std', v['noise_std'], narrowest,
               "the narrowest of the URDF's position ranges: such noise is no measurement")
        speed = np.asarray(model.dq_max, dtype=float)
        speed = speed[np.isfinite(speed) & (speed > 0.0)]
        largest_q = float(max(np.max(np.abs(low[limited])), np.max(np.abs(high[limited]))))
        if speed.size:
            highest = float(np.min(speed)) / (EPS * largest_q)
            _above(node, 'rate', v['rate'], highest,
                   'beyond it the velocity reported from one step, (q_cmd - q) / dt, '
                   'is rounding as large as the velocity limit')


def load_fake_hardware_config(path=None, overrides=None) -> FakeHardwareConfig:
    """Read and validate the ``fake_hardware`` section.

    Raises:
        ConfigError: as :func:`load_config`.
    """
    node = 'fake_hardware'
    grouped = _group_overrides(overrides)
    return _fake_hardware(_section(_read_file(path), node, FAKE_HARDWARE_PARAMETERS, grouped))


def fake_hardware_from_parameters(parameters: Mapping[str, Any]) -> FakeHardwareConfig:
    """Validate a ``fake_hardware`` parameter dictionary (the ROS node's), as the file's.

    Raises:
        ConfigError: as :func:`load_fake_hardware_config`, naming the key.
    """
    return _fake_hardware(_section({'fake_hardware': {'ros__parameters': dict(parameters)}},
                                   'fake_hardware', FAKE_HARDWARE_PARAMETERS, {}))


def _fake_hardware(raw) -> FakeHardwareConfig:
    node = 'fake_hardware'
    names = _check_type(node, 'joint_names',
                        raw.get('joint_names', FAKE_HARDWARE_PARAMETERS['joint_names'].default),
                        FAKE_HARDWARE_PARAMETERS['joint_names'])
    v = _fill(node, raw, FAKE_HARDWARE_PARAMETERS, len(names))
    _positive(node, 'rate', v['rate'])
    if v['rate'] < 1.0:
        raise ConfigError(f'{node}: rate must be >= 1 Hz, got {v["rate"]!r} (the rate is in '
                          'Hz, not the period in s)')
    _positive(node, 'noise_std', v['noise_std'], allow_zero=True)
    if v['latency_steps'] < 0:
        raise ConfigError(f'{node}: latency_steps must be >= 0, got {v["latency_steps"]}')
    _check_fake_hardware_against_urdf(node, names, v)
    return FakeHardwareConfig(tuple(names), np.array(v['initial_positions']), v['rate'],
                              v['noise_std'], v['latency_steps'], v['seed'])


__all__ = ['FakeHardwareConfig', 'fake_hardware_from_parameters', 'load_fake_hardware_config']
