"""Whole-horizon MAP (thesis eq. 5.11) by a vectorised Levenberg–Marquardt in numpy.

All slices' FK is evaluated at once; the normal equations are block-tridiagonal (slice terms
are unary in q_t, smoothness couples t and t+1), solved as a symmetric banded system with
``scipy.linalg.solveh_banded`` — cost linear in L. It minimises exactly the residuals the gtsam
graph holds (tests compare both optima).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded, solveh_banded

from .problem import Problem
from .settings import InferenceSettings

__all__ = ["BatchSolver", "BatchResult", "normal_equations", "banded_marginals"]


@dataclass
class BatchResult:
    """Optimum of one LM run."""

    q: np.ndarray  # (L, n)
    nll: float
    iterations: int
    converged: bool
    seconds: float


def normal_equations(problem: Problem, Q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Cost 0.5‖r‖², gradient g (L, n), diagonal Hessian blocks D (L, n, n), off-diagonal weights W (L−1, n).

    The Gauss–Newton Hessian is block-tridiagonal: D_t on the diagonal and −diag(W_t) between t, t+1.
    """
    L, n = Q.shape
    r, J = problem.slice_residuals(Q)
    cost = float(np.sum(r**2))
    JT = np.swapaxes(J, 1, 2)
    D = JT @ J
    g = (JT @ r[:, :, None])[:, :, 0]
    diag = np.arange(n)
    for term in problem.prior_terms:
        rr = term.residual(Q)
        cost += float(np.sum(rr**2))
        g[term.idx] += rr / term.sigma
        D[term.idx[:, None], diag, diag] += 1.0 / term.sigma**2
    W = np.zeros((max(L - 1, 0), n))
    for term in problem.difference_terms:
        rr = term.residual(Q)
        cost += float(np.sum(rr**2))
        w = 1.0 / term.sigma**2
        g[1:] += rr / term.sigma
        g[:-1] -= rr / term.sigma
        D[1:, diag, diag] += w
        D[:-1, diag, diag] += w
        W += w
    return 0.5 * cost, g, D, W


def _banded(D: np.ndarray, W: np.ndarray, damping: float) -> np.ndarray:
    """Upper banded storage (u+1, L·n) of the block-tridiagonal Hessian plus damping·I."""
    L, n, _ = D.shape
    u = 2 * n - 1 if L > 1 else n - 1
    ab = np.zeros((u + 1, L * n))
    a, b = np.triu_indices(n)
    cols = (np.arange(L)[:, None] * n + b[None, :])
    ab[(u + a - b)[None, :], cols] = D[:, a, b]
    ab[u] += damping
    if L > 1:
        ab[u - n, n:] = -W.reshape(-1)
    return ab


def banded_marginals(problem: Problem, Q: np.ndarray) -> np.ndarray:
    """Marginal covariance (L, n, n) of every q_t: diagonal blocks of the inverse Gauss–Newton Hessian."""
    _, _, D, W = normal_equations(problem, Q)
    L, n, _ = D.shape
    ab = _banded(D, W, 0.0)
    chol = cholesky_banded(ab)
    out = np.zeros((L, n, n))
    chunk = max(1, 4096 // max(n, 1))
    for start in range(0, L, chunk):
        stop = min(L, start + chunk)
        E = np.zeros((L * n, (stop - start) * n))
        E[start * n: stop * n] = np.eye((stop - start) * n)
        X = cho_solve_banded((chol, False), E)
        for k, t in enumerate(range(start, stop)):
            out[t] = X[t * n:(t + 1) * n, k * n:(k + 1) * n]
    return out


class BatchSolver:
    """Levenberg–Marquardt over the whole horizon; ``solve(problem, init)`` is what the benchmark times."""

    def __init__(self, settings: InferenceSettings | None = None) -> None:
        self.settings = settings

    def solve(self, problem: Problem, init: np.ndarray | None = None) -> BatchResult:
        """MAP trajectory from ``init`` (L, n) (default: the fused-mean IK seed of :mod:`.seeds`)."""
        s = self.settings or problem.settings
        t0 = time.perf_counter()
        if init is None:
            from .seeds import fused_seed

            init = fused_seed(problem)
        Q = np.array(init, dtype=float)
        cost, g, D, W = normal_equations(problem, Q)
        # damping mu·I with Nielsen's update (gain ratio rho = actual / predicted decrease)
        mu = s.lambda_initial * max(1.0, float(np.max(np.einsum("lii->li", D))))
        nu = 2.0
        converged = False
        it = 0
        for it in range(1, s.max_iterations + 1):
            try:
                step = solveh_banded(_banded(D, W, mu), -g.reshape(-1), check_finite=False)
            except np.linalg.LinAlgError:
                mu, nu = mu * nu, nu * 2.0
                continue
            predicted = 0.5 * float(step @ (mu * step - g.reshape(-1)))
            Q_new = Q + step.reshape(Q.shape)
            new = normal_equations(problem, Q_new)
            rho = (cost - new[0]) / predicted if predicted > 0 else -1.0
            if rho > 0:
                decrease = (cost - new[0]) / max(cost, 1e-300)
                Q, (cost, g, D, W) = Q_new, new
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                if decrease < s.tolerance or np.max(np.abs(step)) < 1e-10:
                    converged = True
                    break
            else:
                mu, nu = mu * nu, nu * 2.0
                if mu > 1e16:
                    converged = True  # no descent direction left: a (local) minimum
                    break
        return BatchResult(Q, cost, it, converged, time.perf_counter() - t0)
