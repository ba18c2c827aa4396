"""Timing of the inference on one problem, for the benchmarks (``dbnimit bench inference``; docs/benchmarks.md).

Every function times what a user waits for, in this process, with ``time.perf_counter``; absolute numbers depend
on the machine and its load, so compare ratios measured in one run. References are independent of the result
under test: the plain LM from the fused seed, gtsam's own Levenberg–Marquardt on the same graph.
"""

from __future__ import annotations

import time
from typing import Any

import gtsam
import numpy as np

from dbnimit.inference.batch import linearize
from dbnimit.inference.engines import solver_for
from dbnimit.inference.constraints import plan_batch
from dbnimit.inference.gtsam_graph import trajectory_from_values
from dbnimit.inference.judge import collision_free, constraints_met, min_clearance
from dbnimit.inference.nll import nll
from dbnimit.inference.problem import Problem, make_obstacle
from dbnimit.inference.replanning import Replanner

__all__ = ["time_batch", "time_plan", "time_linearize", "time_incremental", "time_replan", "appearing_obstacle_cases",
           "time_replan_cases", "time_sampled"]


def time_batch(problem: Problem, init: np.ndarray | None = None, repeats: int = 5) -> dict[str, Any]:
    """Median wall time of one plain solve (no hard constraints) on the engine of ``problem.settings.solver``."""
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = solver_for(problem.settings).solve(problem, init)
        times.append(time.perf_counter() - t0)
    return {"ms_median": 1e3 * float(np.median(times)), "ms_min": 1e3 * float(np.min(times)),
            "iterations": res.iterations, "nll": res.nll, "collision_free": collision_free(problem, res.q),
            "constraints_met": constraints_met(problem, res.q), "q": res.q}


def time_plan(problem: Problem, init: np.ndarray | None = None, repeats: int = 5, strategy: str | None = None
              ) -> dict[str, Any]:
    """Median wall time of the batch plan ``reproduce`` computes: the constraint strategy of ``problem.settings``
    (or ``strategy``: "augmented_lagrangian" | "ladder"), cold or warm from ``init``."""
    from dataclasses import replace

    if strategy is not None:
        problem = replace(problem, settings=problem.settings.with_(strategy=strategy))
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        if problem.settings.strategy == "ladder":
            from dbnimit.baselines.ladder import multi_start, warm_start

            solver = solver_for(problem.settings)
            res = multi_start(problem, solver) if init is None else warm_start(problem, solver, init)
        else:
            res = plan_batch(problem, solver_for(problem.settings), init)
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


def _gtsam_reference(replanner: Replanner) -> np.ndarray:
    """gtsam's batch Dogleg on the graph iSAM2 holds (the problem's factors and the executed observations), from the
    straight seed: an optimiser independent of iSAM2, started neither at the plan nor at the result under test."""
    from dbnimit.inference.gtsam_graph import q_key
    from dbnimit.inference.seeds import initial_trajectory

    solver = replanner.solver
    seed = initial_trajectory(solver.problem)
    values = gtsam.Values()
    for t in range(solver.problem.L):
        values.insert(q_key(t), np.asarray(seed[t], dtype=float))
    params = gtsam.DoglegParams()
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-10)
    params.setMaxIterations(500)
    result = gtsam.DoglegOptimizer(solver.isam.getFactorsUnsafe(), values, params).optimize()
    return trajectory_from_values(result, solver.problem.L)


def time_incremental(problem: Problem, noise: float = 1e-3, seed: int = 0, reference: bool = True) -> dict[str, Any]:
    """iSAM2 plans the horizon itself, then executes it slice by slice (measured = plan + N(0, ``noise``²) rad): the
    plan time, per-slice update times (median, p99, max, ms), and the end graph error against gtsam's batch Dogleg
    on the same held graph from the straight seed (``reference``)."""
    from dbnimit.inference.gtsam_graph import q_key

    rng = np.random.default_rng(seed)
    replanner = Replanner(problem)
    while not replanner.done:
        replanner.step(replanner.planned(replanner.time) + rng.normal(0.0, noise, problem.n))
    Q = replanner.solver.estimate()
    times = np.asarray(replanner.solver.update_seconds[replanner.plan_updates:])
    out = {"ms_median": 1e3 * float(np.median(times)), "ms_p99": 1e3 * float(np.percentile(times, 99)),
           "ms_max": 1e3 * float(times.max()), "plan_ms": 1e3 * replanner.plan_seconds,
           "plan_nll": float(replanner.result.nll), "plan_updates": int(replanner.plan_updates),
           "collision_free": collision_free(problem, replanner.estimate()),
           "constraints_met": constraints_met(problem, replanner.estimate())}
    if reference:
        held = replanner.solver.isam.getFactorsUnsafe()
        ref = _gtsam_reference(replanner)
        ours, theirs = gtsam.Values(), gtsam.Values()
        for t in range(problem.L):
            ours.insert(q_key(t), Q[t])
            theirs.insert(q_key(t), ref[t])
        out.update({"graph_error": float(held.error(ours)), "graph_error_reference": float(held.error(theirs)),
                    "max_dq_vs_reference": float(np.max(np.abs(Q - ref)))})
    return out


