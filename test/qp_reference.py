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

"""The row QP's reference for the tests: the soft QP with every row in it, a fresh solver.

The formulation :class:`~joint_limits_qp.motion.qp.RowQP` had before it left rows out: ``n + m``
variables ``z = [x; sigma]``, rows ``[C, -I] z <= u`` and ``[C, I] z >= l``, the slacks'
linear weight ``rho`` and quadratic ``eps``, tight tolerances; an inactive row is dropped
(its coefficients zeroed, both sides open).
"""

import numpy as np
import proxsuite


def soft_qp_with_every_row(H, g, lower, upper, C, row_lower, row_upper, active, rho=1e4,
                           eps=1.0):
    """Status name, ``x`` and the slacks ``sigma`` of the soft QP with every active row."""
    n, m = C.shape[1], C.shape[0]
    C = np.where(active[:, None], C, 0.0)
    row_upper = np.where(active, row_upper, np.inf)
    row_lower = np.where(active, row_lower, -np.inf)
    big_H = np.zeros((n + m, n + m))
    big_H[:n, :n] = H
    big_H[n:, n:] = eps * np.eye(m)
    big_g = np.concatenate((g, np.full(m, rho)))
    big_C = np.block([[C, -np.eye(m)], [C, np.eye(m)]])
    big_l = np.concatenate((np.full(m, -np.inf), row_lower))
    big_u = np.concatenate((row_upper, np.full(m, np.inf)))
    qp = proxsuite.proxqp.dense.QP(n + m, 0, 2 * m, True)
    qp.settings.eps_abs = 1e-10     # 1e-12 does not converge under the slack weight 1e4
    qp.settings.eps_rel = 0.0
    qp.settings.check_duality_gap = True
    qp.settings.eps_duality_gap_abs = 1e-9
    qp.settings.max_iter = 100000
    qp.settings.eps_primal_inf = 0.0     # with the slacks every problem is feasible
    qp.settings.eps_dual_inf = 0.0
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
    qp.init(big_H, big_g, None, None, big_C, big_l, big_u,
            np.concatenate((lower, np.zeros(m))), np.concatenate((upper, np.full(m, np.inf))))
    qp.solve()
    z = np.array(qp.results.x)
    return qp.results.info.status.name, z[:n], z[n:]
