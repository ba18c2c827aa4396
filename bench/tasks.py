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
from pathlib import Path

import numpy as np

from dbnimit.sweep.study import labelled_contexts as _variants, task_skill as _skill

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
    parser.add_argument("--json", type=Path, default=None,
                        help="write the per-context records here (JSON, 'results' in a fixed order)")
    parser.add_argument("--journal", type=Path, default=None,
                        help="stream each finished context's record to this JSON-lines file; run again with the same "
                             "file to resume an interrupted benchmark (docs/sweeps.md)")
    from dbnimit.sweep import add_parallel_arguments

    add_factor_argument(parser)
    add_parallel_arguments(parser)


def add_factor_argument(parser: argparse.ArgumentParser) -> None:
    """``--factor NAME`` (repeatable), shared by the benchmarks that learn the shipped tasks (tasks, robots)."""
    parser.add_argument("--factor", action="append", default=[], metavar="NAME",
                        help="append this factor type to every task's reproduction.factors before learning (repeatable; "
                             "e.g. trajectory_prior, whose model learn then fits)")


def factors_note(names: list[str]) -> str:
    """The end of a bench's header sentence: the extra factors, if any."""
    return f", extra factors: {', '.join(names)}." if names else "."


def check_factors(names: list[str]) -> None:
    """ConfigError naming ``--factor`` unless every name is an installed factor type."""
    from dbnimit.errors import ConfigError
    from dbnimit.factors import available

    unknown = [f for f in names if f not in available()]
    if unknown:
        raise ConfigError(f"--factor: unknown factor type(s) {', '.join(unknown)}; expected one of {', '.join(available())}")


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
    from dbnimit.execution import sample_contexts

    if args.json is not None:
        from dbnimit.fileio import check_output_file

        check_output_file(args.json, "--json")

    check_factors(args.factor)
    only = None if args.only is None else set(args.only.split(","))
    words = None if args.variants is None else [w.strip().lower() for w in args.variants.split(",") if w.strip()]
    from dbnimit.bench._verdict import CONFUSION_HEADER

    lines = [f"Contexts per variant: {args.contexts} (seed {args.seed}), method {args.method}, demonstrations: "
             f"{'rendered + perceived' if args.perceived else 'ground truth'} (HAL demonstrator)"
             + factors_note(args.factor), "",
             "| variant | success | rate | median metric | plan collision-free | constraints met | converged | "
             f"{CONFUSION_HEADER} | failures | sim seconds per run |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    from dbnimit.execution.contexts import simulated_tasks, task_of
    from dbnimit.sweep import engine_name, make_items, parallel_kwargs, run_items
    from dbnimit.sweep.study import context_item

    from dbnimit.bench._verdict import confusion, confusion_cells

    names = [n for n in simulated_tasks() if not only or n in only]
    verdicts: dict[str, dict[str, int]] = {}
    skills, variants, params = {}, {}, []
    for name in names:
        skills[name] = _skill(name, args.seed, args.perceived, tuple(args.factor))
        variants[name] = _variants(sample_contexts(name, args.contexts, seed=args.seed + 100), name,
                                   obstacles=not args.no_obstacles)
        params += [{"task": name, "index": k, "variant": label, "context": c.seed, "perceived": args.perceived,
                    "method": args.method} for k, (label, c) in enumerate(variants[name])
                   if not words or any(w in label.lower() for w in words)]
    records = run_items(context_item, make_items(params, args.seed), {"skills": skills, "variants": variants},
                        desc="contexts", journal=args.journal, **parallel_kwargs(args))
    lines[0] += f" Engine: {engine_name(args.workers, args.ray)}."
    for name in names:
        metric = task_of(name).success.metric
        results: dict[str, list] = {}
        for r in records:
            if r["task"] == name:
                results.setdefault(r["variant"], []).append(r)
        for label, rows in results.items():
            ok = sum(r["success"] for r in rows)
            values = [r["metrics"].get(metric) for r in rows if r["metrics"].get(metric) is not None]
            shown = f"{metric} {np.median(values):.3f}" if values else "—"
            free = sum(r["collision_free"] for r in rows)
            met = sum(r["constraints_met"] for r in rows)
            converged = sum(bool(r.get("converged", True)) for r in rows)
            verdicts[label] = confusion(rows)
            reasons: dict[str, int] = {}
            for r in rows:
                if not r["success"]:
                    reason = r["failed"][0] if r["failed"] else "—"     # as failure_reason, from the record
                    reasons[reason] = reasons.get(reason, 0) + 1
            failures = ", ".join(f"{r} {n}" for r, n in sorted(reasons.items(), key=lambda x: -x[1])) or "—"
            lines.append(f"| {label} | {ok}/{len(rows)} | {ok / len(rows):.0%} | {shown} | {free}/{len(rows)} | "
                         f"{met}/{len(rows)} | {converged}/{len(rows)} | {' | '.join(confusion_cells(verdicts[label]))} | "
                         f"{failures} | {np.median([r['sim_seconds'] for r in rows]):.1f} |")
    verdicts["total"] = confusion(records)
    lines.append(f"| **all runs** | {sum(r['success'] for r in records)}/{len(records)} | | | | | | "
                 f"{' | '.join(confusion_cells(verdicts['total']))} | | |")
    if args.json is not None:
        from dbnimit.sweep import write_results

        write_results(args.json, records, benchmark="tasks", engine=engine_name(args.workers, args.ray),
                      contexts=args.contexts, seed=args.seed, method=args.method, perceived=args.perceived,
                      verdict=verdicts)
    if not words and ((not only and not args.no_obstacles) or (only and "hal" in only)):
        lines += ["", "| reproduction | joint RMS deviation from the demos' mean (deg) | per joint | constraints met |",
                  "|---|---|---|---|"]
        lines += _hal_joint_study(args.seed)
    print("\n".join(lines))
    return 0
