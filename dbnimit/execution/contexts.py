"""Reproduction contexts of a task, built from its task file: a default one and random new ones.

A :class:`Context` says where the task's objects stand (the frames of its bodies), the sizes drawn
for them, the obstacles, a forbidden region of a surface (the whiteboard's patch, thesis fig 6.17)
and which variant it is. Everything comes from the task file (docs/tasks.md): each body's nominal
``at.position`` gives :func:`default_context`; its ``at.range`` and ``size_range`` are drawn by
:func:`sample_context`, object by object in declaration order (sizes, then position axes in x, y, z
order), so a seed gives the same contexts whatever else the file says. A frame of another body
(``frame_of``, the board's corners) follows that body's pose and size. The robot's start
(:func:`home_q`) is the IK of the file's ``start`` pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, SceneError
from ..scene import Box, Scene, Sphere

__all__ = ["Context", "task_of", "simulated_tasks", "default_context", "sample_context", "sample_contexts",
           "with_forbidden", "with_variant", "variants", "home_q", "body_pose", "frame_position", "TASKS",
           "TABLE_TOP", "OBJECT_HALF", "BOTTLE_HALF", "GLASS_HALF", "CORNERS", "with_patch", "zora_home_q",
           "corner_positions"]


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
    """Names of the shipped tasks that declare a simulated scene (docs/tasks.md), sorted."""
    from .. import tasks
    from ..task import Task

    return tuple(name for name in tasks.available() if Task.load(tasks.path(name)).simulated)


@dataclass(frozen=True)
class Context:
    """Where a task's objects are in one reproduction, and the obstacles.

    ``objects`` maps each body's name to its frame ``(position (3,), xyzw (4,))``; ``sizes`` each body's
    size (3,) in this context; ``forbidden`` ``(surface, (x0, y0, x1, y1))`` a rectangle in the surface's
    frame (m) the tool must not wipe; ``label`` which variant it is. ``virtual_obstacles``: the obstacles
    exist in the robot's model only (the thesis removed the patch's marker but "kept it in the internal
    memory of the robot", §6.3.2); clearance is then measured on the model. ``spec`` is the task.
    """

    task: str
    objects: dict[str, tuple[np.ndarray, np.ndarray]]
    obstacles: tuple[Sphere | Box, ...] = ()
    sizes: dict[str, np.ndarray] = field(default_factory=dict)
    forbidden: tuple[str, tuple[float, float, float, float]] | None = None
    label: str = "free"
    seed: int | None = None
    virtual_obstacles: bool = False
    spec: Any = field(default=None, compare=False, repr=False)

    def size(self, name: str) -> np.ndarray:
        """The size (3,) of body ``name`` in this context."""
        if name in self.sizes:
            return np.asarray(self.sizes[name], float)
        return np.asarray(self.spec.bodies[name].size, float)

    def position(self, name: str) -> np.ndarray:
        """World position (3,) of a named object (a body's frame or a frame of a body)."""
        return self._pose(name)[0]

    def orientation(self, name: str) -> np.ndarray:
        """World orientation (xyzw) of a named object."""
        return self._pose(name)[1]

    def _pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        if name in self.objects:
            p, q = self.objects[name]
            return np.asarray(p, float), np.asarray(q, float)
        frames = self.spec.frames if self.spec is not None else {}
        if name in frames:
            f = frames[name]
            return frame_position(self, f.object, f.point), self.orientation(f.object)
        raise SceneError(f"context of {self.task}: no object {name!r}; it has {', '.join(self.scene_names())}")

    def scene_names(self) -> list[str]:
        """Every object of the context: the bodies and the frames of bodies."""
        frames = list(self.spec.frames) if self.spec is not None else []
        return list(self.objects) + [n for n in frames if n not in self.objects]

    @property
    def patch(self) -> tuple[float, float, float, float] | None:
        """The forbidden rectangle (x0, y0, x1, y1) of the surface, m (None without one)."""
        return None if self.forbidden is None else self.forbidden[1]

    def scene_objects(self) -> dict[str, dict[str, list[float]]]:
        """The objects as a Scene wants them: every body's frame and every frame of a body."""
        out = {}
        for name in self.scene_names():
            p, q = self._pose(name)
            out[name] = {"position": [float(v) for v in p], "orientation": [float(v) for v in q]}
        return out

    def scene(self, start_q: np.ndarray | str | None = "default", robot: str | None = None) -> Scene:
        """The :class:`dbnimit.Scene` of this context: objects, obstacles and the robot's start: joint
        angles, ``"home"`` or ``"default"`` (:func:`home_q` of the task's ``start`` on ``robot``, default the
        task's) or ``None`` (free: the inference picks the start with the rest of the trajectory and the
        simulated robot starts there)."""
        if isinstance(start_q, str):
            if start_q not in ("default", "home"):
                raise ConfigError(f"start_q: expected joint angles, 'home', 'default' or None, got {start_q!r}")
            start_q = home_q(self.spec, robot)
        return Scene(objects=self.scene_objects(), obstacles=list(self.obstacles) + self.body_obstacles(),
                     start_q=start_q)

    def body_obstacles(self) -> list[Box]:
        """The boxes of the bodies the task file marks ``avoid`` (a compound: each part), where they stand in
        this context: obstacles of the planner's scene (the simulator builds the bodies themselves)."""
        out: list[Box] = []
        bodies = self.spec.bodies if self.spec is not None else {}
        for name, body in bodies.items():
            if not body.avoid:
                continue
            centre, quat = body_pose(self, name)
            R = Rotation.from_quat(quat)
            for c, half in body.boxes(self.size(name)):
                out.append(Box(center=centre + R.apply(c), half_extents=half, orientation=quat))
        return out

    def with_obstacles(self, obstacles: list[Sphere | Box], label: str,
                       forbidden: tuple[str, tuple[float, float, float, float]] | None = None) -> "Context":
        """A copy with other obstacles (and forbidden region)."""
        return replace(self, obstacles=tuple(obstacles), label=label,
                       forbidden=forbidden if forbidden is not None else self.forbidden)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for summary.json)."""
        return {
            "task": self.task,
            "label": self.label,
            "objects": {n: {"position": [round(float(v), 6) for v in p], "orientation": [round(float(v), 6) for v in q]}
                        for n, (p, q) in self.objects.items()},
            "sizes": {n: [float(v) for v in s] for n, s in self.sizes.items()},
            "forbidden": None if self.forbidden is None else {"surface": self.forbidden[0],
                                                              "region": [float(v) for v in self.forbidden[1]]},
            "obstacles": len(self.obstacles),
            "virtual_obstacles": self.virtual_obstacles,
        }


def body_pose(context: Context, name: str) -> tuple[np.ndarray, np.ndarray]:
    """World pose (position, xyzw) of body ``name``'s centre: its frame moved by ``body_at`` x size."""
    p, q = context.objects[name]
    offset = np.asarray(context.spec.bodies[name].body_at) * context.size(name)
    return np.asarray(p, float) + Rotation.from_quat(q).apply(offset), np.asarray(q, float)


