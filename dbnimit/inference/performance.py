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

__all__ = ["time_batch", "time_reproduce_batch", "time_linearize", "time_incremental", "time_replan", "column_figures",
           "appearing_obstacle_cases", "time_replan_cases", "rest_exists"]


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


def time_reproduce_batch(problem: Problem, init: np.ndarray | None = None, repeats: int = 5) -> dict[str, Any]:
    """Median wall time of the batch plan a user gets: ``multi_start`` (cold, what ``reproduce(method="batch")``
    runs) or, with ``init``, :func:`.reproduce_support.warm_start` (LM from ``init``, collision-free first, the
    cold multi-start when that plan fails); its iterations, rounds, repair weight, NLL and success flags."""
    from .reproduce_support import multi_start, warm_start

    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        solver = BatchSolver()
        if init is None:
            res = multi_start(problem, solver)
        else:
            res = warm_start(problem, solver, init)
        times.append(time.perf_counter() - t0)
    return {"ms_median": 1e3 * float(np.median(times)), "ms_min": 1e3 * float(np.min(times)),
            "iterations": res.iterations, "nll": res.nll, "collision_free": collision_free(problem, res.q),
            "constraints_met": constraints_met(problem, res.q), "sweep_rounds": int(getattr(res, "rounds", 0)),
            "repair_weight": float(getattr(res, "repair_weight", 0.0)), "q": res.q}


def time_linearize(problem: Problem, Q: np.ndarray, repeats: int = 20) -> float:
    """Best-of-``repeats`` time (ms) of one Gauss–Newton linearization of the whole horizon at ``Q``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        linearize(problem, Q)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.min(times))


def time_incremental(problem: Problem, init: np.ndarray | None = None, obstacle=None, appear_at: float = 1 / 3,
                     noise: float = 1e-3, seed: int = 0, core: bool = False) -> tuple[dict[str, Any], IncrementalSolver]:
    """Execute the plan slice by slice with iSAM2 (:meth:`IncrementalSolver.step`, the measured configuration
    = plan + N(0, ``noise``²) rad tracking error): per-slice update times (median, p99, max in ms), the
    time to plan and load the horizon, and the NLL reached against a batch LM of the same factors
    (warm-started at the iSAM2 result). With ``obstacle``, it appears after ``appear_at`` × L slices and
    is replanned (:func:`time_replan`, under "replan"). Default: what ``reproduce(method="incremental")``
    runs (multi_start plan, its continued / repaired factors, anchors); ``core``: the plain solver — the
    original factors loaded at one plain LM optimum from the fused seed, no anchors (the earlier rounds' figure)."""
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    if core:
        from .seeds import initial_trajectory

        solver = IncrementalSolver(problem, initial_trajectory(problem) if init is None else init, anchor_sigma=0.0)
    else:
        solver = IncrementalSolver(problem, init)
    load_seconds = time.perf_counter() - t0
    times, out = [], {}
    while not solver.done:
        if obstacle is not None and solver.time == int(appear_at * problem.L):
            out["replan"] = time_replan(solver, obstacle)
        measured = solver.planned(solver.time) + rng.normal(0.0, noise, problem.n)
        t0 = time.perf_counter()
        solver.step(measured)
        times.append(time.perf_counter() - t0)
    Q = solver.estimate()
    held = solver.current_problem()
    reference = BatchSolver().solve(held, Q)
    out.update({"ms_median": 1e3 * float(np.median(times)), "ms_p99": 1e3 * float(np.percentile(times, 99)),
                "ms_max": 1e3 * float(np.max(times)), "plan_and_load_ms": 1e3 * load_seconds,
                "plan_ms": 1e3 * solver.plan_seconds, "nll": nll(held, Q), "nll_batch": reference.nll,
                "nll_ratio": nll(held, Q) / max(reference.nll, 1e-12), "collision_free": collision_free(held, Q),
                "constraints_met": constraints_met(solver.checked_problem(), Q), "fallback_rate": solver.fallback_rate,
                "rejected_steps": solver.rejected_steps, "kept_plan": solver.kept_plan})
    return out, solver


def time_replan(solver: IncrementalSolver, obstacle, iterations: int = 1) -> dict[str, Any]:
    """Time (ms) of ``add_obstacle`` (at the next slice to execute) + ``replan`` on an iSAM2 solver, and the
    result: window replanned, candidate chosen (0 old plan, k detour, −1 batch fallback), path (fast / window / rest),
    time to the first collision-free held plan (add_obstacle included), NLL, collisions."""
    t0 = time.perf_counter()
    affected = solver.add_obstacle(obstacle, from_slice=solver.time)
    t1 = time.perf_counter()
    Q = solver.replan(iterations)
    seconds = time.perf_counter() - t0
    last = solver.replans[-1] if solver.replans else None
    problem = solver.current_problem()
    return {"ms": 1e3 * seconds, "add_obstacle_ms": 1e3 * (t1 - t0), "affected_slices": len(affected),
            "from_slice": solver.time, "window": last.window if last else None,
            "candidate": last.candidate if last else None, "fell_back": bool(last.fell_back) if last else False,
            "sweep_rounds": last.sweep_rounds if last else 0, "repair_weight": last.repair_weight if last else 0.0,
            "nll": nll(problem, Q), "collision_free": collision_free(problem, Q),
            "constraints_met": constraints_met(solver.checked_problem(), Q),
            "path": last.path if last else "none",
            "first_clear_ms": 1e3 * (t1 - t0 + last.first_clear_seconds) if last and last.collision_free else float("nan")}


def column_figures(steps: int = 100, repeats: int = 5, baselines: bool = False) -> dict[str, Any]:
    """The docs' figures on Zora's column scene (2 task constraints, 4 sphere obstacles) with ``steps``
    slices: one linearization, batch cold, iSAM2 per executed slice, replanning after a new sphere on
    the transport path appearing a third into the run (and the run's end NLL against batch), and with
    ``baselines`` A* (time and NLL under the shared definition)."""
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
    incremental, _ = time_incremental(problem)
    out["incremental"] = incremental
    new = Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)
    with_obstacle, _ = time_incremental(problem, obstacle=new)
    out["replan"] = with_obstacle.pop("replan")
    out["incremental_with_obstacle"] = with_obstacle
    if baselines:
        from ..baselines import astar

        t0 = time.perf_counter()
        res = astar.plan(skill, show.scene, problem.kin.chain)
        seconds = time.perf_counter() - t0
        out["astar"] = {"ms": 1e3 * seconds, "found": bool(res.found), "nll": nll(problem, res.q),
                        "collision_free": collision_free(problem, res.q)}
        out["astar_over_batch"] = out["astar"]["ms"] / out["batch"]["ms_median"]
    return out


