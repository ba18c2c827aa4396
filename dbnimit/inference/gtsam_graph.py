"""The DBN as a gtsam factor graph: one Python CustomFactor per slice stacking every FK-dependent row
(slice t's factor also holds the interpolated obstacle rows between t−1 and t, so it has the keys
q_t, q_{t−1}), native PriorFactorVector / BetweenFactorVector for the start prior and smoothness.

Keys print readably: ``q12`` is q at slice 12 (``gtsam.symbol('q', t)``), ``x0`` the first object.
With ``full=True`` the static objects a relation refers to become Point3 (Point2 in 2-D point mode)
variables with PriorFactorPoint3 observations z → x (thesis fig. 5.2); the default (lean) graph
conditions on them, as the vectorised solver does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from ..factors.observation import object_variables
from .keys import q_key, x_key
from .problem import Problem

__all__ = ["q_key", "x_key", "GraphBuild", "slice_rows", "factor_dim", "SliceEvaluator", "slice_factor", "native_factors", "build_graph", "solve_gtsam",
           "trajectory_from_values"]


@dataclass
class GraphBuild:
    """A graph with initial values and where each slice's CustomFactor sits in it."""

    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    slice_index: dict[int, int] = field(default_factory=dict)  # slice t -> factor index in graph
    object_keys: dict[str, int] = field(default_factory=dict)
    evaluator: "SliceEvaluator | None" = None


def _object_jacobian(problem: Problem, t: int, name: str) -> np.ndarray:
    """d(stacked slice residual)/d(object position) at slice t for a conditioned-object problem."""
    from ..factors.task_constraint import weights

    D = problem.kin.dim
    H = np.zeros((problem.rows, D))
    groups = problem.groups()
    for rel in problem.relations:
        if rel.object != name or not rel.static:
            continue
        rows = groups[f"task:{rel.label}"]
        w = weights(rel.var[t, :D], problem.settings.min_variance)
        A = rel.obj_R[t].T if rel.frame == "object" else np.eye(D)
        H[rows.start:rows.start + D] = -w[:, None] * A
    return H


def slice_rows(problem: Problem, t: int) -> int:
    """Rows of slice t's CustomFactor: its unary rows, plus the pair rows of (t−1, t) for t > 0."""
    return problem.rows + (problem.pair_rows if t > 0 else 0)


def factor_dim(problem: Problem, t: int) -> int:
    """Dimension of slice t's CustomFactor in square-root form: one row per tangent dimension of its keys (n for q_t,
    2n with q_{t−1}) plus one for the residual outside the Jacobian's range; 0 when the slice has no rows."""
    if not slice_rows(problem, t):
        return 0
    return problem.n * (2 if t > 0 and problem.pair_rows else 1) + 1


