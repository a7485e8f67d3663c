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

r"""The box-constrained QP of Testa et al. (HFR 2023), eqs. (28) and (31), solved with proxsuite.

Both problems have the form

.. math::

    \min_{\ddot q}\ \tfrac12 \ddot q^T H \ddot q + g^T \ddot q
    \quad \text{s.t.}\quad b_l \le \ddot q \le b_u

- joint space, (28) with the reference (29): ``H = I``, ``g = -ddq_r``;
- Cartesian, (31) with the reference (32): ``H = J^T J + R``, ``g = -J^T (ddx_r - dJ dq)``,
  where ``R`` is a small regularisation (see :mod:`joint_limits_qp.cartesian`).

One :class:`BoxQP` holds one proxsuite dense solver with box constraints for the whole run, and
warm-starts each solve from the previous solution.

Bounded time. proxsuite counts two loops: an outer (proximal) loop capped by ``max_iter`` and,
inside each outer iteration, a semi-smooth Newton loop capped by ``max_iter_in`` (1500 by
default). With only the outer cap, one solve of a badly scaled problem ran 1,501,000 inner
iterations (seconds). :class:`BoxQP` sets both, so one solve costs at most
``max_iter * (max_iter_in + 1)`` iterations, a fixed budget; the UR5e's solves take 1-7.
Inputs that are not finite are not sent to the solver at all (status ``NON_FINITE_INPUT``). After
a solve that did not succeed the next one starts cold: a warm start from a failed solve (or
from a proximal parameter driven to its floor) made ordinary solves take thousands of
iterations.
"""

from dataclasses import dataclass
import math
import time
from typing import Optional

import numpy as np
import proxsuite

from .errors import InvalidParameterError


@dataclass(frozen=True)
class QPSolution:
    """The result of one solve.

    Attributes:
        x: the optimal accelerations.
        z_box: the box constraints' duals (positive where the upper bound is active,
            negative where the lower bound is).
        status: proxsuite's status name, ``'PROXQP_SOLVED'`` on success; ``'NON_FINITE_INPUT'``
            when ``H``, ``g`` or the bounds were not finite (the solver was not called).
        iterations: the solver's iteration count.
        solve_time_us: wall time of the update and solve, in microseconds.
        slack: :class:`RowQP` only: each row's slack ``sigma_i >= 0`` (in the row's units);
            ``None`` for a box QP.
        slack_used: the rows whose slack exceeds :data:`SLACK_TOLERANCE` (the row was not met
            as written: the joint bounds won); 0 for a box QP.
    """

    x: np.ndarray
    z_box: np.ndarray
    status: str
    iterations: int
    solve_time_us: float
    slack: Optional[np.ndarray] = None
    slack_used: int = 0

    @property
    def solved(self) -> bool:
        return self.status == 'PROXQP_SOLVED'


