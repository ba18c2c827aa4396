"""``dbnimit bench robots``: the three thesis tasks on every arm (robot profiles), free and with obstacles.

Per task one skill is learned from the HAL demonstrator (ground truth, as ``dbnimit bench tasks``: the skills are
in task space and do not depend on the robot), then reproduced by ``--method`` on every robot of ``--robots``
(profiles, docs/robots.md) in ``--contexts`` random contexts not seen in the demonstrations (the same contexts as
``bench tasks``: seed + 100) and executed in PyBullet on that robot, with the task's success measured in the
simulator (:mod:`dbnimit.execution.success`). With ``--variants`` each context also runs in every variant of the
task file (column, U-shape, forbidden patch, shelf: placed for that robot, :mod:`dbnimit.execution.obstacle_layouts`)
and with one and two random spheres near that robot's own free plan (:mod:`dbnimit.bench._path_spheres`, as
``bench inference --tasks`` draws them). A scene the checks refuse (:func:`dbnimit.checks.check_room_for_the_task`)
counts as a failed run.

One table, a row per task, variant and robot: successes; the plan's verdict against the simulator
(:mod:`dbnimit.bench._verdict`: ✓✓ / ✓✗ / ✗✓ / ✗✗); the median over runs of each run's largest tool deviation
from the plan in execution (``Execution.tool_deviation``); the median solve time (``plan.seconds``); the
failures' first missed criterion; the runs whose plan the model calls collision-free that touched an obstacle in
execution (the robot or the object it holds: ``Execution.collisions``); the largest joint lag behind the plan (``Execution.joint_lag``) and the executed
duration over the same context's free run (median / worst: issue 20 asks ≤ 1.5 / ≤ 2). ``--json`` writes the rows
and each run.
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Iterator

import numpy as np

NAME = "robots"
HELP = "The three thesis tasks on every robot profile (zora, panda, xarm6), free and with obstacle variants and spheres."

TASK_NAMES = ("pick_and_place", "pouring", "whiteboard")
SPHERES = {"one sphere": 1, "two spheres": 2}
"""The random-sphere variants (label -> number of spheres)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robots", default="zora,panda,xarm6", help="comma-separated robot profiles (default: %(default)s)")
    parser.add_argument("--contexts", type=int, default=20, help="random contexts per task (default: %(default)s)")
    parser.add_argument("--method", default="batch", help="inference method (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of demonstrations and contexts (default: %(default)s)")
    parser.add_argument("--only", default=None, help="comma-separated tasks to run (default: all three)")
    parser.add_argument("--variants", action="store_true",
                        help="also the task files' variants (column, U-shape, forbidden patch, shelf) and one / two "
                             "random spheres near each robot's free plan, in every context")
    parser.add_argument("--select", default=None, metavar="LABELS",
                        help="with --variants: only the variants whose label contains one of these comma-separated "
                             "words (e.g. 'sphere,U-shape'; the free rows always run)")
    parser.add_argument("--json", metavar="OUT", help="also write the rows and the verdict's confusion to this JSON file")
    from dbnimit.bench.tasks import add_factor_argument

    add_factor_argument(parser)


def run_once(skill, context, robot: str, method: str = "batch") -> tuple[dict[str, Any], Any]:
    """One reproduction on ``robot`` in ``context`` and its execution: the run's record and the plan (None when
    the scene was refused: a failed run)."""
    from dbnimit import pipeline
    from dbnimit.bench.tasks import failure_reason
    from dbnimit.errors import DbnimitError
    from dbnimit.reproduction import verdict

    try:
        plan = pipeline.reproduce_stage(skill, context, method, progress=False, robot=robot)
    except DbnimitError as exc:      # e.g. an obstacle over the place or around this robot's start: refused
        return {"verdict": False, "success": False, "refused": str(exc),
                "failure": f"refused: {str(exc).split(': ')[1] if ': ' in str(exc) else str(exc)}"}, None
    started = time.perf_counter()
    execution, outcome = pipeline.simulate_stage(plan, context, video=False, progress=False, robot=robot)
    deviation = execution.tool_deviation
    deviation = float(np.nanmax(deviation)) if deviation is not None and np.any(np.isfinite(deviation)) else None
    lag = execution.joint_lag
    lag = float(np.nanmax(lag)) if lag is not None and np.any(np.isfinite(lag)) else None
    passed = np.asarray(execution.slice_times if execution.slice_times is not None else [], float)
    duration = float(np.nanmax(passed) - passed[0]) if passed.size and np.isfinite(passed[0]) else None
    metric = context.spec.success.metric
    return {"verdict": verdict(plan), "success": bool(outcome.success), "solve_s": float(plan.seconds),
            "simulate_s": time.perf_counter() - started, "collision_free": bool(plan.success["collision_free"]),
            "converged": bool(plan.success.get("converged", True)),
            "constraints_met": bool(plan.success["constraints_met"]), "worst_violation": plan.extras.get("worst_violation"),
            "tool_deviation_max_m": deviation, "joint_lag_max_rad": lag, "duration_s": duration,
            "contacts": [list(c) for c in execution.collisions],
            "metric": outcome.metrics.get(metric), "failure": None if outcome.success else failure_reason(outcome)}, plan


