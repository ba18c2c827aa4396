"""``dbnimit bench inference``: batch LM, iSAM2, greedy and A* on the showcase scenes (Zora).

Per horizon T (default 50, 100, 200) on the column pick-and-place scene (2 task constraints,
4-sphere column, ``dbnimit.scenes.column_scene``): batch cold and warm (from the cold plan after the
mug moved 5 cm), iSAM2 per-slice update while the plan is executed (median, p99), replanning after a
new sphere appears on the transport path a third into the run (its path: fast / window / rest, time to the
first collision-free held plan) and, over ``--replan-cases`` spheres of varied position, size and slice, the
fraction the fast path takes in (performance.time_replan_cases), greedy per step and A* total, each with its
collision_free / constraints_met. ``batch_*``, ``isam2_*``, ``replan_*`` time what
``reproduce`` returns (collision-free first: sweep continuation and constraint repair included);
``*_core_*`` the plain solver of the earlier speed rounds (one LM solve; iSAM2 on the original factors),
kept so those rounds stay comparable — the solver timings are those of :mod:`dbnimit.inference.performance`
(``time_reproduce_batch``, ``time_batch``, ``time_incremental``, ``time_replan``). On the U-shape scene every
method's plan is scored with the shared NLL and counted a success only when its constraints are
met, the sphere model sees no collision (slices and midpoints) AND PyBullet, replaying it with
Zora's real collision geometry (:func:`dbnimit.scenes.simulator_check`), sees none either.
All times are measured in this process; ratios are taken within the run. Results: docs/benchmarks.md.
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
    from dbnimit import scenes
    from dbnimit.scene import Sphere

    return Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT], radius=0.04)


def _greedy_seconds(skill, scene, chain, repeats: int) -> tuple[float, Any]:
    """Median wall time of greedy.plan over ``repeats`` runs (the plan reports its own time) and the last result."""
    from dbnimit.baselines import greedy

    runs = [greedy.plan(skill, scene, chain) for _ in range(max(1, repeats))]
    return float(np.median([g.seconds for g in runs])), runs[-1]


def _flags(prefix: str, figures: dict[str, Any]) -> dict[str, Any]:
    """``<prefix>_collision_free`` / ``<prefix>_constraints_met`` of a timing dict."""
    return {f"{prefix}_collision_free": bool(figures["collision_free"]),
            f"{prefix}_constraints_met": bool(figures["constraints_met"])}


def _isam2(prefix: str, run: dict[str, Any]) -> dict[str, Any]:
    """The iSAM2 and replanning fields of one solver variant (user path or core)."""
    return {
        f"{prefix}_ms_median": _r(run["ms_median"]), f"{prefix}_ms_p99": _r(run["ms_p99"]),
        f"{prefix}_ms_max": _r(run["ms_max"]), f"{prefix}_plan_and_load_ms": _r(run["plan_and_load_ms"]),
        f"{prefix}_nll": _r(run["nll"]), f"{prefix}_nll_over_batch": _r(run["nll_ratio"]),
        f"{prefix}_fallback_rate": _r(run["fallback_rate"]), f"{prefix}_rejected_steps": int(run["rejected_steps"]),
        **_flags(prefix, run),
    }


def _replan(prefix: str, replan: dict[str, Any], end: dict[str, Any]) -> dict[str, Any]:
    """The replanning fields: right after ``replan`` and at the end of the executed run (``end``)."""
    return {
        f"{prefix}_ms": _r(replan["ms"]), f"{prefix}_from_slice": int(replan["from_slice"]),
        f"{prefix}_affected_slices": int(replan["affected_slices"]), f"{prefix}_fell_back": bool(replan["fell_back"]),
        f"{prefix}_sweep_rounds": int(replan["sweep_rounds"]), f"{prefix}_repair_weight": _r(replan["repair_weight"]),
        f"{prefix}_nll": _r(replan["nll"]), **_flags(prefix, replan),
        f"{prefix}_end_collision_free": bool(end["collision_free"]), f"{prefix}_end_constraints_met": bool(end["constraints_met"]),
        f"{prefix}_end_fallback_rate": _r(end["fallback_rate"]),
        f"{prefix}_path": replan["path"], f"{prefix}_first_clear_ms": _r(replan["first_clear_ms"]),
    }


def replan_cases_row(problem, plan: np.ndarray, cases: int) -> dict[str, Any]:
    """The fast path's share of ``cases`` appearing spheres (performance.appearing_obstacle_cases: position, size and
    slice varied) and its times next to the slow path's; how many runs end collision-free and within 3σ."""
    from dbnimit.inference.performance import appearing_obstacle_cases, time_replan_cases

    out = time_replan_cases(problem, appearing_obstacle_cases(problem, plan, cases))
    rows = out["cases"]
    return {"replan_cases": len(rows), "replan_fast_fraction": _r(out["fast_fraction"], 2),
            "replan_fast_first_clear_ms_median": _r(out["fast_first_clear_ms_median"] or float("nan")),
            "replan_fast_converged_ms_median": _r(out["fast_converged_ms_median"] or float("nan")),
            "replan_slow_first_clear_ms_median": _r(out["slow_first_clear_ms_median"]),
            "replan_cases_paths": [r["path"] for r in rows],
            "replan_cases_end_collision_free": int(out["end_collision_free"]),
            "replan_cases_end_constraints_met": int(out["end_constraints_met"])}


