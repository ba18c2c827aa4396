"""One strategy for the hard constraints of the MAP problem: an augmented Lagrangian inside one LM run.

The DBN's obstacle factor is soft (a hinge of margin ε and σ_obs, thesis §5.4.2): on the real task skills
the learned rows are tighter (σ 1 mm) than the hinge (σ 5 mm), so the plain MAP optimum may go through an
obstacle. Being outside an obstacle — at every slice and along the sweep between slices — is a hard
inequality c(q) = d(q) − δ ≥ 0 (d: sphere-to-obstacle clearance, δ = ``hard_clearance``). It is solved
inside the LM by an augmented Lagrangian: round 0 is the plain MAP (λ = 0); then the multipliers are updated,
λ ← max(0, λ − ρ c), rows √ρ · max(0, λ/ρ − c) join the problem (the obstacle hinge with one margin δ + λ/ρ
per row), LM runs warm from the previous round (damping carried over), and ρ grows
``constraint_penalty_growth``× when the violation did not shrink to a quarter. It stops at the first round whose
plan satisfies every constraint, so a scene whose soft optimum is already clear costs one plain LM solve. The slice constraints are evaluated at the
slices, the sweep constraints at each interval's closest sampled approach (:mod:`dbnimit.factors.swept_obstacle`,
sampled as finely as the collision check of :mod:`dbnimit.inference.judge`).

Homotopy seeds (the straight seed lifted over / beside / under the obstacle) are solved once, only when a
trap is detected: the constraint strategy ends in a collision from the straight seed (the U-shape).
The task constraints never buy a collision: the plan kept is collision-free first, then lowest NLL.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import numpy as np

from ..factors.obstacle import clearance, hinge_term
from ..factors.swept_obstacle import closest_approach, swept_term
from .batch import BatchResult, BatchSolver
from .judge import (collision_free, constraint_violations, constraints_met, counted, counted_conflicts, min_clearance,
                    sweep_step)
from .nll import nll
from .problem import Problem
from .seeds import free_map_seed, fused_seed, homotopy_seeds

__all__ = ["ConstrainedResult", "Multipliers", "solve_constrained", "plan_batch", "augmented", "hard_values"]

@dataclass
class Multipliers:
    """Lagrange multipliers of the hard constraints: per slice (L, S, O) and per interval (L−1, S, O), and ρ."""

    slices: np.ndarray
    intervals: np.ndarray
    rho: float

    @classmethod
    def zeros(cls, problem: Problem, rho: float) -> "Multipliers":
        S, O = len(problem.kin.sphere_radii), len(problem.obstacles)
        return cls(np.zeros((problem.L, S, O)), np.zeros((max(problem.L - 1, 0), S, O)), float(rho))


@dataclass
class ConstrainedResult(BatchResult):
    """An LM optimum under the hard constraints: ``rounds`` multiplier updates it took, ``collision_free`` by the
    collision check (:func:`.judge.collision_free`), ``seeds`` initial trajectories solved (1 unless a trap was
    detected), ``multipliers`` at the end, and ``solved`` the augmented problem whose LM optimum ``q`` is (what an
    incremental solver must hold to stay at ``q``; the problem itself without obstacles)."""

    rounds: int = 0
    collision_free: bool = True
    seeds: int = 1
    multipliers: Multipliers | None = None
    solved: Problem | None = None


#: Sweep segments per interval at most for the hard sweep rows (the collision check allows 4096; 64 covers a
#: 0.6 rad wrist turn of Zora at the default step).
SWEEP_SEGMENTS = 64


def _sweep_params(problem: Problem) -> tuple[float, int]:
    """Sampling of the hard sweep rows: as fine as the collision check (:func:`.judge.sweep_step`). Sampled like the
    ``swept_obstacle`` factor (2 cm of sphere travel), the rows' closest sample jumped between iterations and a
    replanned column scene ended 55 mm inside the new sphere between two slices after 8 rounds (clear after 1 round
    at the fine step)."""
    return sweep_step(problem), SWEEP_SEGMENTS


def hard_values(problem: Problem, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constraint values c = d − δ (m) at every slice (L, S, O) and at every interval's closest approach (L−1, S, O)."""
    delta = problem.settings.hard_clearance
    Q = np.asarray(Q, dtype=float)
    c_slices = clearance(problem, problem.kin.centers(Q), idx=np.arange(len(Q))) - delta
    if len(Q) < 2:
        return c_slices, np.zeros((0,) + c_slices.shape[1:])
    step, most = _sweep_params(problem)
    return c_slices, closest_approach(problem, Q[:-1], Q[1:], step, most)[0] - delta