class BoxQP:
    """A reusable proxsuite dense QP with only box constraints, warm-started across solves.

    Args:
        n: number of variables.
        eps_abs: proxsuite's absolute tolerance on the residuals (the duality gap's is 10x).
        max_iter: cap on proxsuite's outer iterations per solve.
        max_iter_in: cap on its inner iterations per outer iteration (see the module).
    """

    #: Status of a solve whose inputs were not finite.
    NON_FINITE_INPUT = 'NON_FINITE_INPUT'

    def __init__(self, n, eps_abs=1e-11, max_iter=100, max_iter_in=20):
        if int(n) != n or n < 1:
            raise InvalidParameterError(f'a QP needs n >= 1 variables, got {n}')
        for name, value in (('max_iter', max_iter), ('max_iter_in', max_iter_in)):
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise InvalidParameterError(f'{name} must be an integer >= 1, got {value!r}')
        self.n = int(n)
        self._solver = proxsuite.proxqp.dense.QP(self.n, 0, 0, True)
        settings = self._solver.settings
        settings.eps_abs = eps_abs
        settings.eps_rel = 0.0
        # Primal and dual residuals alone do not enforce complementarity: warm-started from the
        # previous result, proxsuite may stop with a bound's multiplier still non-zero while
        # the bound is inactive (x off the optimum by 0.05 on the Section 3 kind of sequence,
        # by up to 0.6 on random box QPs). Checking the duality gap too keeps x within 1e-9
        # of the exact solution wherever the unconstrained optimum is at least 0.1 from a
        # bound; nearer, the problem is degenerate and x is only good to ~1e-10 / distance
        # (a few 1e-6 at worst; see test/test_qp.py). The gap cannot be computed to better
        # than ~2e-11 for references of ~1e4 (Section 3, CBF): a tighter gap tolerance makes
        # such solves end at max_iter, hence 10 eps_abs plus a relative 1e-13.
        settings.check_duality_gap = True
        settings.eps_duality_gap_abs = 10.0 * eps_abs
        settings.eps_duality_gap_rel = 1e-13
        settings.max_iter = int(max_iter)
        settings.max_iter_in = int(max_iter_in)
        settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        settings.verbose = False
        self._initialized = False
        # The bytes of the H last sent: comparing them costs ~0.1 us where np.array_equal
        # costs ~1.5 us, and equal bytes mean an equal matrix (the converse fails only for
        # -0.0 against 0.0, where sending H again changes nothing).
        self._last_H = None
        # The warm start also inherits the previous solve's proximal parameter, which ends
        # near its minimum (1e-8); restarting from there with the duality-gap check can take
        # 1000+ iterations on degenerate problems. Resetting it each solve keeps x, y, z warm
        # and the iteration count below ~20.
        self._mu_in = 1e-3

    def solve(self, H, g, lower, upper) -> QPSolution:
        """Solve ``min 1/2 x^T H x + g^T x`` subject to ``lower <= x <= upper``.

        ``H`` is only sent to the solver when it changed since the last call (the joint-space
        QP keeps ``H = I``), which saves proxsuite's refactorisation.
        """
        start = time.perf_counter()
        if not _finite(H, g, lower, upper):
            self._initialized = False   # whatever was sent before, start afresh
            return QPSolution(x=np.full(self.n, np.nan), z_box=np.zeros(self.n),
                              status=self.NON_FINITE_INPUT, iterations=0,
                              solve_time_us=(time.perf_counter() - start) * 1e6)
        solver = self._solver
        H_bytes = np.asarray(H, dtype=float).tobytes()
        if not self._initialized:
            solver.init(H, g, None, None, None, None, None, lower, upper, mu_in=self._mu_in)
            self._initialized = True
            self._last_H = H_bytes
        elif H_bytes == self._last_H:
            solver.update(g=g, l_box=lower, u_box=upper, mu_in=self._mu_in)
        else:
            solver.update(H=H, g=g, l_box=lower, u_box=upper, mu_in=self._mu_in)
            self._last_H = H_bytes
        solver.solve()
        results = solver.results
        if results.info.iter == 0 and not _complementary(results.x, results.z, lower, upper):
            # proxsuite can hand back the previous solution unchanged, in 0 iterations, after
            # the box changed (seen with g unchanged after a first box of width 0 at 0): its
            # duality gap then still describes the old box, and a warm re-init repeats it.
            # Solve again from a cold start (rare: only 0-iteration solves are checked).
            settings = solver.settings
            settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            solver.solve()
            settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            results = solver.results
        status = results.info.status.name
        x = np.array(results.x)
        if status != 'PROXQP_SOLVED' or not math.isfinite(x.dot(x)):
            # Capped, infeasible or worse: the next solve re-initialises (cold start).
            self._initialized = False
        elapsed = (time.perf_counter() - start) * 1e6
        return QPSolution(x=x, z_box=np.array(results.z), status=status,
                          iterations=int(results.info.iter), solve_time_us=elapsed)


#: A row's slack above this (in the row's units: m/s^2 for a wall, N m for a torque) counts as
#: used. proxsuite leaves an unneeded slack at ~1e-12 with the tolerances of :class:`BoxQP`.
SLACK_TOLERANCE = 1e-8


