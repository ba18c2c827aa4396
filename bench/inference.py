"""``dbnimit bench inference``: the batch plan, the old ladder, iSAM2, replanning, greedy and A* on the showcase scenes.

Per horizon T (default 50, 100, 200) on the column pick-and-place scene (2 task constraints, 4-sphere column,
``dbnimit.bench._scenes.column_scene``): the batch plan ``reproduce`` returns (the augmented-Lagrangian constraint
strategy) cold and warm (from the cold plan after the mug moved 5 cm) on the numpy engine and on the gtsam engine
(``batch_gtsam_*``, ``ratio_gtsam_over_numpy``), the previous round's ladder of re-solves and one plain solve on each
engine, iSAM2 planning the horizon itself (``isam2_plan_ms``) and per executed slice (median, p99) with the end state
compared to gtsam's batch Dogleg on the same held graph from the straight seed, replanning after a sphere appears on the transport path a third into the
run and over ``--replan-cases`` spheres of varied position, size and slice (:mod:`dbnimit.bench._inference_timing`),
greedy per step and A* total, each with its collision_free / constraints_met. On the U-shape scene every
method's plan is scored with the shared NLL and counted a success only when its constraints are met, the sphere
model sees no collision (slices and sweep) AND PyBullet, replaying it with Zora's real collision geometry
(:func:`dbnimit.bench._scenes.simulator_check`), sees none either. All times are measured in this process; ratios are
taken within the run. Results: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

NAME = "inference"
HELP = "Batch LM vs iSAM2 vs greedy vs A* on the Zora showcase scenes (times, ratios, U-shape success)."

USHAPE_METHODS = ("batch", "incremental", "greedy", "astar")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", metavar="OUT", help="also write the results to this JSON file")
    parser.add_argument("--horizons", type=int, nargs="+", default=[50, 100, 200], help="time steps T (each ≥ 3)")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions of each batch and greedy timing (median)")
    parser.add_argument("--ushape-steps", type=int, default=100, help="time steps T of the U-shape scene")
    parser.add_argument("--replan-cases", type=int, default=10,
                        help="appearing spheres per T for the fast-path fraction (0: skip)")
    parser.add_argument("--lm", action="store_true",
                        help="also the batch plan, the replan and the appearing spheres with the plain LM (optimizer: lm)")
    parser.add_argument("--tasks", nargs="?", const="all", default=None, metavar="LIST",
                        help="instead: the thesis task skills, free and with obstacles (bench/inference_tasks.py; "
                             "optionally a comma list of tasks)")
    from .inference_tasks import add_task_arguments

    add_task_arguments(parser)


def _r(x: float, digits: int = 3) -> float:
    return round(float(x), digits)


def _extra(value):
    """A Plan.extras value as JSON: numbers rounded, flags/counts/strings as they are, lists and dicts
    element by element, anything else (arrays) by its string form."""
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, float) or np.isscalar(value) and np.issubdtype(type(value), np.number):
        return _r(value)
    if isinstance(value, dict):
        return {str(k): _extra(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_extra(v) for v in value]
    return str(value)


def replan_obstacle():
    """The sphere that appears for the replanning timing: 4 cm, on the transport path, 8 cm before
    the column (the case of docs/inference.md, Performance)."""
    from dbnimit.bench import _scenes as scenes
    from dbnimit.scene import Sphere

    return Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)


def _greedy_seconds(skill, scene, chain, repeats: int) -> tuple[float, Any]:
    """Median wall time of greedy.plan over ``repeats`` runs (the plan reports its own time) and the last result."""
    from dbnimit.baselines import greedy

    runs = [greedy.plan(skill, scene, chain) for _ in range(max(1, repeats))]
    return float(np.median([g.seconds for g in runs])), runs[-1]


def _fields(prefix: str, fig: dict[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    """``<prefix>_<key>`` for the given keys of a timing dict (numbers rounded, flags as they are)."""
    out = {}
    for k in keys:
        v = fig[k]
        out[f"{prefix}_{k}"] = bool(v) if isinstance(v, (bool, np.bool_)) else (int(v) if isinstance(v, int) else _r(v))
    return out


def horizon_row(T: int, repeats: int, replan_cases: int = 10, lm: bool = False) -> dict[str, Any]:
    """Timings (ms), NLLs, success flags and ratios of every method on the column scene learned with T time steps.

    ``batch_*`` is the plan ``reproduce`` returns (the augmented-Lagrangian constraint strategy), ``batch_ladder_*``
    the previous round's ladder of re-solves on the same problem, ``batch_core_*`` one plain LM solve; ``isam2_*``
    executes the plan with iSAM2, ``replan_*`` adds a sphere on the transport path a third into the run; with ``lm``
    the ``lm_*`` fields repeat the batch plan, the replan and the appearing spheres with ``optimizer: lm``."""
    from dbnimit.bench import _scenes as scenes
    from dbnimit.baselines import astar
    from dbnimit.bench._inference_timing import (appearing_obstacle_cases, time_batch, time_incremental, time_plan,
                                                time_replan, time_replan_cases, time_sampled)
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.judge import collision_free, constraints_met
    from dbnimit.inference.nll import nll
    from dbnimit.scene import Scene
    from dataclasses import replace

    show = scenes.column_scene(steps=T)
    skill = show.learn()
    problem = from_skill(skill, show.scene)
    chain = problem.kin.chain
    user = time_plan(problem, repeats=repeats)
    ladder = time_plan(problem, repeats=repeats, strategy="ladder")
    core = time_batch(problem, repeats=repeats)
    on_gtsam = replace(problem, settings=problem.settings.with_(solver="gtsam"))
    gtsam_plan = time_plan(on_gtsam, repeats=repeats)
    gtsam_core = time_batch(on_gtsam, repeats=repeats)
    moved = Scene(objects={"mug": scenes.PICK + np.array([0.05, 0.0, 0.0]), "target": scenes.PLACE},
                  obstacles=show.scene.obstacles, start_q=show.scene.start_q)
    warm = time_plan(from_skill(skill, moved), init=user["q"], repeats=repeats)
    keys = ("ms_median", "iterations", "nll", "collision_free", "constraints_met")
    row: dict[str, Any] = {"T": T}
    for prefix, fig in (("batch", user), ("batch_ladder", ladder), ("batch_core", core), ("batch_warm", warm),
                        ("batch_gtsam", gtsam_plan), ("batch_core_gtsam", gtsam_core)):
        row.update(_fields(prefix, fig, keys))
    row["ratio_ladder_over_batch"] = _r(ladder["ms_median"] / user["ms_median"], 2)
    row["ratio_gtsam_over_numpy"] = _r(gtsam_plan["ms_median"] / user["ms_median"], 3)
    row["ratio_core_gtsam_over_numpy"] = _r(gtsam_core["ms_median"] / core["ms_median"], 2)
    row["batch_gtsam_max_dq_vs_numpy"] = _r(float(np.max(np.abs(gtsam_plan["q"] - user["q"]))), 4)
    run = time_incremental(problem)
    row.update(_fields("isam2", run, ("plan_ms", "plan_nll", "plan_updates", "ms_median", "ms_p99", "ms_max",
                                      "graph_error", "graph_error_reference", "collision_free", "constraints_met")))
    row["ratio_isam2_plan_over_batch"] = _r(run["plan_ms"] / user["ms_median"], 2)
    row["isam2_max_dq_vs_reference"] = float(f"{run['max_dq_vs_reference']:.3g}")
    # before: every update relinearises what moved more than the planning threshold (the execution regime's off)
    planning = replace(problem, settings=problem.settings.with_(
        isam2_execution_threshold=problem.settings.isam2_relinearize_threshold, isam2_execution_skip=1))
    before = time_incremental(planning, reference=False)
    row.update(_fields("isam2_planning_regime", before, ("ms_median", "ms_p99", "collision_free", "constraints_met")))
    row["ratio_isam2_execution_over_planning_regime"] = _r(run["ms_median"] / before["ms_median"], 3)
    sampled = time_sampled(problem)
    row.update(_fields("sampled", sampled, ("ms", "found", "queries", "states_checked", "nll", "collision_free",
                                            "constraints_met", "min_clearance_m")))
    replan = time_replan(problem, replan_obstacle(), seen=T // 3)
    row.update(_fields("replan", replan, ("ms", "iterations", "rounds", "collision_free", "constraints_met",
                                          "end_collision_free", "end_constraints_met")))
    row["replan_window"] = list(replan["window"])
    # before: the whole remaining horizon re-solved (replan_window: tail)
    on_tail = replace(problem, settings=problem.settings.with_(replan_window="tail"))
    replan_tail = time_replan(on_tail, replan_obstacle(), seen=T // 3)
    row.update(_fields("replan_tail", replan_tail, ("ms", "iterations", "rounds", "end_collision_free",
                                                    "end_constraints_met")))
    row["ratio_replan_window_over_tail"] = _r(replan["ms"] / replan_tail["ms"], 3)
    on_isam2 = replace(problem, settings=problem.settings.with_(replan_engine="isam2"))
    replan_isam2 = time_replan(on_isam2, replan_obstacle(), seen=T // 3)
    row.update(_fields("replan_isam2", replan_isam2, ("ms", "iterations", "rounds", "end_collision_free",
                                                      "end_constraints_met")))
    row["ratio_replan_isam2_over_batch"] = _r(replan_isam2["ms"] / replan["ms"], 2)
    if replan_cases > 0:
        drawn = appearing_obstacle_cases(problem, user["q"], replan_cases)
        for prefix, on in (("replan_cases", problem), ("replan_cases_tail", on_tail)):
            cases = time_replan_cases(on, drawn)
            row.update({prefix: len(cases["cases"]), f"{prefix}_ms_median": _r(cases["ms_median"]),
                        f"{prefix}_ms_max": _r(cases["ms_max"]),
                        f"{prefix}_iterations_median": _r(cases["iterations_median"]),
                        f"{prefix}_end_collision_free": int(cases["end_collision_free"]),
                        f"{prefix}_end_constraints_met": int(cases["end_constraints_met"])})
        row["ratio_replan_cases_window_over_tail"] = _r(row["replan_cases_ms_median"]
                                                        / row["replan_cases_tail_ms_median"], 3)
    if lm:
        plain = replace(problem, settings=problem.settings.with_(optimizer="lm"))
        row.update(_fields("lm_batch", time_plan(plain, repeats=repeats), keys))
        row["ratio_batch_over_lm"] = _r(user["ms_median"] / row["lm_batch_ms_median"], 3)
        row.update(_fields("lm_replan", time_replan(plain, replan_obstacle(), seen=T // 3),
                           ("ms", "iterations", "rounds", "end_collision_free", "end_constraints_met")))
        if replan_cases > 0:
            cases = time_replan_cases(plain, drawn)
            row.update({"lm_replan_cases_ms_median": _r(cases["ms_median"]), "lm_replan_cases_ms_max": _r(cases["ms_max"]),
                        "lm_replan_cases_end_collision_free": int(cases["end_collision_free"]),
                        "lm_replan_cases_end_constraints_met": int(cases["end_constraints_met"])})
    greedy_s, g = _greedy_seconds(skill, show.scene, chain, repeats)
    a = astar.plan(skill, show.scene, chain)
    astar_nll = nll(problem, a.q)
    row.update({
        "greedy_ms_per_step": _r(1e3 * greedy_s / (T - 1)),
        "greedy_ms_total": _r(1e3 * greedy_s),
        "greedy_nll": _r(nll(problem, g.q)),
        "greedy_stuck": bool(g.stuck),
        "greedy_collision_free": bool(collision_free(problem, g.q)),
        "greedy_constraints_met": bool(constraints_met(problem, g.q)),
        "astar_ms": _r(1e3 * a.seconds),
        "astar_expanded_nodes": int(a.expanded_nodes),
        "astar_nodes_per_layer": int(a.nodes_per_layer),
        "astar_found": bool(a.found),
        "astar_nll": _r(astar_nll),
        "astar_collision_free": bool(collision_free(problem, a.q)),
        "astar_constraints_met": bool(constraints_met(problem, a.q)),
        "ratio_astar_over_batch": _r(1e3 * a.seconds / user["ms_median"], 3),
        "ratio_greedy_total_over_batch": _r(1e3 * greedy_s / user["ms_median"], 2),
        "batch_nll_le_astar": bool(user["nll"] <= astar_nll),
    })
    return row


def growth(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Cost growth from the shortest to the longest horizon: time ratio per method next to the T ratio
    (linear growth = equal ratios)."""
    if len(rows) < 2:
        return {}
    first, last = rows[0], rows[-1]
    keys = ("batch_ms_median", "batch_ladder_ms_median", "batch_core_ms_median", "batch_gtsam_ms_median",
            "isam2_plan_ms", "isam2_ms_median", "greedy_ms_total", "astar_ms")
    out: dict[str, Any] = {"from_T": first["T"], "to_T": last["T"], "T_ratio": _r(last["T"] / first["T"], 2)}
    for k in keys:
        out[k] = _r(last[k] / first[k], 2) if first[k] > 0 else None
    return out


