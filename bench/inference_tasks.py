"""``dbnimit bench inference --tasks``: batch inference on the three thesis task skills, free and with obstacles.

Per task (pick_and_place, pouring, whiteboard) one skill is learned from the HAL demonstrator's ground truth
(as ``dbnimit bench tasks`` learns it: :func:`bench.tasks._skill`, seed ``--seed``), then reproduced by
``reproduce(method="batch")`` in ``--contexts`` random contexts (``sample_contexts(task, N, seed + 100)``: the
contexts ``dbnimit bench tasks`` draws) per variant and executed in PyBullet (``pipeline.simulate_stage``,
video off). Per variant: solve time median / p95 (``plan.seconds``: the solve, problem building excluded), its
ratio to the same skill's free median (same settings), LM iterations (``plan.extras["iterations"]``), the
rates of collision-free plans, of plans meeting their constraints (3σ rows) and of success in the simulator;
each failed plan's worst violation. One untimed warm-up solve per task precedes the timed ones.

Variants: ``free`` (the context as drawn), ``column`` (pick-and-place: :func:`dbnimit.bench._scenes.column_obstacles`
between object and place, 6 cm beyond the path), ``u-shape`` (pick-and-place: :func:`dbnimit.bench._scenes.fitted_u_shape`),
``patch`` (whiteboard: :func:`dbnimit.execution.contexts.with_patch`), ``one-sphere`` and ``two-spheres`` (every task).

How the spheres are drawn: :mod:`dbnimit.bench._path_spheres` (near the context's free plan, never over the pick,
the place or the pour, nor in the way of the approach to a grasp or a release). The obstacle contexts are the same
for every settings set.

``--compare NAME:key=value,...`` (repeatable) runs every variant again with those InferenceSettings overrides on
top of the task's own reproduction settings (``settings_for(skill, None).with_(**overrides)``, values read by
``yaml.safe_load``); its rows are labelled NAME and also carry ``ratio_to_default`` (median over the default
settings' median of the same variant). Per task, the time of one ``batch.linearize(problem, plan.q)`` at the
skill's length (median of 50, free and with one sphere, context 0) next to the column scene's at the same T
(6 synthetic demonstrations, plain LM optimum; ``bench._inference_timing.time_linearize``, best of 50, and the median of 50
measured alternately with the tasks' in this process), as ratios. Results: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import fields
from typing import Any

import numpy as np

NAME = "inference-tasks"
HELP = "Batch inference on the three thesis task skills, free and with obstacles (same as bench inference --tasks)."

TASKS = ("pick_and_place", "pouring", "whiteboard")
VARIANTS = ("free", "column", "u-shape", "patch", "one-sphere", "two-spheres", "shelf")
"""Variant keys as ``--variants`` takes them; :data:`LABELS` are their names in the table."""
LABELS = {"free": "free", "column": "column", "u-shape": "U-shape", "patch": "patch",
          "one-sphere": "one sphere", "two-spheres": "two spheres", "shelf": "cluttered shelf"}
ONLY = {"column": ("pick_and_place",), "u-shape": ("pick_and_place",), "patch": ("whiteboard",),
        "shelf": ("pick_and_place",)}
"""Variants that exist for some tasks only (the others exist for every task)."""
SPHERES = {"one-sphere": 1, "two-spheres": 2}
DEFAULT = "default"
"""Label of the rows run with the task's own reproduction settings."""

from dbnimit.bench._path_spheres import (OBJECT_CLEARANCE, SPHERE_OFFSET, SPHERE_RADIUS, SPHERE_WINDOW,  # noqa: F401
                                         draw_spheres, keep_out, path_spheres)
KEY_METRIC = {"pick_and_place": "place_error_m", "pouring": "min_mouth_radial_m_while_tilted", "whiteboard": "coverage"}
"""The simulator metric each item records (as ``dbnimit bench tasks`` reports it)."""
LINEARIZE_REPEATS = 50


