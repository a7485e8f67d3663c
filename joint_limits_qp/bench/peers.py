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

r"""The peers, measured in the same run: pink, plain clipping, TSID.

pink (PyPI ``pin-pink``, an optional benchmark extra: ``requirements-bench.txt``) is the Python
alternative a user would reach for: velocity-level differential IK on pinocchio. It drives the
same UR5e pick-and-place at 500 Hz (same URDF, same task limits, same goal splines, same goal
tolerances), with its :class:`ConfigurationLimit`, :class:`VelocityLimit` and
:class:`AccelerationLimit`, solved with proxsuite through qpsolvers. The two runs get the same
limits report (:func:`limits_report`) on what each commands: the positions, the velocities and
the accelerations (for pink, the difference of successive velocities over ``dt``).

The plain reference for the joint-space box QP (28), clipping the reference into the bounds,
is timed with the growth (:func:`~joint_limits_qp.bench.cases.joint_space_growth`).

TSID (PyPI ``tsid``) runs in an environment of its own (its wheel pins its own pinocchio), as
a subprocess: :mod:`~joint_limits_qp.bench.tsid_peer` computes ``TaskJointPosVelAccBounds`` for
the states given to it and times it; here the result is compared with our ``viability``
method on the same states.
"""

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import tempfile
import time
from typing import Optional

import numpy as np

from .stats import Distribution
from ..harness.metrics import limits_report


def pink_version() -> Optional[str]:
    try:
        from importlib.metadata import version
        return version('pin-pink')
    except Exception:  # not installed (PackageNotFoundError), or metadata unreadable
        return None


#: proxsuite's tolerance for pink, near ours (BoxQP: 1e-11): with qpsolvers' default the
#: solver's residual alone makes pink's velocities chatter ~20 times more.
PINK_SOLVER_OPTIONS = {'eps_abs': 1e-9, 'eps_rel': 0.0}