def ushape_row(steps: int = 100, methods: tuple[str, ...] = USHAPE_METHODS) -> dict[str, Any]:
    """Per method on the U-shape scene: success (constraints met, no collision in the sphere model
    at slices and midpoints, none in PyBullet either), the shared NLL and the checks behind it."""
    from dbnimit import reproduce
    from dbnimit.bench import _scenes as scenes

    show = scenes.u_shape_scene(steps=steps)
    skill = show.learn()
    out = {}
    for method in methods:
        plan = reproduce(skill, show.scene, method=method)
        sim = scenes.simulator_check(plan.q, show.scene.obstacles, robot="zora", between=1)
        checks = {k: bool(v) for k, v in plan.success.items()}
        checks["pybullet_collision_free"] = sim.collision_free
        out[method] = {
            "success": all(checks.values()),
            "nll": _r(plan.nll),
            "checks": checks,
            "min_clearance_sphere_model_m": _r(plan.min_clearance, 4),
            "min_distance_pybullet_m": _r(sim.min_distance, 4),
            "pybullet_colliding_samples": len(sim.colliding),
            "pybullet_samples": sim.samples,
            "seconds": _r(plan.seconds),
            "extras": {k: _extra(v) for k, v in plan.extras.items()},
        }
    out["sampled"] = _sampled_on(show, skill)
    return out