def add_task_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of the task harness (shared by ``bench inference --tasks`` and ``bench inference-tasks``)."""
    parser.add_argument("--contexts", type=int, default=10, help="random contexts per task and variant (default: %(default)s)")
    parser.add_argument("--variants", default=None,
                        help=f"comma-separated variants (default: all of {','.join(VARIANTS)})")
    parser.add_argument("--compare", action="append", default=[], metavar="NAME:key=value,...",
                        help="also run every variant with these InferenceSettings overrides (repeatable)")
    parser.add_argument("--seed", type=int, default=0, help="seed of demonstrations, contexts (+100) and spheres "
                                                             "(default: %(default)s)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", metavar="OUT", help="also write the results to this JSON file")
    parser.add_argument("--tasks", default=",".join(TASKS), help="comma-separated tasks (default: all three)")
    add_task_arguments(parser)


def _config_error(message: str):
    """A ConfigError (the CLI prints it as one line and exits with 2)."""
    from dbnimit.errors import ConfigError

    return ConfigError(message)


def parse_tasks(text: str | None) -> tuple[str, ...]:
    """The tasks of ``--tasks`` (None or "all": all three), in their fixed order."""
    if text is None or text.strip() in ("", "all"):
        return TASKS
    names = [w.strip() for w in text.split(",") if w.strip()]
    bad = [w for w in names if w not in TASKS]
    if bad:
        raise _config_error(f"--tasks: unknown task(s) {', '.join(bad)}; expected a comma list of {', '.join(TASKS)}")
    return tuple(t for t in TASKS if t in names)


def parse_variants(text: str | None) -> tuple[str, ...]:
    """The variants of ``--variants`` (None: all), in their fixed order."""
    if text is None:
        return VARIANTS
    names = [w.strip().lower() for w in text.split(",") if w.strip()]
    bad = [w for w in names if w not in VARIANTS]
    if bad or not names:
        raise _config_error(f"--variants: unknown variant(s) {', '.join(bad) or '(none given)'}; "
                            f"expected a comma list of {', '.join(VARIANTS)}")
    return tuple(v for v in VARIANTS if v in names)


def _split_pairs(text: str) -> list[str]:
    """``text`` split at the commas outside brackets, braces and quotes (so ``factors=[a, b]`` stays one pair)."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_compare(specs: list[str]) -> list[tuple[str, dict[str, Any]]]:
    """``--compare`` specs as (NAME, overrides); keys must be InferenceSettings fields and the values valid."""
    import yaml

    from dbnimit.errors import ConfigError
    from dbnimit.inference.settings import InferenceSettings

    known = [f.name for f in fields(InferenceSettings)]
    out: list[tuple[str, dict[str, Any]]] = []
    for spec in specs:
        name, sep, rest = spec.partition(":")
        name = name.strip()
        if not sep or not name or not rest.strip():
            raise _config_error(f"--compare: expected NAME:key=value[,key=value...], got {spec!r}")
        if name == DEFAULT or name in {n for n, _ in out}:
            raise _config_error(f"--compare {name}: expected a NAME other than {DEFAULT!r} and the other --compare names")
        overrides: dict[str, Any] = {}
        for pair in _split_pairs(rest):
            key, eq, value = pair.partition("=")
            key = key.strip()
            if not eq or not key:
                raise _config_error(f"--compare {name}: expected key=value, got {pair!r}")
            if key not in known:
                raise _config_error(f"--compare {name}: {key!r} is no InferenceSettings field; expected one of "
                                    f"{', '.join(known)}")
            try:
                overrides[key] = yaml.safe_load(value)
            except yaml.YAMLError as exc:
                raise _config_error(f"--compare {name}: {key}={value!r} is not a YAML value "
                                    f"({str(exc).splitlines()[0]})") from None
        try:
            InferenceSettings().with_(**overrides)
        except (ConfigError, TypeError, ValueError) as exc:
            raise _config_error(f"--compare {name}: {exc}") from None
        out.append((name, overrides))
    return out