def summarise(task: str, variant: str, robot: str, runs: list[dict[str, Any]],
              free: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The table row of a task, variant and robot's runs: successes, the verdict's confusion, medians; with the
    same contexts' ``free`` runs (in the same order), each executed run's duration over its free run's."""
    from dbnimit.bench._verdict import confusion

    def median(key: str) -> float | None:
        values = [r[key] for r in runs if r.get(key) is not None]
        return float(np.median(values)) if values else None

    failures: dict[str, int] = {}
    for r in runs:
        if r.get("failure"):
            failures[r["failure"]] = failures.get(r["failure"], 0) + 1
    ratios = [r["duration_s"] / f["duration_s"] for r, f in zip(runs, free or [])
              if r.get("duration_s") and f.get("duration_s")]
    return {"task": task, "variant": variant, "robot": robot, "runs": len(runs),
            "successes": sum(r["success"] for r in runs), "refused": sum("refused" in r for r in runs),
            "tool_deviation_median_m": median("tool_deviation_max_m"), "solve_s_median": median("solve_s"),
            "metric_median": median("metric"), "joint_lag_max_rad": max((r["joint_lag_max_rad"] for r in runs
                                                                         if r.get("joint_lag_max_rad") is not None),
                                                                        default=None),
            "contacts_on_clear_plans": sum(bool(r.get("contacts")) for r in runs if r.get("collision_free")),
            "duration_ratio_median": float(np.median(ratios)) if ratios else None,
            "duration_ratio_max": float(np.max(ratios)) if ratios else None,
            "failures": failures, **confusion(runs), "items": runs}


def sphere_contexts(skill, contexts: list, free_plans: list, robot: str, count: int) -> list:
    """The contexts with ``count`` spheres drawn near ``robot``'s free plan in each (None where the free run was
    refused or no sphere could be drawn: the draw's SceneError is the run's refusal)."""
    from dbnimit.bench._path_spheres import path_spheres
    from dbnimit.errors import SceneError
    from dbnimit.inference.adapter import from_skill, settings_for

    out = []
    for context, plan in zip(contexts, free_plans):
        if plan is None:
            out.append(None)
            continue
        problem = from_skill(skill, context.scene(robot=robot), robot=robot, settings=settings_for(skill, None))
        try:
            out.append(context.with_obstacles(path_spheres(problem, context, plan, count),
                                              "one sphere" if count == 1 else f"{count} spheres"))
        except SceneError as exc:
            out.append(exc)
    return out


def evaluate(skill, task: str, robot: str, contexts: list, variants: bool, select: list[str] | None,
             method: str) -> Iterator[dict[str, Any]]:
    """The rows of one task on one robot, each as soon as its runs are done: free, then (``variants``) every file
    variant and the sphere variants."""
    from dbnimit.execution.contexts import variants as file_variants

    free_runs, free_plans = [], []
    for context in contexts:
        run, plan = run_once(skill, context, robot, method)
        free_runs.append(run)
        free_plans.append(plan)
    yield summarise(task, "free", robot, free_runs)
    if not variants:
        return
    groups: dict[str, list] = {}
    for i, context in enumerate(contexts):
        for label, variant in file_variants(context, robot=robot):
            groups.setdefault(label.replace(f"{task} + ", ""), [None] * len(contexts))[i] = variant
    for label, count in SPHERES.items():
        if select is None or any(w in label for w in select):
            groups[label] = sphere_contexts(skill, contexts, free_plans, robot, count)
    for label, scenes in groups.items():
        if select is not None and not any(w in label for w in select):
            continue
        runs, free = [], []
        for scene, free_run in zip(scenes, free_runs):
            if scene is None and label not in SPHERES:
                continue                  # this context has no such file variant
            free.append(free_run)
            if scene is None or isinstance(scene, Exception):
                why = "the free run was refused" if scene is None else str(scene)
                runs.append({"verdict": False, "success": False, "refused": why, "failure": "refused: no scene"})
                continue
            runs.append(run_once(skill, scene, robot, method)[0])
        yield summarise(task, label, robot, runs, free)


def _cell(x: float | None, scale: float, fmt: str) -> str:
    return "—" if x is None else format(x * scale, fmt)


def table_line(r: dict[str, Any]) -> str:
    """One Markdown row of :func:`table`."""
    from dbnimit.bench._verdict import confusion_cells

    failures = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items(), key=lambda x: -x[1])) or "—"
    return (f"| {r['task']} | {r['variant']} | {r['robot']} | {r['successes']}/{r['runs']} | "
            f"{' | '.join(confusion_cells(r))} | {r.get('contacts_on_clear_plans', 0)} | "
            f"{_cell(r['tool_deviation_median_m'], 1e3, '.1f')} | "
            f"{_cell(r.get('joint_lag_max_rad'), 1.0, '.3f')} | {_cell(r.get('duration_ratio_median'), 1.0, '.2f')} / "
            f"{_cell(r.get('duration_ratio_max'), 1.0, '.2f')} | {_cell(r['solve_s_median'], 1.0, '.2f')} | {failures} |")