def _square_root(G: np.ndarray, g: np.ndarray, norm2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Square-root form of K stacked row sets given by their Gauss–Newton pieces G = AᵀA (K, c, c), g = Aᵀr (K, c) and
    ‖r‖² (K,): (e (K, c+1), R (K, c+1, c)) with ‖e‖² = ‖r‖² and ‖e + R δ‖² = ‖r + A δ‖² for every δ — the same error
    and the same Gauss–Newton model as the rows (R = Λ^½Vᵀ from G = VΛVᵀ, e = [Λ^−½Vᵀg, ‖r_⊥‖])."""
    lam, V = np.linalg.eigh(G)
    keep = lam > 1e-12 * np.maximum(lam[:, -1:], 1e-300)
    root = np.sqrt(np.where(keep, lam, 0.0))
    R = root[:, :, None] * np.swapaxes(V, 1, 2)
    inside = np.where(keep, np.einsum("kcj,kc->kj", V, g) / np.where(keep, root, 1.0), 0.0)
    outside = np.sqrt(np.maximum(norm2 - np.einsum("kc,kc->k", inside, inside), 0.0))
    K, c = g.shape
    return np.concatenate([inside, outside[:, None]], axis=1), np.concatenate([R, np.zeros((K, 1, c))], axis=1)


class SliceEvaluator:
    """Every slice factor's rows at one trajectory, from ONE vectorised evaluation, in square-root form.

    gtsam evaluates a graph factor by factor, one Python call each (~1 ms of numpy work for a single slice). The
    slice factors share one evaluator: the first call at a new point reads every q_t from the Values it is given
    (the optimiser's own, not a copy) and evaluates, in one batched FK, the slices whose (q_{t−1}, q_t) changed since
    their last evaluation; the other calls read their rows. A full LM linearisation is one evaluation of all slices,
    an iSAM2 relinearisation one of the slices it relinearises. A slice's hundreds of whitened rows (task, joint,
    obstacle hinges at the slice and between slices) reach gtsam as ``factor_dim`` rows (:func:`_square_root`): the
    same error and Gauss–Newton model, at a fraction of gtsam's elimination and copying cost.
    """

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        L, n = problem.L, problem.n
        self.dims = np.array([factor_dim(problem, t) for t in range(L)])
        self.pair = np.array([t > 0 and problem.pair_rows > 0 for t in range(L)]) & (self.dims > 0)
        width = int(self.dims.max(initial=0))
        self.e = np.zeros((L, width))
        self.H_t = np.zeros((L, width, n))  # ∂e/∂q_t
        self.H_prev = np.zeros((L, width, n))  # ∂e/∂q_{t−1}
        self.with_jacobians = np.zeros(L, dtype=bool)
        self.keys = [q_key(t) for t in range(L)]
        # the point (q_t, and q_{t−1} for pair rows) each slice's rows were evaluated at, as bytes: a cheap exact test
        self.stamps: list[bytes | None] = [None] * L
        # per-slice views (updated in place by evaluate): what the factors return
        self.e_view = [self.e[t, :k] for t, k in enumerate(self.dims)]
        self.H_t_view = [self.H_t[t, :k] for t, k in enumerate(self.dims)]
        self.H_prev_view = [self.H_prev[t, :k] for t, k in enumerate(self.dims)]
        self.evaluations = 0

    def _stamp(self, Q: np.ndarray, t: int) -> bytes:
        """The inputs of slice t's factor in trajectory ``Q``, as bytes."""
        return Q[t].tobytes() + (Q[t - 1].tobytes() if self.pair[t] else b"")

    def _stale(self, Q: np.ndarray, jacobians: bool) -> tuple[np.ndarray, list[bytes]]:
        """Slices whose factor inputs differ from the evaluated point (or lack Jacobians when they are asked for), and
        their stamps at ``Q``."""
        idx, stamps = [], []
        for t in np.flatnonzero(self.dims > 0):
            stamp = self._stamp(Q, t)
            if stamp != self.stamps[t] or (jacobians and not self.with_jacobians[t]):
                idx.append(t)
                stamps.append(stamp)
        return np.asarray(idx, dtype=int), stamps

    def evaluate(self, Q: np.ndarray, jacobians: bool) -> None:
        """Rows (and Jacobians) of the stale slices at trajectory ``Q`` (L, n), in one batched evaluation."""
        p = self.problem
        idx, stamps = self._stale(Q, jacobians)
        if not len(idx):
            return
        self.evaluations += 1
        pairs = idx[self.pair[idx]]
        blocks = p.residual_blocks(Q[idx], idx, Q[pairs - 1], Q[pairs], pairs - 1, jacobians=jacobians, sparse=True)
        for t, stamp in zip(idx, stamps):
            self.stamps[t] = stamp
        self.with_jacobians[idx] = jacobians
        n, is_pair = p.n, self.pair[idx]
        k_pair = np.flatnonzero(is_pair)
        norm2 = np.einsum("km,km->k", blocks.r, blocks.r)
        norm2[k_pair] += np.einsum("km,km->k", blocks.rp, blocks.rp)
        if not jacobians:
            self.e[idx] = 0.0
            self.e[idx, 0] = np.sqrt(norm2)
            return
        D, g = blocks.J.gram(blocks.r, False)
        unary = ~is_pair
        if unary.any():
            e, R = _square_root(D[unary], g[unary], norm2[unary])
            self.e[idx[unary], :n + 1], self.H_t[idx[unary], :n + 1] = e, R
        if len(pairs):
            # keys (q_t, q_{t−1}): the pair (t−1, t) rows' Ja is ∂/∂q_{t−1}, Jb ∂/∂q_t
            Daa, ga = blocks.Ja.gram(blocks.rp, False)
            Dbb, gb = blocks.Jb.gram(blocks.rp, False)
            Bab = blocks.Ja.cross_gram(blocks.Jb, False)
            G = np.zeros((len(pairs), 2 * n, 2 * n))
            G[:, :n, :n] = D[k_pair] + Dbb
            G[:, :n, n:] = np.swapaxes(Bab, 1, 2)
            G[:, n:, :n] = Bab
            G[:, n:, n:] = Daa
            e, R = _square_root(G, np.concatenate([g[k_pair] + gb, ga], axis=1), norm2[k_pair])
            self.e[pairs, :2 * n + 1] = e
            self.H_t[pairs, :2 * n + 1] = R[:, :, :n]
            self.H_prev[pairs, :2 * n + 1] = R[:, :, n:]

    def rows_at(self, values: gtsam.Values, t: int, H) -> np.ndarray:
        """Slice t's factor error at ``values`` (filling H[0] = ∂/∂q_t and H[1] = ∂/∂q_{t−1} when H is given)."""
        pair = self.pair[t]
        stamp = values.atVector(self.keys[t]).tobytes() + (values.atVector(self.keys[t - 1]).tobytes() if pair else b"")
        if stamp != self.stamps[t] or (H is not None and not self.with_jacobians[t]):
            self.evaluate(trajectory_from_values(values, self.problem.L), H is not None)
        if H is not None:
            H[0] = self.H_t_view[t]
            if pair:
                H[1] = self.H_prev_view[t]
        return self.e_view[t]


def slice_factor(problem: Problem, t: int, object_keys: dict[str, int] | None = None,
                 evaluator: SliceEvaluator | None = None) -> gtsam.CustomFactor:
    """The CustomFactor of slice t: whitened stacked residual of every slice term at q_t and, for t > 0,
    of every pair term at (q_{t−1}, q_t) (unit noise). Keys: q_t, then q_{t−1} when it has pair rows.

    ``evaluator`` (shared by the graph's slice factors) evaluates them all at once (:class:`SliceEvaluator`);
    without it, or with object variables, the factor evaluates its own slice."""
    rows, n = problem.rows, problem.n
    idx = np.array([t])
    names = list(object_keys or {})
    pair = t > 0 and problem.pair_rows > 0
    keys = [q_key(t)] + ([q_key(t - 1)] if pair else []) + [object_keys[nm] for nm in names]
    total = slice_rows(problem, t) if pair else rows
    D = problem.kin.dim

    if evaluator is not None and not names:
        def shared(this, values, H):
            return evaluator.rows_at(values, t, H)

        return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(int(evaluator.dims[t])), gtsam.KeyVector(keys), shared)

    def error(this, values, H):
        q = np.asarray(values.atVector(q_key(t)), dtype=float)
        local = problem
        for nm in names:
            p = values.atPoint3(object_keys[nm]) if D == 3 else values.atPoint2(object_keys[nm])
            local = local.with_object_position(nm, np.asarray(p, dtype=float))
        if pair:
            q_prev = np.asarray(values.atVector(q_key(t - 1)), dtype=float)
            blocks = local.residual_blocks(q[None, :], idx, q_prev[None, :], q[None, :], idx - 1,
                                           jacobians=H is not None)
            r, J, rp, Ja, Jb = blocks.r, blocks.J, blocks.rp, blocks.Ja, blocks.Jb
        else:
            r, J = local.slice_residuals(q[None, :], idx)
        if H is not None:
            assert J.shape == (1, rows, n), J.shape
            if pair:
                H[0] = np.concatenate([J[0], Jb[0]], axis=0)
                H[1] = np.concatenate([np.zeros((rows, n)), Ja[0]], axis=0)
            else:
                H[0] = J[0]
            for k, nm in enumerate(names, start=2 if pair else 1):
                Ho = _object_jacobian(local, t, nm)
                H[k] = np.concatenate([Ho, np.zeros((total - rows, Ho.shape[1]))], axis=0) if pair else Ho
        return np.concatenate([r[0], rp[0]]) if pair else r[0]

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(total), gtsam.KeyVector(keys), error)


