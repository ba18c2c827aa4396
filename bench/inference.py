"""``dbnimit bench inference``: batch LM, iSAM2, greedy and A* on the showcase scenes (Zora).

Per horizon T (50, 100, 200) on the column pick-and-place scene (2 task constraints, 4-sphere
obstacle): batch solve cold and warm (after the mug moves 5 cm), iSAM2 per-slice update
(median, p99), replanning after a new obstacle, greedy per step and A* total; on the U-shape
scene, every method's success and NLL (the shared NLL of dbnimit.inference.nll). All times are
measured in this process; ratios are reported against the batch solve. Results: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

NAME = "inference"
HELP = "Batch LM vs iSAM2 vs greedy vs A* on the Zora showcase scenes (times, ratios, U-shape success)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", metavar="OUT", help="also write the results to this JSON file")
    parser.add_argument("--horizons", type=int, nargs="+", default=[50, 100, 200], help="time steps T")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions of each batch timing")


def _ms(seconds: float) -> float:
    return round(1e3 * seconds, 3)


def _time_batch(problem, init=None, repeats: int = 5) -> tuple[float, np.ndarray]:
    from dbnimit.inference.batch import BatchSolver

    solver, times, q = BatchSolver(), [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        q = solver.solve(problem, init).q
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), q


def _isam2_slices(problem) -> list[float]:
    from dbnimit.inference.incremental import IncrementalSolver

    solver = IncrementalSolver(problem)
    times = []
    while not solver.done:
        t0 = time.perf_counter()
        solver.step()
        times.append(time.perf_counter() - t0)
    return times, solver


def horizon_row(T: int, repeats: int) -> dict[str, Any]:
    """Timings of every method on the column scene learned with T time steps."""
    from dbnimit import robots, scenes
    from dbnimit.baselines import astar, greedy
    from dbnimit.inference.adapter import from_skill
    from dbnimit.scene import Scene, Sphere

    show = scenes.column_scene(steps=T)
    skill = show.learn()
    chain = robots.load("zora")
    problem = from_skill(skill, show.scene)
    batch_s, q_cold = _time_batch(problem, repeats=repeats)
    moved = Scene(objects={"mug": scenes.PICK + np.array([0.05, 0.0, 0.0]), "target": scenes.PLACE},
                  obstacles=show.scene.obstacles, start_q=show.scene.start_q)
    warm_s, _ = _time_batch(from_skill(skill, moved), init=q_cold, repeats=repeats)
    slices, solver = _isam2_slices(problem)
    t0 = time.perf_counter()
    solver.add_obstacle(Sphere(center=0.5 * (scenes.PICK + scenes.PLACE) + [0.0, -0.08, scenes.TRANSPORT_HEIGHT],
                               radius=0.04))
    solver.replan()
    replan_s = time.perf_counter() - t0
    g = greedy.plan(skill, show.scene, chain)
    a = astar.plan(skill, show.scene, chain)
    return {
        "T": T,
        "batch_ms_median": _ms(batch_s),
        "batch_warm_ms_median": _ms(warm_s),
        "isam2_ms_median": _ms(float(np.median(slices))),
        "isam2_ms_p99": _ms(float(np.percentile(slices, 99))),
        "replan_ms": _ms(replan_s),
        "greedy_ms_per_step": _ms(g.seconds / T),
        "greedy_ms_total": _ms(g.seconds),
        "astar_ms": _ms(a.seconds),
        "astar_expanded_nodes": a.expanded_nodes,
        "astar_found": a.found,
        "ratio_astar_over_batch": round(a.seconds / batch_s, 1),
        "ratio_greedy_total_over_batch": round(g.seconds / batch_s, 2),
    }


def ushape_row() -> dict[str, Any]:
    """Success (constraints met, collision free) and shared NLL of every method on the U-shape scene."""
    from dbnimit import reproduce, scenes

    show = scenes.u_shape_scene()
    skill = show.learn()
    out = {}
    for method in ("batch", "incremental", "greedy", "astar"):
        plan = reproduce(skill, show.scene, method=method)
        out[method] = {
            "success": bool(all(plan.success.values())),
            "checks": {k: bool(v) for k, v in plan.success.items()},
            "nll": round(float(plan.nll), 3),
            "min_clearance_m": round(float(plan.min_clearance), 4),
            "seconds": round(float(plan.seconds), 3),
        }
    return out


def run(args: argparse.Namespace) -> int:
    rows = []
    for T in args.horizons:
        row = horizon_row(T, args.repeats)
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    ushape = ushape_row()
    for method, r in ushape.items():
        print(f"ushape {method}: success={r['success']} nll={r['nll']} min_clearance={r['min_clearance_m']} "
              f"checks={r['checks']}")
    result = {"benchmark": NAME, "format_version": 1, "scene": "column (Zora, 2 task constraints, 4 spheres)",
              "horizons": {str(r["T"]): r for r in rows}, "ushape": ushape}
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, result)
    return 0
