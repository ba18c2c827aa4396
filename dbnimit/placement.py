"""Where a task's bodies stand in one reproduction: the :class:`Context`, the geometry that places the bodies
of a :class:`~dbnimit.task.Task` and the robot's start joints.

Everything here takes a Task already read; :mod:`.contexts` reads task files by name and draws random contexts,
and a task file's own checks at load (:mod:`dbnimit.task_checks`) place its bodies with these functions.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import ConfigError, SceneError
from .scene import Box, Scene, Sphere

__all__ = ["Context", "body_pose", "frame_position", "place_body", "context_from", "nominal_context",
           "start_joints"]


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
            start_q = start_joints(self.spec, robot)
        return Scene(objects=self.scene_objects(), obstacles=list(self.obstacles) + self.body_obstacles(),
                     start_q=start_q, supports=self.supports(), arm_obstacles=self.body_obstacles(arm_only=True))

    def supports(self) -> list[Box]:
        """The task's table as a box (its top at the table's height), or nothing: a support of the planner's scene."""
        layout = getattr(self.spec, "layout", None)
        table = None if layout is None else layout.table
        if table is None:
            return []
        size, foot = np.asarray(table.size, float), np.asarray(table.center, float)
        return [Box(center=[foot[0], foot[1], foot[2] + size[2] / 2], half_extents=size / 2)]

    def body_obstacles(self, arm_only: bool = False) -> list[Box]:
        """The boxes of the bodies the task file marks ``avoid: true`` (``arm_only``: ``avoid: arm``; a compound: each
        part), where they stand in this context: obstacles of the planner's scene (the simulator builds the bodies
        themselves)."""
        out: list[Box] = []
        bodies = self.spec.bodies if self.spec is not None else {}
        for name, body in bodies.items():
            if body.avoid and (body.avoid == "arm") == arm_only:
                out.extend(self.body_boxes(name))
        return out

    def body_boxes(self, name: str) -> list[Box]:
        """The boxes of body ``name`` (a compound: each part) where it stands in this context, turned with it."""
        centre, quat = body_pose(self, name)
        R = Rotation.from_quat(quat)
        return [Box(center=centre + R.apply(c), half_extents=half, orientation=quat)
                for c, half in self.spec.bodies[name].boxes(self.size(name))]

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


def place_body(task, body, size: np.ndarray, anchor_position: np.ndarray,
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


def context_from(task, drawn: dict[str, tuple[np.ndarray, np.ndarray]], seed: int | None) -> Context:
    """The context of ``task`` whose bodies have the drawn (size, anchor position) each."""
    objects, sizes = {}, {}
    for name, body in task.bodies.items():        # a body attached to another comes after it (task.py checks)
        size, anchor = drawn[name]
        attached = body.placement.attached_to
        objects[name] = place_body(task, body, size, anchor, objects[attached] if attached else None)
        if body.size_ranges:
            sizes[name] = size
    return Context(task.name, objects, sizes=sizes, seed=seed, spec=task)


def nominal_context(task: Any) -> Context:
    """The nominal context of a Task (each body at its ``at.position``, of its ``size``)."""
    return context_from(task, {n: (np.asarray(b.size, float), np.asarray(b.placement.position, float))
                               for n, b in task.bodies.items()}, None)


@lru_cache(maxsize=None)
def _ik_start(robot: str, effector: tuple, orientation: tuple | None, seed: tuple | None) -> tuple[float, ...]:
    from . import ik, robots
    from .poses import pose_to_matrix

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


def start_joints(task: Any, robot: str | None = None) -> np.ndarray:
    """The start joints of ``robot`` (default: the task's) for a Task: see :func:`dbnimit.execution.contexts.home_q`."""
    from .robots import profile_names
    from .robots.home import home_q as profile_home_q

    s = task.start
    robot = task.robot if robot is None else robot
    seed = s.seed_for(robot, task.robot)           # the file's seed for this robot (ik_seed: {robot: [...]})
    if seed is not None or robot not in profile_names():
        return np.array(_ik_start(robot, s.effector, s.orientation, seed))
    return profile_home_q(robot, s.effector, s.orientation, task.name)
