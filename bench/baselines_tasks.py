"""``dbnimit bench baselines-tasks``: the thesis baselines (greedy §5.4.1–5.4.2, A* §5.4.3) on the three thesis tasks,
run in the simulator: success, and whether the arm touched the table.

Per task (pick_and_place, pouring, whiteboard) one skill is learned from the HAL demonstrator's ground truth (as
``dbnimit bench tasks`` learns it, seed ``--seed``), reproduced by each of ``--methods`` in ``--contexts`` contexts
(``sample_contexts(task, N, seed + 100)``, the contexts ``dbnimit bench tasks`` draws), free or with the obstacle
variants of ``dbnimit bench inference --tasks`` (``--variants``: column and U-shape on pick-and-place, one sphere near
the batch plan's path on every task; :func:`bench.inference_tasks._obstacle_context`), and executed in PyBullet
(``pipeline.simulate_stage``, video off). Per method and task: success in the simulator, the runs in which the arm
came within 0 of the table (``Execution.body_distance["table"]``: PyBullet's closest points of every robot link to the
table, the quantity behind the ``no_contact: table`` predicate) and the deepest such contact, the plans the shared
judge calls collision-free (its sweep check holds the table with the exemptions at the grasp and the release), and
the solve time median, with its ratio to the batch plan's median in the same process when ``batch`` is one of the
methods. The cost of seeing the table, per task on its first context: ``greedy.plan`` and ``astar.plan`` with the
supports and without (``supports=False``), alternately ``--repeats`` times in this process, as the ratio of the
medians. Results: docs/benchmarks.md ("Baselines on the real tasks").
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

NAME = "baselines-tasks"
HELP = "Greedy and A* (the thesis baselines) on the three thesis tasks in the simulator: success, table contacts."

TASKS = ("pick_and_place", "pouring", "whiteboard")
METHODS = ("greedy", "astar", "batch")
VARIANTS = ("free", "column", "u-shape", "one-sphere", "two-spheres")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--contexts", type=int, default=5, help="contexts per task (default: %(default)s)")
    parser.add_argument("--tasks", default=",".join(TASKS), help="comma-separated tasks (default: %(default)s)")
    parser.add_argument("--methods", default=",".join(METHODS),
                        help="comma-separated methods among greedy, astar, batch (default: %(default)s)")
    parser.add_argument("--variants", default="free",
                        help=f"comma-separated scene variants among {', '.join(VARIANTS)} (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="timed plans with and without the table per baseline and task (0: none; default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the demonstrations; contexts use seed + 100")
    parser.add_argument("--json", default=None, help="write the records as JSON here")


def _names(text: str, known: tuple[str, ...], option: str) -> tuple[str, ...]:
    from dbnimit.errors import ConfigError

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in known]
    if not names or unknown:
        raise ConfigError(f"{option}: expected names among {', '.join(known)}, got {text!r}")
    return names


def table_gap(execution) -> float:
    """Least distance (m) between the robot and the table over an execution (negative: penetration); +inf when the
    task has no table or the robot never came within the logger's 0.3 m."""
    d = np.asarray(execution.body_distance.get("table", np.array([np.inf])), float)
    return float(np.min(d)) if d.size else float("inf")


ONLY = {"column": ("pick_and_place",), "u-shape": ("pick_and_place",)}
"""Variants that exist for some tasks only (as in ``bench inference --tasks``)."""


def variant_contexts(skill, contexts: list, variant: str, free_plans: dict[int, Any]) -> list:
    """``contexts`` with the obstacles of ``variant`` (the sphere variants drawn near each context's batch plan,
    kept in ``free_plans`` by context index for the next variant), or the SceneError of a draw that found no room
    (:func:`bench.inference_tasks._drawn_context`: the run counts as refused)."""
    from dbnimit import pipeline
    from dbnimit.bench.inference_tasks import _drawn_context
    from dbnimit.inference.adapter import from_skill, settings_for

    if variant == "free":
        return list(contexts)
    out = []
    for k, c in enumerate(contexts):
        problem = from_skill(skill, c.scene(), settings=settings_for(skill, None))
        if "sphere" in variant and k not in free_plans:
            free_plans[k] = pipeline.reproduce_stage(skill, c, "batch", progress=False)
        out.append(_drawn_context(variant, c, problem, free_plans.get(k)))
    return out


def run_item(skill, context, method: str, seed: int | None = None) -> dict[str, Any]:
    """One reproduction by ``method`` in ``context`` and its execution: the record of :func:`run` (``context`` a
    SceneError: the scene could not be drawn, a refused run of the context of ``seed``)."""
    from dbnimit import pipeline
    from dbnimit.errors import SceneError

    if isinstance(context, SceneError):
        return {"context_seed": seed, "error": str(context), "success": False}
    try:
        plan = pipeline.reproduce_stage(skill, context, method, progress=False)
    except SceneError as exc:
        return {"context_seed": context.seed, "error": str(exc), "success": False}
    execution, outcome = pipeline.simulate_stage(plan, context, video=False, progress=False)
    gap = table_gap(execution)
    return {"context_seed": context.seed, "success": bool(outcome.success), "failed": list(outcome.failed),
            "collision_free": bool(plan.success.get("collision_free", True)),
            "constraints_met": bool(plan.success.get("constraints_met", True)),
            "solve_s": float(plan.seconds), "table_gap_m": gap if np.isfinite(gap) else None,
            "table_contact": bool(gap <= 0.0),
            "obstacle_contacts": [list(c) for c in outcome.metrics.get("collisions", [])]}


