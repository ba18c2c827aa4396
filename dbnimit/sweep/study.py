"""The item of a task study: one context of one thesis task, reproduced on Zora and executed in PyBullet.

Used by ``dbnimit bench tasks`` and ``dbnimit sweep``. The ``shared`` object of the sweep holds the
learned skills (by task name) and each task's (variant label, context) list; an item names the task,
the index of its context in that list, the inference method and the inference settings changed from
the task's defaults. The record holds the plan's flags and NLL and the simulator's success and metrics.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .items import Item, plain

__all__ = ["context_item", "reproduce_in", "task_skill", "learn_task_skills", "labelled_contexts"]


def task_skill(task_name: str, seed: int, perceived: bool, factors: tuple[str, ...] = ()):
    """The skill of a shipped task learned from its demonstrator's runs (``factors``: appended to the task's
    reproduction.factors first, as a task file naming them would)."""
    from .. import pipeline, tasks
    from ..task import Task

    task = Task.load(tasks.path(task_name))
    extra = [f for f in factors if f not in task.reproduction.factors]
    if extra:
        spec = task.to_dict()
        spec["reproduction"]["factors"] = list(task.reproduction.factors) + extra
        task = Task.from_dict(spec, source=task.source)
    runs = pipeline.demonstrate_stage(task, task.demonstrator.demos, seed, progress=False)
    if perceived:
        pipeline.render_stage(runs, progress=False)
        demos, _ = pipeline.perceive_stage(runs, progress=False)
    else:
        demos = [r.truth for r in runs]
    return pipeline.skill_from(task, task_name, demos, progress=False)


def _skill_item(item: Item, shared: dict) -> dict:
    p = item.params
    return {"skill": task_skill(p["task"], p["seed"], p["perceived"], tuple(p["factors"]))}


def learn_task_skills(task_names: list[str], seed: int, perceived: bool, factors: tuple[str, ...] = (), *,
                      workers: int | None = None, ray: str | None = None) -> dict:
    """One skill per task name (:func:`task_skill`), learned in the sweep's workers, one task per worker.

    Always in worker processes (local, or Ray's with ``ray``), even for one task or ``workers=1``: they run
    numpy single-threaded as the items do, and a skill learned there is the same, float for float, whatever
    the engine and the worker count (a skill learned with the driver's threaded BLAS differs in the last bits,
    enough to change some items' results), so a sweep resumed on another engine reuses consistent records.
    """
    from .engines import processes, ray_cluster
    from .items import make_items
    from .runner import default_workers

    params = [{"task": name, "seed": seed, "perceived": perceived, "factors": list(factors)} for name in task_names]
    if not params:
        return {}
    items = make_items(params, seed)
    n = min(workers or default_workers(), len(items))
    if ray is not None:
        stream = ray_cluster(_skill_item, items, None, None if ray == "local" else ray, n)
    else:
        stream = processes(_skill_item, items, None, n)
    records = {index: record for index, record, _ in stream}
    return {name: records[i]["skill"] for i, name in enumerate(task_names)}


def labelled_contexts(contexts: list, name: str, obstacles: bool = True) -> list:
    """(label, context) pairs: the free contexts, then (with ``obstacles``) each of them in every variant of the
    task file (:func:`dbnimit.execution.contexts.variants`), context by context."""
    from ..execution.contexts import variants

    out = [(name, c) for c in contexts]
    if obstacles:
        for c in contexts:
            out += variants(c)
    return out


def reproduce_in(skill, context, method: str, settings: dict[str, Any] | None = None):
    """The plan of ``skill`` in ``context`` by ``method``; ``settings`` overrides some of the task's inference
    settings (``None``: exactly :func:`dbnimit.pipeline.reproduce_stage`)."""
    from .. import pipeline

    if not settings:
        return pipeline.reproduce_stage(skill, context, method, progress=False)
    from ..inference.adapter import settings_for
    from ..reproduction import reproduce

    plan = reproduce(skill, context.scene(), method=method, settings=settings_for(skill, None).with_(**settings),
                     context=context)
    if skill.grasp is not None:          # as reproduce_stage: the executor reads the learned grasp from the plan
        plan.extras["grasp"] = np.asarray(skill.grasp, float)
    return plan


def context_item(item: Item, shared: dict) -> dict:
    """One context of one variant: ``item.params`` = task, index, method, optional settings, optional simulate."""
    from .. import pipeline

    p = item.params
    label, context = shared["variants"][p["task"]][p["index"]]
    settings = p.get("settings") or None
    plan = reproduce_in(shared["skills"][p["task"]], context, p["method"], settings)
    from ..reproduction import verdict

    record = {"task": p["task"], "variant": label, "context": context.seed, "method": p["method"],
              "settings": settings, "nll": float(plan.nll),
              "collision_free": bool(plan.success["collision_free"]),
              "constraints_met": bool(plan.success["constraints_met"]),
              "converged": bool(plan.success.get("converged", True)),
              "outcome_predicted": plan.success.get("outcome_predicted"),
              "verdict": verdict(plan), "worst_violation": plan.extras.get("worst_violation", ""),
              "iterations": plan.extras.get("iterations")}
    if not p.get("simulate", True):
        return record
    started = time.perf_counter()
    _, outcome = pipeline.simulate_stage(plan, context, video=False, progress=False)
    return {**record, "success": bool(outcome.success), "failed": [str(f) for f in outcome.failed],
            "metrics": plain(outcome.metrics),
            "sim_seconds": time.perf_counter() - started}
