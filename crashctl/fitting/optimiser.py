"""Levenberg–Marquardt on several starting points at once.

Each iteration evaluates every active start's cost, gradient and
Gauss–Newton matrix in one compiled call (`_Problem.normal`), without
storing the residuals, and proposes and accepts the steps of all starts
together (`crashctl._kernels.propose`, `crashctl._kernels.accept`).
"""

import numpy as np


def _levenberg_marquardt(problem, theta0, max_iter=200, tol=1e-10, stride=1):
    """Minimise ||r(theta)||² from several starts at once (theta0: (S, p)).

    Marquardt's scaled damping with Nielsen's update of the damping from the
    ratio of actual to predicted reduction; a step is accepted only where it
    lowers the cost. Returns theta (S, p), cost (S,), iterations and J J^T
    (S, p, p) at theta.
    """
    # compiled on first use (cached on disk), so importing crashctl stays light
    from .. import _kernels

    theta = np.clip(np.array(theta0, dtype=float), problem.lower, problem.upper)
    S, P = theta.shape
    A, g, cost = problem.normal(theta, stride=stride)
    lam = np.full(S, 1e-3)
    nu = np.full(S, 2.0)
    active = np.isfinite(cost)
    it = 0
    while it < max_iter:
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        it += 1
        trial, predicted = _kernels.propose(theta, A, g, lam, problem.lower, problem.upper, idx)
        A_new, g_new, c_new = problem.normal(trial, stride=stride)
        _kernels.accept(idx, trial, predicted, c_new, A_new, g_new, theta, cost, A, g, lam, nu,
                        active, tol)
    return theta, cost, it, A