def summarise(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts over one task and method's records (errors count as failures)."""
    gaps = [i["table_gap_m"] for i in items if i.get("table_gap_m") is not None]
    times = [i["solve_s"] for i in items if "solve_s" in i]
    contact = [i for i in items if i.get("table_contact")]
    return {"contexts": len(items), "successes": sum(i["success"] for i in items),
            "table_contacts": len(contact),
            "deepest_table_contact_mm": round(-1e3 * min(i["table_gap_m"] for i in contact), 1) if contact else None,
            "table_contacts_judged_collision_free": sum(i.get("collision_free", False) for i in contact),
            "collision_free": sum(i.get("collision_free", False) for i in items),
            "least_table_gap_mm": round(1e3 * min(gaps), 1) if gaps else None,
            "solve_s_median": round(float(np.median(times)), 3) if times else None,
            "errors": sum(1 for i in items if "error" in i)}


def table_cost(skill, context, repeats: int) -> dict[str, Any]:
    """Median seconds of ``greedy.plan`` / ``astar.plan`` in ``context`` with the table and without, timed alternately
    ``repeats`` times after one untimed pair, and their ratio."""
    import time

    from dbnimit import robots
    from dbnimit.baselines import astar, greedy

    chain = robots.load(skill.task.robot)
    scene = context.scene()
    out: dict[str, Any] = {}
    for name, module, settings in (("greedy", greedy, greedy.GreedySettings), ("astar", astar, astar.AStarSettings)):
        times: dict[bool, list[float]] = {True: [], False: []}
        for k in range(repeats + 1):
            for on in (True, False):
                started = time.perf_counter()
                module.plan(skill, scene, chain, settings(supports=on))
                if k:
                    times[on].append(time.perf_counter() - started)
        with_table, without = float(np.median(times[True])), float(np.median(times[False]))
        out[name] = {"with_table_s": round(with_table, 4), "without_s": round(without, 4),
                     "ratio": round(with_table / without, 2)}
    return out


def run(args: argparse.Namespace) -> int:
    from dbnimit.errors import ConfigError
    from dbnimit.execution import sample_contexts
    from dbnimit.fileio import write_json
    from dbnimit.sweep.study import task_skill

    tasks = _names(args.tasks, TASKS, "--tasks")
    methods = _names(args.methods, METHODS, "--methods")
    variants = _names(args.variants, VARIANTS, "--variants")
    if not 1 <= args.contexts <= 100:
        raise ConfigError(f"--contexts: expected a number of contexts in [1, 100], got {args.contexts}")
    results: dict[str, Any] = {}
    for task in tasks:
        skill = task_skill(task, args.seed, False)
        contexts = sample_contexts(task, args.contexts, seed=args.seed + 100)
        free_plans: dict[int, Any] = {}
        for variant in [v for v in variants if task in ONLY.get(v, TASKS)]:
            scenes = variant_contexts(skill, contexts, variant, free_plans)
            rows = {}
            for method in methods:
                items = [run_item(skill, s, method, c.seed) for s, c in zip(scenes, contexts)]
                rows[method] = s = {**summarise(items), "items": items}
                print(f"{task} {variant} {method}: {s['successes']}/{s['contexts']} succeed, table touched in "
                      f"{s['table_contacts']} (deepest {s['deepest_table_contact_mm']} mm, "
                      f"{s['table_contacts_judged_collision_free']} of them judged collision-free), least gap "
                      f"{s['least_table_gap_mm']} mm, solve median {s['solve_s_median']} s", flush=True)
            if "batch" in rows and rows["batch"]["solve_s_median"]:
                for s in rows.values():
                    if s["solve_s_median"] is not None:
                        s["time_ratio_to_batch"] = round(s["solve_s_median"] / rows["batch"]["solve_s_median"], 2)
            results[f"{task}/{variant}"] = rows
        if args.repeats > 0:
            cost = table_cost(skill, contexts[0], args.repeats)
            results[f"{task}/table_cost"] = cost
            print(f"{task}: the table's cost, context {contexts[0].seed}: " + "; ".join(
                f"{m} {c['with_table_s']} s with, {c['without_s']} s without ({c['ratio']}x)" for m, c in cost.items()),
                flush=True)
    out = {"benchmark": NAME, "format_version": 1, "seed": args.seed, "contexts_seed": args.seed + 100,
           "contexts": args.contexts, "methods": list(methods), "variants": list(variants), "results": results}
    print("task/variant | method | success | table touched (judged clear) | deepest mm | solve s median | "
          "ratio to batch")
    for key, rows in results.items():
        if key.endswith("/table_cost"):
            continue
        for method, s in rows.items():
            print(f"{key} | {method} | {s['successes']}/{s['contexts']} | {s['table_contacts']} "
                  f"({s['table_contacts_judged_collision_free']}) | {s['deepest_table_contact_mm']} | "
                  f"{s['solve_s_median']} | {s.get('time_ratio_to_batch')}")
    if args.json:
        write_json(args.json, out)
    return 0
