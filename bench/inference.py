"""``dbnimit bench inference``: batch LM, iSAM2, greedy and A* on the showcase scenes (Zora).

Per horizon T (default 50, 100, 200) on the column pick-and-place scene (2 task constraints,
4-sphere column, ``dbnimit.scenes.column_scene``): batch solve cold and warm (from the cold
optimum after the mug moved 5 cm), iSAM2 per-slice update while the plan is executed (median,
p99), replanning after a new sphere appears on the transport path a third into the run, greedy
per step and A* total — the solver timings are those of :mod:`dbnimit.inference.performance`
(``time_batch``, ``time_incremental``, ``time_replan``: the figures of docs/inference.md). On the U-shape scene every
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


def horizon_row(T: int, repeats: int) -> dict[str, Any]:
    """Timings (ms), NLLs and ratios of every method on the column scene learned with T time steps."""
    from dbnimit import scenes
    from dbnimit.baselines import astar
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.nll import nll
    from dbnimit.inference.performance import time_batch, time_incremental
    from dbnimit.inference.reproduce_support import collision_free, constraints_met
    from dbnimit.scene import Scene

    show = scenes.column_scene(steps=T)
    skill = show.learn()
    problem = from_skill(skill, show.scene)
    chain = problem.kin.chain
    cold = time_batch(problem, repeats=repeats)
    moved = Scene(objects={"mug": scenes.PICK + np.array([0.05, 0.0, 0.0]), "target": scenes.PLACE},
                  obstacles=show.scene.obstacles, start_q=show.scene.start_q)
    warm = time_batch(from_skill(skill, moved), init=cold["q"], repeats=repeats)
    incremental, _ = time_incremental(problem)
    replan = time_incremental(problem, obstacle=replan_obstacle())[0]["replan"]
    greedy_s, g = _greedy_seconds(skill, show.scene, chain, repeats)
    a = astar.plan(skill, show.scene, chain)
    astar_nll = nll(problem, a.q)
    return {
        "T": T,
        "batch_ms_median": _r(cold["ms_median"]),
        "batch_iterations": int(cold["iterations"]),
        "batch_nll": _r(cold["nll"]),
        "batch_collision_free": bool(cold["collision_free"]),
        "batch_warm_ms_median": _r(warm["ms_median"]),
        "batch_warm_iterations": int(warm["iterations"]),
        "batch_warm_collision_free": bool(warm["collision_free"]),
        "isam2_ms_median": _r(incremental["ms_median"]),
        "isam2_ms_p99": _r(incremental["ms_p99"]),
        "isam2_ms_max": _r(incremental["ms_max"]),
        "isam2_plan_and_load_ms": _r(incremental["plan_and_load_ms"]),
        "isam2_nll": _r(incremental["nll"]),
        "isam2_nll_over_batch": _r(incremental["nll_ratio"]),
        "isam2_collision_free": bool(incremental["collision_free"]),
        "replan_ms": _r(replan["ms"]),
        "replan_from_slice": int(replan["from_slice"]),
        "replan_affected_slices": int(replan["affected_slices"]),
        "replan_fell_back": bool(replan["fell_back"]),
        "replan_nll": _r(replan["nll"]),
        "replan_collision_free": bool(replan["collision_free"]),
        "greedy_ms_per_step": _r(1e3 * greedy_s / (T - 1)),
        "greedy_ms_total": _r(1e3 * greedy_s),
        "greedy_nll": _r(nll(problem, g.q)),
        "greedy_stuck": bool(g.stuck),
        "astar_ms": _r(1e3 * a.seconds),
        "astar_expanded_nodes": int(a.expanded_nodes),
        "astar_nodes_per_layer": int(a.nodes_per_layer),
        "astar_found": bool(a.found),
        "astar_nll": _r(astar_nll),
        "astar_collision_free": bool(collision_free(problem, a.q)),
        "astar_constraints_met": bool(constraints_met(problem, a.q)),
        "ratio_astar_over_batch": _r(1e3 * a.seconds / cold["ms_median"], 1),
        "ratio_greedy_total_over_batch": _r(1e3 * greedy_s / cold["ms_median"], 2),
        "batch_nll_le_astar": bool(cold["nll"] <= astar_nll),
    }


def growth(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Cost growth from the shortest to the longest horizon: time ratio per method next to the T ratio
    (linear growth = equal ratios)."""
    if len(rows) < 2:
        return {}
    first, last = rows[0], rows[-1]
    keys = ("batch_ms_median", "isam2_ms_median", "greedy_ms_total", "astar_ms")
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

    if any(T < 3 for T in args.horizons) or args.ushape_steps < 3 or args.repeats < 1:
        raise ConfigError("bench inference: --horizons and --ushape-steps expect integers >= 3, --repeats >= 1")
    rows = []
    for T in sorted(args.horizons):
        row = horizon_row(T, args.repeats)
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
    result = {"benchmark": NAME, "format_version": 2,
              "scene": "column (Zora, 2 task constraints, 4 spheres); ushape (Zora, 3 boxes)",
              "repeats": args.repeats, "horizons": {str(r["T"]): r for r in rows}, "growth": grow,
              "ushape_steps": args.ushape_steps, "ushape": ushape}
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, result)
    return 0
