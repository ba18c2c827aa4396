"""Whole-horizon MAP (thesis eq. 5.11) by a vectorised Levenberg–Marquardt in numpy.

All slices' FK is evaluated at once; the normal equations are block-tridiagonal (slice terms
are unary in q_t, smoothness and the interpolated obstacle rows couple t and t+1), solved as a symmetric banded system with
``scipy.linalg.solveh_banded`` — cost linear in L. It minimises exactly the residuals the gtsam
graph holds (tests compare both optima).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded, solveh_banded

from .problem import Problem, StackedJacobian, StackedResidual
from .settings import InferenceSettings

__all__ = ["BatchSolver", "BatchResult", "decrement", "Linearization", "linearize", "assemble", "normal_equations",
           "banded_marginals"]


@dataclass
class BatchResult:
    """Optimum of one LM run."""

    q: np.ndarray  # (L, n)
    nll: float
    iterations: int
    converged: bool
    seconds: float
    damping: float = float("nan")  # the LM damping μ at the end (a continued solve starts from it)


@dataclass
class Linearization:
    """The Gauss–Newton model of the NLL at Q: cost 0.5‖r‖², gradient, block-tridiagonal Hessian,
    and the nonlinear rows with their Jacobians (for the geodesic-acceleration correction)."""

    cost: float
    g: np.ndarray  # (L, n)
    D: np.ndarray  # (L, n, n) diagonal blocks
    B: np.ndarray  # (L-1, n, n) blocks H[t, t+1]
    rows: StackedResidual | np.ndarray  # (L, rows) slice rows (obstacle rows sparse)
    J: StackedJacobian  # (L, rows, n)
    pair_rows: StackedResidual | np.ndarray  # (L-1, pair_rows) pair rows
    Ja: StackedJacobian  # (L-1, pair_rows, n) d rp / d q_t
    Jb: StackedJacobian  # (L-1, pair_rows, n) d rp / d q_{t+1}

    @property
    def r(self) -> np.ndarray:
        """(L, rows) slice rows, dense."""
        return _dense(self.rows)

    @property
    def rp(self) -> np.ndarray:
        """(L−1, pair_rows) pair rows, dense."""
        return _dense(self.pair_rows)


def _dense(rows: StackedResidual | np.ndarray) -> np.ndarray:
    return rows.dense() if isinstance(rows, StackedResidual) else rows


def _sumsq(rows: StackedResidual | np.ndarray) -> float:
    return rows.sumsq() if isinstance(rows, StackedResidual) else float(np.sum(rows**2))


def linearize(problem: Problem, Q: np.ndarray, curvature: bool = True) -> Linearization:
    """Gauss–Newton normal equations of every term at Q (one batched FK for the slices and the
    interpolated configurations; obstacle rows kept sparse). Slice terms fill D_t, pair terms D_t,
    D_{t+1} and B_t, smoothness adds w to both diagonal blocks and −w·I to B_t. With ``curvature`` the obstacle
    rows add their distance curvature (:func:`dbnimit.factors.obstacle.distance_curvature`): the model LM steps
    on; without it the positive semi-definite Gauss–Newton Hessian (the Laplace approximation of the marginals)."""
    blocks = problem.residual_blocks(Q, sparse=True)
    return assemble(problem, Q, blocks.rows, blocks.J, blocks.pair_rows, blocks.Ja, blocks.Jb, curvature)


def assemble(problem: Problem, Q: np.ndarray, r: StackedResidual | np.ndarray, J: StackedJacobian,
             rp: StackedResidual | np.ndarray, Ja: StackedJacobian, Jb: StackedJacobian,
             curvature: bool = True) -> Linearization:
    """The :class:`Linearization` of given slice and pair rows (stacked or dense) at Q plus the problem's linear prior
    and difference terms (what :func:`linearize` sums after its one evaluation; :mod:`.active_set` passes rows of its
    own)."""
    L, n = Q.shape
    cost = _sumsq(r)
    D, g = J.gram(r, curvature)
    B = np.zeros((max(L - 1, 0), n, n))
    diag = np.arange(n)
    if rp.shape[1] and L > 1:
        cost += _sumsq(rp)
        Daa, ga = Ja.gram(rp, curvature)
        Dbb, gb = Jb.gram(rp, curvature)
        D[:-1] += Daa
        D[1:] += Dbb
        B += Ja.cross_gram(Jb, curvature)
        g[:-1] += ga
        g[1:] += gb
    for term in problem.prior_terms:
        rr = term.residual(Q)
        cost += float(np.sum(rr**2))
        g[term.idx] += rr / term.sigma
        D[term.idx[:, None], diag, diag] += 1.0 / term.sigma**2
    for term in problem.difference_terms:
        rr = term.residual(Q)
        cost += float(np.sum(rr**2))
        w = 1.0 / term.sigma**2
        g[1:] += rr / term.sigma
        g[:-1] -= rr / term.sigma
        D[1:, diag, diag] += w
        D[:-1, diag, diag] += w
        B[:, diag, diag] -= w
    return Linearization(0.5 * cost, g, D, B, r, J, rp, Ja, Jb)


def normal_equations(problem: Problem, Q: np.ndarray, curvature: bool = True
                     ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Cost 0.5‖r‖², gradient g (L, n), diagonal Hessian blocks D (L, n, n), off-diagonal blocks B (L−1, n, n).

    The Hessian is block-tridiagonal: D_t on the diagonal and B_t = H[t, t+1] above it.
    """
    lin = linearize(problem, Q, curvature)
    return lin.cost, lin.g, lin.D, lin.B


