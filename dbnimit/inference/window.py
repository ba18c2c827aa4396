"""Levenberg–Marquardt over a window of slices [lo, hi) with the rest of the trajectory held fixed,
for several candidate initialisations at once (replanning after a scene change, thesis §5.4.1).

A change of the scene (an obstacle appears, an object is seen elsewhere) changes the factors of a
few slices only; the slices outside the window keep their plan, and the slices just outside it
enter the window's factors as constants (smoothness and the interpolated obstacle rows of the two
boundary intervals). The candidates (e.g. the old plan and detours around a new obstacle,
:mod:`.detours`) are stacked into ONE residual evaluation per iteration; their Hessians are
independent block-tridiagonal systems solved as one banded system (zero coupling between
candidates), each with its own damping and accept/reject decision. Cost per iteration: linear in
(candidates × window length), independent of the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solveh_banded

from .batch import _banded
from .problem import Problem

__all__ = ["WindowResult", "window_cost", "solve_window"]


@dataclass
class WindowResult:
    """Per candidate: the refined window (K, W, n), the cost of the factors touching it, iterations."""

    X: np.ndarray  # (K, W, n)
    cost: np.ndarray  # (K,) 0.5·Σ r² of every factor touching the window
    iterations: np.ndarray  # (K,)
    converged: np.ndarray  # (K,) bool


class _Window:
    """Index bookkeeping of the factors touching the window [lo, hi) of a trajectory Q (L, n)."""

    def __init__(self, problem: Problem, Q: np.ndarray, lo: int, hi: int) -> None:
        L = problem.L
        if not 0 <= lo < hi <= L:
            raise ValueError(f"window [{lo}, {hi}) outside the horizon of {L} slices")
        self.problem, self.Q, self.lo, self.hi, self.W = problem, np.asarray(Q, dtype=float), lo, hi, hi - lo
        # pairs (p, p+1) with at least one end inside the window
        self.pairs = np.arange(max(lo - 1, 0), min(hi, L - 1))
        a, b = self.pairs - lo, self.pairs + 1 - lo
        self.a_in = (a >= 0) & (a < self.W)
        self.b_in = (b >= 0) & (b < self.W)
        self.a_local, self.b_local = a, b
        self.priors = [(term, np.flatnonzero((term.idx >= lo) & (term.idx < hi))) for term in problem.prior_terms]

    def full(self, X: np.ndarray) -> np.ndarray:
        """(K, P+1, n) configurations of every slice the window's pairs touch, window slices replaced by X."""
        K = len(X)
        span = np.arange(self.pairs[0], self.pairs[-1] + 2) if len(self.pairs) else np.arange(self.lo, self.hi)
        out = np.broadcast_to(self.Q[span], (K, len(span), self.problem.n)).copy()
        out[:, self.lo - span[0]: self.hi - span[0]] = X
        return out

    def linearize(self, X: np.ndarray, jacobians: bool = True):
        """Cost (K,), and with ``jacobians`` the gradient (K, W, n), diagonal blocks (K, W, n, n) and
        off-diagonal blocks (K, W−1, n, n) of the Gauss–Newton model of the window's factors at X (K, W, n)."""
        p, K, W, n = self.problem, len(X), self.W, self.problem.n
        F = self.full(X)
        first = self.pairs[0] if len(self.pairs) else self.lo
        Qa = F[:, self.pairs - first].reshape(-1, n)
        Qb = F[:, self.pairs + 1 - first].reshape(-1, n)
        idx = np.tile(np.arange(self.lo, self.hi), K)
        pair_idx = np.tile(self.pairs, K)
        blocks = p.residual_blocks(X.reshape(-1, n), idx, Qa, Qb, pair_idx, jacobians=jacobians, sparse=True)
        P = len(self.pairs)
        cost = np.sum(blocks.r.reshape(K, W, -1) ** 2, axis=(1, 2)) + np.sum(blocks.rp.reshape(K, P, -1) ** 2, axis=(1, 2))
        g = np.zeros((K, W, n))
        D = np.zeros((K, W, n, n))
        B = np.zeros((K, max(W - 1, 0), n, n))
        if jacobians:
            Dk, gk = blocks.J.gram(blocks.r)
            D += Dk.reshape(K, W, n, n)
            g += gk.reshape(K, W, n)
            if blocks.rp.shape[1] and P:
                self._add_pairs(blocks, D, g, B, K, P, n)
        diag = np.arange(n)
        for term, k in self.priors:
            if not len(k):
                continue
            t = term.idx[k] - self.lo
            rr = (X[:, t] - term.mean[k]) / term.sigma[k]
            cost += np.sum(rr**2, axis=(1, 2))
            if jacobians:
                np.add.at(g, (slice(None), t), rr / term.sigma[k])
                for j, tj in enumerate(t):
                    D[:, tj, diag, diag] += 1.0 / term.sigma[k][j] ** 2
        for term in p.difference_terms:
            sigma = term.sigma[self.pairs]  # (P, n)
            rr = (F[:, self.pairs + 1 - first] - F[:, self.pairs - first]) / sigma
            cost += np.sum(rr**2, axis=(1, 2))
            if jacobians:
                w = 1.0 / sigma**2
                ga, gb = -rr / sigma, rr / sigma
                g[:, self.a_local[self.a_in]] += ga[:, self.a_in]
                g[:, self.b_local[self.b_in]] += gb[:, self.b_in]
                D[:, self.a_local[self.a_in][:, None], diag, diag] += w[self.a_in][None]
                D[:, self.b_local[self.b_in][:, None], diag, diag] += w[self.b_in][None]
                both = self.a_in & self.b_in
                B[:, self.a_local[both][:, None], diag, diag] -= w[both][None]
        return 0.5 * cost, g, D, B

    def _add_pairs(self, blocks, D, g, B, K, P, n) -> None:
        """Scatter the pair rows' Gauss–Newton blocks into the window's D, g, B (pairs with ends inside)."""
        Daa, ga = blocks.Ja.gram(blocks.rp)
        Dbb, gb = blocks.Jb.gram(blocks.rp)
        Dab = blocks.Ja.cross_gram(blocks.Jb)
        Daa, ga = Daa.reshape(K, P, n, n), ga.reshape(K, P, n)
        Dbb, gb = Dbb.reshape(K, P, n, n), gb.reshape(K, P, n)
        Dab = Dab.reshape(K, P, n, n)
        D[:, self.a_local[self.a_in]] += Daa[:, self.a_in]
        g[:, self.a_local[self.a_in]] += ga[:, self.a_in]
        D[:, self.b_local[self.b_in]] += Dbb[:, self.b_in]
        g[:, self.b_local[self.b_in]] += gb[:, self.b_in]
        both = self.a_in & self.b_in
        B[:, self.a_local[both]] += Dab[:, both]


