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

__all__ = ["context_item", "reproduce_in"]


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
