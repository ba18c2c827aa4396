"""``dbnimit bench robots``: the three thesis tasks on other arms (robot profiles) over random new contexts.

Per task one skill is learned from the HAL demonstrator (ground truth, as ``dbnimit bench tasks``: the
skills are in task space and do not depend on the robot), then reproduced by ``--method`` on every robot
of ``--robots`` (profiles, docs/robots.md) in ``--contexts`` random contexts not seen in the
demonstrations (the same contexts as ``bench tasks``: seed + 100) and executed in PyBullet on that robot,
with the task's success measured in the simulator (:mod:`dbnimit.execution.success`). Prints a Markdown
table: successes, the median of the task's metric, collision-free plans, constraints met among the
successes, the failures' first missed criterion, and the seconds per reproduction and per simulation.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

NAME = "robots"
HELP = "Success rates of the three thesis tasks on other robot profiles (panda, xarm6) over random new contexts."

TASK_NAMES = ("pick_and_place", "pouring", "whiteboard")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robots", default="panda,xarm6", help="comma-separated robot profiles (default: %(default)s)")
    parser.add_argument("--contexts", type=int, default=20, help="random contexts per task (default: %(default)s)")
    parser.add_argument("--method", default="batch", help="inference method (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of demonstrations and contexts (default: %(default)s)")
    parser.add_argument("--only", default=None, help="comma-separated tasks to run (default: all three)")
    parser.add_argument("--variants", action="store_true",
                        help="also the task files' variants (column, U-shape, forbidden patch) in every context")
    parser.add_argument("--json", metavar="OUT", help="also write the rows and the verdict's confusion to this JSON file")
    from dbnimit.bench.tasks import add_factor_argument

    add_factor_argument(parser)


def evaluate_robot(skill, task_name: str, robot: str, contexts: list, method: str = "batch") -> dict:
    """Reproduce ``skill`` on ``robot`` in every context and execute it; the table row's numbers."""
    from dbnimit import pipeline
    from dbnimit.bench.tasks import failure_reason
    from dbnimit.execution.contexts import task_of

    metric = task_of(task_name).success.metric
    from dbnimit.bench._verdict import confusion
    from dbnimit.reproduction import verdict

    outcomes, free, met, plan_s, sim_s, runs = [], 0, 0, [], [], []
    reasons: dict[str, int] = {}
    from dbnimit.errors import DbnimitError

    for context in contexts:
        started = time.perf_counter()
        try:
            plan = pipeline.reproduce_stage(skill, context, method, progress=False, robot=robot)
        except DbnimitError as exc:      # e.g. a variant's obstacle around this robot's home: a failed run
            reason = f"refused: {str(exc).split(':')[0]}"
            reasons[reason] = reasons.get(reason, 0) + 1
            runs.append({"verdict": False, "success": False})
            continue
        plan_s.append(time.perf_counter() - started)
        started = time.perf_counter()
        _, outcome = pipeline.simulate_stage(plan, context, video=False, progress=False, robot=robot)
        sim_s.append(time.perf_counter() - started)
        outcomes.append(outcome)
        free += bool(plan.success["collision_free"])
        met += bool(plan.success["constraints_met"])
        runs.append({"verdict": verdict(plan), "success": bool(outcome.success),
                     "converged": bool(plan.success.get("converged", True))})
        if not outcome.success:
            reason = failure_reason(outcome)
            reasons[reason] = reasons.get(reason, 0) + 1
    values = [o.metrics.get(metric) for o in outcomes if o.metrics.get(metric) is not None]
    return {"metric_name": metric, "successes": sum(o.success for o in outcomes), "runs": len(contexts), "collision_free": free,
            "constraints_met": met, "metric": float(np.median(values)) if values else None, "failures": reasons,
            "plan_seconds": float(np.median(plan_s)) if plan_s else float("nan"),
            "sim_seconds": float(np.median(sim_s)) if sim_s else float("nan"),
            "converged": sum(r.get("converged", False) for r in runs), **confusion(runs)}


def run(args: argparse.Namespace) -> int:
    from dbnimit.bench.tasks import _skill, check_factors, factors_note
    from dbnimit.errors import ConfigError
    from dbnimit.execution import sample_contexts
    from dbnimit.execution.contexts import variants
    from dbnimit.bench._verdict import CONFUSION_HEADER, confusion_cells, total
    from dbnimit.robots import profile_names

    check_factors(args.factor)
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    unknown = [r for r in robots if r not in profile_names()]
    if unknown:
        raise ConfigError(f"--robots: {unknown[0]!r}: expected robot profiles among {', '.join(profile_names())}")
    tasks = TASK_NAMES if args.only is None else tuple(t for t in TASK_NAMES if t in args.only.split(","))
    lines = [f"Contexts per task: {args.contexts} (seed {args.seed + 100}), method {args.method}, skills from "
             f"ground-truth HAL demonstrations (seed {args.seed})"
             + factors_note(args.factor), "",
             "| task (variant) | robot | success | median metric | plan collision-free | constraints met | converged | "
             f"{CONFUSION_HEADER} | failures | reproduce s | simulate s |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for name in tasks:
        skill = _skill(name, args.seed, perceived=False, factors=tuple(args.factor))
        free = sample_contexts(name, args.contexts, seed=args.seed + 100)
        groups: dict[str, list] = {name: free}
        for c in free if args.variants else []:
            for label, variant in variants(c):
                groups.setdefault(label, []).append(variant)
        for (label, contexts), robot in ((g, r) for g in groups.items() for r in robots):
            r = evaluate_robot(skill, name, robot, contexts, args.method)
            metric = "—" if r["metric"] is None else f"{r['metric_name']} {r['metric']:.3f}"
            failures = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items(), key=lambda x: -x[1])) or "—"
            lines.append(f"| {label} | {robot} | {r['successes']}/{r['runs']} | {metric} | {r['collision_free']}/{r['runs']} | "
                         f"{r['constraints_met']}/{r['runs']} | {r['converged']}/{r['runs']} | "
                         f"{' | '.join(confusion_cells(r))} | {failures} | "
                         f"{r['plan_seconds']:.2f} | {r['sim_seconds']:.2f} |")
            rows.append({"task": name, "variant": label, "robot": robot, **r})
            print(lines[-1], flush=True)
    overall = total(rows)
    lines.append(f"| **all runs** | | {sum(r['successes'] for r in rows)}/{sum(r['runs'] for r in rows)} | | | | | "
                 f"{' | '.join(confusion_cells(overall))} | | | |")
    print("\n".join(lines))
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, {"benchmark": NAME, "format_version": 1, "contexts": args.contexts, "seed": args.seed,
                               "method": args.method, "results": rows, "verdict": {"total": overall}})
    return 0