def appearing_obstacle_cases(problem: Problem, plan: np.ndarray, cases: int = 10, seed: int = 0,
                             radii: tuple[float, float] = (0.02, 0.05), gaps: tuple[float, float] = (-0.03, 0.03),
                             appear: tuple[float, float] = (0.25, 0.5)) -> list[tuple[int, Any]]:
    """``cases`` spheres that appear mid-run near the effector path of ``plan`` (L, n), as (slice seen, Sphere): seen
    at a slice drawn in ``appear`` × L, centred beside the effector position of a later slice (drawn up to 15 % of L
    before the end), across the path's direction, its surface ``gaps`` m from the effector's collision sphere
    (negative: the plan passes through it), radius drawn in ``radii``. Drawn again when the sphere would hit the start
    or the slices already executed, or lies outside the hinge's margin of the plan (nothing to replan)."""
    from ..scene import Sphere
    from .detours import affected_window
    from .problem import make_obstacle
    from .reproduce_support import min_clearance

    rng = np.random.default_rng(seed)
    L = problem.L
    path = problem.kin.evaluate(plan, spheres=False).p
    tip = float(problem.kin.sphere_radii[-1]) if len(problem.kin.sphere_radii) else 0.0
    out: list[tuple[int, Any]] = []
    for _ in range(200 * cases):
        if len(out) == cases:
            break
        seen = int(rng.uniform(*appear) * L)
        at = int(rng.integers(seen + 2, max(seen + 3, int(0.85 * L))))
        tangent = path[min(at + 1, L - 1)] - path[max(at - 1, 0)]
        across = np.cross(tangent, rng.normal(size=3))
        if np.linalg.norm(across) < 1e-9:
            continue
        across /= np.linalg.norm(across)
        radius = float(rng.uniform(*radii))
        sphere = Sphere(center=path[at] + across * (radius + tip + rng.uniform(*gaps)), radius=radius)
        o = make_obstacle(sphere, problem.kin.dim, "appearing")
        with_it = problem.with_obstacles([*problem.obstacles, o])
        start_clear = min_clearance(with_it, plan[:seen + 1]) if seen > 0 else np.inf
        if start_clear < problem.settings.obstacle_margin or affected_window(with_it, plan, o, seen) is None:
            continue
        out.append((seen, sphere))
    return out