def _sampled_on(show, skill) -> dict[str, Any]:
    """The sampling planner's path itself on a showcase scene (no optimisation), judged like the methods: the shared
    NLL, constraints met, no collision in the sphere model or in PyBullet."""
    from dbnimit.bench import _scenes as scenes
    from dbnimit.bench._inference_timing import time_sampled
    from dbnimit.inference.adapter import from_skill

    fig = time_sampled(from_skill(skill, show.scene))
    sim = scenes.simulator_check(fig["q"], show.scene.obstacles, robot="zora", between=1)
    checks = {"constraints_met": bool(fig["constraints_met"]), "collision_free": bool(fig["collision_free"]),
              "pybullet_collision_free": sim.collision_free}
    return {"success": all(checks.values()), "nll": _r(fig["nll"]), "checks": checks, "found": fig["found"],
            "min_clearance_sphere_model_m": _r(fig["min_clearance_m"], 4),
            "min_distance_pybullet_m": _r(sim.min_distance, 4), "seconds": _r(fig["ms"] / 1e3), "states_checked": fig["states_checked"]}


def run(args: argparse.Namespace) -> int:
    from dbnimit.errors import ConfigError

    if args.tasks is not None:
        from .inference_tasks import run as run_tasks

        return run_tasks(args)
    if any(T < 3 for T in args.horizons) or args.ushape_steps < 3 or args.repeats < 1 or args.replan_cases < 0:
        raise ConfigError("bench inference: --horizons and --ushape-steps expect integers >= 3, --repeats >= 1, "
                          "--replan-cases >= 0")
    rows = []
    for T in sorted(args.horizons):
        row = horizon_row(T, args.repeats, args.replan_cases, args.lm)
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    grow = growth(rows)
    if grow:
        print("growth " + " ".join(f"{k}={v}" for k, v in grow.items()), flush=True)
    ushape = ushape_row(args.ushape_steps)
    for method, r in ushape.items():
        print(f"ushape {method}: success={r['success']} nll={r['nll']} checks={r['checks']} "
              f"sphere-model clearance={r['min_clearance_sphere_model_m']} pybullet={r['min_distance_pybullet_m']}",
              flush=True)
    result = {"benchmark": NAME, "format_version": 5,
              "scene": "column (Zora, 2 task constraints, 4 spheres); ushape (Zora, 3 boxes)",
              "repeats": args.repeats, "horizons": {str(r["T"]): r for r in rows}, "growth": grow,
              "ushape_steps": args.ushape_steps, "ushape": ushape}
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, result)
    return 0