def frame_position(context: Context, name: str, point: Any) -> np.ndarray:
    """World position of ``point`` (object frame of body ``name``, units of its size)."""
    p, q = context.objects[name]
    return np.asarray(p, float) + Rotation.from_quat(q).apply(np.asarray(point, float) * context.size(name))


def _place(task, body, size: np.ndarray, anchor_position: np.ndarray,
           parent: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The frame (position, xyzw) of a body whose anchor point is at ``anchor_position`` (z from the table with ``on``;
    in the ``parent`` frame (position, xyzw) of the body it is ``attached_to``)."""
    placement = body.placement
    R = Rotation.from_quat(placement.orientation)
    position = np.asarray(anchor_position, float) - R.apply(np.asarray(placement.anchor) * size)
    if placement.on == "table":
        centre = position + R.apply(np.asarray(body.body_at) * size)
        half_z = float(np.abs(R.as_matrix()[2]) @ (size / 2))   # the body's half extent along the vertical
        position[2] += task.layout.table.top + half_z - centre[2]
    if parent is not None:
        R_parent = Rotation.from_quat(parent[1])
        return np.asarray(parent[0], float) + R_parent.apply(position), (R_parent * R).as_quat()
    return position, np.asarray(placement.orientation, float)


def _context(task, drawn: dict[str, tuple[np.ndarray, np.ndarray]], seed: int | None) -> Context:
    objects, sizes = {}, {}
    for name, body in task.bodies.items():        # a body attached to another comes after it (task.py checks)
        size, anchor = drawn[name]
        attached = body.placement.attached_to
        objects[name] = _place(task, body, size, anchor, objects[attached] if attached else None)
        if body.size_ranges:
            sizes[name] = size
    return Context(task.name, objects, sizes=sizes, seed=seed, spec=task)


def default_context(task: Any) -> Context:
    """The nominal context of a task (each body at its ``at.position``, of its ``size``)."""
    task = task_of(task)
    return _context(task, {n: (np.asarray(b.size, float), np.asarray(b.placement.position, float))
                           for n, b in task.bodies.items()}, None)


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
    return _context(task, drawn, seed)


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
    from .obstacle_layouts import robot_reach, variant_obstacles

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


@lru_cache(maxsize=None)
def _home_q(robot: str, effector: tuple, orientation: tuple | None, seed: tuple | None) -> tuple[float, ...]:
    from .. import ik, robots
    from ..poses import pose_to_matrix

    chain = robots.load(robot)
    q0 = np.zeros(chain.n) if seed is None else np.asarray(seed, float)
    if len(q0) != chain.n:
        raise ConfigError(f"start.ik_seed: expected {chain.n} joint angles for robot {robot!r}, got {len(q0)}")
    q0 = np.clip(q0, chain.lower, chain.upper)
    if orientation is not None:
        res = ik.solve(chain, pose_to_matrix(np.asarray(effector), np.asarray(orientation)), q0=q0,
                       settings=ik.IKSettings.for_pose_targets())
    else:
        res = ik.solve(chain, np.asarray(effector), q0=q0)
    return tuple(float(v) for v in res.q)


def home_q(task: Any, robot: str | None = None) -> np.ndarray:
    """The start joints of ``robot`` (default: the task's) for ``task``: IK of its ``start.effector`` (and
    ``orientation``) from ``start.ik_seed`` — the seed is the task's robot's, or the one the file gives ``robot``
    (``ik_seed: {zora: [...], panda: [...]}``); a robot without one starts from its profile
    (:func:`dbnimit.robots.home.home_q`: the profile's seed for the task and its home position where it moves the
    task's; docs/robots.md). Cached."""
    from ..robots import profile_names
    from ..robots.home import home_q as profile_home_q

    task = task_of(task)
    s = task.start
    robot = task.robot if robot is None else robot
    seed = s.seed_for(robot, task.robot)           # the file's seed for this robot (ik_seed: {robot: [...]})
    if seed is not None or robot not in profile_names():
        return np.array(_home_q(robot, s.effector, s.orientation, seed))
    return profile_home_q(robot, s.effector, s.orientation, task.name)


# ---- the shipped thesis tasks' values, for code that predates task files (read from the files) ----

def _shipped(name: str):
    from .. import tasks
    from ..task import Task

    return Task.load(tasks.path(name))


TASKS = ("pick_and_place", "pouring", "whiteboard")
"""The three thesis tasks (chapter 6) shipped as task files with a simulated scene."""
TABLE_TOP = _shipped("pick_and_place").layout.table.top
"""Height (m) of the table top in the shipped thesis tasks."""
OBJECT_HALF = np.asarray(_shipped("pick_and_place").bodies["object"].size) / 2
BOTTLE_HALF = np.asarray(_shipped("pouring").bodies["bottle"].size) / 2
GLASS_HALF = np.asarray(_shipped("pouring").bodies["glass"].size) / 2
"""Half extents of the shipped tasks' pick-and-place box, bottle and glass (tasks/*.yaml)."""
CORNERS = tuple(_shipped("whiteboard").frames)
"""Names of the shipped whiteboard's corner frames (upper-left, upper-right, lower-right, lower-left)."""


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


def corner_positions(origin: np.ndarray, quat: np.ndarray, size: tuple[float, float]) -> np.ndarray:
    """World positions (4, 3) of a rectangle's corners ul, ur, lr, ll (the whiteboard's corner frames):
    ``origin`` is the upper-left corner, x to the right, y downwards (``quat``)."""
    w, h = size[0], size[1]
    local = np.array([[0.0, 0.0, 0.0], [w, 0.0, 0.0], [w, h, 0.0], [0.0, h, 0.0]])
    return np.asarray(origin, float) + Rotation.from_quat(quat).apply(local)
