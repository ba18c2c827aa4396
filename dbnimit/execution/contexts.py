"""Reproduction contexts of a task, built from its task file: a default one and random new ones.

A :class:`Context` says where the task's objects stand (the frames of its bodies), the sizes drawn
for them, the obstacles, a forbidden region of a surface (the whiteboard's patch, thesis fig 6.17)
and which variant it is. Everything comes from the task file (docs/tasks.md): each body's nominal
``at.position`` gives :func:`default_context`; its ``at.range`` and ``size_range`` are drawn by
:func:`sample_context`, object by object in declaration order (sizes, then position axes in x, y, z
order), so a seed gives the same contexts whatever else the file says. A frame of another body
(``frame_of``, the board's corners) follows that body's pose and size. The robot's start
(:func:`home_q`) is the IK of the file's ``start`` pose. The :class:`Context` and the geometry that places the
bodies live in :mod:`dbnimit.placement` (they need a task, not the loader of task files).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..scene import Box
from ..placement import Context, body_pose, context_from, frame_position, nominal_context, start_joints
from ..placement import place_body as _place  # noqa: F401  (its name before placement.py, for synthetic, scene_io)

__all__ = ["Context", "task_of", "simulated_tasks", "default_context", "sample_context", "sample_contexts",
           "with_forbidden", "with_variant", "variants", "home_q", "body_pose", "frame_position", "with_patch",
           "zora_home_q"]


def task_of(task: Any):
    """The :class:`dbnimit.Task` of ``task``: a Task, a shipped name or a task file path (ConfigError
    when it declares nothing to simulate: bodies, start and success)."""
    from ..task import Task

    t = task if isinstance(task, Task) else Task.load(task)
    if not t.simulated:
        missing = [k for k, v in (("objects[].shape", t.bodies), ("start", t.start), ("success", t.success)) if not v]
        raise ConfigError(f"{t.source or t.name}: {missing[0]}: expected the simulator's sections (bodies, start, "
                          f"success; docs/tasks.md) to simulate task {t.name!r}")
    return t


def simulated_tasks() -> tuple[str, ...]:
    """Names of the shipped tasks that declare a simulated scene (docs/tasks.md) and are one skill, sorted (a task of
    sub-actions, lay_table, is learned and run by :mod:`dbnimit.subactions`)."""
    from .. import tasks
    from ..task import Task

    loaded = {name: Task.load(tasks.path(name)) for name in tasks.available()}
    return tuple(name for name, t in loaded.items() if t.simulated and t.subactions is None)


def default_context(task: Any) -> Context:
    """The nominal context of a task (each body at its ``at.position``, of its ``size``)."""
    return nominal_context(task_of(task))


def sample_context(task: Any, rng: np.random.Generator, seed: int | None = None) -> Context:
    """A random context of ``task``: per body in declaration order its ``size_range`` axes, then its
    ``at.range`` axes, drawn uniformly (one draw per range, x before y before z)."""
    task = task_of(task)
    drawn = {}
    for name, body in task.bodies.items():
        size = np.asarray(body.size, float).copy()
        for axis, (lo, hi) in body.size_ranges.items():
            size["xyz".index(axis)] = float(rng.uniform(lo, hi))
        position = np.asarray(body.placement.position, float).copy()
        ranges = body.placement.ranges
        if ranges:
            axes = ["xyz".index(a) for a in ranges]
            position[axes] = rng.uniform([r[0] for r in ranges.values()], [r[1] for r in ranges.values()])
        drawn[name] = (size, position)
    return context_from(task, drawn, seed)


def sample_contexts(task: Any, n: int, seed: int = 0) -> list[Context]:
    """``n`` random contexts of ``task``, reproducible from ``seed``."""
    if n < 1:
        raise ConfigError(f"sample_contexts: n: expected at least 1 context, got {n}")
    task = task_of(task)
    rng = np.random.default_rng(seed)
    return [sample_context(task, rng, seed=seed * 1000 + k) for k in range(n)]


def with_forbidden(context: Context, surface: str, region: tuple[float, float, float, float],
                   thickness: float = 0.03, grow: float = 0.03, label: str = "forbidden") -> Context:
    """``context`` with a forbidden rectangle of ``surface`` (thesis fig 6.17): ``region`` as fractions
    (x0, y0, x1, y1) of the surface's size, covered by a box obstacle ``thickness`` m deep in front of it
    (on the side of its frame's -z) and ``grow`` m larger on every side. The box is not grown by half the
    tool's footprint: Zora's collision spheres around the tool already span about the sponge's footprint
    (±5.6 × ±2.6 cm about the tip against the sponge's ±5 × ±3.5 cm), so keeping them out of the box keeps
    the sponge off the patch. The obstacle is virtual, as in the thesis (in the robot's model only)."""
    if surface not in context.objects:
        raise ConfigError(f"forbidden.surface: expected a body of {context.task} "
                          f"({', '.join(context.objects)}), got {surface!r}")
    w, h = context.size(surface)[:2]
    x0, y0, x1, y1 = region[0] * w, region[1] * h, region[2] * w, region[3] * h
    quat = context.orientation(surface)
    half = np.array([(x1 - x0) / 2 + grow, (y1 - y0) / 2 + grow, thickness / 2])
    centre = context.position(surface) + Rotation.from_quat(quat).apply([(x0 + x1) / 2, (y0 + y1) / 2, -thickness / 2])
    return replace(context.with_obstacles([Box(center=centre, half_extents=half, orientation=quat)], label,
                                          forbidden=(surface, (x0, y0, x1, y1))), virtual_obstacles=True)


def with_variant(context: Context, variant: Any, robot: str | None = None) -> Context:
    """``context`` changed as the task file's variant (a :class:`~dbnimit.task_scene.VariantSpec` or its
    name) says: obstacles from its generators (:mod:`dbnimit.execution.variants`), a forbidden region; placed for
    ``robot`` (default: the task's; :mod:`dbnimit.execution.obstacle_layouts`). For another robot the forbidden box
    grows by ``grow`` less how much farther that robot's hand spheres reach from the tool than the task robot's
    (the smaller of the two sideways axes), so that the sponge keeps the same distance from the patch."""
    from .obstacle_layouts import variant_obstacles
    from .reach import robot_reach

    if isinstance(variant, str):
        found = [v for v in context.spec.variants if v.name == variant]
        if not found:
            raise ConfigError(f"variant: expected one of {', '.join(v.name for v in context.spec.variants) or 'none'} "
                              f"(task {context.task}), got {variant!r}")
        variant = found[0]
    out = context
    if variant.forbidden is not None:
        f = variant.forbidden
        grow = f["grow"]
        if robot is not None and context.spec is not None and robot != context.spec.robot:
            extra = robot_reach(context, robot).hand - robot_reach(context, context.spec.robot).hand
            w, h = context.size(f["surface"])[:2]
            smallest = 0.5 * min((f["region"][2] - f["region"][0]) * w, (f["region"][3] - f["region"][1]) * h)
            grow = max(grow - float(np.min(extra)), 0.005 - smallest)   # the box never shrinks to nothing
        out = with_forbidden(out, f["surface"], tuple(f["region"]), f["thickness"], grow, label=variant.name)
    if variant.obstacles:
        obstacles = list(out.obstacles)
        for kind, params in variant.obstacles.items():
            obstacles += variant_obstacles(kind, context, params, robot)
        out = out.with_obstacles(obstacles, variant.name)
    return out


def variants(context: Context, robot: str | None = None) -> list[tuple[str, Context]]:
    """(label, context) of every variant the task file declares, for this context, placed for ``robot`` (default:
    the task's)."""
    return [(v.label, with_variant(context, v, robot)) for v in context.spec.variants]


def home_q(task: Any, robot: str | None = None) -> np.ndarray:
    """The start joints of ``robot`` (default: the task's) for ``task``: IK of its ``start.effector`` (and
    ``orientation``) from ``start.ik_seed`` — the seed is the task's robot's, or the one the file gives ``robot``
    (``ik_seed: {zora: [...], panda: [...]}``); a robot without one starts from its profile
    (:func:`dbnimit.robots.home.home_q`: the profile's seed for the task and its home position where it moves the
    task's; docs/robots.md). Cached."""
    return start_joints(task_of(task), robot)


def with_patch(context: Context, fraction: tuple[float, float, float, float] | None = None, thickness: float = 0.03,
               grow: float = 0.03) -> Context:
    """The task's ``forbidden`` variant (the whiteboard's patch, fig 6.17) of ``context``; ``fraction``
    replaces the file's region."""
    found = [v for v in context.spec.variants if v.forbidden is not None]
    if not found:
        raise ConfigError(f"with_patch: task {context.task!r} declares no variant with a forbidden region")
    f = found[0].forbidden
    return with_forbidden(context, f["surface"], tuple(fraction or f["region"]), thickness, grow, label="patch")


def zora_home_q(task: Any = "pick_and_place", robot: str | None = None) -> np.ndarray:
    """:func:`home_q` of a task (the name predates robots other than Zora)."""
    return home_q(task, robot)
