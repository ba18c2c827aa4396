"""Obstacle hinge on the sweep between slices: for every interval q_t → q_{t+1} and every (robot sphere,
obstacle) pair, the hinge of :mod:`dbnimit.factors.obstacle` at the interpolated configuration
q(τ) = (1 − τ) q_t + τ q_{t+1} where that sphere comes closest to that obstacle.

Fixed interpolation points (:mod:`dbnimit.factors.interpolated_obstacle`, GPMP2's interpolated
factors) see a fast interval at a few τ only: a link swinging 0.6 rad within one slice passed a
3 cm wall between them. Here each interval is sampled at τ = j/M, j = 1 … M−1, with M chosen so
that no collision sphere moves more than ``settings.obstacle_sweep_step`` between samples (M from
the largest sphere displacement between the two slices, at least 2: the midpoint, at most
``settings.obstacle_sweep_max``); each (sphere, obstacle) row takes the sample of least clearance,
the continuous-collision idea of TrajOpt (Schulman et al. 2013) applied to the sphere model.
The row is the sampled min_τ of the hinge argument, so its gradient is the hinge's at that τ*
(∂r/∂q_t = (1 − τ*) ∂r/∂q(τ*), ∂r/∂q_{t+1} = τ* ∂r/∂q(τ*)); the factor couples consecutive
slices only, so the batch Hessian stays block-tridiagonal.
"""

from __future__ import annotations

import numpy as np

from ..geometry import ObstacleArrays, distances
from ._terms import PairContext, PairTerm, SparseResidual, SparseRows
from .obstacle import clearance, distance_curvature, support_offsets

NAME = "swept_obstacle"
DESCRIPTION = "obstacle hinge at the point of each interval's sweep where a sphere comes closest (no tunnelling)"
JUDGED = False  # a hinge: the collision check judges clearance


def sample_counts(chord: np.ndarray, step: float, most: int) -> np.ndarray:
    """Segments M per interval (≥ 2) so that a sphere moving ``chord`` m travels ≤ ``step`` per segment."""
    return np.clip(np.ceil(np.asarray(chord, dtype=float) / step), 2, max(int(most), 2)).astype(int)