def window_cost(problem: Problem, Q: np.ndarray, lo: int, hi: int, X: np.ndarray | None = None) -> np.ndarray:
    """0.5·Σ r² of every factor touching slices [lo, hi) of Q, with the window replaced by each X[k] (K,)."""
    win = _Window(problem, Q, lo, hi)
    X = np.asarray(Q, dtype=float)[None, lo:hi] if X is None else np.asarray(X, dtype=float)
    return win.linearize(X, jacobians=False)[0]


def solve_window(problem: Problem, Q: np.ndarray, lo: int, hi: int, candidates: np.ndarray,
                 max_iterations: int = 30, lambda_initial: float | None = None, tolerance: float | None = None,
                 absolute_tolerance: float | None = None) -> WindowResult:
    """LM (the batch solver's damping rule and stopping tests) on slices [lo, hi) of ``Q`` for every
    candidate window ``candidates`` (K, W, n) at once; the slices outside stay as in ``Q``."""
    s = problem.settings
    lam0 = s.lambda_initial if lambda_initial is None else lambda_initial
    rel_tol = s.tolerance if tolerance is None else tolerance
    abs_tol = s.absolute_tolerance if absolute_tolerance is None else absolute_tolerance
    win = _Window(problem, Q, lo, hi)
    X = np.array(candidates, dtype=float)
    K, W, n = X.shape
    cost, g, D, B = win.linearize(X)
    mu = lam0 * np.maximum(1.0, np.max(np.einsum("kwii->kwi", D), axis=(1, 2)))
    nu = np.full(K, 2.0)
    iterations = np.zeros(K, dtype=int)
    done = np.zeros(K, dtype=bool)
    for _ in range(max_iterations):
        active = np.flatnonzero(~done)
        if not len(active):
            break
        iterations[active] += 1
        Ka = len(active)
        damping = np.repeat(mu[active], W * n)
        # the candidates' systems side by side: zero coupling block between one candidate's last slice
        # and the next one's first
        Bs = np.zeros((Ka * W - 1, n, n)) if Ka * W > 1 else np.zeros((0, n, n))
        for j, k in enumerate(active):
            Bs[j * W: j * W + W - 1] = B[k]
        ab = _banded(D[active].reshape(-1, n, n), Bs, 0.0)
        ab[-1] += damping
        try:
            v = solveh_banded(ab, -g[active].reshape(-1), check_finite=False).reshape(Ka, W, n)
        except np.linalg.LinAlgError:
            mu[active] *= nu[active]
            nu[active] *= 2.0
            continue
        predicted = 0.5 * np.einsum("kwn,kwn->k", v, mu[active, None, None] * v - g[active])
        trial = X[active] + v
        c_new, g_new, D_new, B_new = win.linearize(trial)
        rho = np.where(predicted > 0, (cost[active] - c_new) / np.where(predicted > 0, predicted, 1.0), -1.0)
        for j, k in enumerate(active):
            if rho[j] > 0:
                gain = cost[k] - c_new[j]
                X[k], cost[k], g[k], D[k], B[k] = trial[j], c_new[j], g_new[j], D_new[j], B_new[j]
                mu[k] *= max(1.0 / 3.0, 1.0 - (2.0 * min(rho[j], 1.0) - 1.0) ** 3)
                nu[k] = 2.0
                if gain / max(cost[k] + gain, 1e-300) < rel_tol or gain < abs_tol or np.max(np.abs(v[j])) < 1e-10:
                    done[k] = True
            else:
                mu[k] *= nu[k]
                nu[k] *= 2.0
                if mu[k] > 1e16:
                    done[k] = True
    return WindowResult(X, cost, iterations, done)
