"""Checks and multi-start logic shared by the reproduction methods: success flags, best-of-seeds batch."""

from __future__ import annotations

import numpy as np

from ..factors.obstacle import clearance
from ..factors.task_constraint import weights
from .batch import BatchResult, BatchSolver
from .nll import nll
from .problem import Problem
from .seeds import fused_seed, homotopy_seeds

__all__ = ["min_clearance", "collision_free", "constraints_met", "multi_start"]


def min_clearance(problem: Problem, Q: np.ndarray) -> float:
    """Smallest sphere-to-obstacle distance over the trajectory (m), slices and the midpoints between
    them (a path that tunnels through a thin obstacle between two slices counts); +inf without obstacles."""
    if not problem.obstacles:
        return float("inf")
    Q = np.asarray(Q, dtype=float)
    centers = problem.kin.centers(np.concatenate([Q, 0.5 * (Q[1:] + Q[:-1])]))
    return float(np.min(clearance(problem, centers)))


def collision_free(problem: Problem, Q: np.ndarray) -> bool:
    """True when no collision sphere penetrates an obstacle at any slice (no margin)."""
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


def multi_start(problem: Problem, solver: BatchSolver, extra_inits: list[np.ndarray] = ()) -> BatchResult:
    """Batch LM from the fused-mean seed (and, per settings.seeds, homotopy seeds around obstacles); best NLL wins.

    "auto" tries the homotopy seeds only when the first optimum collides or misses a constraint.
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
    return best