def _obstacle_context(variant: str, context, problem, free_plan):
    """The context of ``variant`` (obstacles attached with ``with_obstacles``, so the simulator sees them)."""
    from dbnimit.bench._shipped import OBJECT_HALF
    from dbnimit.execution.contexts import with_patch
    from dbnimit.bench._scenes import column_obstacles, fitted_u_shape

    if variant == "free":
        return context
    if variant == "patch":
        return with_patch(context)
    if variant in SPHERES:
        return context.with_obstacles(path_spheres(problem, context, free_plan, SPHERES[variant]), variant)
    if variant == "shelf":  # the task file's variant (dbnimit.bench._clutter)
        from dbnimit.execution.contexts import with_variant
        return with_variant(context, "shelf")
    pick, place = context.position("object"), context.position("target") + [0, 0, OBJECT_HALF[2]]
    if variant == "column":
        return context.with_obstacles(column_obstacles(pick, place), "column")
    return context.with_obstacles(fitted_u_shape(pick, place, 0.15), "ushape")


def _drawn_context(variant: str, context, problem, free_plan):
    """:func:`_obstacle_context`, or the SceneError of a draw that found no room (the run counts as refused, as
    ``bench robots`` counts it), so one context without room does not end the bench."""
    from dbnimit.errors import SceneError

    try:
        return _obstacle_context(variant, context, problem, free_plan)
    except SceneError as exc:
        return exc


def _reproduce(skill, context, settings):
    """The batch Plan in ``context`` (``pipeline.reproduce_stage`` with explicit settings when given)."""
    from dbnimit import pipeline
    from dbnimit.reproduction import reproduce

    if settings is None:
        return pipeline.reproduce_stage(skill, context, "batch", progress=False)
    plan = reproduce(skill, context.scene(), method="batch", settings=settings, context=context)
    if skill.grasp is not None:
        plan.extras["grasp"] = np.asarray(skill.grasp, float)
    return plan


def _r(x: float | None, digits: int = 3) -> float | None:
    """``x`` rounded for the JSON; None for None and non-finite values (JSON has no NaN)."""
    return None if x is None or not np.isfinite(x) else round(float(x), digits)


def _obstacle_dict(o) -> dict[str, Any]:
    """A Sphere / Box as plain data for the item records (so a scene can be rebuilt from the JSON)."""
    if hasattr(o, "radius"):
        return {"sphere": [_r(v, 4) for v in o.center], "radius": _r(o.radius, 4)}
    return {"box": [_r(v, 4) for v in o.center], "half_extents": [_r(v, 4) for v in o.half_extents]}


def _item(task: str, variant: str, label: str, k: int, context, plan, outcome, error: str | None) -> dict[str, Any]:
    """The record of one reproduction + execution (``plan`` / ``outcome`` None when the scene was refused)."""
    from dbnimit.bench.tasks import failure_reason

    row: dict[str, Any] = {"task": task, "variant": variant, "settings": label, "context": k, "context_seed": context.seed,
                           "obstacles": [_obstacle_dict(o) for o in context.obstacles]}
    if plan is None:
        return {**row, "error": error, "solve_ms": None, "iterations": None, "collision_free": False,
                "constraints_met": False, "converged": False, "verdict": False, "success": False,
                "worst_violation": error}
    from dbnimit.reproduction import verdict

    met = bool(plan.success["constraints_met"])
    row.update({"solve_ms": _r(1e3 * plan.seconds, 2), "iterations": plan.extras.get("iterations"),
                "collision_free": bool(plan.success["collision_free"]), "constraints_met": met,
                "converged": bool(plan.success.get("converged", True)),
                "outcome_predicted": plan.success.get("outcome_predicted"), "verdict": verdict(plan),
                "predicted_failed": (plan.extras.get("predicted") or {}).get("failed"),
                "within_limits": bool(plan.success.get("within_limits", True)),
                "success": bool(outcome.success), "nll": _r(plan.nll), "min_clearance_m": _r(plan.min_clearance, 4),
                "violations": plan.extras.get("violations"),
                "worst_violation": None if met else plan.extras.get("worst_violation"),
                "worst_violation_sigmas": None if met else _r(plan.extras.get("worst_violation_sigmas"), 2),
                "sweep_rounds": plan.extras.get("sweep_rounds"), "repair_weight": _r(plan.extras.get("repair_weight")),
                "sim_failure": None if outcome.success else failure_reason(outcome),
                "sim_metric": {KEY_METRIC[task]: _r(outcome.metrics.get(KEY_METRIC[task]), 4)},
                "sim_collisions": [list(c) for c in outcome.metrics.get("collisions", [])]})
    return row


