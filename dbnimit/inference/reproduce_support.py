"""Checks and multi-start logic shared by the reproduction methods: success flags, best-of-seeds batch.

The collision check follows the robot between slices by adaptive subdivision: every interval q_t → q_{t+1}
is cut into segments until no collision sphere moves more than ``sweep_step(problem)`` between two checked
configurations, so a fast sweep (a wrist turn within one slice) cannot jump over an obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..factors.obstacle import clearance
from ..factors.task_constraint import weights
from .batch import BatchResult, BatchSolver
from .nll import nll
from .problem import Problem
from .seeds import fused_seed, homotopy_seeds

__all__ = ["min_clearance", "collision_free", "constraints_met", "multi_start", "sweep_step", "Sweep", "sweep", "swept_resolve"]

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


def min_clearance(problem: Problem, Q: np.ndarray) -> float:
    """Smallest sphere-to-obstacle distance over the trajectory (m): the slices and the configurations of the
    adaptive subdivision between them (:func:`sweep`); +inf without obstacles."""
    if not problem.obstacles:
        return float("inf")
    return sweep(problem, Q).min_clearance


def collision_free(problem: Problem, Q: np.ndarray) -> bool:
    """True when no collision sphere penetrates an obstacle at any slice or anywhere the sweep between
    consecutive slices was checked (no margin)."""
    return min_clearance(problem, Q) >= 0.0


def constraints_met(problem: Problem, Q: np.ndarray) -> bool:
    """Every task-constraint residual within success_sigmas·σ at the slices where σ is small enough."""
    s = problem.settings
    r, _ = problem.slice_residuals(np.asarray(Q, dtype=float))
    groups = problem.groups()
    D = problem.kin.dim
    for rel in problem.relations:
        rows = groups[f"task:{rel.label}"]
        sigma = np.sqrt(rel.var)
        limit = np.full(rel.var.shape[1], s.success_max_sigma)
        limit[D:] = s.success_max_sigma_rotation
        checked = np.isfinite(rel.var) & (sigma <= limit) & (weights(rel.var, s.min_variance) > 0)
        if np.any(np.abs(r[:, rows][checked]) > s.success_sigmas):
            return False
    return True


def swept_resolve(problem: Problem, solver: BatchSolver, result: BatchResult) -> BatchResult:
    """The optimum re-solved with the ``swept_obstacle`` factor in place of ``interpolated_obstacle`` when its
    sweep collides between slices (fixed interpolation points let a fast interval pass an obstacle); kept when
    that plan is collision-free along its whole sweep (its NLL scored in ``problem``, the factors asked for)."""
    s = problem.settings
    if not problem.obstacles or "swept_obstacle" in s.factors or collision_free(problem, result.q):
        return result
    factors = tuple(dict.fromkeys("swept_obstacle" if f == "interpolated_obstacle" else f for f in s.factors))
    if "swept_obstacle" not in factors:
        factors += ("swept_obstacle",)
    swept = replace(problem, settings=s.with_(factors=factors))
    res = solver.solve(swept, result.q)
    res.seconds += result.seconds
    res.iterations += result.iterations
    res.nll = nll(problem, res.q)
    return res if collision_free(problem, res.q) else result


def multi_start(problem: Problem, solver: BatchSolver, extra_inits: list[np.ndarray] = ()) -> BatchResult:
    """Batch LM from the fused-mean seed (and, per settings.seeds, homotopy seeds around obstacles); best NLL wins.

    "auto" tries the homotopy seeds only when the first optimum collides (anywhere along its sweep, :func:`sweep`)
    or misses a constraint; collision-free first, then lowest NLL wins.
    """
    mode = problem.settings.seeds
    best = solver.solve(problem, fused_seed(problem))
    inits = list(extra_inits)
    if mode == "all" or (mode == "auto" and problem.obstacles and
                         not (collision_free(problem, best.q) and constraints_met(problem, best.q))):
        inits += homotopy_seeds(problem)
    seconds = best.seconds
    for init in inits:
        res = solver.solve(problem, init)
        seconds += res.seconds
        ok_new = collision_free(problem, res.q)
        ok_best = collision_free(problem, best.q)
        if (ok_new and not ok_best) or (ok_new == ok_best and res.nll < best.nll):
            best = res
    best.seconds = seconds
    return swept_resolve(problem, solver, best)