def time_replan(problem: Problem, obstacle, seen: int, noise: float = 1e-3, seed: int = 0) -> dict[str, Any]:
    """Execute to slice ``seen`` (tracking noise), add ``obstacle`` and replan the remaining horizon: time (ms),
    iterations, multiplier rounds, collision-free and constraints-met after the replan and at the end of the run."""
    rng = np.random.default_rng(seed)
    replanner = Replanner(problem)
    while replanner.time < seen:
        replanner.step(replanner.planned(replanner.time) + rng.normal(0.0, noise, problem.n))
    t0 = time.perf_counter()
    replanner.add_obstacle(obstacle)
    replanner.replan()
    seconds = time.perf_counter() - t0
    last = replanner.replans[-1]
    while not replanner.done:
        replanner.step(replanner.planned(replanner.time) + rng.normal(0.0, noise, problem.n))
    Q = replanner.estimate()
    return {"ms": 1e3 * seconds, "iterations": last.iterations, "rounds": last.rounds, "from_slice": seen,
            "window": tuple(int(k) for k in last.window),
            "collision_free": bool(last.collision_free), "constraints_met": bool(last.constraints_met),
            "end_collision_free": collision_free(replanner.problem, Q),
            "end_constraints_met": constraints_met(replanner.problem, Q), "nll": nll(replanner.problem, Q)}


def appearing_obstacle_cases(problem: Problem, plan: np.ndarray, cases: int = 10, seed: int = 0,
                             radii: tuple[float, float] = (0.02, 0.05), gaps: tuple[float, float] = (-0.03, 0.03),
                             appear: tuple[float, float] = (0.25, 0.5)) -> list[tuple[int, Any]]:
    """``cases`` spheres that appear mid-run near the effector path of ``plan`` (L, n), as (slice seen, Sphere): seen
    at a slice drawn in ``appear`` × L, centred beside the effector at a later slice, across the path, its surface
    ``gaps`` m from the effector's collision sphere (negative: the plan passes through it), radius in ``radii``.
    Drawn again when it would touch the slices already executed or lies outside the hinge margin of the plan."""
    from dbnimit.scene import Sphere

    rng = np.random.default_rng(seed)
    L = problem.L
    path = problem.kin.evaluate(plan, spheres=False).p
    tip = float(problem.kin.sphere_radii[-1]) if len(problem.kin.sphere_radii) else 0.0
    margin = problem.settings.obstacle_margin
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
        with_it = problem.with_obstacle(make_obstacle(sphere, problem.kin.dim, "appearing"))
        if min_clearance(with_it, plan[:seen + 1]) < margin or min_clearance(with_it, plan[seen:]) >= margin:
            continue
        out.append((seen, sphere))
    return out


def time_replan_cases(problem: Problem, cases: list[tuple[int, Any]], noise: float = 1e-3, seed: int = 0
                      ) -> dict[str, Any]:
    """:func:`time_replan` for every case of :func:`appearing_obstacle_cases`; medians and counts."""
    rows = [time_replan(problem, sphere, seen, noise, seed + k) for k, (seen, sphere) in enumerate(cases)]
    return {"cases": rows, "ms_median": float(np.median([r["ms"] for r in rows])) if rows else float("nan"),
            "ms_max": float(np.max([r["ms"] for r in rows])) if rows else float("nan"),
            "iterations_median": float(np.median([r["iterations"] for r in rows])) if rows else float("nan"),
            "end_collision_free": sum(r["end_collision_free"] for r in rows),
            "end_constraints_met": sum(bool(r["end_constraints_met"]) for r in rows)}


def time_sampled(problem: Problem) -> dict[str, Any]:
    """The sampling planner's path as a plan of its own (:func:`dbnimit.inference.sampling.sampled_seed` on the fused
    seed, no optimisation), scored under the DBN: time (ms, IK of the fused seed included), the shared NLL,
    collision-free, constraints-met, and the planner's own figures (queries, configurations checked). ``found`` is
    False where the fused seed is already clear or no window could be connected (then ``q`` is the fused seed)."""
    from dbnimit.inference.sampling import sampled_seed
    from dbnimit.inference.seeds import fused_seed

    t0 = time.perf_counter()
    straight = fused_seed(problem)
    found = sampled_seed(problem, straight)
    seconds = time.perf_counter() - t0
    Q = straight if found is None else found[0]
    paths = [] if found is None else found[1]
    return {"ms": 1e3 * seconds, "found": found is not None, "queries": len(paths),
            "states_checked": int(sum(p.states for p in paths)), "nll": nll(problem, Q),
            "collision_free": collision_free(problem, Q), "constraints_met": constraints_met(problem, Q),
            "min_clearance_m": min_clearance(problem, Q), "q": Q}