def run_pink(config, task, max_steps: int, acceleration_limit: bool = True,
             solver_options: Optional[dict] = None) -> dict:
    """Pink's differential IK on the pick-and-place; ``{'skipped': why}`` without pink.

    Each 500 Hz step: the goal spline's pose at ``t`` is the target of a ``FrameTask`` on
    ``tool0`` (position and orientation costs 1, pink's default gain 1); ``solve_ik`` with the
    configuration and velocity limits (and, with ``acceleration_limit``, pink's
    ``AccelerationLimit``) of the task limits of ``config/ur5e.yaml``, solver ``proxqp``; the
    velocity is integrated over ``dt``. A goal counts as reached, as in our loop, once its
    spline has ended and the tool is within the goal tolerances; it is held ``settle_time``
    before the next is sent, or given up after ``goal_timeout``; the run ends after the last.

    When the QP with the acceleration limit has no solution (pink raises ``NoSolutionFound``),
    the step is solved again without it, as a user would have to (counted in ``fallbacks``,
    and timed: the user pays for both solves); when that fails too the velocity is set to zero
    (``failures``). ``solver_options`` go to proxsuite (default :data:`PINK_SOLVER_OPTIONS`).
    """
    try:
        import pink
        from pink.exceptions import NoSolutionFound
        from pink.limits import AccelerationLimit, ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask
    except ImportError as error:
        return {'skipped': f'pink is not installed ({error}); pip install -r '
                           'requirements-bench.txt'}
    import logging
    import warnings

    import pinocchio as pin

    from ..config import load_fake_hardware_config
    from ..control_loop import goal_pose
    from ..motion.model import RobotModel
    from ..motion.trajectory import CartesianReference

    robot = RobotModel.from_urdf(config.urdf or None, joint_names=config.joint_names,
                                 base_frame=config.base_frame, tool_frame=config.tool_frame)
    if not robot._identity_order or not robot._base_is_root:
        return {'skipped': 'the pink peer needs the joints in URDF order and base = root'}
    model = robot.model   # a fresh model: its limits become the task's
    limits = config.limits
    model.lowerPositionLimit = np.array(limits.q_min)
    model.upperPositionLimit = np.array(limits.q_max)
    model.velocityLimit = np.array(limits.dq_max)
    q0 = np.array(load_fake_hardware_config().initial_positions, dtype=float)
    configuration = pink.Configuration(model, model.createData(), q0)
    frame_task = FrameTask(config.tool_frame, position_cost=1.0, orientation_cost=1.0)
    basic_limits = [ConfigurationLimit(model), VelocityLimit(model)]
    accel = AccelerationLimit(model, np.array(limits.ddq_max)) if acceleration_limit else None
    pink_limits = basic_limits + ([accel] if accel is not None else [])
    dt = config.dt
    options = dict(PINK_SOLVER_OPTIONS if solver_options is None else solver_options)
    reference = CartesianReference(robot.pose(q0), config.spline, 0.0)
    goals = [goal_pose(goal) for goal in _goals(task)]
    names = [w.name for w in task.waypoints]
    q_log = np.full((max_steps, model.nq), math.nan)
    dq_log = np.full((max_steps, model.nq), math.nan)
    step_ns = np.empty(max_steps, dtype=np.int64)
    goal_index = 0
    reference.set_goal(0.0, goals[0])
    sent_at, reached_at = 0.0, None
    outcomes = []
    fallbacks = failures = 0
    clock = time.perf_counter_ns
    steps = max_steps
    root = logging.getLogger()
    level = root.level
    # pink logs every configuration beyond a limit (safety_break=False) and numpy warns
    # about the square root of a negative distance: counted in the report instead.
    root.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            for k in range(max_steps):
                t = k * dt
                start = clock()
                frame_task.set_target(reference.sample(t).pose)
                try:
                    velocity = pink.solve_ik(configuration, [frame_task], dt, solver='proxqp',
                                             limits=pink_limits, safety_break=False,
                                             **options)
                except NoSolutionFound:
                    fallbacks += 1
                    try:
                        velocity = pink.solve_ik(configuration, [frame_task], dt,
                                                 solver='proxqp', limits=basic_limits,
                                                 safety_break=False, **options)
                    except NoSolutionFound:
                        failures += 1
                        velocity = np.zeros(model.nv)
                configuration.integrate_inplace(velocity, dt)
                if accel is not None:
                    accel.set_last_integration(velocity, dt)
                step_ns[k] = clock() - start
                q_log[k] = configuration.q
                dq_log[k] = velocity
                reached = False
                if reference.finished(t):
                    pose = configuration.get_transform_frame_to_world(config.tool_frame)
                    goal = goals[goal_index]
                    distance = float(np.linalg.norm(goal.translation - pose.translation))
                    angle = float(np.linalg.norm(pin.log3(goal.rotation @ pose.rotation.T)))
                    reached = (distance <= config.position_tolerance
                               and angle <= config.orientation_tolerance)
                if not reached:
                    reached_at = None
                elif reached_at is None:
                    reached_at = t
                settled = reached and t - reached_at >= task.settle_time
                if settled or t - sent_at >= task.goal_timeout:
                    outcomes.append({'name': names[goal_index], 'reached': bool(settled),
                                     'sent_s': sent_at, 'done_s': t})
                    goal_index += 1
                    if goal_index == len(goals):
                        steps = k + 1
                        break
                    reference.set_goal(t, goals[goal_index])
                    sent_at, reached_at = t, None
    finally:
        root.setLevel(level)
    q_log, dq_log = q_log[:steps], dq_log[:steps]
    ddq_log = np.diff(np.vstack((np.zeros((1, model.nv)), dq_log)), axis=0) / dt
    return {
        'version': pink_version(),
        'solver': 'proxqp (qpsolvers)',
        'solver_options': options,
        'limits': ['ConfigurationLimit', 'VelocityLimit']
        + (['AccelerationLimit'] if accel is not None else []),
        'steps': int(steps),
        'step': Distribution.of(step_ns[:steps]).as_dict(),
        'goals': outcomes,
        'goals_reached': sum(o['reached'] for o in outcomes),
        'goals_sent': len(outcomes),
        'fallbacks_without_acceleration_limit': fallbacks,
        'failures': failures,
        'limits_report': limits_report(q_log, dq_log, ddq_log, limits, dt),
    }


def _goals(task):
    from ..interfaces.state import PoseGoal
    return [PoseGoal(0.0, task.frame_id, w.position, w.quaternion_xyzw) for w in task.waypoints]


def default_tsid_python() -> Optional[str]:
    """``$JLQP_TSID_PYTHON`` (the interpreter of an environment with ``tsid``), or ``None``."""
    return os.environ.get('JLQP_TSID_PYTHON') or None


