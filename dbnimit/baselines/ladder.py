"""The previous round's ladder of re-solves for a collision-free batch plan, kept as a measured baseline
(``reproduction.strategy: ladder``) beside the augmented Lagrangian of :mod:`dbnimit.inference.constraints`.

The ladder: LM from the fused seed; when its sweep collides, re-solves with the swept hinge at σ_obs·0.7^k
(:func:`clear_sweep`); when the clear plan misses a constraint, re-solves with stiffened task rows
(:func:`repair_constraints`); when that still fails, four homotopy seeds with the same continuation and repair
(:func:`multi_start`). docs/benchmarks.md ("Inference on the real tasks") measures it against the new strategy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..inference.batch import BatchResult, BatchSolver
from ..inference.judge import (Sweep, Violation, collision_free, constraint_violations, constraints_met, limit_excess,  # noqa: F401
                    min_clearance, sweep, sweep_step, within_limits, worst_violation)
from ..inference.nll import nll
from ..inference.problem import Problem
from ..inference.seeds import fused_seed, homotopy_seeds

__all__ = ["min_clearance", "collision_free", "constraints_met", "limit_excess", "within_limits", "constraint_violations",
           "worst_violation", "Violation", "multi_start", "sweep_step", "Sweep", "sweep", "swept_problem",
           "clear_sweep", "ClearedResult", "repair_constraints", "repair_problem", "solved_problem", "warm_start"]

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
