"""Checks and multi-start logic shared by the reproduction methods: success flags, best-of-seeds batch.

The collision check follows the robot between slices by adaptive subdivision: every interval q_t → q_{t+1}
is cut into segments until no collision sphere moves more than ``sweep_step(problem)`` between two checked
configurations, so a fast sweep (a wrist turn within one slice) cannot jump over an obstacle.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..factors.obstacle import clearance
from ..factors.task_constraint import weights
from .batch import BatchResult, BatchSolver
from .nll import nll
from .problem import Problem
from .seeds import fused_seed, homotopy_seeds

__all__ = ["min_clearance", "collision_free", "constraints_met", "limit_excess", "within_limits", "constraint_sigmas", "constraint_violations",
           "worst_violation", "Violation", "multi_start", "sweep_step", "Sweep", "sweep", "swept_problem",
           "clear_sweep", "ClearedResult", "repair_constraints", "repair_problem", "solved_problem", "warm_start"]

#: Rounds of refinement of the subdivision (each one batched FK call over the refined intervals).
_MAX_ROUNDS = 8


def sweep_step(problem: Problem) -> float:
    """Largest sphere displacement (m) allowed between two checked configurations: ``sweep_fraction`` of the
    smallest collision-sphere radius (of the obstacle margin when the spheres have no radius, e.g. a point)."""
    radii = np.asarray(problem.kin.sphere_radii, dtype=float)
    positive = radii[radii > 0]
    reference = float(positive.min()) if len(positive) else float(problem.settings.obstacle_margin)
    return problem.settings.sweep_fraction * reference


@dataclass
class Sweep:
    """The adaptive subdivision of a trajectory: ``segments`` (L−1,) per interval (τ = k/segments), the
    clearance (m) at every checked configuration folded into ``interval_clearance`` (L−1,) (endpoints included)
    and ``slice_clearance`` (L,); ``displacement`` (L−1,) is the largest sphere move between checked neighbours."""

    segments: np.ndarray
    slice_clearance: np.ndarray
    interval_clearance: np.ndarray
    displacement: np.ndarray
    step: float

    @property
    def min_clearance(self) -> float:
        """Smallest clearance over the slices and every checked configuration between them."""
        values = np.concatenate([self.slice_clearance, self.interval_clearance])
        return float(values.min()) if len(values) else float("inf")


def _subdivided(Q: np.ndarray, intervals: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Configurations (1 − τ) q_t + τ q_{t+1}, τ = k/m_t, k = 0 … m_t, of the given intervals, and their owners."""
    counts = segments + 1
    owner = np.repeat(intervals, counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    k = np.arange(int(counts.sum())) - first
    tau = (k / np.repeat(segments, counts))[:, None]
    return (1.0 - tau) * Q[owner] + tau * Q[owner + 1], owner


def sweep(problem: Problem, Q: np.ndarray, max_segments: int = 4096) -> Sweep:
    """Subdivide every interval until no sphere moves more than :func:`sweep_step` between checked configurations.

    Start from the chord (the largest sphere displacement between the two slices, at least two segments: the
    midpoint is always checked); each round evaluates the sphere centres of all sub-configurations of the
    intervals still too coarse in ONE batched FK call and refines those by the measured ratio.
    """
    Q = np.asarray(Q, dtype=float)
    L = len(Q)
    step = sweep_step(problem)
    centers = problem.kin.centers(Q)
    has_obstacles = bool(problem.obstacles)
    slice_clear = clearance(problem, centers).min(axis=(1, 2)) if has_obstacles else np.full(L, np.inf)
    n_int = max(L - 1, 0)
    chord = np.linalg.norm(centers[1:] - centers[:-1], axis=-1).max(axis=-1) if n_int else np.zeros(0)
    segments = np.clip(np.ceil(chord / step), 2, max_segments).astype(int)
    interval_clear = np.minimum(slice_clear[:-1], slice_clear[1:]) if n_int else np.zeros(0)
    displacement = np.zeros(n_int)
    todo = np.arange(n_int)
    for _ in range(_MAX_ROUNDS):
        if not len(todo):
            break
        X, owner = _subdivided(Q, todo, segments[todo])
        C = problem.kin.centers(X)  # ONE FK call over every sub-configuration of this round
        if has_obstacles:
            np.minimum.at(interval_clear, owner, clearance(problem, C).min(axis=(1, 2)))
        moves = np.linalg.norm(C[1:] - C[:-1], axis=-1).max(axis=-1)
        starts = np.cumsum(segments[todo] + 1) - (segments[todo] + 1)
        same = owner[1:] == owner[:-1]
        worst = np.maximum.reduceat(np.where(same, moves, 0.0), starts) if len(moves) else np.zeros(len(todo))
        displacement[todo] = worst
        coarse = (worst > step) & (segments[todo] < max_segments)
        if not np.any(coarse):
            break
        todo = todo[coarse]
        ratio = np.ceil(worst[coarse] / step * 1.25)
        segments[todo] = np.minimum(segments[todo] * np.maximum(ratio, 2), max_segments).astype(int)
    return Sweep(segments, slice_clear, interval_clear, displacement, step)


#: The last few (problem, trajectory) → min_clearance results: the batch path checks the same optimum several times
#: (ranking, continuation, success, the Plan's flags); each check is one adaptive sweep (~2.5 ms at T = 100).
_CLEARANCE_MEMO: dict[tuple, tuple[Problem, float]] = {}
_CLEARANCE_MEMO_SIZE = 8


def min_clearance(problem: Problem, Q: np.ndarray) -> float:
    """Smallest sphere-to-obstacle distance over the trajectory (m): the slices and the configurations of the
    adaptive subdivision between them (:func:`sweep`); +inf without obstacles. Repeated checks of the same
    trajectory in the same problem are answered from a small memo (keyed by the problem object, its obstacle
    list and settings, and the trajectory's bytes; the problem is held, so its id cannot be reused)."""
    if not problem.obstacles:
        return float("inf")
    Q = np.ascontiguousarray(Q, dtype=float)
    key = (id(problem), id(problem.obstacles), len(problem.obstacles), id(problem.settings), Q.shape, Q.tobytes())
    hit = _CLEARANCE_MEMO.get(key)
    if hit is not None and hit[0] is problem:
        return hit[1]
    value = sweep(problem, Q).min_clearance
    if len(_CLEARANCE_MEMO) >= _CLEARANCE_MEMO_SIZE:
        _CLEARANCE_MEMO.pop(next(iter(_CLEARANCE_MEMO)))
    _CLEARANCE_MEMO[key] = (problem, value)
    return value


def collision_free(problem: Problem, Q: np.ndarray) -> bool:
    """True when no collision sphere penetrates an obstacle at any slice or anywhere the sweep between
    consecutive slices was checked (no margin)."""
    return min_clearance(problem, Q) >= 0.0


@dataclass(frozen=True)
class Violation:
    """A task-constraint row outside ``success_sigmas``·σ: relation ``constraint`` (its label), ``slice``,
    ``row`` (component of the relation's residual) and ``sigmas`` = |whitened residual|."""

    constraint: str
    slice: int
    row: int
    sigmas: float


def limit_excess(problem: Problem, Q: np.ndarray) -> float:
    """Largest distance (rad) any slice of ``Q`` lies outside the robot's joint range (≤ 0 inside; −inf for the point
    robot or a robot without finite limits): the executor clips such a command, so the robot would not follow the plan."""
    kin = problem.kin
    if getattr(kin, "point", False):
        return float("-inf")
    Q = np.asarray(Q, dtype=float)
    lower, upper = np.asarray(kin.lower, float), np.asarray(kin.upper, float)
    finite = np.isfinite(lower) & np.isfinite(upper)
    if not finite.any():
        return float("-inf")
    return float(np.max(np.maximum(Q[:, finite] - upper[finite], lower[finite] - Q[:, finite])))


def within_limits(problem: Problem, Q: np.ndarray) -> bool:
    """True when no slice of ``Q`` lies beyond a joint limit by more than 3σ of the joint-range hinge
    (factors/joint_limits.py, σ = ``settings.extra["joint_limit_sigma"]``): a plan past the range is not a success."""
    from ..factors.joint_limits import DEFAULT_SIGMA

    sigma = float(problem.settings.extra.get("joint_limit_sigma", DEFAULT_SIGMA))
    return bool(limit_excess(problem, Q) <= 3.0 * sigma)


def constraint_sigmas(problem: Problem, Q: np.ndarray) -> dict[str, np.ndarray]:
    """|whitened task residual| (L, d) per relation label at the rows :func:`constraints_met` checks
    (σ finite and ≤ ``success_max_sigma`` / ``success_max_sigma_rotation``, weight > 0), 0 elsewhere."""
    s = problem.settings
    r, _ = problem.slice_residuals(np.asarray(Q, dtype=float))
    groups = problem.groups()
    D = problem.kin.dim
    out = {}
    for rel in problem.relations:
        rows = groups[f"task:{rel.label}"]
        sigma = np.sqrt(rel.var)
        limit = np.full(rel.var.shape[1], s.success_max_sigma)
        limit[D:] = s.success_max_sigma_rotation
        checked = np.isfinite(rel.var) & (sigma <= limit) & (weights(rel.var, s.min_variance) > 0)
        out[rel.label] = np.where(checked, np.abs(r[:, rows]), 0.0)
    return out


def constraint_violations(problem: Problem, Q: np.ndarray) -> list[Violation]:
    """Every checked task row beyond ``success_sigmas``·σ, worst first: which constraint gave way at which
    slice (e.g. to an obstacle, whose constraints override the learned ones, thesis §5.4.2)."""
    limit = problem.settings.success_sigmas
    out = [Violation(label, int(t), int(k), float(a[t, k]))
           for label, a in constraint_sigmas(problem, Q).items() for t, k in zip(*np.nonzero(a > limit))]
    return sorted(out, key=lambda v: -v.sigmas)


def worst_violation(problem: Problem, Q: np.ndarray) -> float:
    """Largest |whitened residual| (in σ) over the checked task rows (0 without any)."""
    values = [float(a.max()) for a in constraint_sigmas(problem, Q).values() if a.size]
    return max(values, default=0.0)


def constraints_met(problem: Problem, Q: np.ndarray) -> bool:
    """Every task-constraint residual within success_sigmas·σ at the slices where σ is small enough."""
    return not constraint_violations(problem, Q)


@dataclass
class ClearedResult(BatchResult):
    """A batch optimum after :func:`clear_sweep`: ``rounds`` re-solves it took (0: the optimum was clear),
    ``obstacle_sigma`` the hinge σ of the plan kept, ``collision_free`` its sweep check; ``repair_weight`` the
    task-weight multiplier of :func:`repair_constraints` that met the constraints (0: not repaired); ``solved``
    the problem whose LM optimum ``q`` is (None: the original one) — what iSAM2 must hold to stay at ``q``."""

    rounds: int = 0
    obstacle_sigma: float = float("nan")
    collision_free: bool = True
    repair_weight: float = 0.0
    solved: Problem | None = None


def solved_problem(problem: Problem, result: BatchResult) -> Problem:
    """The problem ``result.q`` is the optimum of: the continued or repaired one of a :class:`ClearedResult`,
    else ``problem`` itself (a plan loaded into iSAM2 with other factors is left by its first update)."""
    solved = getattr(result, "solved", None)
    return problem if solved is None else solved


def swept_problem(problem: Problem, obstacle_sigma: float) -> Problem:
    """``problem`` with the ``swept_obstacle`` factor in place of ``interpolated_obstacle`` (the hinge at each
    interval's closest approach) and the hinge σ set to ``obstacle_sigma``."""
    s = problem.settings
    factors = tuple(dict.fromkeys("swept_obstacle" if f == "interpolated_obstacle" else f for f in s.factors))
    if "swept_obstacle" not in factors:
        factors += ("swept_obstacle",)
    return replace(problem, settings=s.with_(factors=factors, obstacle_sigma=float(obstacle_sigma)))


def clear_sweep(problem: Problem, solver: BatchSolver, result: BatchResult) -> ClearedResult:
    """Continue the obstacle penalty from ``result`` until its whole sweep is collision-free (thesis §5.4.2:
    online obstacle constraints override the learned ones; the hinge is soft only as a numerical device).

    Round k re-solves, warm-started at the previous plan, with the ``swept_obstacle`` hinge at
    σ_k = obstacle_sigma · sweep_continuation_ratio^k (k = 0 … sweep_continuation_rounds − 1) and stops at
    the first plan whose sweep (:func:`sweep`) is clear. The task constraints that had to give way stay
    visible in :func:`constraint_violations`; the NLL is scored in ``problem``. When no round clears the
    sweep, the plan of largest clearance is returned with ``collision_free`` False.
    """
    s = problem.settings
    base = ClearedResult(result.q, result.nll, result.iterations, result.converged, result.seconds,
                         0, s.obstacle_sigma, True)
    if not problem.obstacles:
        return base
    clear = min_clearance(problem, result.q)
    if clear >= 0.0:
        return base
    best, best_clear = replace(base, collision_free=False), clear
    Q, seconds, iterations = result.q, result.seconds, result.iterations
    sigma = s.obstacle_sigma
    for k in range(int(s.sweep_continuation_rounds)):
        swept = swept_problem(problem, sigma)
        res = solver.solve(swept, Q)
        Q, seconds, iterations = res.q, seconds + res.seconds, iterations + res.iterations
        clear = min_clearance(problem, Q)
        if clear > best_clear:
            best, best_clear = ClearedResult(Q, nll(problem, Q), iterations, res.converged, seconds, k + 1, sigma,
                                             clear >= 0.0, solved=swept), clear
        if clear >= 0.0:
            break
        sigma *= s.sweep_continuation_ratio
    best.seconds, best.iterations = seconds, iterations
    return best


#: Task-weight multipliers (σ / √w) tried by :func:`repair_constraints`, and its hinge: a margin of 2 mm at
#: σ 0.5 mm keeps the sweep clear (the obstacle rows stay much stiffer than the stiffened task rows).
REPAIR_WEIGHTS = (9.0, 100.0)
REPAIR_MARGIN, REPAIR_SIGMA = 0.002, 0.0005


def repair_problem(problem: Problem, weight: float) -> Problem:
    """``problem`` as :func:`repair_constraints` solves it: task rows weighted ``weight``× (variances / weight)
    and the swept hinge at :data:`REPAIR_MARGIN` (or the problem's margin if smaller) / :data:`REPAIR_SIGMA`."""
    swept = swept_problem(problem, REPAIR_SIGMA)
    swept = replace(swept, settings=swept.settings.with_(obstacle_margin=min(REPAIR_MARGIN,
                                                                             problem.settings.obstacle_margin)))
    return replace(swept, relations=[replace(rel, var=rel.var / weight) for rel in problem.relations])


def repair_constraints(problem: Problem, solver: BatchSolver, result: ClearedResult) -> ClearedResult:
    """A collision-free plan that misses task constraints, re-solved for one that meets them and stays clear.

    The obstacle hinge's margin and σ trade clearance against the learned constraints continuously, so the
    NLL optimum can leave a row past ``success_sigmas``·σ where a plan with both exists (n_demos = 4 column:
    3.5σ at 2.6 mm clearance). The repair weights the task rows ``w``× (w in :data:`REPAIR_WEIGHTS`) with the
    swept hinge at :data:`REPAIR_MARGIN` / :data:`REPAIR_SIGMA`, warm-started at ``result``; the first plan
    collision-free along its sweep AND within the constraints is kept (NLL scored in ``problem``), otherwise
    ``result`` is (collision-free first: a collision is never traded for a constraint)."""
    if (not problem.obstacles or not problem.settings.constraint_repair or not result.collision_free
            or constraints_met(problem, result.q)):
        return result
    seconds, iterations = result.seconds, result.iterations
    for w in REPAIR_WEIGHTS:
        stiff = repair_problem(problem, w)
        res = solver.solve(stiff, result.q)
        seconds, iterations = seconds + res.seconds, iterations + res.iterations
        if collision_free(problem, res.q) and constraints_met(problem, res.q):
            return ClearedResult(res.q, nll(problem, res.q), iterations, res.converged, seconds, result.rounds,
                                 REPAIR_SIGMA, True, w, solved=stiff)
    result.seconds, result.iterations = seconds, iterations
    return result


def _rank(problem: Problem, result: BatchResult) -> tuple[bool, bool, float]:
    """Sort key of a plan: collision-free first (along its sweep), then constraints met, then lowest NLL."""
    return (not collision_free(problem, result.q), not constraints_met(problem, result.q), float(result.nll))


def _best_solve(problem: Problem, solver: BatchSolver, inits: list[np.ndarray]) -> BatchResult:
    """LM from every initial trajectory; the best by :func:`_rank` (its ``seconds`` the sum of the solves)."""
    results = [solver.solve(problem, init) for init in inits]
    best = results[0] if len(results) == 1 else min(results, key=lambda res: _rank(problem, res))
    best.seconds = sum(res.seconds for res in results)
    return best


def _cleared(problem: Problem, solver: BatchSolver, result: BatchResult) -> ClearedResult:
    """Collision-free first on one optimum: sweep continuation, then constraint repair."""
    return repair_constraints(problem, solver, clear_sweep(problem, solver, result))


def _succeeded(problem: Problem, result: BatchResult) -> bool:
    return collision_free(problem, result.q) and constraints_met(problem, result.q)


def multi_start(problem: Problem, solver: BatchSolver, extra_inits: list[np.ndarray] = ()) -> ClearedResult:
    """Batch LM from the fused-mean seed (and ``extra_inits``), made collision-free first; homotopy seeds around
    obstacles only when that fails (``settings.seeds`` "auto"), always ("all") or never ("single").

    "auto": the best first optimum (by :func:`_rank`) is continued by :func:`clear_sweep` until its sweep is clear
    (a collision is never traded for a learned constraint) and repaired by :func:`repair_constraints` when it
    misses constraints next to an obstacle; only when that plan still collides or misses a constraint are the
    homotopy seeds solved, their best continued the same way, and the better of the two plans (collision-free,
    then constraints met, then NLL in ``problem``) kept. Continuing first is 3-4x cheaper than solving four seeds
    when the first optimum only grazes an obstacle between slices (docs/inference.md, "Collision-free first").
    """
    started = time.perf_counter()
    mode = problem.settings.seeds
    homotopy = homotopy_seeds(problem) if mode == "all" else []
    best = _cleared(problem, solver, _best_solve(problem, solver, [fused_seed(problem), *extra_inits, *homotopy]))
    if mode == "auto" and problem.obstacles and not _succeeded(problem, best):
        seeds = homotopy_seeds(problem)
        if seeds:
            other = _cleared(problem, solver, _best_solve(problem, solver, seeds))
            iterations = best.iterations + other.iterations
            if _rank(problem, other) < _rank(problem, best):
                best = other
            best.iterations = iterations
    best.seconds = time.perf_counter() - started
    return best


def warm_start(problem: Problem, solver: BatchSolver, init: np.ndarray) -> ClearedResult:
    """LM from ``init`` (e.g. the previous plan after an object moved), made collision-free first; when that plan
    collides or misses a constraint, the cold :func:`multi_start` is solved too and the better plan (collision-free,
    then constraints met, then NLL) kept. The warm optimum alone stayed clear but missed constraints on the column
    scene after the mug moved 5 cm (its repair starts from the old plan's side of the column)."""
    started = time.perf_counter()
    best = _cleared(problem, solver, solver.solve(problem, init))
    if problem.obstacles and not _succeeded(problem, best):
        cold = multi_start(problem, solver, extra_inits=[best.q])
        if _rank(problem, cold) < _rank(problem, best):
            best = cold
    best.seconds = time.perf_counter() - started
    return best