def native_factors(problem: Problem) -> list:
    """PriorFactorVector of every prior term and BetweenFactorVector of every smoothness pair."""
    out = []
    for term in problem.prior_terms:
        for k, t in enumerate(term.idx):
            out.append(gtsam.PriorFactorVector(q_key(t), term.mean[k], gtsam.noiseModel.Diagonal.Sigmas(term.sigma[k])))
    zero = np.zeros(problem.n)
    for term in problem.difference_terms:
        for t in range(problem.L - 1):
            out.append(gtsam.BetweenFactorVector(q_key(t), q_key(t + 1), zero,
                                                 gtsam.noiseModel.Diagonal.Sigmas(term.sigma[t])))
    return out


def build_graph(problem: Problem, init: np.ndarray, full: bool = False) -> GraphBuild:
    """The factor graph of ``problem`` with initial values ``init`` (L, n); ``full`` adds object variables (each
    slice factor then evaluates itself); otherwise the slice factors share one :class:`SliceEvaluator`."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    build = GraphBuild(graph, values)
    evaluator = None if full else SliceEvaluator(problem)
    build.evaluator = evaluator
    if full:
        for i, (name, p, sigma) in enumerate(object_variables(problem)):
            key = x_key(i)
            build.object_keys[name] = key
            noise = gtsam.noiseModel.Isotropic.Sigma(len(p), sigma)
            if len(p) == 3:
                graph.add(gtsam.PriorFactorPoint3(key, gtsam.Point3(*p), noise))
                values.insert(key, gtsam.Point3(*p))
            else:
                graph.add(gtsam.PriorFactorPoint2(key, gtsam.Point2(*p), noise))
                values.insert(key, gtsam.Point2(*p))
    for t in range(problem.L):
        values.insert(q_key(t), np.asarray(init[t], dtype=float))
        if slice_rows(problem, t):
            build.slice_index[t] = graph.size()
            graph.add(slice_factor(problem, t, build.object_keys or None, evaluator=evaluator))
    for factor in native_factors(problem):
        graph.add(factor)
    for term in problem.graph_terms:
        for factor in term.factors():
            graph.add(factor)
    return build


def trajectory_from_values(values: gtsam.Values, L: int) -> np.ndarray:
    """q (L, n) read back from gtsam Values."""
    return np.stack([values.atVector(q_key(t)) for t in range(L)]).astype(float, copy=False)


def solve_gtsam(problem: Problem, init: np.ndarray, full: bool = False, max_iterations: int = 200,
                tolerance: float = 1e-12) -> tuple[np.ndarray, gtsam.Values, GraphBuild]:
    """MAP by gtsam's Levenberg–Marquardt on the graph, ``full`` with the objects as variables (the full DBN of
    fig. 5.2; the engines solve the lean graph, :class:`.gtsam_engine.GtsamSolver`)."""
    build = build_graph(problem, init, full=full)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(tolerance)
    params.setAbsoluteErrorTol(tolerance)
    result = gtsam.LevenbergMarquardtOptimizer(build.graph, build.values, params).optimize()
    return trajectory_from_values(result, problem.L), result, build
