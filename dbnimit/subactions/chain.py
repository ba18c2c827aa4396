"""``dbnimit demo`` for a task of sub-actions (lay_table): demonstrate → segment and learn → reproduce → simulate.

The demonstrations come from the task file's demonstrator (the order of the sub-actions drawn per
demonstration), each sub-action is learned as its own skill and their order as a partial order
(:func:`~.learn.learn_subactions`), the reproduction in a new context runs the sub-skills back to back in
an order the partial order allows (:func:`~.reproduce.reproduce_subactions`), and the simulator runs it as
one motion. Success is the task file's predicates and, besides, the order the simulated gripper took
the pieces in keeping every ``before`` pair the demonstrator was given (:func:`executed_order`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

__all__ = ["SubactionRun", "run", "executed_order", "order_kept", "summary", "write_outputs"]


@dataclass
class SubactionRun:
    """What one run produced (see :func:`run`)."""

    task: Any
    method: str
    context: Any
    demos: list
    learned: Any
    sequence: Any
    execution: Any
    outcome: Any
    stages: dict[str, float]
    files: dict[str, str] = field(default_factory=dict)

    @property
    def order(self) -> list[str]:
        """The sub-actions in the order the simulated gripper grasped their objects."""
        return executed_order(self.execution, self.learned.grasps)

    @property
    def order_ok(self) -> bool:
        """True when the executed order keeps every ``before`` pair of the task's demonstrator."""
        return order_kept(self.order, self.task)

    @property
    def success(self) -> bool:
        """The task's predicates held and the pieces were taken in an allowed order."""
        return bool(self.outcome.success) and self.order_ok


def executed_order(execution, grasps: dict[str, str]) -> list[str]:
    """The sub-actions (``grasps``: sub-action -> object) in the order the execution grasped their objects (first
    successful grasp of each)."""
    of = {obj: name for name, obj in grasps.items()}
    order: list[str] = []
    for e in execution.events:
        if e["action"] == "grasp" and e["ok"] and e["object"] in of and of[e["object"]] not in order:
            order.append(of[e["object"]])
    return order


def order_kept(order: Sequence[str], task) -> bool:
    """True when ``order`` holds every sub-action the demonstrator names, each ``before`` pair first-then."""
    spec = task.demonstrator
    names = [n for n, _ in spec.subactions] if spec is not None else list(order)
    if sorted(order) != sorted(names):
        return False
    at = {n: k for k, n in enumerate(order)}
    return all(at[a] < at[b] for a, b in (spec.before if spec is not None else ()))


def run(task_name, method: str = "batch", n_demos: int | None = None, seed: int = 0, context=None,
        order: Sequence[str] | None = None, video: bool = True, robot: str | None = None,
        learned=None) -> SubactionRun:
    """Demonstrate ``task_name`` (its demonstrator, ``n_demos`` from ``seed``), learn its sub-actions (or use
    ``learned``), reproduce them in ``context`` (default: the task's nominal one) in ``order`` (default: nearest
    first) with ``method`` on ``robot`` and simulate."""
    from ..demonstrator.keyframes import demonstrate_keyframes
    from ..execution import default_context, evaluate, execute
    from ..execution.contexts import task_of
    from ..execution.execute import default_camera
    from .learn import learn_subactions
    from .reproduce import reproduce_subactions

    task = task_of(task_name)
    context = default_context(task) if context is None else context
    stages: dict[str, float] = {}
    started = time.perf_counter()
    demos: list = []
    if learned is None:
        demos = [r.truth for r in demonstrate_keyframes(task, n_demos, seed)]
        stages["demonstrate"] = time.perf_counter() - started
        started = time.perf_counter()
        learned = learn_subactions(task, demos)
        stages["learn"] = time.perf_counter() - started
        started = time.perf_counter()
    sequence = reproduce_subactions(learned, context, order=order, method=method, robot=robot)
    stages["reproduce"] = time.perf_counter() - started
    started = time.perf_counter()
    execution = execute(sequence.plan, context, camera=default_camera(context) if video else None,
                        robot=sequence.plan.extras["robot"])
    outcome = evaluate(execution)
    stages["simulate"] = time.perf_counter() - started
    return SubactionRun(task=task, method=method, context=context, demos=demos, learned=learned, sequence=sequence,
                        execution=execution, outcome=outcome, stages=stages)


def summary(result: SubactionRun) -> dict[str, Any]:
    """The JSON-serialisable summary (``summary.json``), with the learned order and the one reproduced."""
    order = result.learned.order
    metrics = {k: v for k, v in result.outcome.metrics.items() if k != "grasp_events"}
    return {
        "format": "dbnimit.demo_summary",
        "format_version": 1,
        "task": result.task.name,
        "robot": result.sequence.plan.extras["robot"],
        "method": result.method,
        "success": bool(result.success),
        "predicates_hold": bool(result.outcome.success),
        "failed": list(result.outcome.failed),
        "metrics": metrics,
        "grasp_events": result.execution.events,
        "seconds_total": float(sum(result.stages.values())),
        "stages": {k: float(v) for k, v in result.stages.items()},
        "demonstrations": {"count": len(result.demos), "source": "keyframe demonstrator (task file)",
                           "orders": [list(o) for o in order.seen]},
        "subactions": {
            "learned_before": [{"first": a, "then": b, "gap_mean_s": p.gap_mean, "gap_std_s": p.gap_std}
                               for (a, b), p in order.before.items()],
            "allowed_orders": [list(o) for o in order.orders()],
            "planned_order": list(result.sequence.order),
            "executed_order": result.order,
            "order_kept": bool(result.order_ok),
            "order_seen_in_a_demonstration": tuple(result.sequence.order) in set(order.seen),
        },
        "plan": {"nll": float(result.sequence.plan.nll), "verdict": result.sequence.plan.extras.get("verdict", ""),
                 "solve_seconds": float(result.sequence.plan.seconds)},
        "context": result.context.to_dict(),
        "files": result.files,
    }


def write_outputs(result: SubactionRun, out: str | Path) -> dict[str, str]:
    """Write the sub-skills and ``order.json``, the joined plan, the scene, the GIF and ``summary.json`` into
    ``out``; returns name -> path."""
    from ..execution.plan_io import save_plan
    from ..execution.scene_io import save_scene
    from ..fileio import write_json
    from ..sim import save_video

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, str] = {}
    for k, path in enumerate(result.learned.save(out)):
        files[path.name] = str(path)
    files["plan"] = str(save_plan(out / "plan.npz", result.sequence.plan))
    files["scene"] = str(save_scene(out / "scene.yaml", result.context))
    if result.execution.frames:
        files["video"] = str(save_video(result.execution.frames, out / "reproduction.gif", fps=12))
    result.files = files
    files["summary"] = str(out / "summary.json")
    write_json(out / "summary.json", summary(result))
    return files
