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
  where ``R`` is a small regularisation (see :mod:`joint_limits_qp.motion.cartesian`).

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

from ..errors import InvalidParameterError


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
        rows_sent: :class:`RowQP` only: the rows that could bind, sent to proxsuite (0: the
            box QP was solved).
    """

    x: np.ndarray
    z_box: np.ndarray
    status: str
    iterations: int
    solve_time_us: float
    slack: Optional[np.ndarray] = None
    slack_used: int = 0
    rows_sent: int = 0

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
        return self._solve_finite(H, g, lower, upper, start)

    def _solve_finite(self, H, g, lower, upper, start, slack=None) -> QPSolution:
        """:meth:`solve` past its check of the inputs.

        ``start``: the solve's clock; ``slack``: the result's (for :class:`RowQP`).
        """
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
                          iterations=int(results.info.iter), solve_time_us=elapsed, slack=slack)


#: A row's slack above this (in the row's units: m/s^2 for a wall, N m for a torque) counts as
#: used. proxsuite leaves an unneeded slack at ~1e-12 with the tolerances of :class:`BoxQP`.
SLACK_TOLERANCE = 1e-8

#: The outer iterations of :class:`RowQP`'s first attempt with hard rows (its inner cap is the
#: QP's): every hard attempt of the pick-and-place with a wall and collision pairs and of the
#: ``wall_live`` fault case ends within 6 (2-10 inner iterations in all); an attempt that does
#: not falls back to the soft QP, which gives the same answer.
HARD_ATTEMPT_MAX_ITER = 6

#: The soft QP's relative tolerance (proxsuite's ``eps_rel``, ~4.5 ulp): with a slack in use
#: the row's multiplier is ``rho + epsilon sigma ~ 1e4`` per unit of the row, and the box's
#: ``~rho |C_ij|``: for a torque row (``|C_ij| ~ 10``) the dual residual sums terms of ~1e6,
#: whose rounding (~1e-10) is above ``eps_abs = 1e-11``, so the absolute test was met only by
#: luck of rounding and most such solves ended at the iteration cap. ``eps_abs + eps_rel``
#: times the largest term (proxsuite's own rule) is the rounding floor; for a wall row (terms
#: of ~1e4) it adds ~1e-11, the primal side gains ~1e-13. Scaling the rows does not help:
#: proxsuite's Ruiz preconditioner already equilibrates them, and the multipliers' magnitude
#: is the problem's (``rho`` per unit of the row); scaling and applying ``rho`` to the scaled
#: row solves, but changes the answer (``rho / |C_i|`` per unit of the row: a larger
#: overrun than needed, x up to 2.2 off on test_qp_rows_soundness's problems).
SOFT_EPS_REL = 1e-15

#: The soft QP's initial proximal parameter where a row certainly needs its slack
#: (:class:`BoxQP` uses 1e-3, and so does the soft QP otherwise): the multipliers grow by
#: ``(C x - u) / mu_in`` per outer iteration, and with a slack in use they are ~``rho |C_ij|``
#: (1e5-1e6 for a torque row): from 1e-3 they took more than the controller's 10 outer
#: iterations. With 1e-6 (and :data:`SOFT_EPS_REL`) 0 of 400 random single-row problems with
#: ``|C_ij| ~ 10`` end at the cap (307 before), 1 of 400 at ~30 (398), 1 of 400 at ~1 (0);
#: 1e-7 ended warm-started sequences in test_qp_rows.py at the cap.
SOFT_MU_IN = 1e-6


class _Solver:
    """One proxsuite dense solver of a fixed size and the arrays sent to it.

    ``initialized`` is ``False`` when its next solve must start cold.
    """

    __slots__ = ('qp', 'initialized', 'H', 'g', 'C', 'lo', 'up', 'l_box', 'u_box')

    def __init__(self, n, r, k, settings, slack_curvature=None, slack_weight=None):
        """``n`` variables of which the last ``r`` are slacks (``slack_*`` given), ``k`` rows."""
        self.qp = proxsuite.proxqp.dense.QP(n, 0, k, True)
        for name, value in settings.items():
            setattr(self.qp.settings, name, value)
        if r:
            # The slacks make every problem feasible and H is positive definite, so
            # proxsuite's infeasibility detection can only be wrong: with its default (1e-4) it
            # called "x <= 0.125, x - sigma <= -0.25" primal infeasible under the weight 1e4.
            self.qp.settings.eps_primal_inf = 0.0
            self.qp.settings.eps_dual_inf = 0.0
        self.initialized = False
        self.H = np.zeros((n, n))
        self.H.reshape(-1)[(n + 1) * (n - r)::n + 1] = slack_curvature if r else 0.0
        self.g = np.zeros(n)
        self.g[n - r:] = slack_weight if r else 0.0
        self.C = np.zeros((k, n))
        self.lo = np.full(k, -np.inf)
        self.up = np.full(k, np.inf)
        self.l_box = np.zeros(n)
        self.u_box = np.full(n, np.inf)

    def solve(self, mu_in):
        """Send the arrays (init when cold, else update) and solve, warm-started."""
        qp = self.qp
        if not self.initialized:
            qp.init(self.H, self.g, None, None, self.C, self.lo, self.up, self.l_box,
                    self.u_box, mu_in=mu_in)
            self.initialized = True
        else:
            qp.update(H=self.H, g=self.g, C=self.C, l=self.lo, u=self.up, l_box=self.l_box,
                      u_box=self.u_box, mu_in=mu_in)
        qp.solve()
        results = qp.results
        if results.info.iter == 0 and not _complementary_rows(
                results, self.C, self.lo, self.up, self.l_box, self.u_box):
            # As in BoxQP: a 0-iteration solve that kept a stale solution (here also one
            # warm-started from a problem with other rows); solve again cold.
            settings = qp.settings
            settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            qp.solve()
            settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            results = qp.results
        return results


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

    Only the rows that can bind are sent to proxsuite; the others cannot change the solution
    and their slacks are 0:

    - rows marked inactive by their constraint (``active``: a collision pair beyond its
      detection distance);
    - sides the box implies: ``C_i x <= u_i`` for every ``x`` of the box when
      ``sum_j max(C_ij b_l,j, C_ij b_u,j) <= u_i`` (likewise the lower side). On the UR5e's
      pick-and-place with a wall and collision pairs, no row can bind in ~90 % of the steps.

    With no row left the QP is the :class:`BoxQP`. Otherwise the solution is first sought with
    the rows hard (``n`` variables, one proxsuite row per row): where it solves with every row
    multiplier ``|y_i| <= rho`` it is the soft QP's solution with ``sigma = 0`` (the KKT
    conditions of the soft QP hold with the slacks' multipliers ``rho - |y_i| >= 0``). That
    attempt is capped at :data:`HARD_ATTEMPT_MAX_ITER` outer iterations and skipped where a
    slack is certainly needed (a row the box cannot meet on its own:
    ``sum_j min(C_ij b_l,j, C_ij b_u,j) > u_i``) and after a solve that went to the soft QP,
    until a solve without rows (so a state that defeats the attempt pays for it once, not
    every step). Failing, the soft QP is solved (``n + r`` variables for ``r`` rows sent):
    rows ``[C, -I] z <= u`` for ``z = [x; sigma]`` for the upper sides that can bind and
    ``[C, I] z >= l`` for the lower ones. On the same steps the hard attempt's solves take
    ~10 % less time than the soft QP's, and no more at the 99th percentile, with the slacks
    used (``wall_live``) or not. proxsuite's solvers are sized once per size met, created on
    first use (one per row count for the hard QP; for the soft one, one per count of rows and
    of sides: upper-only rows give one per row count), each warm-started from its own previous
    solution; all share :class:`BoxQP`'s settings and iteration caps (but for the soft QP's
    :data:`SOFT_EPS_REL` and, where a slack is certainly needed, :data:`SOFT_MU_IN`), the
    refusal of non-finite input, the cold start of every solver after a solve that did not
    succeed, and the check of 0-iteration solves. :attr:`max_iterations` is the most one solve
    can take.

    Args:
        n: number of variables ``x``.
        m: number of rows (>= 1).
        two_sided: per row, whether it has a lower side (default: every row); an upper-only
            row's ``l`` is ignored (give ``-inf``).
        slack_weight: ``rho``.
        slack_curvature: ``epsilon``.
        eps_abs, max_iter, max_iter_in: as :class:`BoxQP`.
        hard_first: try the hard rows first (above); ``False``: always the soft QP.
    """

    NON_FINITE_INPUT = BoxQP.NON_FINITE_INPUT

    def __init__(self, n, m, slack_weight=1e4, slack_curvature=1.0, eps_abs=1e-11,
                 max_iter=100, max_iter_in=20, two_sided=None, hard_first=True):
        if int(n) != n or n < 1:
            raise InvalidParameterError(f'a QP needs n >= 1 variables, got {n}')
        if isinstance(m, bool) or int(m) != m or m < 1:
            raise InvalidParameterError(f'a row QP needs m >= 1 rows, got {m!r}')
        for name, value in (('slack_weight', slack_weight),
                            ('slack_curvature', slack_curvature)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidParameterError(f'{name} must be finite and > 0, got {value!r}')
        # The box QP: the solve without rows, and the settings of every solver.
        self._box = BoxQP(n, eps_abs=eps_abs, max_iter=max_iter, max_iter_in=max_iter_in)
        self.n, self.m = int(n), int(m)
        two_sided = np.ones(self.m, dtype=bool) if two_sided is None else np.array(
            two_sided, bool)
        if two_sided.shape != (self.m,):
            raise InvalidParameterError(f'two_sided must have {m} entries, got {two_sided!r}')
        self._two_sided = two_sided
        self._any_two_sided = bool(two_sided.any())
        box_settings = self._box._solver.settings
        self._settings = {name: getattr(box_settings, name) for name in (
            'eps_abs', 'eps_rel', 'check_duality_gap', 'eps_duality_gap_abs',
            'eps_duality_gap_rel', 'max_iter', 'max_iter_in', 'initial_guess', 'verbose')}
        self._hard_settings = dict(self._settings, max_iter=min(int(max_iter),
                                                                HARD_ATTEMPT_MAX_ITER))
        self._soft_settings = dict(self._settings, eps_rel=SOFT_EPS_REL)
        self._soft_mu_in = SOFT_MU_IN
        self.hard_first = bool(hard_first)
        #: The most iterations one solve can take (a failed hard attempt, then the soft QP).
        self.max_iterations = int(max_iter) * (int(max_iter_in) + 1) + (
            self._hard_settings['max_iter'] * (int(max_iter_in) + 1) if hard_first else 0)
        self._mu_in = self._box._mu_in
        self._soft = {}       # (rows, upper sides, lower sides) -> _Solver
        self._hard = {}       # rows -> _Solver
        self._soft_before = False
        self._no_slack = np.zeros(self.m)
        self._no_slack.setflags(write=False)
        self.slack_weight = float(slack_weight)
        self.slack_curvature = float(slack_curvature)

    def _cold(self):
        """Every solver starts cold at its next solve."""
        self._box._initialized = False
        for solver in self._soft.values():
            solver.initialized = False
        for solver in self._hard.values():
            solver.initialized = False

    def solve(self, H, g, lower, upper, C, row_lower, row_upper, active=None) -> QPSolution:
        """Solve the QP above; ``C`` is ``(m, n)``, ``row_lower``/``row_upper`` may be +-inf.

        Arrays of floats (the hot path converts nothing); ``active``: ``m`` booleans, the rows
        that may bind (default all). A row with ``l > u``, a NaN, or a side infinite the wrong
        way is refused as non-finite input, active or not. The result's ``x`` and ``z_box`` are
        those of the ``n`` variables; ``slack`` holds every row's ``sigma`` (0 for the rows not
        sent), :attr:`QPSolution.rows_sent` how many rows went to proxsuite.
        """
        start = time.perf_counter()
        n, m = self.n, self.m
        if active is not None:
            active = np.asarray(active, dtype=bool)
        if C.shape != (m, n) or row_lower.shape != (m,) or row_upper.shape != (m,) or (
                active is not None and active.shape != (m,)):
            raise InvalidParameterError(
                f'rows of shape {C.shape}, {row_lower.shape}, {row_upper.shape}' + (
                    '' if active is None else f', active {active.shape}')
                + f': expected ({m}, {n}), ({m},), ({m},)')
        flat = C.reshape(-1)
        with np.errstate(over='ignore', invalid='ignore'):
            # C finite; no side NaN, no upper side -inf, no lower side +inf (u - l >= 0 is
            # False for each, and for a crossed row); an upper-only row's l is ignored.
            finite = (math.isfinite(flat.dot(flat))
                      and (row_upper - row_lower).min() >= 0.0
                      and _finite_unguarded(H, g, lower, upper))
        if not finite:
            self._cold()
            self._soft_before = False
            return QPSolution(x=np.full(n, np.nan), z_box=np.zeros(n),
                              status=self.NON_FINITE_INPUT, iterations=0,
                              solve_time_us=(time.perf_counter() - start) * 1e6,
                              slack=np.full(m, np.nan), slack_used=0)
        # The extremes of C_i x over the box, C+ b_u + C- b_l and C+ b_l + C- b_u with
        # C+ = max(C, 0): a side beyond them cannot bind.
        spread = np.maximum(C, 0.0).dot(upper - lower)
        highest = C.dot(lower) + spread
        binding = upper_side = highest > row_upper
        if active is not None:
            upper_side &= active
        lower_side = lowest = None
        if self._any_two_sided:
            lowest = C.dot(upper) - spread
            lower_side = (lowest < row_lower) & self._two_sided
            if active is not None:
                lower_side &= active
            binding = upper_side | lower_side
        # nonzero and count_nonzero, not .any(): its Python-level wrapper costs ~1 us a step.
        rows = binding.nonzero()[0]
        if not rows.size:
            self._soft_before = False
            solution = self._box._solve_finite(H, g, lower, upper, start, self._no_slack)
            if not solution.solved:
                self._cold()
            return solution
        iterations = 0
        # A row the box cannot meet on its own needs its slack: no hard attempt, and the soft
        # QP starts with the small proximal parameter its large multipliers need.
        C_rows = C[rows]
        if lowest is None:
            hopeless = np.count_nonzero(C_rows.dot(upper) - spread[rows] > row_upper[rows]) > 0
        else:
            hopeless = (np.count_nonzero(lowest[rows] > row_upper[rows]) > 0
                        or np.count_nonzero(self._two_sided[rows]
                                            & (highest[rows] < row_lower[rows])) > 0)
        if self.hard_first and not self._soft_before:
            if not hopeless:
                results, iterations = self._solve_hard(H, g, lower, upper, C_rows, rows,
                                                       row_lower, row_upper)
                if results is not None:
                    return QPSolution(
                        x=np.array(results.x), z_box=np.array(results.z[rows.size:]),
                        status='PROXQP_SOLVED', iterations=iterations,
                        solve_time_us=(time.perf_counter() - start) * 1e6,
                        slack=self._no_slack, slack_used=0, rows_sent=int(rows.size))
        results = self._solve_soft(H, g, lower, upper, C_rows, rows, upper_side, lower_side,
                                   row_lower, row_upper, hopeless)
        iterations += int(results.info.iter)
        status = results.info.status.name
        z = np.array(results.x)
        if status != 'PROXQP_SOLVED' or not math.isfinite(z.dot(z)):
            self._cold()
        slack = np.zeros(m)
        slack[rows] = z[n:]
        slack_used = int(np.count_nonzero(slack > SLACK_TOLERANCE))
        self._soft_before = True
        k = results.z.size - n - rows.size
        return QPSolution(x=z[:n], z_box=np.array(results.z[k:k + n]), status=status,
                          iterations=iterations, solve_time_us=(time.perf_counter() - start) * 1e6,
                          slack=slack, slack_used=slack_used, rows_sent=int(rows.size))

    def _solve_hard(self, H, g, lower, upper, C_rows, rows, row_lower, row_upper):
        """The QP with ``rows`` hard: ``(results, iterations)``.

        ``results`` is ``None`` unless it solved with every multiplier within ``rho``.
        """
        r = rows.size
        solver = self._hard.get(r)
        if solver is None:
            solver = self._hard[r] = _Solver(self.n, 0, r, self._hard_settings)
        solver.H[:] = H
        solver.g[:] = g
        solver.C[:] = C_rows
        if self._any_two_sided:
            solver.lo[:] = np.where(self._two_sided[rows], row_lower[rows], -np.inf)
        solver.up[:] = row_upper[rows]
        solver.l_box[:] = lower
        solver.u_box[:] = upper
        results = solver.solve(self._mu_in)
        iterations = int(results.info.iter)
        if results.info.status.name == 'PROXQP_SOLVED':
            multipliers = results.z[:r]
            x = results.x
            if (math.isfinite(x.dot(x)) and math.isfinite(multipliers.dot(multipliers))
                    and np.abs(multipliers).max() <= self.slack_weight):
                self._soft_before = False
                return results, iterations
        # Not met as hard rows (or not in time): the soft QP decides; this solver starts cold.
        solver.initialized = False
        return None, iterations

    def _solve_soft(self, H, g, lower, upper, C_rows, rows, upper_side, lower_side, row_lower,
                    row_upper, hopeless=False):
        """The soft QP of ``rows``: one slack each, one proxsuite row per side that can bind.

        ``C_rows`` is ``C[rows]``. ``hopeless``: a row certainly needs its slack; the solve then
        starts from :data:`SOFT_MU_IN` (else :class:`BoxQP`'s 1e-3, which warm-started sequences
        of rows that can be met need: from 1e-7 some of them ended at the cap).
        """
        n, r = self.n, rows.size
        if lower_side is None:            # upper sides only: the slack block is -I
            uppers, lowers = None, None
            ku, kl = r, 0
        else:
            uppers = upper_side[rows].nonzero()[0]           # positions in rows
            lowers = lower_side[rows].nonzero()[0]
            ku, kl = uppers.size, lowers.size
        key = (r, ku, kl)
        solver = self._soft.get(key)
        if solver is None:
            solver = self._soft[key] = _Solver(n + r, r, ku + kl, self._soft_settings,
                                               self.slack_curvature, self.slack_weight)
            if uppers is None:
                solver.C[:, n:] = -np.eye(r)
        solver.H[:n, :n] = H
        solver.g[:n] = g
        if uppers is None:
            solver.C[:, :n] = C_rows
            solver.up[:] = row_upper[rows]
        else:
            block = solver.C
            block[:, n:] = 0.0
            block[:ku, :n] = C_rows[uppers]
            block[np.arange(ku), n + uppers] = -1.0
            solver.up[:ku] = row_upper[rows[uppers]]
            block[ku:, :n] = C_rows[lowers]
            block[np.arange(ku, ku + kl), n + lowers] = 1.0
            solver.lo[ku:] = row_lower[rows[lowers]]
        solver.l_box[:n] = lower
        solver.u_box[:n] = upper
        return solver.solve(self._soft_mu_in if hopeless else self._mu_in)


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
    # An infinite side adds nothing to the scale: with it, the scale of a one-sided row (or of
    # a slack's box [0, inf)) was inf, and ``x < inf - inf`` is False, so no multiplier of a
    # one-sided row was ever checked (a stale 0-iteration solve of a wall row passed).
    scale = 1.0 + np.abs(np.where(np.isfinite(lower), lower, 0.0)) + np.abs(
        np.where(np.isfinite(upper), upper, 0.0))
    slack = tol * scale
    # A multiplier on an infinite side is not complementary either (``x >= inf`` is False).
    inactive_upper = (z > tol) & ~(x >= upper - slack)
    inactive_lower = (z < -tol) & ~(x <= lower + slack)
    return not (inactive_upper.any() or inactive_lower.any())


def _complementary_rows(results, C, row_lower, row_upper, l_box, u_box):
    """:func:`_complementary` of the box and of the rows (a multiplier on an infinite side: no)."""
    k = row_lower.size
    with np.errstate(invalid='ignore'):
        return (_complementary(results.x, results.z[k:], l_box, u_box)
                and _complementary(C.dot(results.x), results.z[:k], row_lower, row_upper))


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