def run_tsid(python: Optional[str], states_q, states_dq, limits, dt, urdf, ours,
             timeout: float = 600.0) -> dict:
    """Run TSID's ``TaskJointPosVelAccBounds`` on the states, in its own interpreter ``python``.

    ``ours`` is a :class:`~joint_limits_qp.limits.BoundMethod` (``viability``) evaluated on
    the same states for the comparison. The robot is built from the URDF first and, if that
    fails, from a pinocchio model; each attempt is recorded. Returns what TSID gave (bounds
    agreement, timing), or ``{'failed': ...}`` with where and how each attempt failed.
    """
    if python is None:
        return {'skipped': 'no TSID environment (create one outside the repository, e.g. '
                           'python3 -m venv TSID_VENV && TSID_VENV/bin/pip install tsid, '
                           'then set JLQP_TSID_PYTHON=TSID_VENV/bin/python)'}
    script = Path(__file__).with_name('tsid_peer.py')
    attempts = []
    with tempfile.TemporaryDirectory() as folder:
        request = Path(folder) / 'request.npz'
        answer = Path(folder) / 'answer.npz'
        np.savez(request, q=states_q, dq=states_dq, q_min=limits.q_min, q_max=limits.q_max,
                 dq_max=limits.dq_max, ddq_max=limits.ddq_max, dt=dt, urdf=str(urdf))
        for source in ('urdf', 'model'):
            attempt = _tsid_attempt(python, script, request, answer, source, timeout)
            attempts.append(attempt)
            if attempt.get('ok'):
                break
        else:
            return {'failed': '; '.join(f'{a["source"]}: {a["failed"]}' for a in attempts),
                    'python': python, 'attempts': attempts}
        result = np.load(answer)
        lower, upper, times = result['lower'], result['upper'], result['step_ns']
    ours_lower = np.empty_like(lower)
    ours_upper = np.empty_like(upper)
    for k in range(lower.shape[0]):
        ours_lower[k], ours_upper[k] = ours.bounds(states_q[k], states_dq[k])
    viable = limits.is_viable(states_q, states_dq).all(axis=1)
    difference = np.maximum(np.abs(lower - ours_lower), np.abs(upper - ours_upper))
    agree = difference <= 1e-6 * np.maximum(np.abs(ours_upper - ours_lower), 1.0)
    return {
        'python': python,
        'attempts': attempts,
        'versions': attempts[-1].get('versions'),
        'states': int(lower.shape[0]),
        'viable_states': int(viable.sum()),
        'max_abs_difference_viable': float(difference[viable].max()) if viable.any() else None,
        'agreeing_joint_states_viable': float(agree[viable].mean()) if viable.any() else None,
        'max_abs_difference_all': float(difference.max()),
        'step': Distribution.of(times).as_dict(),
    }


def _tsid_attempt(python, script, request, answer, source, timeout) -> dict:
    try:
        completed = subprocess.run([python, str(script), str(request), str(answer), source],
                                   capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as error:
        return {'source': source, 'failed': f'{type(error).__name__}: {error}'}
    meta = _last_json_line(completed.stdout) or {}
    if completed.returncode == 0 and answer.exists():
        return {'source': source, 'ok': True, 'versions': meta.get('versions')}
    code = completed.returncode
    if code < 0:
        try:
            how = f'killed by {signal.Signals(-code).name}'
        except ValueError:
            how = f'killed by signal {-code}'
    else:
        how = f'exit code {code}'
    stderr = [line for line in completed.stderr.strip().splitlines()
              if 'already registered' not in line]
    said = meta.get('error') or (stderr[-1] if stderr else '')
    return {'source': source, 'stage': meta.get('stage'), 'versions': meta.get('versions'),
            'failed': f'at {meta.get("stage")}: {said} ({how})'.replace(':  (', ': ('),
            'returncode': code}


def _last_json_line(text: str) -> Optional[dict]:
    for line in reversed(text.strip().splitlines()):
        try:
            value = json.loads(line)
        except ValueError:
            continue
        if isinstance(value, dict):
            return value
    return None


def _tail(text: str, lines: int = 3) -> str:
    return '\n'.join(text.strip().splitlines()[-lines:])


__all__ = ['default_tsid_python', 'limits_report', 'pink_version', 'run_pink', 'run_tsid']
