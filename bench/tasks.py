"""``dbnimit bench tasks``: the shipped tasks with a simulated scene (the three thesis tasks) over random new contexts.

Per task one skill is learned from the task file's demonstrator (ground truth by default, ``--perceived``
for rendered + perceived demonstrations), then reproduced by ``--method`` and executed in
PyBullet in ``--contexts`` random contexts not seen in the demonstrations, with the task's success
measured in the simulator (:mod:`dbnimit.execution.success`). Variants are the task files'
``variants``: pick-and-place around the column (fig 6.7) and through the U-shape (fig 6.10), the
whiteboard with a forbidden patch (fig 6.17). Finally pick-and-place reproduced on HAL with and without joint constraints
(figs 6.4/6.5): the joint-space deviation from the demonstrations' mean. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

NAME = "tasks"
HELP = "Success rates of the three thesis tasks on Zora over random new contexts (and HAL joint constraints)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--contexts", type=int, default=20, help="random contexts per variant (default: %(default)s)")
    parser.add_argument("--method", default="batch", help="inference method (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of demonstrations and contexts (default: %(default)s)")
    parser.add_argument("--perceived", action="store_true", help="learn from rendered + perceived demonstrations")
    parser.add_argument("--no-obstacles", action="store_true",
                        help="only the tasks in free contexts (no column, U-shape or forbidden patch variants)")
    parser.add_argument("--only", default=None, help="comma-separated variants to run (e.g. pick_and_place,whiteboard)")
    parser.add_argument("--variants", default=None,
                        help="comma-separated words: only the variants whose label contains one of them, "
                             "case-insensitive (e.g. u-shape,patch,column); skips the HAL study")


def _skill(task_name: str, seed: int, perceived: bool):
    from dbnimit import pipeline
    from dbnimit.task import Task
    from dbnimit import tasks

    task = Task.load(tasks.path(task_name))
    runs = pipeline.demonstrate_stage(task, task.demonstrator.demos, seed, progress=False)
    if perceived:
        pipeline.render_stage(runs, progress=False)
        demos, _ = pipeline.perceive_stage(runs, progress=False)
    else:
        demos = [r.truth for r in runs]
    return pipeline.skill_from(task, task_name, demos, progress=False)


def _variants(contexts: list, name: str, obstacles: bool = True):
    """(label, context) pairs: the free contexts, then (with ``obstacles``) each of them in every variant of the
    task file (:func:`dbnimit.execution.contexts.variants`), context by context."""
    from dbnimit.execution.contexts import variants

    out = [(name, c) for c in contexts]
    if obstacles:
        for c in contexts:
            out += variants(c)
    return out


def failure_reason(outcome) -> str:
    """The first predicate a failed run missed, as the task file lists them (for the table's failures column)."""
    return outcome.failed[0] if outcome.failed else "—"


def _hal_joint_study(seed: int) -> list[str]:
    """Pick-and-place reproduced on HAL with and without joint constraints (thesis figs 6.4/6.5)."""
    from dataclasses import replace

    from dbnimit import pipeline
    from dbnimit.reproduction import reproduce
    from dbnimit.scene import Scene
    from dbnimit.task import Task
    from dbnimit import tasks
    from dbnimit.demonstrator import default_context

    runs = pipeline.demonstrate_stage("pick_and_place", 8, seed, progress=False)
    demos = [r.truth for r in runs]          # HAL's own hand: no retargeting
    base = Task.load(tasks.path("pick_and_place"))
    nominal = default_context("pick_and_place")
    scene = Scene(objects={"object": nominal["object_start"], "target": nominal["target"]})
    rows = []
    for joints in (True, False):
        task = replace(base, robot="hal", joint_constraints=joints)
        skill = pipeline.learn_stage(task, pipeline.align_stage(task, demos, progress=False), progress=False)
        mean_q = np.mean(np.stack([d.resample(d.t[0] + skill.time * d.duration).joints for d in demos]), axis=0)
        plan = reproduce(skill, scene, method="batch")
        dev = np.degrees(np.sqrt(np.mean(((plan.q - mean_q + np.pi) % (2 * np.pi) - np.pi) ** 2, axis=0)))
        rows.append(f"| HAL, joint constraints {'on' if joints else 'off'} | {np.mean(dev):.1f} | "
                    f"{' / '.join(f'{v:.0f}' for v in dev)} | {plan.success['constraints_met']} |")
    return rows


def run(args: argparse.Namespace) -> int:
    from dbnimit import pipeline
    from dbnimit.execution import sample_contexts

    only = None if args.only is None else set(args.only.split(","))
    words = None if args.variants is None else [w.strip().lower() for w in args.variants.split(",") if w.strip()]
    lines = [f"Contexts per variant: {args.contexts} (seed {args.seed}), method {args.method}, demonstrations: "
             f"{'rendered + perceived' if args.perceived else 'ground truth'} (HAL demonstrator).", "",
             "| variant | success | rate | median metric | plan collision-free | constraints met (of the successes) | "
             "failures | sim seconds per run |",
             "|---|---|---|---|---|---|---|---|"]
    from dbnimit.execution.contexts import simulated_tasks, task_of

    for name in simulated_tasks():
        if only and name not in only:
            continue
        metric = task_of(name).success.metric
        skill = _skill(name, args.seed, args.perceived)
        results: dict[str, list] = {}
        for label, context in _variants(sample_contexts(name, args.contexts, seed=args.seed + 100), name,
                                        obstacles=not args.no_obstacles):
            if words and not any(w in label.lower() for w in words):
                continue
            plan = pipeline.reproduce_stage(skill, context, args.method, progress=False)
            started = time.perf_counter()
            _, outcome = pipeline.simulate_stage(plan, context, video=False, progress=False)
            results.setdefault(label, []).append((outcome, plan.success["collision_free"], time.perf_counter() - started,
                                                  plan.success["constraints_met"]))
        for label, rows in results.items():
            ok = sum(o.success for o, _, _, _ in rows)
            values = [o.metrics.get(metric) for o, _, _, _ in rows if o.metrics.get(metric) is not None]
            shown = f"{metric} {np.median(values):.3f}" if values else "—"
            free = sum(c for _, c, _, _ in rows)
            met = sum(m for o, _, _, m in rows if o.success)
            reasons: dict[str, int] = {}
            for o, _, _, _ in rows:
                if not o.success:
                    r = failure_reason(o)
                    reasons[r] = reasons.get(r, 0) + 1
            failures = ", ".join(f"{r} {n}" for r, n in sorted(reasons.items(), key=lambda x: -x[1])) or "—"
            lines.append(f"| {label} | {ok}/{len(rows)} | {ok / len(rows):.0%} | {shown} | {free}/{len(rows)} | "
                         f"{met}/{ok} | {failures} | {np.median([s for _, _, s, _ in rows]):.1f} |")
            print(lines[-1], flush=True)
    if not words and ((not only and not args.no_obstacles) or (only and "hal" in only)):
        lines += ["", "| reproduction | joint RMS deviation from the demos' mean (deg) | per joint | constraints met |",
                  "|---|---|---|---|"]
        lines += _hal_joint_study(args.seed)
    print("\n".join(lines))
    return 0