def _median(values: list) -> float | None:
    """Median of the values that are not None (None when there are none)."""
    values = [v for v in values if v is not None]
    return _r(np.median(values), 2) if values else None


def summarise(items: list[dict[str, Any]]) -> dict[str, Any]:
    """The per-variant record of its items: medians, p95, rates (errors count as failures), the verdict's confusion
    with the simulator (:mod:`dbnimit.bench._verdict`), failed plans' worst violations."""
    from dbnimit.bench._verdict import confusion

    ms = [i["solve_ms"] for i in items if i["solve_ms"] is not None]
    its = [i["iterations"] for i in items if i["iterations"] is not None]
    n = len(items)
    return {"task": items[0]["task"], "variant": items[0]["variant"], "settings": items[0]["settings"], "contexts": n,
            "solve_ms_median": _r(np.median(ms)) if ms else None,
            "solve_ms_p95": _r(np.percentile(ms, 95)) if ms else None,
            "iterations_median": _r(np.median(its), 1) if its else None,
            "violations_median": _median([i.get("violations") for i in items]),
            "worst_violation_sigmas_median": _median([i.get("worst_violation_sigmas") for i in items]),
            "collision_free_rate": _r(sum(i["collision_free"] for i in items) / n),
            "constraints_met_rate": _r(sum(i["constraints_met"] for i in items) / n),
            "success_rate": _r(sum(i["success"] for i in items) / n),
            "converged_rate": _r(sum(bool(i.get("converged")) for i in items) / n),
            **confusion(items),
            "errors": sum(1 for i in items if i.get("error")),
            "worst_violations": [i["worst_violation"] for i in items if not i["constraints_met"]],
            "items": items}


def linearize_times(problems: dict[str, tuple[Any, np.ndarray]], column: tuple[Any, np.ndarray],
                    repeats: int = LINEARIZE_REPEATS) -> dict[str, Any]:
    """Median ms of one ``batch.linearize`` per named (problem, Q), measured alternately with the column scene's
    (``column``), plus the column's best of ``repeats`` by ``bench._inference_timing.time_linearize``, and the ratios."""
    from dbnimit.inference.batch import linearize
    from dbnimit.bench._inference_timing import time_linearize

    named = {**problems, "column": column}
    times: dict[str, list[float]] = {k: [] for k in named}
    for _ in range(repeats):
        for key, (problem, Q) in named.items():
            t0 = time.perf_counter()
            linearize(problem, Q)
            times[key].append(time.perf_counter() - t0)
    med = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
    out: dict[str, Any] = {"T": int(column[1].shape[0]), "repeats": repeats,
                           "column_ms_median": _r(med["column"], 4),
                           "column_ms_best_time_linearize": _r(time_linearize(*column, repeats=repeats), 4)}
    for key in problems:
        out[f"{key}_ms_median"] = _r(med[key], 4)
        out[f"ratio_{key}_to_column"] = _r(med[key] / med["column"])
    return out


def _column(T: int) -> tuple[Any, np.ndarray]:
    """The column scene's problem at T steps and its plain LM optimum."""
    from dbnimit.bench import _scenes as scenes
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.batch import BatchSolver

    show = scenes.column_scene(steps=T)
    problem = from_skill(show.learn(), show.scene)
    return problem, BatchSolver().solve(problem).q