def augmented(problem: Problem, multipliers: Multipliers) -> Problem:
    """``problem`` plus the augmented-Lagrangian rows √ρ · max(0, λ/ρ − c) of every hard constraint (a shallow copy:
    the original terms are shared, the NLL of a plan is still scored in ``problem``)."""
    delta = problem.settings.hard_clearance
    rho = multipliers.rho
    sigma = 1.0 / np.sqrt(rho)
    out = copy.copy(problem)
    out.slice_terms = problem.slice_terms + [hinge_term(problem, delta + multipliers.slices / rho, sigma,
                                                        name="hard_obstacle", group="hard_obstacle")]
    if problem.L > 1:
        step, most = _sweep_params(problem)
        out.pair_terms = problem.pair_terms + [swept_term(problem, delta + multipliers.intervals / rho, sigma, step,
                                                          most, name="hard_obstacle_between",
                                                          group="hard_obstacle_between")]
    out.needs_spheres = True
    out.widen_hinges = lambda band: _widened_augmented(problem, multipliers, band)
    return out


def _widened_augmented(problem: Problem, multipliers: Multipliers, band: float):
    """The augmented problem's hinge rows within ``band`` beyond their margins (:func:`.active_set.widened`): the
    problem's own, and the hard rows at δ + λ/ρ + band, which shift by band·√ρ."""
    from .active_set import Widened, widened

    base = widened(problem, band)
    wider = augmented(problem, Multipliers(multipliers.slices + band * multipliers.rho,
                                           multipliers.intervals + band * multipliers.rho, multipliers.rho))
    shift = band * np.sqrt(multipliers.rho)
    out = copy.copy(wider)
    out.widen_hinges = None
    out.slice_terms = base.problem.slice_terms + wider.slice_terms[len(problem.slice_terms):]
    out.pair_terms = base.problem.pair_terms + wider.pair_terms[len(problem.pair_terms):]
    return Widened(out, base.slice_shift + [shift] * (len(out.slice_terms) - len(problem.slice_terms)),
                   base.pair_shift + [shift] * (len(out.pair_terms) - len(problem.pair_terms)))


def solve_constrained(problem: Problem, solver: BatchSolver, init: np.ndarray,
                      multipliers: Multipliers | None = None, damping: float | None = None) -> ConstrainedResult:
    """LM from ``init`` under the hard obstacle constraints (module docstring); ``multipliers`` warm-start the
    augmented Lagrangian (replanning passes the previous plan's), ``damping`` the LM's μ."""
    s = problem.settings
    started = time.perf_counter()
    if not problem.obstacles:
        res = solver.solve(problem, init, damping=damping)
        return ConstrainedResult(res.q, res.nll, res.iterations, res.converged, time.perf_counter() - started,
                                 res.damping, solved=problem)
    lam = multipliers or Multipliers.zeros(problem, 1.0 / s.constraint_sigma ** 2)
    Q, mu, iterations, previous = np.asarray(init, dtype=float), damping, 0, np.inf
    rounds, converged, aug = 0, False, problem
    for rounds in range(int(s.constraint_rounds) + 1):
        # round 0 is the plain MAP (λ = 0 and no penalty yet) unless multipliers are given (a warm replan): its
        # hard rows would be zero wherever the soft optimum is clear, and evaluating them cost half the solve
        aug = problem if rounds == 0 and multipliers is None else augmented(problem, lam)
        res = solver.solve(aug, Q, damping=mu)
        Q, mu, converged = res.q, res.damping, res.converged
        iterations += res.iterations
        if rounds == 0 and _clear_by_far(problem, Q):
            break
        c_slices, c_intervals = hard_values(problem, Q)
        violation = max(0.0, -float(min(c_slices.min(), c_intervals.min() if c_intervals.size else np.inf)))
        if violation <= 0.5 * s.hard_clearance or rounds == int(s.constraint_rounds):
            break
        rho = lam.rho
        lam = Multipliers(np.maximum(0.0, lam.slices - rho * c_slices), np.maximum(0.0, lam.intervals - rho * c_intervals),
                          rho * (s.constraint_penalty_growth if violation > 0.25 * previous else 1.0))
        previous = violation
    return ConstrainedResult(Q, nll(problem, Q), iterations, converged, time.perf_counter() - started, mu,
                             rounds=rounds, collision_free=collision_free(problem, Q), multipliers=lam, solved=aug)


