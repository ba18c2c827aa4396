"""Replanning around an obstacle that appears mid-run (thesis §5.4.1, fig. 6.8): the window of slices
it affects, detour seeds for that window, and the choice among the refined candidates.

The old plan is a poor start once an obstacle sits on it (a local optimum pushes the arm *into*
the obstacle's far side or leaves it colliding; docs/inference.md, Performance). Like the batch
solver's homotopy seeds (:func:`.seeds.homotopy_seeds`), the detours lift the planned effector
path over, beside (both sides) and under the obstacle with a raised-cosine bump that vanishes at
the window's ends, so a detour joins the untouched plan smoothly; IK (the batched DLS of
:func:`.seeds.ik_batch`) turns each into joint angles. The old window and the detours are refined
together by :func:`.window.solve_window`; a collision-free candidate beats a colliding one, then
the lower cost wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..factors.obstacle import clearance, signed_distance
from .problem import ObstacleData, Problem
from .seeds import detour_directions, ik_batch
from .window import solve_window

__all__ = ["affected_window", "detour_seeds", "Replanned", "replan_window", "clear_window", "repair_window",
           "replan_rest", "rest_starts"]


def _extent(obstacle: ObstacleData) -> float:
    """Radius of a sphere enclosing the obstacle (m)."""
    return obstacle.radius if obstacle.kind == "sphere" else float(np.linalg.norm(obstacle.half_extents))


def _clearance_per_slice(problem: Problem, Q: np.ndarray, obstacle: ObstacleData) -> np.ndarray:
    """Smallest sphere clearance (L,) to ``obstacle`` at each slice and the midpoints next to it (m)."""
    mid = 0.5 * (Q[1:] + Q[:-1])
    d = signed_distance(obstacle, problem.kin.centers(np.concatenate([Q, mid])))[0] - problem.kin.sphere_radii
    d = np.min(d, axis=1)
    out, between = d[:len(Q)].copy(), d[len(Q):]
    out[1:] = np.minimum(out[1:], between)
    out[:-1] = np.minimum(out[:-1], between)
    return out


def _span(mask: np.ndarray, offset: int) -> tuple[int, int] | None:
    hits = np.flatnonzero(mask)
    return (offset + int(hits[0]), offset + int(hits[-1]) + 1) if len(hits) else None


def affected_window(problem: Problem, Q: np.ndarray, obstacle: ObstacleData, from_slice: int = 0,
                    pad: int = 2) -> tuple[tuple[int, int], tuple[int, int] | None] | None:
    """The slices to replan for ``obstacle`` (from ``from_slice`` on): the window [lo, hi) where its hinge
    is active at a slice or a neighbouring midpoint (clearance < margin), widened by ``pad``, and the
    core inside it where the plan comes within half the margin (the part a detour must move; None
    when the hinge is only grazed). None when the hinge is nowhere active: the plan stands."""
    Q = np.asarray(Q, dtype=float)
    d = _clearance_per_slice(problem, Q, obstacle)[from_slice:]
    eps = problem.settings.obstacle_margin
    active = _span(d < eps, from_slice)
    if active is None:
        return None
    lo, hi = max(from_slice, active[0] - pad), min(problem.L, active[1] + pad)
    return (lo, hi), _span(d < 0.5 * eps, from_slice)


def detour_seeds(problem: Problem, Q: np.ndarray, obstacle: ObstacleData, lo: int, hi: int,
                 core: tuple[int, int]) -> np.ndarray:
    """Joint-space windows (K, hi − lo, n) whose effector path is the planned one pushed past ``obstacle``
    along each of :func:`.seeds.detour_directions` over the ``core`` slices, by a raised-cosine bump that rises over
    as many slices again before and after the core (within [lo, hi)) and is zero outside."""
    Q = np.asarray(Q, dtype=float)
    X = Q[lo:hi]
    W = hi - lo
    path = problem.kin.evaluate(X, spheres=False).p
    D = path.shape[1]
    reach = float(np.max(problem.kin.sphere_radii, initial=0.0)) + problem.settings.obstacle_margin
    a, b = core[0] - lo, core[1] - lo
    ramp = max(2, b - a)
    t = np.arange(W)
    rise = np.clip(np.minimum((t - (a - ramp)) / ramp, ((b - 1 + ramp) - t) / ramp), 0.0, 1.0)
    bump = 0.5 - 0.5 * np.cos(np.pi * rise)
    moved = bump > 0
    out = []
    for direction in detour_directions(path[min(b, W - 1)] - path[max(a, 0)], D):
        along = (obstacle.center - path[a:b]) @ direction
        lift = float(np.max(_extent(obstacle) + reach + 0.02 + along))
        if lift <= 0.0:
            continue
        targets = path + (bump * lift)[:, None] * direction
        if problem.kin.point:
            out.append(targets)
            continue
        seed = X.copy()
        seed[moved] = ik_batch(problem, targets[moved], X[moved])
        out.append(seed)
    return np.stack(out) if out else np.zeros((0, W, problem.n))


@dataclass
class Replanned:
    """The chosen window and what was tried."""

    lo: int
    hi: int
    X: np.ndarray  # (W, n) the chosen window
    candidate: int  # 0 = the old plan, k ≥ 1 = detour k
    collision_free: bool
    costs: np.ndarray  # (K,) window cost of every refined candidate
    clearances: np.ndarray  # (K,) smallest clearance (m) of each over its sweep
    sweep_rounds: int = 0  # continuation rounds of the window's hinge (:func:`clear_window`)
    repair_weight: float = 0.0  # task-weight multiplier of :func:`repair_window` (0: not repaired)


def _spans(problem: Problem, Q: np.ndarray, lo: int, hi: int, X: np.ndarray) -> np.ndarray:
    """(K, ·, n) slices [lo − 1, hi + 1) of Q with the window replaced by each X[k]."""
    a, b = max(lo - 1, 0), min(hi + 1, problem.L)
    spans = np.broadcast_to(Q[a:b], (len(X), b - a, problem.n)).copy()
    spans[:, lo - a: hi - a] = X
    return spans


def _midpoint_clearance(problem: Problem, Q: np.ndarray, lo: int, hi: int, X: np.ndarray) -> np.ndarray:
    """Smallest sphere–obstacle clearance (K,) at slices [lo, hi) and the midpoints of the intervals touching
    them, window replaced by each X[k]: one FK call for every candidate (the screening's cheap test)."""
    if not problem.obstacles:
        return np.full(len(X), np.inf)
    spans = _spans(problem, Q, lo, hi, X)
    configs = np.concatenate([spans, 0.5 * (spans[:, 1:] + spans[:, :-1])], axis=1)
    K, C, n = configs.shape
    d = clearance(problem, problem.kin.centers(configs.reshape(-1, n)))
    return np.min(d.reshape(K, -1), axis=1)


def _window_clearance(problem: Problem, Q: np.ndarray, lo: int, hi: int, X: np.ndarray) -> np.ndarray:
    """Smallest sphere–obstacle clearance (K,) over slices [lo, hi) and the whole sweep of the intervals
    touching them (``reproduce_support.sweep``, the check of ``Plan.success``), window replaced by each X[k]."""
    from .reproduce_support import min_clearance

    if not problem.obstacles:
        return np.full(len(X), np.inf)
    return np.array([min_clearance(problem, span) for span in _spans(problem, Q, lo, hi, X)])


def sweep_aware(problem: Problem, stiffness: float = 1.0) -> Problem:
    """``problem`` with the ``swept_obstacle`` hinge (each interval's closest approach) in place of the
    interpolated one, its σ divided by ``stiffness``: what a window must satisfy to pass the sweep check."""
    from .reproduce_support import swept_problem

    if not problem.obstacles:
        return problem
    return swept_problem(problem, problem.settings.obstacle_sigma / stiffness)


def replaced(Q: np.ndarray, lo: int, hi: int, X: np.ndarray) -> np.ndarray:
    """A copy of the plan ``Q`` with slices [lo, hi) replaced by ``X``."""
    out = np.array(Q, dtype=float)
    out[lo:hi] = X
    return out


def clear_window(problem: Problem, Q: np.ndarray, lo: int, hi: int, X: np.ndarray, max_iterations: int = 25,
                 buffer: float = 0.0) -> tuple[np.ndarray, int, bool]:
    """The batch's sweep continuation (:func:`.reproduce_support.clear_sweep`) on the window [lo, hi): while
    its sweep clearance is below ``buffer`` (m; 0: while it collides), re-solve it warm-started with the swept hinge
    at σ_obs · ratio^k, k = 1 … ``sweep_continuation_rounds``; returns the window, the rounds taken and whether it
    is clear (clearance ≥ 0)."""
    s = problem.settings
    clear = _window_clearance(problem, Q, lo, hi, X[None])[0]
    rounds, stiffness = 0, 1.0
    while clear < buffer and rounds < int(s.sweep_continuation_rounds):
        rounds += 1
        stiffness /= s.sweep_continuation_ratio
        X = solve_window(sweep_aware(problem, stiffness), Q, lo, hi, X[None], max_iterations=max_iterations).X[0]
        clear = _window_clearance(problem, Q, lo, hi, X[None])[0]
    return X, rounds, bool(clear >= 0.0)


#: Slices added on each side of the window for the second repair attempt, and its LM iterations: on the 6-demo
#: column at T = 100 the 10-slice window could not meet both (×9: 3.2σ, ×100: −1.7 mm); widened by 15 it did.
REPAIR_PAD, REPAIR_PAD_ITERATIONS = 15, 60


def repair_window(problem: Problem, checked: Problem, Q: np.ndarray, lo: int, hi: int, X: np.ndarray,
                  max_iterations: int = 25, from_slice: int = 0, buffer: float = 0.0,
                  pads: tuple[int, ...] = (0, REPAIR_PAD)) -> tuple[int, int, np.ndarray, float]:
    """The batch's constraint repair (:func:`.reproduce_support.repair_constraints`) on a collision-free window:
    when a task row of ``checked`` (the problem plans are judged by) at slices [lo, hi) is beyond 3σ, the
    window is re-solved with the rows weighted w× (w in REPAIR_WEIGHTS) and the thin stiff swept hinge, first
    as it is, then widened by :data:`REPAIR_PAD` slices each side (not before ``from_slice``); the first one
    clear along its sweep (by ``buffer`` m) and within the constraints there is kept. ``pads``: the widenings tried
    (0: the window as it is). Returns (lo, hi, window, w); w = 0: unchanged, because nothing was violated or no
    repair met both."""
    from .reproduce_support import REPAIR_WEIGHTS, constraint_violations, repair_problem

    def violated(a: int, b: int, Qw: np.ndarray) -> bool:
        return any(a <= v.slice < b for v in constraint_violations(checked, Qw))

    Q = replaced(Q, lo, hi, X)
    if not checked.obstacles or not checked.settings.constraint_repair or not violated(lo, hi, Q):
        return lo, hi, X, 0.0
    for pad in pads:
        iterations = max(max_iterations, REPAIR_PAD_ITERATIONS) if pad else max_iterations
        a, b = max(lo - pad, from_slice), min(hi + pad, problem.L)
        if pad and (a, b) == (lo, hi):
            continue
        for w in REPAIR_WEIGHTS:
            stiff = repair_problem(checked, w)
            stiff.prior_terms = list(problem.prior_terms)  # with the executed slices' observations
            Xr = solve_window(stiff, Q, a, b, Q[None, a:b], max_iterations=iterations).X[0]
            Qr = replaced(Q, a, b, Xr)
            if _window_clearance(checked, Q, a, b, Xr[None])[0] >= buffer and not violated(a, b, Qr):
                return a, b, Xr, w
    return lo, hi, X, 0.0


def replan_window(problem: Problem, Q: np.ndarray, obstacle: ObstacleData, from_slice: int = 0,
                  max_iterations: int = 25, screen_iterations: int = 4, keep: int = 1,
                  stiffness: float = 1.0, checked: Problem | None = None,
                  repair_pads: tuple[int, ...] = (0, REPAIR_PAD)) -> Replanned | None:
    """Refine the old plan's window and every detour of it and pick the best: all candidates for
    ``screen_iterations`` LM iterations, the ``keep`` lowest-cost ones on to ``max_iterations``;
    collision-free first, then the lowest cost of the window's factors. The chosen window then follows the
    batch's rule, collision-free first: its hinge is continued until its sweep is clear (:func:`clear_window`)
    and a task row of ``checked`` (default ``problem``) it leaves beyond 3σ is repaired (:func:`repair_window` with
    ``repair_pads``). None when the obstacle's hinge is nowhere active on the plan."""
    found = affected_window(problem, Q, obstacle, from_slice)
    if found is None:
        return None
    (lo, hi), core = found
    Q = np.asarray(Q, dtype=float)
    candidates = Q[None, lo:hi]
    if core is not None:
        candidates = np.concatenate([candidates, detour_seeds(problem, Q, obstacle, lo, hi, core)])
    # with the swept hinge: the window must clear the whole sweep (the check of Plan.success), not only
    # slices and midpoints; the screening ranks by the midpoint test, the kept ones get the sweep check
    swept = sweep_aware(problem, stiffness)
    res = solve_window(swept, Q, lo, hi, candidates, max_iterations=min(screen_iterations, max_iterations))
    costs = res.cost + 1e6 * (_midpoint_clearance(problem, Q, lo, hi, res.X) < 0.0)
    best = np.argsort(costs)[:keep]
    if max_iterations > screen_iterations:
        more = solve_window(swept, Q, lo, hi, res.X[best], max_iterations=max_iterations - screen_iterations)
        res.X[best], res.cost[best] = more.X, more.cost
    free = np.full(len(res.X), -np.inf)
    free[best] = _window_clearance(problem, Q, lo, hi, res.X[best])
    order = np.lexsort((np.where(np.isin(np.arange(len(free)), best), res.cost, np.inf), free < 0.0))
    chosen = int(order[0])
    X, rounds, clear = res.X[chosen], 0, bool(free[chosen] >= 0.0)
    if not clear:
        X, rounds, clear = clear_window(swept, Q, lo, hi, X, max_iterations)
    weight = 0.0
    if clear:
        lo, hi, X, weight = repair_window(problem, problem if checked is None else checked, Q, lo, hi, X,
                                          max_iterations, from_slice, pads=repair_pads)
    return Replanned(lo, hi, X, chosen, clear, res.cost, free, rounds, weight)


#: Sweep clearance (m) the remainder's continuation aims at: 1 mrad of tracking noise on an executed slice moved a
#: +0.1 mm remainder 19 µm into the new sphere (6-demo column, T = 100).
REST_BUFFER = 0.001


def rest_starts(problem: Problem, Q: np.ndarray, from_slice: int, obstacle: ObstacleData | None = None,
                fused: bool = True, extra: list[np.ndarray] = ()) -> list[np.ndarray]:
    """Starts (each (L − from_slice, n)) for re-solving the remainder [from_slice, L) with the slices before it fixed:
    the old plan's remainder, ``extra`` ones, the fused seed's remainder (``fused``: the start from scratch, which
    knows nothing of the old plan's basin) and the detours of ``obstacle``'s window inside the old remainder."""
    from .seeds import fused_seed

    Q = np.asarray(Q, dtype=float)
    starts = [Q[from_slice:], *[np.asarray(x, dtype=float) for x in extra]]
    if fused:
        starts.append(fused_seed(problem)[from_slice:])
    found = None if obstacle is None else affected_window(problem, Q, obstacle, from_slice)
    if found is not None and found[1] is not None:
        (lo, hi), core = found
        for detour in detour_seeds(problem, Q, obstacle, lo, hi, core):
            seed = Q.copy()
            seed[lo:hi] = detour
            starts.append(seed[from_slice:])
    return starts


def replan_rest(problem: Problem, checked: Problem, Q: np.ndarray, from_slice: int, windows: np.ndarray,
                max_iterations: int = 60, buffer: float = REST_BUFFER, defer_repair: bool = True) -> Replanned:
    """The whole not-yet-executed remainder [from_slice, L) re-solved under the rule (the slices before it fixed), for
    when a window's repair left a task row beyond 3σ (the window is too short to move the rows next to it): the
    starts ``windows`` (K, L − from_slice, n; e.g. :func:`rest_starts`) ONE AT A TIME in the given order, each refined
    by LM with the swept hinge, continued until its sweep clears ``buffer`` (:func:`clear_window`) and repaired
    (:func:`repair_window`); the first one clear AND within the constraints of ``checked`` is returned (the later
    starts are not solved), else the clear one with the fewest violated rows (collision-free first), else the one of
    largest clearance. One at a time because the joint LM of all starts missed plans that a start solved alone
    reaches (appearing-obstacle case 8 at T = 100: the third detour alone, 7 continuation rounds, clear and met).
    ``defer_repair``: the repair runs only when no start met every row after its continuation (then on the clear
    ones, fewest violated rows first): on the bench's sphere at T = 200 five starts' repairs failed (≈ 0.3 s each) before the
    sixth start's continuation met every row unrepaired (docs/inference.md, replanning round 8)."""
    from .reproduce_support import constraint_violations

    Q = np.asarray(Q, dtype=float)
    lo, hi = int(from_slice), problem.L
    swept = sweep_aware(problem)
    windows = np.asarray(windows, dtype=float)
    costs, clearances = np.full(len(windows), np.nan), np.full(len(windows), -np.inf)
    best, best_key = None, None

    def judged(k: int, X: np.ndarray, rounds: int, weight: float) -> bool:
        """Record start k's window X; True when it is clear and within the constraints (the search stops)."""
        nonlocal best, best_key
        sweep_clear = float(_window_clearance(checked, Q, lo, hi, X[None])[0])
        clearances[k] = sweep_clear
        violated = len(constraint_violations(checked, replaced(Q, lo, hi, X)))
        key = (sweep_clear < 0.0, violated, -sweep_clear)
        if best_key is None or key < best_key:
            best, best_key = Replanned(lo, hi, X, int(k), sweep_clear >= 0.0, costs, clearances, rounds, weight), key
        return sweep_clear >= 0.0 and not violated

    continued = []
    for k, start in enumerate(windows):
        res = solve_window(swept, Q, lo, hi, start[None], max_iterations=max_iterations)
        costs[k] = res.cost[0]
        X, rounds, clear = clear_window(swept, Q, lo, hi, res.X[0], max_iterations, buffer)
        if defer_repair:
            if judged(k, X, rounds, 0.0):
                return best
            continued.append((k, X, rounds, clear))
            continue
        weight = 0.0
        if clear:
            _, _, X, weight = repair_window(problem, checked, Q, lo, hi, X, max_iterations, lo, buffer)
        if judged(k, X, rounds, weight):
            return best
    if defer_repair:  # no start met every row unrepaired: repair the clear ones, fewest violated rows first
        ranked = sorted((c for c in continued if c[3]), key=lambda c: (
            len(constraint_violations(checked, replaced(Q, lo, hi, c[1]))), -clearances[c[0]]))
        for k, X, rounds, _ in ranked:
            _, _, Xr, weight = repair_window(problem, checked, Q, lo, hi, X, max_iterations, lo, buffer)
            if weight and judged(k, Xr, rounds, weight):
                return best
    return best