class RowQP:
    r""":class:`BoxQP` with general linear rows, each softened by its own slack.

    .. math::

        \min_{x, \sigma}\ \tfrac12 x^T H x + g^T x
            + \sum_i \left(\rho\,\sigma_i + \tfrac{\epsilon}{2}\sigma_i^2\right)
        \quad\text{s.t.}\quad b_l \le x \le b_u,\quad
        l - \sigma \le C x \le u + \sigma,\quad \sigma \ge 0

    The box ``b_l <= x <= b_u`` (the joint bounds) is hard; each row ``l_i <= C_i x <= u_i`` has
    one slack ``sigma_i >= 0`` that relaxes whichever side would be violated, so the QP is
    feasible whatever the rows ask, and where they conflict with the box the box wins. The
    linear weight ``rho`` makes the penalty exact: the slack stays at zero whenever the rows can
    be met inside the box with multipliers below ``rho`` (a row's multiplier is the marginal cost
    of the task, ~``|H| |Delta x|``: a few units for the Cartesian QP, whose accelerations are
    boxed to ~10 rad/s^2); the small quadratic ``epsilon`` keeps the Hessian positive
    definite. Every slack above :data:`SLACK_TOLERANCE` is counted in
    :attr:`QPSolution.slack_used`.

    In proxsuite (dense, one solver sized once for ``n + m`` variables, the inequality rows
    and the box, warm-started like :class:`BoxQP` with its iteration caps, settings, cold start
    after a failed solve and refusal of non-finite input): rows ``[C, -I] z <= u`` for
    ``z = [x; sigma]`` and, for the two-sided rows only, ``[C, I] z >= l``; an upper-only row
    (a wall) costs one proxsuite row, a two-sided one (a torque) two.

    Args:
        n: number of variables ``x``.
        m: number of rows (>= 1).
        two_sided: per row, whether it has a lower side (default: every row); an upper-only
            row must be given ``l = -inf``.
        slack_weight: ``rho``.
        slack_curvature: ``epsilon``.
        eps_abs, max_iter, max_iter_in: as :class:`BoxQP`.
    """

    NON_FINITE_INPUT = BoxQP.NON_FINITE_INPUT

    def __init__(self, n, m, slack_weight=1e4, slack_curvature=1.0, eps_abs=1e-11,
                 max_iter=100, max_iter_in=20, two_sided=None):
        if int(n) != n or n < 1:
            raise InvalidParameterError(f'a QP needs n >= 1 variables, got {n}')
        if isinstance(m, bool) or int(m) != m or m < 1:
            raise InvalidParameterError(f'a row QP needs m >= 1 rows, got {m!r}')
        for name, value in (('slack_weight', slack_weight),
                            ('slack_curvature', slack_curvature)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidParameterError(f'{name} must be finite and > 0, got {value!r}')
        # The box QP's solver settings, for n + m variables and 2 m rows.
        self._box = BoxQP(n, eps_abs=eps_abs, max_iter=max_iter, max_iter_in=max_iter_in)
        self.n, self.m = int(n), int(m)
        n, m = self.n, self.m
        two_sided = np.ones(m, dtype=bool) if two_sided is None else np.array(two_sided, bool)
        if two_sided.shape != (m,):
            raise InvalidParameterError(f'two_sided must have {m} entries, got {two_sided!r}')
        self._lower_rows = np.flatnonzero(two_sided)     # rows with a lower side
        self._upper_only = np.flatnonzero(~two_sided)
        k = m + self._lower_rows.size                    # proxsuite's inequality rows
        self._k = k
        settings = self._box._solver.settings
        self._solver = proxsuite.proxqp.dense.QP(n + m, 0, k, True)
        for name in ('eps_abs', 'eps_rel', 'check_duality_gap', 'eps_duality_gap_abs',
                     'eps_duality_gap_rel', 'max_iter', 'max_iter_in', 'initial_guess',
                     'verbose'):
            setattr(self._solver.settings, name, getattr(settings, name))
        # The slacks make every problem feasible and H is positive definite, so proxsuite's
        # infeasibility detection can only be wrong: with its default (1e-4) it called
        # "x <= 0.125, x - sigma <= -0.25" primal infeasible under the slack weight 1e4.
        self._solver.settings.eps_primal_inf = 0.0
        self._solver.settings.eps_dual_inf = 0.0
        self._mu_in = self._box._mu_in
        self._initialized = False
        self._H = np.zeros((n + m, n + m))
        self._H[n:, n:] = float(slack_curvature) * np.eye(m)
        self._g = np.zeros(n + m)
        self._g[n:] = float(slack_weight)
        self._C = np.zeros((k, n + m))
        self._C[:m, n:] = -np.eye(m)
        self._C[m:, n:] = np.eye(m)[self._lower_rows]
        self._l = np.full(k, -np.inf)
        self._u = np.full(k, np.inf)
        self._l_box = np.zeros(n + m)
        self._u_box = np.full(n + m, np.inf)
        self.slack_weight = float(slack_weight)

    def solve(self, H, g, lower, upper, C, row_lower, row_upper) -> QPSolution:
        """Solve the QP above; ``C`` is ``(m, n)``, ``row_lower``/``row_upper`` may be +-inf.

        Arrays of floats (the hot path converts nothing). A row with ``l > u``, a NaN, or a
        side infinite the wrong way is refused as non-finite input. The result's ``x`` and
        ``z_box`` are those of the ``n`` variables; ``slack`` holds ``sigma``.
        """
        start = time.perf_counter()
        n, m = self.n, self.m
        if C.shape != (m, n) or row_lower.shape != (m,) or row_upper.shape != (m,):
            raise InvalidParameterError(
                f'rows of shape {C.shape}, {row_lower.shape}, {row_upper.shape}: expected '
                f'({m}, {n}), ({m},), ({m},)')
        flat = C.reshape(-1)
        with np.errstate(over='ignore', invalid='ignore'):
            # C finite; no side NaN, no upper side -inf, no lower side +inf (u - l >= 0 is
            # False for each, and for a crossed row); an upper-only row's l is ignored.
            finite = (math.isfinite(flat.dot(flat))
                      and (row_upper - row_lower).min() >= 0.0
                      and _finite_unguarded(H, g, lower, upper))
        if not finite:
            self._initialized = False
            return QPSolution(x=np.full(n, np.nan), z_box=np.zeros(n),
                              status=self.NON_FINITE_INPUT, iterations=0,
                              solve_time_us=(time.perf_counter() - start) * 1e6,
                              slack=np.full(m, np.nan), slack_used=0)
        big_H, big_g, big_C = self._H, self._g, self._C
        big_H[:n, :n] = H
        big_g[:n] = g
        big_C[:m, :n] = C
        if self._lower_rows.size:
            big_C[m:, :n] = C[self._lower_rows]
            self._l[m:] = row_lower[self._lower_rows]
        self._u[:m] = row_upper
        self._l_box[:n] = lower
        self._u_box[:n] = upper
        solver = self._solver
        if not self._initialized:
            solver.init(big_H, big_g, None, None, big_C, self._l, self._u, self._l_box,
                        self._u_box, mu_in=self._mu_in)
            self._initialized = True
        else:
            solver.update(H=big_H, g=big_g, C=big_C, l=self._l, u=self._u, l_box=self._l_box,
                          u_box=self._u_box, mu_in=self._mu_in)
        solver.solve()
        results = solver.results
        if results.info.iter == 0 and not _complementary(
                results.x[:n], results.z[self._k:self._k + n], lower, upper):
            # As in BoxQP: a 0-iteration solve that kept a stale solution; solve cold.
            settings = solver.settings
            settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            solver.solve()
            settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            results = solver.results
        status = results.info.status.name
        z = np.array(results.x)
        if status != 'PROXQP_SOLVED' or not math.isfinite(z.dot(z)):
            self._initialized = False
        slack = z[n:]
        elapsed = (time.perf_counter() - start) * 1e6
        return QPSolution(x=z[:n], z_box=np.array(results.z[self._k:self._k + n]), status=status,
                          iterations=int(results.info.iter), solve_time_us=elapsed,
                          slack=slack, slack_used=int(np.count_nonzero(slack > SLACK_TOLERANCE)))


#: The largest magnitude :class:`BoxQP` sends to proxsuite: beyond it (where a sum of squares
#: would overflow) an input is refused as not finite.
LARGEST_INPUT = 1e150


def _finite(H, g, lower, upper) -> bool:
    """Whether every input is finite and at most :data:`LARGEST_INPUT` in magnitude.

    One stacked comparison (~3 us): a comparison with NaN is False, so NaN fails it too, and
    nothing is computed that could overflow.
    """
    stacked = np.concatenate((np.ravel(H), np.ravel(g), np.ravel(lower), np.ravel(upper)))
    return np.count_nonzero(np.less_equal(np.abs(stacked), LARGEST_INPUT)) == stacked.size


def _finite_unguarded(H, g, lower, upper) -> bool:
    g = np.asarray(g, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    H = np.asarray(H, dtype=float).reshape(-1)
    return (math.isfinite(g.dot(g)) and math.isfinite(lower.dot(lower))
            and math.isfinite(upper.dot(upper)) and math.isfinite(H.dot(H)))


def _complementary(x, z, lower, upper, tol=1e-9):
    """Whether every bound with a non-zero multiplier is active (KKT complementarity)."""
    z = np.asarray(z, dtype=float)
    if not np.count_nonzero(np.greater(np.abs(z), tol)):
        return True         # no multiplier: nothing to be active (the common case, ~1 us)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    slack = tol * (1.0 + np.abs(lower) + np.abs(upper))
    inactive_upper = (z > tol) & (x < upper - slack)
    inactive_lower = (z < -tol) & (x > lower + slack)
    return not (inactive_upper.any() or inactive_lower.any())


def joint_space_reference(q_desired, q, dq, stiffness, damping):
    """Eq. (29): ``ddq_r = K (q_d - q) - D dq`` with diagonal gains (scalars or vectors)."""
    return stiffness * (np.asarray(q_desired) - q) - damping * dq


class JointSpaceQP:
    """Eq. (28): track ``ddq_r`` within the bounds, ``min ||ddq - ddq_r||^2`` on a box."""

    def __init__(self, n, **solver_options):
        self._qp = BoxQP(n, **solver_options)
        self._H = np.eye(n)

    def solve(self, ddq_reference, lower, upper) -> QPSolution:
        return self._qp.solve(self._H, -np.asarray(ddq_reference, dtype=float), lower, upper)


def clip_solution(ddq_reference, lower, upper):
    """The closed form of (28): with ``H = I`` the box QP's solution is the clipped reference."""
    return np.clip(ddq_reference, lower, upper)