def horizon_row(T: int, repeats: int, replan_cases: int = 10) -> dict[str, Any]:
    """Timings (ms), NLLs, success flags and ratios of every method on the column scene learned with T time steps.

    ``batch_*`` / ``isam2_*`` / ``replan_*`` time what the user gets (``reproduce``'s path: multi_start with
    sweep continuation and constraint repair; iSAM2 holding those factors, anchored); ``*_core_*`` the plain
    solver the earlier speed rounds timed (one LM from the fused seed; iSAM2 on the original factors, no anchors)."""
    from dbnimit import scenes
    from dbnimit.baselines import astar
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.nll import nll
    from dbnimit.inference.performance import time_batch, time_incremental, time_reproduce_batch
    from dbnimit.inference.reproduce_support import collision_free, constraints_met
    from dbnimit.scene import Scene

    show = scenes.column_scene(steps=T)
    skill = show.learn()
    problem = from_skill(skill, show.scene)
    chain = problem.kin.chain
    user = time_reproduce_batch(problem, repeats=repeats)
    core = time_batch(problem, repeats=repeats)
    moved = Scene(objects={"mug": scenes.PICK + np.array([0.05, 0.0, 0.0]), "target": scenes.PLACE},
                  obstacles=show.scene.obstacles, start_q=show.scene.start_q)
    moved_problem = from_skill(skill, moved)
    warm = time_reproduce_batch(moved_problem, init=user["q"], repeats=repeats)
    warm_core = time_batch(moved_problem, init=core["q"], repeats=repeats)
    row: dict[str, Any] = {"T": T}
    for prefix, fig in (("batch", user), ("batch_core", core), ("batch_warm", warm), ("batch_warm_core", warm_core)):
        row[f"{prefix}_ms_median"] = _r(fig["ms_median"])
        row[f"{prefix}_iterations"] = int(fig["iterations"])
        row[f"{prefix}_nll"] = _r(fig["nll"])
        row.update(_flags(prefix, fig))
        if "sweep_rounds" in fig:
            row[f"{prefix}_sweep_rounds"], row[f"{prefix}_repair_weight"] = fig["sweep_rounds"], _r(fig["repair_weight"])
    for prefix, is_core in (("isam2", False), ("isam2_core", True)):
        run, _ = time_incremental(problem, core=is_core)
        with_obstacle, replanned = time_incremental(problem, obstacle=replan_obstacle(), core=is_core)
        row.update(_isam2(prefix, run))
        row.update(_replan("replan" if not is_core else "replan_core", with_obstacle["replan"], with_obstacle))
        if not is_core and not with_obstacle["constraints_met"]:  # does a plan clear and within 3σ exist at all?
            from dbnimit.inference.performance import rest_exists

            row["replan_rest_exists"] = rest_exists(replanned, with_obstacle["replan"]["from_slice"], user["q"])
    if replan_cases > 0:
        row.update(replan_cases_row(problem, user["q"], replan_cases))
        row["ratio_replan_fast_over_batch"] = _r(row["replan_fast_first_clear_ms_median"] / user["ms_median"], 3)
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
        "ratio_astar_over_batch": _r(1e3 * a.seconds / user["ms_median"], 1),
        "ratio_astar_over_batch_core": _r(1e3 * a.seconds / core["ms_median"], 1),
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
    keys = ("batch_ms_median", "batch_core_ms_median", "isam2_ms_median", "isam2_core_ms_median", "greedy_ms_total",
            "astar_ms")
    out: dict[str, Any] = {"from_T": first["T"], "to_T": last["T"], "T_ratio": _r(last["T"] / first["T"], 2)}
    for k in keys:
        out[k] = _r(last[k] / first[k], 2) if first[k] > 0 else None
    return out


def ushape_row(steps: int = 100, methods: tuple[str, ...] = USHAPE_METHODS) -> dict[str, Any]:
    """Per method on the U-shape scene: success (constraints met, no collision in the sphere model
    at slices and midpoints, none in PyBullet either), the shared NLL and the checks behind it."""
    from dbnimit import reproduce, scenes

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
    return out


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
        row = horizon_row(T, args.repeats, args.replan_cases)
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
    result = {"benchmark": NAME, "format_version": 4,
              "scene": "column (Zora, 2 task constraints, 4 spheres); ushape (Zora, 3 boxes)",
              "repeats": args.repeats, "horizons": {str(r["T"]): r for r in rows}, "growth": grow,
              "ushape_steps": args.ushape_steps, "ushape": ushape}
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, result)
    return 0