def run_tasks(tasks: tuple[str, ...], n_contexts: int, variants: tuple[str, ...],
              compare: list[tuple[str, dict[str, Any]]], seed: int = 0, progress: bool = True,
              linearize: bool = True) -> dict[str, Any]:
    """The whole harness: per task, settings set and variant the records of :func:`summarise`, and the
    linearisation timings (``linearize``); JSON-ready."""
    from tqdm import tqdm

    from dbnimit import pipeline
    from dbnimit.errors import SceneError
    from dbnimit.execution import sample_contexts
    from dbnimit.inference.adapter import from_skill, settings_for

    from dbnimit.bench.tasks import _skill

    plan_tasks = [(t, [v for v in variants if t in ONLY.get(v, TASKS)]) for t in tasks]
    plan_tasks = [(t, vs) for t, vs in plan_tasks if vs]
    if not plan_tasks:
        raise _config_error(f"--variants: none of {', '.join(variants)} applies to the task(s) {', '.join(tasks)}")
    labels = [DEFAULT] + [name for name, _ in compare]
    total = sum(len(vs) for _, vs in plan_tasks) * n_contexts * len(labels)
    records: list[dict[str, Any]] = []
    lin: dict[str, Any] = {}
    columns: dict[int, tuple[Any, np.ndarray]] = {}
    with tqdm(total=total, desc="bench tasks", unit="item", disable=not progress) as bar:
        for task, task_variants in plan_tasks:
            bar.set_postfix_str(f"{task}: learning")
            skill = _skill(task, seed, False)
            settings = {DEFAULT: None, **{n: settings_for(skill, None).with_(**ov) for n, ov in compare}}
            contexts = sample_contexts(task, n_contexts, seed=seed + 100)
            problems = [from_skill(skill, c.scene(), settings=settings_for(skill, None)) for c in contexts]
            _reproduce(skill, contexts[0], None)  # warm-up (imports, caches): not timed
            free_plans = [_reproduce(skill, c, None) for c in contexts]
            scenes = {v: [_drawn_context(v, c, p, f) for c, p, f in zip(contexts, problems, free_plans)]
                      for v in task_variants}
            plans_of: dict[tuple[str, str], list] = {}
            for label in labels:
                for variant in task_variants:
                    items, plans = [], []
                    for k, context in enumerate(scenes[variant]):
                        bar.set_postfix_str(f"{task} {LABELS[variant]} {label}")
                        plan = outcome = error = None
                        try:
                            if isinstance(context, SceneError):   # no scene could be drawn: a refused run
                                refused, context = context, contexts[k]
                                raise refused
                            plan = free_plans[k] if (label, variant) == (DEFAULT, "free") else \
                                _reproduce(skill, context, settings[label])
                            _, outcome = pipeline.simulate_stage(plan, context, video=False, progress=False)
                        except SceneError as exc:
                            plan, error = None, str(exc)
                        items.append(_item(task, variant, label, k, context, plan, outcome, error))
                        plans.append(plan)
                        bar.update(1)
                    plans_of[(label, variant)] = plans
                    records.append(summarise(items))
            if linearize:
                T = int(problems[0].L)
                if T not in columns:
                    columns[T] = _column(T)
                named = {"free": (problems[0], free_plans[0].q)}
                one = plans_of.get((DEFAULT, "one-sphere"))
                if one and one[0] is not None:
                    named["one_sphere"] = (from_skill(skill, scenes["one-sphere"][0].scene(),
                                                      settings=settings_for(skill, None)), one[0].q)
                lin[task] = linearize_times(named, columns[T])
    _ratios(records)
    from dbnimit.bench._verdict import KEYS, total

    return {"benchmark": NAME, "format_version": 1, "method": "batch", "seed": seed, "contexts_seed": seed + 100,
            "contexts": n_contexts, "tasks": [t for t, _ in plan_tasks], "variants": list(variants),
            "settings": {DEFAULT: "the task's reproduction settings", **{n: ov for n, ov in compare}},
            "results": records, "linearize": lin,
            "verdict": {**{f"{r['task']}/{r['variant']}/{r['settings']}": {k: r[k] for k in KEYS} for r in records},
                        "total": total(records)}}


