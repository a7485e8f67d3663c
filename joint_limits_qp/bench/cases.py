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

"""The measurements: each part of the control step alone, the libraries' floor, the growth.

Every function here takes recorded inputs (:mod:`~joint_limits_qp.bench.workload`) and returns
plain dicts of :class:`~joint_limits_qp.bench.stats.Distribution` values, so that the runner
can write them to JSON as they are.

The library calls are made exactly as the package makes them: the five pinocchio calls of
:meth:`~joint_limits_qp.motion.model.RobotModel.kinematics`, and proxsuite's ``update`` + ``solve``
on the solver that :class:`~joint_limits_qp.motion.qp.BoxQP` configures (same settings, same warm
start, same ``mu_in``). Their sum is the floor of a Cartesian step: what the step would cost if all
of our Python around them were free.
"""

import dataclasses
from typing import Dict, Sequence

import numpy as np

from .stats import Distribution, Exponent, fit_exponent, time_calls
from .workload import cartesian_inputs, LoopRun, run_joint_space
from ..interfaces.messages import joint_state_from_msg
from ..limits import make, METHODS
from ..motion.integration import integrate
from ..motion.qp import BoxQP, clip_solution, JointSpaceQP


def _dist(samples) -> dict:
    return Distribution.of(samples).as_dict()


def method_parameters(config, name) -> dict:
    """The configured parameters of method ``name`` (``config/ur5e.yaml``)."""
    return config.params_for(name)


#: The jerk limit of the bench's ``viability_jerk``, per rad/s^2 of ``ddq_max`` (1/s): the
#: acceleration can go from 0 to its limit in 20 ms.
BENCH_JERK_PER_ACCELERATION = 50.0


def with_bench_jerk(name, limits):
    """``limits``, with the bench's jerk limit if method ``name`` needs one they lack."""
    if METHODS[name].uses_previous_acceleration and limits.dddq_max is None:
        return dataclasses.replace(limits, dddq_max=BENCH_JERK_PER_ACCELERATION * limits.ddq_max)
    return limits


def bounds_per_method(limits, dt, states: Sequence, steps: int, params_of,
                      previous: Sequence = None) -> Dict[str, dict]:
    """``bounds(q, dq)`` of every method alone, on ``states`` (cycled).

    A method that needs a jerk limit (``viability_jerk``) gets :data:`BENCH_JERK_PER_ACCELERATION`
    times each joint's ``ddq_max`` when the limits have none, and ``previous``, the acceleration
    commanded before each state (zero when not given), as ``bounds(q, dq, ddq_prev)``.
    """
    out = {}
    for name in METHODS:
        method = make(name, with_bench_jerk(name, limits), dt, **params_of(name))
        inputs = states
        if method.uses_previous_acceleration and previous is not None:
            inputs = [(q, dq, ddq) for (q, dq), ddq in zip(states, previous, strict=True)]
        out[name] = _dist(time_calls(method.bounds, inputs, steps))
    return out


def pinocchio_kinematics(model):
    """The pinocchio calls of :meth:`RobotModel.kinematics`, without the wrapper around them."""
    import pinocchio as pin

    pmodel, data, tool = model.model, model.data, model.tool_id
    zero = np.zeros(pmodel.nv)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    forward = pin.forwardKinematics
    jacobians = pin.computeJointJacobians
    placement = pin.updateFramePlacement
    jacobian = pin.getFrameJacobian
    drift = pin.getFrameClassicalAcceleration

    def call(q, dq):
        forward(pmodel, data, q, dq, zero)
        jacobians(pmodel, data)
        placement(pmodel, data, tool)
        jacobian(pmodel, data, tool, lwa)
        drift(pmodel, data, tool, lwa)

    return call


def proxsuite_update_solve(problems):
    """The proxsuite ``update`` + ``solve`` calls as :class:`BoxQP` calls them, on a fresh BoxQP.

    The solver is initialised with the first problem (untimed, as in the loop), so the timed
    calls are warm-started updates like every step after the first.
    """
    n = problems[0][0].shape[0]
    qp = BoxQP(n)
    qp.solve(*problems[0])
    solver = qp._solver
    mu_in = qp._mu_in

    def call(H, g, lower, upper):
        solver.update(H=H, g=g, l_box=lower, u_box=upper, mu_in=mu_in)
        solver.solve()

    return call


