"""Reproduce a task of sub-actions: an order the learned partial order allows, the sub-skills back to back.

The order is the user's (checked against the learned precedences) or nearest first: of the sub-actions
whose predecessors are done, the one whose object is nearest the tool. Each sub-skill is reproduced in
the scene as the earlier ones leave it — its start the joint configuration the last one ended in, the
pieces laid before it where the plan puts them (:func:`dbnimit.execution.predicted.kinematic_execution`:
carried with the tool from the grasp, dropped onto the support under it at the release), and every other
piece, laid or not yet moved, an obstacle of its plan there (:mod:`.pieces`) — and the plans
are joined into one (:class:`SequencePlan`) that the simulator runs as one motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["SequencePlan", "reproduce_subactions", "join_plans", "after_plan"]


@dataclass
class SequencePlan:
    """The reproduction: the ``order`` it took, each sub-skill's ``plans``, the joined ``plan``, the contexts
    each sub-skill started in (``contexts``; the pieces where the earlier plans left them) and the scenes it was
    planned in (``scenes``: the other pieces obstacles there, :func:`.pieces.piece_scene`)."""

    order: list[str]
    plans: list
    plan: object
    contexts: list = field(default_factory=list)
    scenes: list = field(default_factory=list)


def after_plan(context, plan):
    """``context`` with its graspable bodies where ``plan`` (with its learned grasp in ``extras["grasp"]``) leaves
    them, predicted from the plan's kinematics."""
    from ..execution.contexts import body_pose
    from ..execution.predicted import kinematic_execution

    L = len(plan.t)
    tip = np.tile(np.eye(4), (L, 1, 1))
    tip[:, :3, 3] = plan.effector
    if plan.effector_orientation is not None:
        tip[:, :3, :3] = Rotation.from_quat(plan.effector_orientation).as_matrix()
    ex = kinematic_execution(context, plan.t, plan.q, tip, plan.extras.get("grasp"), np.full(L, np.inf))
    objects = dict(context.objects)
    for name in {e["object"] for e in ex.events if e["action"] == "release"}:
        centre, quat = ex.objects[name][-1, :3], ex.objects[name][-1, 3:]
        offset = body_pose(context, name)[0] - np.asarray(context.objects[name][0], float)   # frame -> centre
        R_now, R_was = Rotation.from_quat(quat), Rotation.from_quat(context.objects[name][1])
        objects[name] = (centre - R_now.apply(R_was.inv().apply(offset)), quat)
    return replace(context, objects=objects)


def join_plans(plans: Sequence, order: Sequence[str]):
    """One Plan of ``plans`` run back to back: each one's first slice (where the last one ended) dropped, a uniform
    time step (the smallest demonstrated one of them), the grasps joined; NLL, time and the success flags summed
    or all-of; ``extras["subactions"]`` says which slices are whose."""
    from ..reproduction import Plan

    q, effector, orient, grasp, spans = [], [], [], [], []
    at = 0
    for k, p in enumerate(plans):
        lo = 0 if k == 0 else 1
        q.append(np.asarray(p.q)[lo:])
        effector.append(np.asarray(p.effector)[lo:])
        if p.effector_orientation is not None:
            orient.append(np.asarray(p.effector_orientation)[lo:])
        g = p.extras.get("grasp")
        grasp.append(np.zeros(len(p.t))[lo:] if g is None else np.asarray(g, float)[lo:])
        spans.append({"name": order[k], "first": at, "last": at + len(q[-1]) - 1})
        at += len(q[-1])
    dt = min(float(p.t[1] - p.t[0]) / max(1.0, float(p.time_scale)) for p in plans)
    Q = np.vstack(q)
    success = {key: all(p.success.get(key, True) for p in plans) for key in plans[0].success}
    return Plan(method=plans[0].method, t=np.arange(len(Q)) * dt, q=Q, effector=np.vstack(effector),
                effector_orientation=np.vstack(orient) if len(orient) == len(plans) else None,
                residuals={f"{order[k]}:{name}": r for k, p in enumerate(plans) for name, r in p.residuals.items()},
                nll=float(sum(p.nll for p in plans)),
                nll_terms={f"{order[k]}:{name}": v for k, p in enumerate(plans) for name, v in p.nll_terms.items()},
                seconds=float(sum(p.seconds for p in plans)), success=success,
                min_clearance=float(min(p.min_clearance for p in plans)), time_scale=1.0,
                extras={"grasp": np.concatenate(grasp), "subactions": spans, "order": list(order),
                        "verdict": "; ".join(f"{order[k]}: {p.extras.get('verdict', '')}" for k, p in enumerate(plans))})


def reproduce_subactions(learned, context, order: Sequence[str] | None = None, method: str = "batch",
                         robot: str | None = None) -> SequencePlan:
    """Reproduce ``learned`` (:class:`~.learn.SubactionSkills`) in ``context`` (module docstring): in ``order`` (the
    user's, checked) or nearest first, on ``robot`` (default the task's)."""
    from ..execution.contexts import home_q
    from ..reproduction import reproduce
    from .order import check_order, nearest_ready
    from .pieces import piece_scene

    task = learned.task
    robot = task.robot if robot is None else robot
    if order is not None:
        order = check_order(learned.order, order)
    q = home_q(task, robot)
    tool = np.asarray(task.start.effector, float)
    done: list[str] = []
    plans, contexts, scenes = [], [], []
    pieces = list(dict.fromkeys(learned.grasps.values()))
    ctx = context
    while len(done) < len(learned.order.names):
        positions = {n: ctx.position(learned.grasps[n]) for n in learned.order.names}
        name = order[len(done)] if order is not None else nearest_ready(learned.order, done, positions, tool)
        skill = learned.skills[name]
        contexts.append(ctx)
        scenes.append(piece_scene(ctx, learned.grasps[name], pieces, q, robot))
        plan = reproduce(skill, scenes[-1], method=method, robot=robot)
        if skill.grasp is not None:
            plan.extras["grasp"] = np.asarray(skill.grasp, float)
        plans.append(plan)
        done.append(name)
        ctx = after_plan(ctx, plan)
        q, tool = np.asarray(plan.q[-1], float), np.asarray(plan.effector[-1], float)
    joined = join_plans(plans, done)
    joined.extras["robot"] = robot
    return SequencePlan(order=done, plans=plans, plan=joined, contexts=contexts, scenes=scenes)