def _ratios(records: list[dict[str, Any]]) -> None:
    """``ratio_to_free`` (median over the same task and settings' free median) and, for compared settings,
    ``ratio_to_default`` (over the default settings' median of the same task and variant), in place."""
    by = {(r["task"], r["settings"], r["variant"]): r for r in records}

    def ratio(a, b):
        return _r(a / b) if a is not None and b else None

    for r in records:
        free = by.get((r["task"], r["settings"], "free"))
        r["ratio_to_free"] = ratio(r["solve_ms_median"], free["solve_ms_median"]) if free else None
        if r["settings"] != DEFAULT:
            base = by.get((r["task"], DEFAULT, r["variant"]))
            r["ratio_to_default"] = ratio(r["solve_ms_median"], base["solve_ms_median"]) if base else None
            # the default plan's NLL against this setting's, context by context (a long-run reference: --compare
            # long:max_iterations=2000,...): how many default plans end within 1 % of it
            pairs = [(a.get("nll"), b.get("nll")) for a, b in zip(base["items"], r["items"])] if base else []
            pairs = [(a, b) for a, b in pairs if a is not None and b is not None and b > 0]
            r["default_nll_within_1pct"] = sum(a <= 1.01 * b for a, b in pairs)
            r["default_nll_ratio_max"] = _r(max(a / b for a, b in pairs)) if pairs else None


def _rate(rate: float | None, n: int) -> str:
    """A rate as the table shows it: k/N."""
    return "—" if rate is None else f"{round(rate * n)}/{n}"


def _num(x: float | None, fmt: str) -> str:
    """A table cell: ``x`` formatted, or a dash for a missing value."""
    return "—" if x is None else format(x, fmt)


def table(result: dict[str, Any]) -> str:
    """The Markdown table of a :func:`run_tasks` result (and the linearisation lines)."""
    from dbnimit.bench._verdict import CONFUSION_HEADER, confusion_cells

    compared = len(result["settings"]) > 1
    head = ["task", *(["settings"] if compared else []), "variant", "N", "solve ms median / p95", "÷ free",
            *(["÷ default"] if compared else []), "iterations median", "collision-free", "constraints met", "converged",
            "success", *CONFUSION_HEADER.split(" | ")]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result["results"]:
        n = r["contexts"]
        cells = [r["task"], *([r["settings"]] if compared else []), LABELS[r["variant"]], str(n),
                 f"{_num(r['solve_ms_median'], '.0f')} / {_num(r['solve_ms_p95'], '.0f')}",
                 _num(r["ratio_to_free"], ".2f"), *([_num(r.get("ratio_to_default"), ".2f")] if compared else []),
                 _num(r["iterations_median"], ".0f"), _rate(r["collision_free_rate"], n),
                 _rate(r["constraints_met_rate"], n), _rate(r["converged_rate"], n), _rate(r["success_rate"], n),
                 *confusion_cells(r)]
        lines.append("| " + " | ".join(cells) + " |")
    total = result["verdict"]["total"]
    lines.append("| **all runs** | " + " | ".join([""] * (len(head) - 5)) + " | " + " | ".join(confusion_cells(total)) + " |")
    if result["linearize"]:
        lines += ["", "| task | T | linearize ms, free | one sphere | column (median / best) | free ÷ column | "
                      "one sphere ÷ column |", "|---|---|---|---|---|---|---|"]
        for task, x in result["linearize"].items():
            lines.append(f"| {task} | {x['T']} | {_num(x['free_ms_median'], '.2f')} | "
                         f"{_num(x.get('one_sphere_ms_median'), '.2f')} | {x['column_ms_median']:.2f} / "
                         f"{x['column_ms_best_time_linearize']:.2f} | {_num(x['ratio_free_to_column'], '.2f')} | "
                         f"{_num(x.get('ratio_one_sphere_to_column'), '.2f')} |")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """CLI entry (``bench inference --tasks [LIST]`` and ``bench inference-tasks``): run, print the table, write JSON."""
    tasks = parse_tasks(args.tasks)
    variants = parse_variants(args.variants)
    compare = parse_compare(args.compare)
    if args.contexts < 1:
        raise _config_error(f"--contexts: expected an integer >= 1, got {args.contexts}")
    result = run_tasks(tasks, args.contexts, variants, compare, seed=args.seed)
    print(table(result), flush=True)
    if args.json:
        from dbnimit.fileio import write_json

        write_json(args.json, result)
    return 0