def cartesian_parts(run: LoopRun, model, controller_factory, bounds, dt, problems, steps):
    """Each part of the Cartesian step alone, and the step itself, on the run's inputs.

    Returns:
        ``(parts, library)``: our parts (conversion, reference sampling, bounds, kinematics
        wrapper, BoxQP wrapper, Cartesian solve, the whole Cartesian step) and the library
        calls (pinocchio kinematics, proxsuite update + solve), each a distribution.
    """
    inputs = cartesian_inputs(run)
    states = [(q, dq) for q, dq, _ in inputs]
    parts = {}
    parts['joint_state_from_msg'] = _dist(
        time_calls(joint_state_from_msg, [(m,) for m in run.messages], steps))
    parts['bounds'] = _dist(time_calls(bounds.bounds, states, steps))
    parts['RobotModel.kinematics'] = _dist(time_calls(model.kinematics, states, steps))
    box = BoxQP(problems[0][0].shape[0])
    box.solve(*problems[0])
    parts['BoxQP.solve'] = _dist(time_calls(box.solve, problems, steps))
    solve_inputs = [(q, dq, point, lower, upper) for (q, dq, point), (_, _, lower, upper)
                    in zip(inputs, problems, strict=False)]
    parts['CartesianController.solve'] = _dist(
        time_calls(controller_factory().solve, solve_inputs, steps))
    controller = controller_factory()

    def cartesian_step(q, dq, point):
        lower, upper = bounds.bounds(q, dq)
        solution = controller.solve(q, dq, point, lower, upper)
        return integrate(q, dq, solution.ddq, dt)

    parts['cartesian_step'] = _dist(time_calls(cartesian_step, inputs, steps))
    library = {
        'pinocchio_kinematics': _dist(time_calls(pinocchio_kinematics(model), states, steps)),
        'proxsuite_update_solve': _dist(time_calls(proxsuite_update_solve(problems), problems,
                                                   steps)),
    }
    library['floor_p50_us'] = (library['pinocchio_kinematics']['p50_us']
                               + library['proxsuite_update_solve']['p50_us'])
    library['floor_p99_us'] = (library['pinocchio_kinematics']['p99_us']
                               + library['proxsuite_update_solve']['p99_us'])
    return parts, library


def _growth_entry(sizes, dists) -> dict:
    p50 = [d['p50_us'] for d in dists]
    exponent: Exponent = fit_exponent(sizes, p50)
    return {'n': list(sizes), 'p50_us': p50, 'p99_us': [d['p99_us'] for d in dists],
            'p999_us': [d['p999_us'] for d in dists], 'max_us': [d['max_us'] for d in dists],
            'exponent': exponent.overall, 'exponent_largest': exponent.largest}


def joint_space_growth(sizes, steps, record_steps, dt=0.002):
    """The bounds of every method, the joint-space QP (28) and clipping, for ``n`` joints.

    For each ``n`` one joint-space closed loop (:func:`run_joint_space`) gives the states,
    references and bounds, which every timed call then cycles through.
    """
    bounds = {name: [] for name in METHODS}
    qp, clip = [], []
    agreement = []
    for n in sizes:
        run = run_joint_space(n, record_steps, dt)
        states = list(zip(run.q, run.dq, strict=True))
        for name in METHODS:
            if METHODS[name].uses_previous_acceleration:
                # The states of its own loop (a jerk-limited run brakes earlier and holds at
                # the limits), with the previous acceleration.
                own = run_joint_space(n, record_steps, dt, method=name, params={},
                                      jerk_per_acceleration=BENCH_JERK_PER_ACCELERATION)
                method = make(name, own.limits, dt)
                inputs = list(zip(own.q, own.dq, own.ddq_prev, strict=True))
                bounds[name].append(_dist(time_calls(method.bounds, inputs, steps)))
                continue
            method = make(name, run.limits, dt, **({'p': 2.0} if name == 'invariance' else {}))
            bounds[name].append(_dist(time_calls(method.bounds, states, steps)))
        problems = list(zip(run.reference, run.lower, run.upper, strict=True))
        solver = JointSpaceQP(n)
        qp.append(_dist(time_calls(solver.solve, problems, steps)))
        clip.append(_dist(time_calls(clip_solution, problems, steps)))
        # proxsuite and the closed form must agree for the comparison to mean anything.
        check = JointSpaceQP(n)
        worst = 0.0
        for reference, lower, upper in problems[:500]:
            x = check.solve(reference, lower, upper).x
            closed_form = clip_solution(reference, lower, upper)
            worst = max(worst, float(np.max(np.abs(x - closed_form))))
        agreement.append(worst)
    return {
        'bounds': {name: _growth_entry(sizes, dists) for name, dists in bounds.items()},
        'joint_space_qp': _growth_entry(sizes, qp),
        'clip': _growth_entry(sizes, clip),
        'qp_vs_clip_max_abs_difference': agreement,
    }


__all__ = ['bounds_per_method', 'cartesian_parts', 'joint_space_growth', 'method_parameters',
           'pinocchio_kinematics', 'proxsuite_update_solve']