@lru_cache(maxsize=32)
def _band_layout(L: int, n: int) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where the entries of D (upper triangles) and B land in the upper banded storage of an (L·n)²
    block-tridiagonal matrix: bandwidth u and flat indices (band row · L·n + column) for D[:, a, b]
    (a ≤ b) and B[:, a, b], with the (a, b) selections; computed once per shape (the LM loop builds
    the banded matrix every iteration)."""
    u = 2 * n - 1 if L > 1 else n - 1
    width = L * n
    a, b = np.triu_indices(n)
    d_flat = ((u + a - b)[None, :] * width + np.arange(L)[:, None] * n + b[None, :]).ravel()
    d_sel = a * n + b
    # block (t, t+1): row t·n + a, column (t+1)·n + b → band row u − n + a − b
    a, b = np.indices((n, n)).reshape(2, -1)
    b_flat = ((u - n + a - b)[None, :] * width + np.arange(1, L)[:, None] * n + b[None, :]).ravel()
    b_sel = a * n + b
    for arr in (d_flat, d_sel, b_flat, b_sel):
        arr.setflags(write=False)
    return u, d_flat, d_sel, b_flat, b_sel


def _banded(D: np.ndarray, B: np.ndarray, damping: float) -> np.ndarray:
    """Upper banded storage (2n, L·n) of the block-tridiagonal Hessian plus damping·I."""
    L, n, _ = D.shape
    u, d_flat, d_sel, b_flat, b_sel = _band_layout(L, n)
    ab = np.zeros((u + 1) * L * n)
    ab[d_flat] = D.reshape(L, n * n)[:, d_sel].ravel()
    if L > 1:
        ab[b_flat] = B.reshape(L - 1, n * n)[:, b_sel].ravel()
    ab = ab.reshape(u + 1, L * n)
    ab[u] += damping
    return ab


def _second_derivative_gradient(problem: Problem, lin: Linearization, Q: np.ndarray, V: np.ndarray,
                                h: float) -> np.ndarray:
    """Jᵀ r_vv (L, n): r_vv ≈ (2/h)((r(Q + hV) − r(Q))/h − J V), the second directional derivative of the
    nonlinear rows along V (linear rows have none) — the geodesic acceleration's right-hand side."""
    blocks = problem.residual_blocks(Q + h * V, jacobians=False)
    rvv = (2.0 / h) * ((blocks.r - lin.r) / h - lin.J.matvec(V))
    out = lin.J.rmatvec(rvv)
    if lin.pair_rows.shape[1]:
        rvv_p = (2.0 / h) * ((blocks.rp - lin.rp) / h - lin.Ja.matvec(V[:-1]) - lin.Jb.matvec(V[1:]))
        out[:-1] += lin.Ja.rmatvec(rvv_p)
        out[1:] += lin.Jb.rmatvec(rvv_p)
    return out


def banded_marginals(problem: Problem, Q: np.ndarray) -> np.ndarray:
    """Marginal covariance (L, n, n) of every q_t: diagonal blocks of the inverse Gauss–Newton Hessian."""
    _, _, D, B = normal_equations(problem, Q, curvature=False)
    L, n, _ = D.shape
    ab = _banded(D, B, 0.0)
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


def accepted_damping(mu: float, rho: float, floor: float) -> float:
    """LM's damping after an accepted step of gain ratio ``rho`` (Nielsen's update, never below twice ``floor``)."""
    return max(mu * max(1.0 / 3.0, 1.0 - (2.0 * min(rho, 1.0) - 1.0) ** 3), 2.0 * floor)


def small_step(settings: InferenceSettings, gain: float, cost: float, step: np.ndarray) -> bool:
    """An accepted step too small to go on by the settings' tolerances (relative and absolute gain, step size): a stop
    only where the Gauss–Newton :func:`decrement` agrees."""
    decrease = gain / max(cost, 1e-300)
    return decrease < settings.tolerance or gain < settings.absolute_tolerance or np.max(np.abs(step)) < 1e-10