TABLE_HEAD = ("| task | variant | robot | success | ✓✓ | ✓✗ | ✗✓ | ✗✗ | contacts on clear plans | "
              "tool deviation mm (median of max) | joint lag rad (max) | duration ÷ free (median / max) | "
              "solve s (median) | failures |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def run(args: argparse.Namespace) -> int:
    from dbnimit.bench._verdict import confusion_cells, total
    from dbnimit.bench.tasks import _skill, check_factors, factors_note
    from dbnimit.errors import ConfigError
    from dbnimit.execution import sample_contexts
    from dbnimit.robots import profile_names

    check_factors(args.factor)
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    unknown = [r for r in robots if r not in profile_names()]
    if unknown:
        raise ConfigError(f"--robots: {unknown[0]!r}: expected robot profiles among {', '.join(profile_names())}")
    if args.contexts < 1:
        raise ConfigError(f"--contexts: expected an integer >= 1, got {args.contexts}")
    tasks = TASK_NAMES if args.only is None else tuple(t for t in TASK_NAMES if t in args.only.split(","))
    select = None if args.select is None else [w.strip() for w in args.select.split(",") if w.strip()]
    print(f"Contexts per task: {args.contexts} (seed {args.seed + 100}), method {args.method}, skills from "
          f"ground-truth HAL demonstrations (seed {args.seed})" + factors_note(args.factor) + "\n\n" + TABLE_HEAD,
          flush=True)
    rows = []
    for name in tasks:
        skill = _skill(name, args.seed, perceived=False, factors=tuple(args.factor))
        contexts = sample_contexts(name, args.contexts, seed=args.seed + 100)
        for robot in robots:
            for row in evaluate(skill, name, robot, contexts, args.variants, select, args.method):
                rows.append(row)
                print(table_line(row), flush=True)
    overall = total(rows)
    print(f"| **all runs** | | | {sum(r['successes'] for r in rows)}/{sum(r['runs'] for r in rows)} | "
          f"{' | '.join(confusion_cells(overall))} | {sum(r['contacts_on_clear_plans'] for r in rows)} | | | | | |")
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, {"benchmark": NAME, "format_version": 2, "contexts": args.contexts, "seed": args.seed,
                               "method": args.method, "robots": robots, "results": rows, "verdict": {"total": overall}})
    return 0