def interior_samples(Qa: np.ndarray, Qb: np.ndarray, segments: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Configurations (1 − τ) q_a + τ q_b at τ = j/M_k, j = 1 … M_k − 1, of every interval k, with their owner
    interval and τ."""
    counts = segments - 1
    owner = np.repeat(np.arange(len(segments)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    tau = (np.arange(int(counts.sum())) - first + 1) / np.repeat(segments, counts)
    return (1.0 - tau)[:, None] * Qa[owner] + tau[:, None] * Qb[owner], owner, tau


def closest_approach(problem, Qa: np.ndarray, Qb: np.ndarray, step: float, most: int, evaluate=None, idx=None,
                     exact_below: float | None = None):
    """Least clearance d (K, S, O) of every (interval, sphere, obstacle) over the interval's interior samples, with
    what its Jacobian needs: the samples' kinematic state, owner interval, τ, and the per-sample clearance (N, S, O).
    ``evaluate`` maps sample configurations to a SliceContext-like (default: the problem's kinematics); ``idx`` (K,)
    the intervals' first slices (default 0 … K−1), for the spheres acting there; ``exact_below``: clearances are
    exact below it, elsewhere a lower bound at least that (default :func:`.obstacle.exact_clearance`)."""
    K = len(Qa)
    if K > 1 and np.array_equal(Qa[1:], Qb[:-1]):   # a trajectory's consecutive pairs: every slice's centres once
        ends = problem.kin.centers(np.concatenate([Qa, Qb[-1:]]))
        start, end = ends[:-1], ends[1:]
    else:
        ends = problem.kin.centers(np.concatenate([Qa, Qb]))
        start, end = ends[:K], ends[K:]
    chord = np.linalg.norm(end - start, axis=-1).max(axis=-1)
    segments = sample_counts(chord, step, most)
    X, owner, tau = interior_samples(Qa, Qb, segments)
    state = evaluate(X).kin if evaluate is not None else problem.kin.evaluate(X, spheres=True)
    idx = np.arange(K) if idx is None else np.asarray(idx)
    d = clearance(problem, state.centers, idx=idx[owner], between=True, exact_below=exact_below)  # (N, S, O)
    counts = segments - 1
    starts = np.cumsum(counts) - counts
    return np.minimum.reduceat(d, starts, axis=0), state, owner, tau, d


def swept_term(problem, eps, sigma: float, step: float, most: int, name: str = NAME,
               group: str = "obstacle_between", offset: np.ndarray | None = None) -> PairTerm:
    """The pair term of S × O hinge rows max(0, ε − min_τ d)/σ over each interval's samples (spaced ≤ ``step`` m of
    sphere travel, at most ``most`` segments); ``eps`` a margin or one per interval and row (L−1, S, O); ``offset``
    (O,) added to the distances (a support's soft rows, :func:`.obstacle.support_offsets`)."""
    obstacles = list(problem.obstacles)
    radii = problem.kin.sphere_radii
    S, O = len(radii), len(obstacles)
    per_row = np.ndim(eps) > 0

    def evaluate(pctx: PairContext):
        Qa, Qb = pctx.Qa, pctx.Qb
        K, n = Qa.shape
        e = eps[pctx.idx] if per_row else eps
        # exact distances within the margin only: a row beyond it is 0 whatever its distance (a support's offset
        # only lifts distances, so it needs none beyond either); 1 µm beyond it, so that the bound a far pair gets,
        # (ρ + reach) − ρ, is above every margin after rounding (at the margin itself it could be 1 ulp below)
        reach = (float(np.max(e)) if np.size(e) else 0.0) + 1e-6
        closest, state, owner, tau, d = closest_approach(problem, Qa, Qb, step, most, pctx.evaluate, pctx.idx,
                                                         exact_below=reach)
        if offset is not None:
            closest, d = closest + offset, d + offset
        active = closest < e
        k_act, s_act, o_act = np.nonzero(active)
        if getattr(pctx, "sparse_residual", False):   # the active rows only (the others are exactly 0)
            gap = (e[k_act, s_act, o_act] if np.ndim(e) else e) - closest[k_act, s_act, o_act]
            r = SparseResidual(k_act, s_act * O + o_act, gap / sigma, (K, S * O))
        else:
            r = np.where(active, (e - closest) / sigma, 0.0).reshape(K, S * O)
        if not pctx.jacobians:
            return r, None, None
        # the sample of least clearance of every active (interval, sphere, obstacle) (the last of equal minima),
        # searched among the active triples' own samples (not a pass over every sample, sphere and obstacle)
        rows = np.zeros(len(k_act), dtype=np.int64)
        if len(k_act):
            per = np.bincount(owner, minlength=K)   # samples per interval, interval-major from sample begin[k]
            begin = np.cumsum(per) - per
            counts = per[k_act]
            which = np.repeat(np.arange(len(k_act)), counts)
            sample = np.repeat(begin[k_act] - (np.cumsum(counts) - counts), counts) + np.arange(len(which))
            at_min = np.flatnonzero(d[sample, s_act[which], o_act[which]] == closest[k_act, s_act, o_act][which])
            rows[which[at_min]] = sample[at_min]
        Jd = np.zeros((len(rows), n))
        C = np.zeros((len(rows), n, n))
        if len(rows):
            Jc = state.sphere_jacobians(rows, s_act)  # (P, D, n)
            centers = state.centers[rows, s_act]  # (P, D)
            row_r = r.values if isinstance(r, SparseResidual) else r.reshape(K, S, O)[k_act, s_act, o_act]
            for j in range(O):
                sel = o_act == j
                if np.any(sel):
                    g = distances(ObstacleArrays([obstacles[j]]), centers[sel])[1](np.ones(int(sel.sum()), bool))
                    Jd[sel] = np.einsum("pd,pdn->pn", g[:, 0], Jc[sel]) * (-1.0 / sigma)
                    if obstacles[j].kind == "sphere":  # distance curvature (flat box faces have none)
                        norm = np.linalg.norm(centers[sel] - obstacles[j].center, axis=1)
                        C[sel] = distance_curvature(Jc[sel], g[:, 0], norm, row_r[sel], sigma)
        w = tau[rows][:, None]
        slots, cols = k_act, s_act * O + o_act
        if pctx.sparse:
            shape = (K, S * O, n)
            w3 = w[:, :, None]
            return (r, SparseRows(slots, cols, (1.0 - w) * Jd, shape, (1.0 - w3) ** 2 * C, w3 * (1.0 - w3) * C),
                    SparseRows(slots, cols, w * Jd, shape, w3 ** 2 * C))
        Ja, Jb = np.zeros((K, S * O, n)), np.zeros((K, S * O, n))
        Ja[slots, cols] = (1.0 - w) * Jd
        Jb[slots, cols] = w * Jd
        return r, Ja, Jb

    groups = {f"{group}:{o.label}": slice(j, S * O, O) for j, o in enumerate(obstacles)}
    return PairTerm(name, S * O, evaluate, groups)


def build(problem) -> list:
    """One pair term of S × O hinge rows (the sweep's closest approach per sphere and obstacle), or nothing
    without obstacles or a second slice."""
    if not problem.obstacles or problem.L < 2:
        return []
    s = problem.settings
    return [swept_term(problem, s.obstacle_margin, s.obstacle_sigma, float(s.obstacle_sweep_step),
                       int(s.obstacle_sweep_max), offset=support_offsets(problem))]