def _clear_by_far(problem: Problem, Q: np.ndarray) -> bool:
    """The plan clears every obstacle by far more than the stop test asks (half the hard clearance) by the collision
    check's adaptive sweep (:func:`.judge.min_clearance`, which the result reports anyway): the hard values, sampled
    as finely (:func:`_sweep_params`), can differ from it by at most a sample's sphere travel, so it stops the same
    round without them — a scene whose only obstacle is the table far below the arm costs no sweep of its own."""
    step = sweep_step(problem)
    return min_clearance(problem, Q) >= 0.5 * float(problem.settings.hard_clearance) + 2.0 * step


#: A plan whose fused rows all lie within this many σ is not solved again (``retry_unmet``): its misses are small next
#: to a plan in another local minimum (an untilted Zora pour beside two spheres missed by 20σ), and the verdict's test
#: with its causes (an IK per violation) cost 0.13–0.36 s on every pick-and-place plan beside an obstacle (its
#: forced deviations 5–8σ), a quarter to a half of the solve.
RETRY_SIGMAS = 10.0


def _retry_wanted(problem: Problem, best: ConstrainedResult) -> bool:
    """The plan collides, or misses its constraints by the verdict's test (:func:`.judge.constraints_met`) with a fused
    row beyond :data:`RETRY_SIGMAS`, or a request row or a conflict counts against it."""
    if not best.collision_free:
        return True
    violations = constraint_violations(problem, best.q, causes=False)   # worst first
    if violations and violations[0].sigmas > RETRY_SIGMAS:
        return not constraints_met(problem, best.q)
    return bool(counted(problem, best.q, [])) or bool(counted_conflicts(problem, best.q))


def _key(result: ConstrainedResult) -> tuple[bool, float]:
    """Collision-free first, then the lowest NLL (in the original problem)."""
    return (not result.collision_free, float(result.nll))


def plan_batch(problem: Problem, solver: BatchSolver | None = None, init: np.ndarray | None = None
               ) -> ConstrainedResult:
    """The batch plan: :func:`solve_constrained` from ``init`` (default: the fused-mean seed); when that ends in a
    collision (a trap: the obstacle lies between the seed and every clear plan nearby), the seeds of
    :func:`.seeds.homotopy_seeds` (the fused seed with its colliding windows replaced by OMPL paths around the
    obstacles, :mod:`.sampling`) are solved once the same way and the best plan kept (collision-free first, then NLL).
    With ``settings.retry_unmet``, a best plan that still collides or misses its constraints (:func:`.judge.constraints_met`,
    the verdict's test, where a fused row is beyond :data:`RETRY_SIGMAS`: :func:`_retry_wanted`) is solved once more from :func:`.seeds.free_map_seed` (the MAP without the obstacles), and the
    better of the two by the same key is kept: an honest second start, not an exemption."""
    if solver is None:
        from .engines import solver_for

        solver = solver_for(problem.settings)
    started = time.perf_counter()
    best = solve_constrained(problem, solver, fused_seed(problem) if init is None else init)
    iterations, seeds = best.iterations, 1
    if not best.collision_free and problem.obstacles:
        for seed in homotopy_seeds(problem):
            other = solve_constrained(problem, solver, seed)
            iterations, seeds = iterations + other.iterations, seeds + 1
            if _key(other) < _key(best):
                best = other
    if problem.settings.retry_unmet and any(not o.support for o in problem.obstacles) and _retry_wanted(problem, best):
        found = free_map_seed(problem, solver)
        if found is not None:
            other = solve_constrained(problem, solver, found[0])
            iterations, seeds = iterations + found[1] + other.iterations, seeds + 1
            if _key(other) < _key(best):
                best = other
    best.iterations, best.seeds = iterations, seeds
    best.seconds = time.perf_counter() - started
    return best
