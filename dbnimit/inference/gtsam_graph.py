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
from .problem import Problem

__all__ = ["q_key", "x_key", "GraphBuild", "slice_rows", "slice_factor", "CachedLinearization", "linearize_slices", "native_factors", "build_graph", "solve_gtsam",
           "trajectory_from_values"]


def q_key(t: int) -> int:
    """Key of q_t (prints as 'q<t>')."""
    return gtsam.symbol("q", int(t))


def x_key(i: int) -> int:
    """Key of object variable i (prints as 'x<i>')."""
    return gtsam.symbol("x", int(i))


@dataclass
class GraphBuild:
    """A graph with initial values and where each slice's CustomFactor sits in it."""

    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    slice_index: dict[int, int] = field(default_factory=dict)  # slice t -> factor index in graph
    object_keys: dict[str, int] = field(default_factory=dict)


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


def slice_factor(problem: Problem, t: int, object_keys: dict[str, int] | None = None,
                 cache: dict | None = None) -> gtsam.CustomFactor:
    """The CustomFactor of slice t: whitened stacked residual of every slice term at q_t and, for t > 0,
    of every pair term at (q_{t−1}, q_t) (unit noise). Keys: q_t, then q_{t−1} when it has pair rows.

    ``cache`` ((id(problem), t) → :class:`CachedLinearization`) holds linearizations computed beforehand
    for many slices at once (:func:`linearize_slices`); a call at exactly the cached point uses it."""
    rows, n = problem.rows, problem.n
    idx = np.array([t])
    names = list(object_keys or {})
    pair = t > 0 and problem.pair_rows > 0
    keys = [q_key(t)] + ([q_key(t - 1)] if pair else []) + [object_keys[nm] for nm in names]
    total = slice_rows(problem, t) if pair else rows
    D = problem.kin.dim

    def error(this, values, H):
        q = np.asarray(values.atVector(q_key(t)), dtype=float)
        if cache is not None and not names:
            hit = cache.get((id(problem), t))
            q_prev = np.asarray(values.atVector(q_key(t - 1)), dtype=float) if pair else None
            if hit is not None and hit.matches(q, q_prev):
                if H is not None:
                    H[0] = hit.H[0]
                    if pair:
                        H[1] = hit.H[1]
                return hit.r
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


@dataclass
class CachedLinearization:
    """Residual and Jacobians of slice t's factor at (q_t, q_{t−1})."""

    q: np.ndarray
    q_prev: np.ndarray | None
    r: np.ndarray
    H: list

    def matches(self, q: np.ndarray, q_prev: np.ndarray | None) -> bool:
        """True when the factor is evaluated at exactly the cached point."""
        return np.array_equal(q, self.q) and (q_prev is None or np.array_equal(q_prev, self.q_prev))


def linearize_slices(problem: Problem, slices: list[int], points: dict[int, np.ndarray]
                     ) -> dict[tuple[int, int], CachedLinearization]:
    """Linearizations of the slice factors ``slices`` at ``points`` (t → q_t) in ONE vectorised evaluation:
    iSAM2 relinearizes factor by factor, each Python call costing a full numpy round trip; evaluating
    the slices it is about to relinearize together beforehand turns those calls into look-ups."""
    slices = [t for t in slices if slice_rows(problem, t)]
    if not slices:
        return {}
    idx = np.asarray(slices)
    Q = np.stack([points[t] for t in slices])
    out = {}
    pairs = idx[(idx > 0)] if problem.pair_rows else idx[:0]
    blocks = problem.residual_blocks(Q, idx, np.stack([points[t - 1] for t in pairs]) if len(pairs) else Q[:0],
                                     Q[idx > 0] if len(pairs) else Q[:0], pairs - 1)
    k_pair = {int(t): k for k, t in enumerate(pairs)}
    rows, n = problem.rows, problem.n
    for k, t in enumerate(slices):
        if t in k_pair:
            j = k_pair[t]
            r = np.concatenate([blocks.r[k], blocks.rp[j]])
            H = [np.concatenate([blocks.J[k], blocks.Jb[j]]), np.concatenate([np.zeros((rows, n)), blocks.Ja[j]])]
            out[id(problem), t] = CachedLinearization(points[t].copy(), points[t - 1].copy(), r, H)
        else:
            out[id(problem), t] = CachedLinearization(points[t].copy(), None, blocks.r[k].copy(), [blocks.J[k].copy()])
    return out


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


def build_graph(problem: Problem, init: np.ndarray, full: bool = False, cache: dict | None = None) -> GraphBuild:
    """The factor graph of ``problem`` with initial values ``init`` (L, n); ``full`` adds object variables; ``cache``
    the slice factors' shared linearization cache (:func:`linearize_slices`)."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    build = GraphBuild(graph, values)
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
            graph.add(slice_factor(problem, t, build.object_keys or None, cache=cache))
    for factor in native_factors(problem):
        graph.add(factor)
    return build


def trajectory_from_values(values: gtsam.Values, L: int) -> np.ndarray:
    """q (L, n) read back from gtsam Values."""
    return np.stack([np.asarray(values.atVector(q_key(t)), dtype=float) for t in range(L)])


def solve_gtsam(problem: Problem, init: np.ndarray, full: bool = False, max_iterations: int = 200,
                tolerance: float = 1e-12) -> tuple[np.ndarray, gtsam.Values, GraphBuild]:
    """MAP by gtsam's Levenberg–Marquardt on the graph (the reference the vectorised solver is tested against)."""
    build = build_graph(problem, init, full=full)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(tolerance)
    params.setAbsoluteErrorTol(tolerance)
    result = gtsam.LevenbergMarquardtOptimizer(build.graph, build.values, params).optimize()
    return trajectory_from_values(result, problem.L), result, build
