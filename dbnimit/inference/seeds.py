"""Initial trajectories for the batch solve: IK of the fused mean, and sampled seeds around obstacles.

The fused mean at slice t is the precision-weighted mean of the effector positions every task
constraint asks for (the mean of the product of Gaussians, thesis §5.4.3's heuristic target).
IK is a damped-least-squares update (thesis §3.6.3, the ``dls`` method of dbnimit.ik) run for
all slices at once — one vectorised FK per iteration instead of L separate solves. Where that seed
collides, the homotopy seeds replace its colliding windows by joint-space paths of a sampling planner
(:mod:`.sampling`, thesis §7.2), so that a U-shaped obstacle or a shelf that traps the straight seed
has a seed on the far side of it.
"""

from __future__ import annotations

import numpy as np

from .problem import Problem

__all__ = ["fused_targets", "ik_batch", "ik_sequential", "fused_seed", "initial_trajectory", "homotopy_seeds",
           "detour_seed", "unobstructed", "free_map_seed"]


def fused_targets(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Fused effector target (L, D) and its precision (L, D) (0 where no relation constrains a slice)."""
    L, D = problem.L, problem.kin.dim
    num, prec = np.zeros((L, D)), np.zeros((L, D))
    for rel in problem.relations:
        mu = rel.mean[:, :D]
        target = rel.obj_p + (np.einsum("lij,lj->li", rel.obj_R, mu) if rel.frame == "object" else mu)
        var = rel.var[:, :D]
        w = np.where(np.isfinite(var), 1.0 / np.maximum(np.where(np.isfinite(var), var, 1.0), 1e-12), 0.0)
        num += w * target
        prec += w
    with np.errstate(invalid="ignore", divide="ignore"):
        fused = num / prec
    # slices with no information: interpolate between informed ones (hold at the ends)
    for k in range(D):
        ok = prec[:, k] > 0
        if ok.any():
            fused[:, k] = np.interp(np.arange(L), np.flatnonzero(ok), fused[ok, k])
    return fused, prec


def ik_batch(problem: Problem, targets: np.ndarray, q0: np.ndarray, mask: np.ndarray | None = None,
             iterations: int = 40, damping: float = 0.05, max_step: float = 0.3) -> np.ndarray:
    """Damped-least-squares IK of every slice at once: Δq = Jᵀ(JJᵀ + λ²I)⁻¹ e, steps capped at ``max_step``;
    stops when every slice is within 10 µm or none got 0.1 mm closer in an iteration."""
    Q = np.array(q0, dtype=float)
    if problem.kin.point:
        return np.where(np.isnan(targets), Q, targets) if mask is None else np.where(mask[:, None], targets, Q)
    mask = np.ones(len(Q), dtype=bool) if mask is None else mask
    lower, upper = problem.kin.lower, problem.kin.upper
    previous = np.full(len(Q), np.inf)
    for _ in range(iterations):
        kin = problem.kin.evaluate(Q)
        e = np.where(mask[:, None], targets - kin.p, 0.0)
        err = np.linalg.norm(e, axis=1)
        if np.max(err) < 1e-5 or np.max(previous - err) < 1e-4:  # converged, or no slice gets closer (limits)
            break
        previous = err
        J = kin.Jp
        A = J @ np.swapaxes(J, 1, 2) + damping**2 * np.eye(J.shape[1])
        dq = np.einsum("lji,lj->li", J, np.linalg.solve(A, e[..., None])[..., 0])
        norm = np.linalg.norm(dq, axis=1, keepdims=True)
        dq *= np.minimum(1.0, max_step / np.maximum(norm, 1e-12))
        Q = np.clip(Q + dq, lower, upper)
    return Q


def _base_configuration(problem: Problem) -> np.ndarray:
    """The start q broadcast over the horizon, replaced by the joint-constraint mean where it is informative."""
    q_start = problem.start_q if problem.start_q is not None else problem.default_start
    Q = np.broadcast_to(q_start, (problem.L, problem.n)).copy()
    if problem.joint_mean is not None:
        informative = np.isfinite(problem.joint_var) & (problem.joint_var < 0.1)
        Q = np.where(informative, problem.joint_mean, Q)
    return Q


def fused_seed(problem: Problem) -> np.ndarray:
    """IK of the fused mean at every slice (joint mean / start where no relation is informative)."""
    Q = _base_configuration(problem)
    if not problem.relations:
        return Q
    targets, prec = fused_targets(problem)
    if not np.any(prec > 0):
        return Q
    return _pin_start(problem, ik_batch(problem, targets, Q))


def initial_trajectory(problem: Problem) -> np.ndarray:
    """The default initial trajectory of the batch and incremental solvers."""
    return fused_seed(problem)


def _pin_start(problem: Problem, Q: np.ndarray) -> np.ndarray:
    """The seed with q_0 set to the measured start (its prior is the stiffest factor)."""
    if problem.start_q is not None:
        Q[0] = problem.start_q
    return Q


def homotopy_seeds(problem: Problem, count: int = 1) -> list[np.ndarray]:
    """Seeds that go around the obstacles the fused seed collides with: its colliding windows replaced by paths of
    the sampling planner (:func:`.sampling.sampled_seed`, OMPL's RRT-Connect in joint space, shortcut), one per
    planner seed (``count``); none when the fused seed is clear or no window could be connected."""
    if not problem.obstacles:
        return []
    from .sampling import sampled_seed

    straight = fused_seed(problem)
    seeds = []
    for k in range(count):
        found = sampled_seed(problem, straight, seed=problem.settings.sampling_seed + 101 * k)
        if found is not None:
            seeds.append(_pin_start(problem, found[0]))
    return seeds


def unobstructed(problem: Problem) -> Problem:
    """``problem`` without its obstacles other than the supports (the table stays): the same skill in its free scene."""
    return problem.with_obstacles([o for o in problem.obstacles if o.support])


def free_map_seed(problem: Problem, solver) -> tuple[np.ndarray, int] | None:
    """The MAP of :func:`unobstructed` ``problem`` from the fused seed, by ``solver`` (a :class:`.batch.BatchSolver`),
    and its iterations; None when ``problem`` has no obstacle besides its supports. A seed that holds every learned
    relation (the tilt of a pour, which the fused seed's position targets leave out) for the obstacles to push
    aside: from the fused seed, 3 of 8 Zora pours beside two spheres ended untilted (docs/benchmarks.md, "An
    optimiser for obstacle scenes")."""
    free = unobstructed(problem)
    if len(free.obstacles) == len(problem.obstacles):
        return None
    res = solver.solve(free, fused_seed(problem))
    return _pin_start(problem, np.array(res.q)), int(res.iterations)


def ik_sequential(problem: Problem, targets: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """IK of every slice warm-started at the previous slice's solution (slice 0 at ``q0[0]``): a seed that
    stays on one IK branch along a detour, where independent per-slice IK from one configuration jumped
    between branches (steps of several rad between slices)."""
    Q = np.array(q0, dtype=float)
    if problem.kin.point:
        return ik_batch(problem, targets, Q)
    previous = Q[0]
    for t in range(len(Q)):
        previous = ik_batch(problem, targets[t:t + 1], previous[None, :])[0]
        Q[t] = previous
    return Q


def detour_seed(problem: Problem, Q: np.ndarray, obstacles) -> np.ndarray:
    """``Q`` (K, n) with the effector path bent around ``obstacles`` (ObstacleData): at the slices where the effector
    comes within its sphere's reach plus the margin of an obstacle, the path is pushed along the obstacle's outward
    normal (its component across the path; "up" where the path runs through the centre) by what it lacks, with a
    cosine bump over those slices and as many on each side, and followed by IK warm from ``Q``. A cheap seed on one
    side of an obstacle that appeared on the path (replanning), where the path through it leaves LM a saddle."""
    from ..geometry import arrays_of, pair_distances

    Q = np.array(Q, dtype=float)
    K = len(Q)
    if not obstacles or K < 3:
        return Q
    P = problem.kin.evaluate(Q).p
    D = P.shape[1]
    reach = float(np.max(problem.kin.sphere_radii, initial=0.0)) + problem.settings.obstacle_margin
    tangent = np.gradient(P, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    arrays = arrays_of(list(obstacles))
    offset = np.zeros((K, D))
    tt = np.arange(K)
    for o in range(len(arrays)):
        sd, grad, _ = pair_distances(arrays, P, np.full(K, o))
        need = np.maximum(reach - sd, 0.0)
        if not need.any():
            continue
        worst = int(np.argmax(need))
        u = grad[worst] - (grad[worst] @ tangent[worst]) * tangent[worst]
        if np.linalg.norm(u) < 0.3:  # through the centre: go over it (3-D) or to its left (2-D)
            u = np.eye(D)[-1] if D == 3 else np.array([-tangent[worst, 1], tangent[worst, 0]])
            u = u - (u @ tangent[worst]) * tangent[worst]
        u /= np.linalg.norm(u)
        lo, hi = np.flatnonzero(need)[[0, -1]]
        pad = max(2, int(hi - lo + 1))
        window = np.clip(np.minimum((tt - (lo - pad)) / pad, ((hi + pad) - tt) / pad), 0.0, 1.0)
        bump = 0.5 - 0.5 * np.cos(np.pi * window)
        offset = offset + bump[:, None] * float(need.max()) * u
    moved = np.any(offset != 0.0, axis=1)
    if problem.kin.point:
        return np.where(moved[:, None], Q + offset, Q)
    return np.where(moved[:, None], ik_batch(problem, P + offset, Q, mask=moved), Q)