def decrement(lin: Linearization, floor: float = 0.0) -> float:
    """½ gᵀ (H + εI)⁻¹ g (nats): what the local Gauss–Newton model says is left to gain at ``lin`` (the stop test of
    :class:`BatchSolver`). ε starts at 1e-9 of the largest diagonal (or ``floor``, the damping an indefinite
    Hessian needed) and grows ×100 while the factorisation fails (obstacle curvature can make H indefinite)."""
    g = lin.g.reshape(-1)
    eps = max(floor, 1e-9 * max(1.0, float(np.max(np.einsum("lii->li", lin.D)))))
    for _ in range(8):
        try:
            v = solveh_banded(_banded(lin.D, lin.B, eps), g, check_finite=False)
            return 0.5 * float(g @ v)
        except np.linalg.LinAlgError:
            eps *= 100.0
    return float("inf")


class BatchSolver:
    """Levenberg–Marquardt over the whole horizon; ``solve(problem, init)`` is what the benchmark times."""

    def __init__(self, settings: InferenceSettings | None = None) -> None:
        self.settings = settings

    def solve(self, problem: Problem, init: np.ndarray | None = None, damping: float | None = None,
              max_iterations: int | None = None) -> BatchResult:
        """MAP trajectory from ``init`` (L, n) (default: the seed of :func:`.seeds.initial_trajectory`);
        ``damping`` the initial μ (default from ``lambda_initial``: a continued solve passes the previous
        result's), ``max_iterations`` overrides the settings' cap.

        Levenberg–Marquardt with Nielsen's damping update (the plain LM; the engine factory's numpy solver is
        :class:`.active_set.ActiveSetSolver`, whose model also holds the hinges about to switch on) and, with
        ``settings.geodesic_acceleration``,
        Transtrum & Sethna's second-order correction (one extra residual evaluation per step): the
        NLL has curved valleys (the arm's null space under position-only constraints) in which plain
        LM creeps; the correction follows their curvature.
        """
        s = self.settings or problem.settings
        if problem.graph_terms:
            from ..errors import ConfigError

            names = ", ".join(sorted({term.name for term in problem.graph_terms}))
            raise ConfigError(f"reproduction.factors: {names} is written as gtsam factors, which the numpy engine cannot "
                              "evaluate; expected reproduction.solver: gtsam (or method: incremental)")
        t0 = time.perf_counter()
        if init is None:
            from .seeds import initial_trajectory

            init = initial_trajectory(problem)
        Q = np.array(init, dtype=float)
        lin = linearize(problem, Q)
        mu = damping if damping is not None and np.isfinite(damping) else \
            s.lambda_initial * max(1.0, float(np.max(np.einsum("lii->li", lin.D))))
        nu = 2.0
        converged = False
        it = 0
        cap = s.max_iterations if max_iterations is None else int(max_iterations)
        # the obstacle rows' distance curvature can make the damped Hessian indefinite: a failed factorisation
        # raises μ (×4) and sets a floor the next decreases respect (halved at every accepted step, as the
        # Hessian changes); it costs no linearization and is not counted as an iteration
        floor, failures = 0.0, 0
        while it < cap:
            try:
                ab = _banded(lin.D, lin.B, mu)
                v = solveh_banded(ab, -lin.g.reshape(-1), check_finite=False)
            except np.linalg.LinAlgError:
                floor, mu = max(floor, mu), mu * 4.0
                failures += 1
                if failures > 4 * cap or mu > 1e16:
                    break
                continue
            it += 1
            step = v
            if s.geodesic_acceleration:
                gvv = _second_derivative_gradient(problem, lin, Q, v.reshape(Q.shape), s.geodesic_step)
                a = solveh_banded(ab, -gvv.reshape(-1), check_finite=False)
                if np.linalg.norm(a) <= s.geodesic_ratio * np.linalg.norm(v):
                    step = v + 0.5 * a
            predicted = 0.5 * float(v @ (mu * v - lin.g.reshape(-1)))
            Q_new = Q + step.reshape(Q.shape)
            new = linearize(problem, Q_new)
            rho = (lin.cost - new.cost) / predicted if predicted > 0 else -1.0
            if rho > 0:
                gain, cost = lin.cost - new.cost, lin.cost
                Q, lin = Q_new, new
                floor *= 0.5
                mu = accepted_damping(mu, rho, floor)
                nu = 2.0
                if small_step(s, gain, cost, step):
                    # a small step is a stop only where the model has little left to gain (a slow creep along a
                    # curved valley also takes small steps): the Gauss–Newton decrement ½ gᵀH⁻¹g
                    if decrement(lin, floor) <= s.decrement_tolerance * max(lin.cost, 1.0):
                        converged = True
                        break
            else:
                mu, nu = mu * nu, nu * 2.0
                if mu > 1e16:
                    converged = True  # no descent direction left: a (local) minimum
                    break
        return BatchResult(Q, lin.cost, it, converged, time.perf_counter() - t0, mu)
