"""Timing of the inference on a problem, reusable by benchmarks and docs (docs/inference.md, "Performance").

Every function times what a user waits for, in this process, with ``time.perf_counter``; the
absolute numbers depend on the machine and its load, so compare ratios measured in one run.
:func:`column_figures` gathers the figures docs/inference.md reports for Zora's column scene.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .batch import BatchSolver, linearize
from .incremental import IncrementalSolver
from .nll import nll
from .problem import Problem
from .reproduce_support import collision_free, constraints_met

__all__ = ["time_batch", "time_linearize", "time_incremental", "time_replan", "column_figures"]


def time_batch(problem: Problem, init: np.ndarray | None = None, repeats: int = 5) -> dict[str, Any]:
    """Median wall time of ``BatchSolver().solve(problem, init)`` (cold: the seed is computed inside
    when ``init`` is None), its iterations and the optimum's NLL and success flags."""
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = BatchSolver().solve(problem, init)
        times.append(time.perf_counter() - t0)
    return {"ms_median": 1e3 * float(np.median(times)), "ms_min": 1e3 * float(np.min(times)),
            "iterations": res.iterations, "nll": res.nll, "collision_free": collision_free(problem, res.q),
            "constraints_met": constraints_met(problem, res.q), "q": res.q}


def time_linearize(problem: Problem, Q: np.ndarray, repeats: int = 20) -> float:
    """Best-of-``repeats`` time (ms) of one Gauss–Newton linearization of the whole horizon at ``Q``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        linearize(problem, Q)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.min(times))


def time_incremental(problem: Problem, init: np.ndarray | None = None) -> tuple[dict[str, Any], IncrementalSolver]:
    """Per-slice iSAM2 update times (median, p99, max in ms) adding every slice in turn, and the NLL
    reached (after the last slice and after :meth:`IncrementalSolver.converge`)."""
    solver = IncrementalSolver(problem, init)
    times = []
    while not solver.done:
        t0 = time.perf_counter()
        solver.step()
        times.append(time.perf_counter() - t0)
    after_steps = nll(problem, solver.estimate())
    Q = solver.converge()
    out = {"ms_median": 1e3 * float(np.median(times)), "ms_p99": 1e3 * float(np.percentile(times, 99)),
           "ms_max": 1e3 * float(np.max(times)), "nll_after_steps": after_steps, "nll": nll(problem, Q),
           "collision_free": collision_free(problem, Q), "constraints_met": constraints_met(problem, Q)}
    return out, solver


def time_replan(solver: IncrementalSolver, obstacle, iterations: int = 3) -> dict[str, Any]:
    """Time (ms) of ``add_obstacle`` + ``replan`` on an iSAM2 solver holding every slice, and the result."""
    t0 = time.perf_counter()
    affected = solver.add_obstacle(obstacle)
    Q = solver.replan(iterations)
    seconds = time.perf_counter() - t0
    return {"ms": 1e3 * seconds, "affected_slices": len(affected), "nll": nll(solver.problem, Q),
            "collision_free": collision_free(solver.problem, Q)}


def column_figures(steps: int = 100, repeats: int = 5, baselines: bool = False) -> dict[str, Any]:
    """The docs' figures on Zora's column scene (2 task constraints, 4 sphere obstacles) with ``steps``
    slices: one linearization, batch cold, iSAM2 per slice, replanning after a new sphere on the
    transport path, and with ``baselines`` A* (time and NLL under the shared definition)."""
    from .. import scenes
    from ..scene import Sphere
    from .adapter import from_skill
    from .seeds import initial_trajectory

    show = scenes.column_scene(steps=steps)
    skill = show.learn()
    problem = from_skill(skill, show.scene)
    out: dict[str, Any] = {"steps": steps, "linearize_ms": time_linearize(problem, initial_trajectory(problem))}
    batch = time_batch(problem, repeats=repeats)
    out["batch"] = {k: v for k, v in batch.items() if k != "q"}
    incremental, solver = time_incremental(problem)
    out["incremental"] = incremental
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    out["replan"] = time_replan(solver, new)
    if baselines:
        from ..baselines import astar

        t0 = time.perf_counter()
        res = astar.plan(skill, show.scene, problem.kin.chain)
        seconds = time.perf_counter() - t0
        out["astar"] = {"ms": 1e3 * seconds, "found": bool(res.found), "nll": nll(problem, res.q),
                        "collision_free": collision_free(problem, res.q)}
        out["astar_over_batch"] = out["astar"]["ms"] / out["batch"]["ms_median"]
    return out
