"""What the obstacles force a plan to give up: the evidence the judge uses to excuse a violation.

A learned row may give way to an obstacle only where the obstacle requires it, and only as far as it requires
(docs/inference.md, "Judging a plan"). The evidence never comes from the plan being judged: it is the problem's
obstacle-free MAP, solved once from the problem's own seed (:func:`.seeds.fused_seed`) — the motion the skill would
make if nothing were in the way — and the obstacles themselves. Where the reference keeps the hinge margin ε from
every obstacle within :data:`WINDOW` slices of slice t, nothing forces a deviation at t. Where some of its collision
spheres do not, the plan may have moved its tool by as much as it takes to carry those spheres clear along the
direction it moved (from the reference's tool position to the plan's): the exit distance of the spheres, inflated by
their radius and a clearance κ, out of every obstacle along that ray. The clearance is what the DBN's own terms ask
of a row of σ: the hard clearance δ for a tight row, up to the margin ε for a loose one,

    κ = δ + (ε − δ) · σ² / (σ² + σ_obs²/k)

(the MAP of the row against the hinges of σ_obs of the k (sphere, slice) pairs within the window that lack the
margin: an upper bound, as if the smoothness prior carried every one of their pushes to slice t). A thin wall across
the path thus allows a detour over it, a sphere on the path the few centimetres around it, and a plan farther off
than that is not excused.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .problem import Problem

__all__ = ["Reference", "obstacle_free_reference", "allowed_deviation", "WINDOW"]

#: Slices on either side of a slice the obstacle-free reference cannot keep, over which a detour may spread
#: (chosen by measurement on the bench's obstacle scenes: docs/inference.md).
WINDOW = 8


#: Probes along the deviation: steps (m) and the farthest (m) a detour is looked for.
_STEP, _REACH = 0.005, 0.6


@dataclass(frozen=True)
class Reference:
    """The obstacle-free MAP ``q`` (L, n) of a problem, its tool positions ``tool`` (L, D), its collision-sphere
    centres ``centers`` (L, S, D) and each sphere's clearance ``clearance`` (L, S) m to the nearest obstacle."""

    q: np.ndarray
    tool: np.ndarray
    centers: np.ndarray
    clearance: np.ndarray


_MEMO: dict[tuple, tuple[Problem, Reference]] = {}
_MEMO_SIZE = 8


def obstacle_free_reference(problem: Problem, seed: np.ndarray | None = None) -> Reference:
    """The obstacle-free MAP of ``problem`` from its own seed (``seed``: another initial trajectory, for the test
    that a verdict does not depend on it) with its tool, spheres and their clearance; memoised per problem and seed."""
    key = (id(problem), id(problem.obstacles), len(problem.obstacles), id(problem.settings),
           None if seed is None else np.ascontiguousarray(seed, float).tobytes())
    hit = _MEMO.get(key)
    if hit is not None and hit[0] is problem:
        return hit[1]
    from ..factors.obstacle import clearance
    from .engines import solver_for
    from .seeds import fused_seed

    free = replace(problem, obstacles=[])
    init = fused_seed(free) if seed is None else np.asarray(seed, float)
    settings = free.settings.with_(solver="gtsam" if free.graph_terms else free.settings.solver)
    Q = solver_for(settings).solve(free, init).q
    centers = problem.kin.centers(Q)
    c = _soft(problem, clearance(problem, centers, idx=np.arange(len(Q)))).min(axis=2) if problem.obstacles else \
        np.full(centers.shape[:2], np.inf)
    value = Reference(Q, problem.kin.evaluate(Q).p.copy(), centers, c)
    if len(_MEMO) >= _MEMO_SIZE:
        _MEMO.pop(next(iter(_MEMO)))
    _MEMO[key] = (problem, value)
    return value


def _soft(problem: Problem, d: np.ndarray) -> np.ndarray:
    """Distances (..., O) as the soft rows see them: a support's lifted by the margin it does not ask
    (:func:`dbnimit.factors.obstacle.support_offsets`)."""
    from ..factors.obstacle import support_offsets

    offset = support_offsets(problem)
    return d if offset is None else d + offset


def allowed_deviation(problem: Problem, reference: Reference, t: int, tool: np.ndarray, sigma: float,
                      window: int = WINDOW) -> float:
    """How far (m) the obstacles may have pushed the tool of a plan at slice ``t`` (its position ``tool`` (D,)) for
    a row of σ ``sigma`` (m): 0 where the reference keeps the margin within ``window`` slices, else the exit
    distance along the plan's deviation of the reference's spheres that lack it (module docstring)."""
    s = problem.settings
    eps, delta, s_obs = s.obstacle_margin, s.hard_clearance, s.obstacle_sigma
    lo, hi = max(0, t - window), min(problem.L, t + window + 1)
    lacking = reference.clearance[lo:hi] < eps
    if not np.any(lacking):
        return 0.0
    # every sphere lacking the margin within the window pushes with its own hinge row, and the smoothness prior
    # carries the push to slice t: k rows of σ_obs act (at most) as one of σ_obs / √k
    k = max(1, int(lacking.sum()))
    weight = sigma ** 2 / (sigma ** 2 + s_obs ** 2 / k) if np.isfinite(sigma) else 1.0
    kappa = delta + (eps - delta) * weight
    move = np.asarray(tool, float) - reference.tool[t]
    length = float(np.linalg.norm(move))
    if length < 1e-9:
        return 0.0
    from ..factors.obstacle import carried_exempt, support_free, supports_of
    from ..geometry import arrays_of, distances

    points = reference.centers[lo:hi][lacking]                                  # (P, D)
    radii = np.broadcast_to(np.asarray(problem.kin.sphere_radii, float), lacking.shape)[lacking]
    steps = np.arange(0.0, _REACH + _STEP, _STEP)
    probes = points[:, None, :] + steps[None, :, None] * (move / length)        # (P, M, D)
    d = distances(problem.obstacles, probes)[0]                                 # (P, M, O)
    free = support_free(problem, np.arange(lo, hi))
    if free is not None:                      # the carried object and the hand at a grasp against the table
        tops = supports_of(arrays_of(problem.obstacles))
        d[..., tops] = np.where(free[lacking][:, None, None], np.inf, d[..., tops])
    exempt = carried_exempt(problem)
    if exempt is not None:                    # the carried object against an obstacle of the arm only
        d = np.where(exempt[np.nonzero(lacking)[1]][:, None, :], np.inf, d)
    clear = _soft(problem, d).min(axis=-1) - radii[:, None] >= kappa
    first = np.where(clear.any(axis=1), np.argmax(clear, axis=1), len(steps) - 1)
    return float(steps[first].max())