def time_replan_cases(problem: Problem, cases: list[tuple[int, Any]], noise: float = 1e-3, seed: int = 0,
                      existence: bool = False) -> dict[str, Any]:
    """Replanning after each appearing obstacle of ``cases`` (:func:`appearing_obstacle_cases`) on iSAM2 loaded at
    the user's plan (multi_start, its solved problem, anchors), executed with N(0, ``noise``²) tracking error up to the
    slice it is seen at: per case the path taken (fast / window / rest / batch), the time to the first collision-free
    held plan and to the converged one (+ the deferred convergence over the following steps), and the end of the
    run's sweep clearance and constraints. With ``existence`` a case whose end misses a constraint is checked by a
    batch solve of the whole remaining horizon from scratch (:func:`.detours.replan_rest` from the fused seed, the old
    plan and its detours): whether a plan clear and within 3σ exists. Summary: the fast path's fraction, medians."""
    from .batch import BatchSolver
    from .reproduce_support import constraint_violations, min_clearance, multi_start, solved_problem

    res = multi_start(problem, BatchSolver())
    solved = solved_problem(problem, res)
    rows = []
    for k, (seen, sphere) in enumerate(cases):
        rng = np.random.default_rng(seed + k)
        solver = IncrementalSolver(problem, plan=res.q, solved=solved)
        while solver.time < seen:
            solver.step(solver.planned(solver.time) + rng.normal(0.0, noise, problem.n))
        t0 = time.perf_counter()
        solver.add_obstacle(sphere, from_slice=solver.time)
        solver.replan()
        seconds = time.perf_counter() - t0
        last = solver.replans[-1]
        converged_at = None
        while not solver.done:
            solver.step(solver.planned(solver.time) + rng.normal(0.0, noise, problem.n))
            if converged_at is None and solver.refining is None:
                converged_at = seconds + solver.refine_seconds
        checked = solver.checked_problem()
        Q = solver.estimate()
        row = {"seen": seen, "radius": float(sphere.radius), "path": last.path, "ms": 1e3 * seconds,
               "first_clear_ms": 1e3 * last.first_clear_seconds if last.collision_free else None,
               "converged_ms": 1e3 * (converged_at if converged_at is not None else seconds + solver.refine_seconds),
               "updates": last.updates, "replan_constraints_met": bool(last.constraints_met),
               "end_clearance_mm": 1e3 * min_clearance(checked, Q), "end_constraints_met": not constraint_violations(checked, Q),
               "fallback_rate": solver.fallback_rate}
        if existence and not row["end_constraints_met"]:
            row["feasible_rest"] = rest_exists(solver, seen, res.q)
        rows.append(row)
    fast = [r for r in rows if r["path"] == "fast"]
    return {"cases": rows, "fast_fraction": len(fast) / max(len(rows), 1),
            "fast_first_clear_ms_median": float(np.median([r["first_clear_ms"] for r in fast])) if fast else None,
            "fast_converged_ms_median": float(np.median([r["converged_ms"] for r in fast])) if fast else None,
            "slow_first_clear_ms_median": float(np.median([r["first_clear_ms"] for r in rows if r["path"] != "fast"
                                                           and r["first_clear_ms"] is not None] or [np.nan])),
            "end_collision_free": sum(r["end_clearance_mm"] >= 0.0 for r in rows),
            "end_constraints_met": sum(bool(r["end_constraints_met"]) for r in rows)}


def rest_exists(solver: IncrementalSolver, seen: int, plan: np.ndarray) -> bool:
    """Whether the remaining horizon from ``seen`` has a plan clear along its sweep and within 3σ of ``solver``'s judged
    problem conditioned on the slices executed BEFORE ``seen`` only (after a finished run the later executed slices'
    observations would pin the remainder to what was executed): the remainder re-solved from scratch
    (:func:`.detours.replan_rest` from each of :func:`.detours.rest_starts` — old plan, fused seed, detours — one at a
    time until one meets both)."""
    from .detours import replan_rest, rest_starts
    from .reproduce_support import constraint_violations

    checked = _executed_before(solver, solver.checked, seen)
    held = _executed_before(solver, solver.problem, seen)
    Q = np.array(plan, dtype=float)
    Q[:seen] = np.stack([solver.executed[t] for t in range(seen)])
    for start in rest_starts(held, Q, seen, solver.checked.obstacles[-1]):
        rest = replan_rest(held, checked, Q, seen, start[None])
        Q_rest = Q.copy()
        Q_rest[seen:] = rest.X
        if rest.collision_free and not constraint_violations(checked, Q_rest):
            return True
    return False


def _executed_before(solver: IncrementalSolver, problem: Problem, seen: int) -> Problem:
    """``problem`` with the observations of the slices ``solver`` executed before ``seen`` as one more prior term."""
    from dataclasses import replace

    from .problem import PriorTerm

    idx = np.arange(seen)
    p = replace(problem)
    p.prior_terms = [*p.prior_terms, PriorTerm("executed", idx, np.stack([solver.executed[t] for t in idx]),
                                               np.full((seen, p.n), p.settings.start_sigma))]
    return p
