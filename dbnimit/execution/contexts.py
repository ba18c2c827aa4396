"""The scene of each thesis task in Zora's workspace: a default context and random new ones.

A :class:`Context` says where the task's objects are (names as the demonstrator uses them:
``object``/``target``, ``bottle``/``glass``, ``board`` + its four corners), the board's size,
obstacles, and the geometry of the simulated bodies. Random contexts draw object positions,
board size and board position from ranges inside Zora's reach (shoulder at (0.15, 0, 1.00) m,
0.8 m reach, docs/robots.md) on a table in front of the robot. Ranges are documented in
docs/tutorial.md ("Contexts"); they are not tied to the demonstrations, so a drawn context is a
new one (the demonstrator draws its own, thesis §6.1.1/§6.2.1/§6.3.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..scene import Box, Scene, Sphere

__all__ = [
    "TASKS",
    "TABLE_TOP",
    "TABLE_CENTER",
    "TABLE_HALF_EXTENTS",
    "OBJECT_HALF",
    "BOTTLE_HALF",
    "GLASS_HALF",
    "SPONGE_SIZE",
    "BOARD_X",
    "CORNERS",
    "Context",
    "default_context",
    "sample_context",
    "sample_contexts",
    "board_rotation",
    "corner_positions",
    "zora_home_q",
    "with_patch",
    "START",
    "PICK_TARGET",
    "PICK_OBJECT_RANGE",
    "POUR_BOTTLE_RANGE",
    "POUR_GLASS_RANGE",
]

TASKS = ("pick_and_place", "pouring", "whiteboard")
"""The three thesis tasks (chapter 6) reproduced on Zora."""

TABLE_TOP = 0.75
"""Height of the table top (m) in front of Zora."""
TABLE_CENTER = np.array([0.65, 0.0, 0.0])
"""Where the box table stands on the floor (centre of its footprint)."""
TABLE_HALF_EXTENTS = np.array([0.28, 0.6, TABLE_TOP / 2])
"""Half extents of the box table: from x = 0.37 m to 0.93 m, y = ±0.6 m."""
OBJECT_HALF = np.array([0.02, 0.02, 0.04])
"""The pick-and-place object: a 4 × 4 × 8 cm box (its position is its centre)."""
BOTTLE_HALF = np.array([0.025, 0.025, 0.10])
"""The bottle: 5 × 5 × 20 cm (the demonstrator's is 7 cm wide, as wide as Zora's open gripper); its
mouth is the centre of its top face."""
GLASS_HALF = np.array([0.04, 0.04, 0.05])
"""The glass: 8 × 8 × 10 cm, as the demonstrator's; its rim is the centre of its top face."""
SPONGE_SIZE = np.array([0.10, 0.07])
"""The sponge's footprint on the board (m, along the board's x and y): the demonstrator's sponge,
held with its long side across the vertical strokes."""
BOARD_X = 0.62
"""Distance (m, world x) of the vertical whiteboard's plane from Zora's base."""
CORNERS = ("corner_ul", "corner_ur", "corner_lr", "corner_ll")
"""Names of the board's corner frames (upper-left, upper-right, lower-right, lower-left)."""


@dataclass(frozen=True)
class Context:
    """Where a task's objects are in one reproduction, and the obstacles.

    ``objects`` maps names to ``(position (3,), xyzw (4,))``; ``board_size`` (width, height) m and
    ``patch`` (x0, y0, x1, y1) — a forbidden rectangle in board coordinates, fig 6.17 — only for
    the whiteboard. ``label`` says which variant it is (e.g. "column"). ``virtual_obstacles``: the
    obstacles exist in the robot's model only (the thesis removed the patch's marker but "kept it
    in the internal memory of the robot", §6.3.2); clearance is then measured on the model.
    """

    task: str
    objects: dict[str, tuple[np.ndarray, np.ndarray]]
    obstacles: tuple[Sphere | Box, ...] = ()
    board_size: tuple[float, float] | None = None
    patch: tuple[float, float, float, float] | None = None
    label: str = "free"
    seed: int | None = None
    virtual_obstacles: bool = False

    def position(self, name: str) -> np.ndarray:
        """World position (3,) of a named object."""
        return np.asarray(self.objects[name][0], dtype=float)

    def orientation(self, name: str) -> np.ndarray:
        """World orientation (xyzw) of a named object."""
        return np.asarray(self.objects[name][1], dtype=float)

    def scene_objects(self) -> dict[str, dict[str, list[float]]]:
        """The objects as a Scene wants them; the whiteboard's corners are added from board pose and size."""
        out = {name: {"position": list(map(float, p)), "orientation": list(map(float, q))}
               for name, (p, q) in self.objects.items()}
        if self.task == "whiteboard":
            quat = self.orientation("board")
            for name, p in zip(CORNERS, corner_positions(self.position("board"), quat, self.board_size)):
                out[name] = {"position": p.tolist(), "orientation": list(map(float, quat))}
        return out

    def scene(self, start_q: np.ndarray | str | None = "default", robot: str = "zora") -> Scene:
        """The :class:`dbnimit.Scene` of this context: objects, obstacles and the robot's start: joint
        angles, ``"home"`` (:func:`zora_home_q` of ``robot``), ``None`` (free: the inference picks the start with
        the rest of the trajectory and the simulated robot starts there) or ``"default"``
        (:data:`START`: per task, whichever measured better)."""
        if isinstance(start_q, str) and start_q == "default":
            start_q = START[self.task]
        if isinstance(start_q, str):
            if start_q != "home":
                raise ConfigError(f"start_q: expected joint angles, 'home' or None, got {start_q!r}")
            start_q = zora_home_q(self.task, robot)
        return Scene(objects=self.scene_objects(), obstacles=list(self.obstacles), start_q=start_q)

    def with_obstacles(self, obstacles: list[Sphere | Box], label: str,
                       patch: tuple[float, float, float, float] | None = None) -> "Context":
        """A copy with other obstacles (and forbidden patch)."""
        return replace(self, obstacles=tuple(obstacles), label=label, patch=patch if patch is not None else self.patch)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for summary.json and scene files)."""
        return {
            "task": self.task,
            "label": self.label,
            "objects": {n: {"position": [round(float(v), 6) for v in p], "orientation": [round(float(v), 6) for v in q]}
                        for n, (p, q) in self.objects.items()},
            "board_size": None if self.board_size is None else [float(v) for v in self.board_size],
            "patch": None if self.patch is None else [float(v) for v in self.patch],
            "obstacles": len(self.obstacles),
            "virtual_obstacles": self.virtual_obstacles,
        }


START = {"pick_and_place": "home", "pouring": "home", "whiteboard": "home"}
"""Zora's start per task: :func:`zora_home_q`. Pouring's home holds the gripper as for the side grasp
(:data:`HOME_ORIENTATION`). Measured (perceived demonstrations, 21 contexts): a free start (the inference
picks q_0) landed 12 of 21 batch plans on another IK branch for the first slices, flipping back within
two slices (time scale 6-10) and sweeping the gripper into the bottle in 5; the ready pose 21 of 22
succeed, ground truth 21 of 22 (at (0.30, -0.17, 0.92), 4 cm nearer the bottles, 19 and 20 of 21: the
gripper clipped near bottles on its way). A position-only home made Zora swing its wrist through the bottle."""


def with_patch(context: Context, fraction: tuple[float, float, float, float] = (0.4, 0.35, 0.6, 0.65),
               thickness: float = 0.03, grow: float = 0.03) -> Context:
    """The whiteboard ``context`` with a forbidden patch (thesis fig 6.17): a rectangle given as
    fractions (x0, y0, x1, y1) of the board, covered by a box obstacle ``thickness`` m deep in front
    of the board and ``grow`` m larger on every side. The box is not grown by half a sponge: Zora's
    collision spheres around the tool already span about the sponge's footprint (±5.6 × ±2.6 cm about
    the tip against the sponge's ±5 × ±3.5 cm), so keeping them out of the box keeps the sponge off the
    patch; half a sponge on top kept the tip a whole sponge away and coverage of the rest below 90 %.
    The obstacle is virtual, as in the thesis (in the robot's model only)."""
    if context.task != "whiteboard":
        raise ConfigError(f"with_patch: expected a whiteboard context, got {context.task!r}")
    w, h = context.board_size
    x0, y0, x1, y1 = fraction[0] * w, fraction[1] * h, fraction[2] * w, fraction[3] * h
    quat = context.orientation("board")
    half = np.array([(x1 - x0) / 2 + grow, (y1 - y0) / 2 + grow, thickness / 2])
    centre = context.position("board") + Rotation.from_quat(quat).apply([(x0 + x1) / 2, (y0 + y1) / 2, -thickness / 2])
    return replace(context.with_obstacles([Box(center=centre, half_extents=half, orientation=quat)], "patch",
                                          patch=(x0, y0, x1, y1)), virtual_obstacles=True)


def board_rotation(yaw: float = 0.0) -> Rotation:
    """Orientation of a vertical board facing Zora: x to the right (world −y), y downwards, z = x × y
    (into the board, world +x); ``yaw`` turns the board about the world vertical."""
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    return Rotation.from_euler("z", yaw) * Rotation.from_matrix(R)


def corner_positions(origin: np.ndarray, quat: np.ndarray, size: tuple[float, float]) -> np.ndarray:
    """World positions (4, 3) of the board's corners ul, ur, lr, ll; ``origin`` is the upper-left corner."""
    w, h = size
    local = np.array([[0.0, 0.0, 0.0], [w, 0.0, 0.0], [w, h, 0.0], [0.0, h, 0.0]])
    return np.asarray(origin, float) + Rotation.from_quat(quat).apply(local)


PICK_TARGET = np.array([0.47, 0.16])
"""The pick-and-place target (x, y) on Zora's table: fixed, as in the thesis's experiment (§6.1.1)."""
PICK_OBJECT_RANGE = (np.array([0.42, -0.22]), np.array([0.52, -0.12]))
"""Where new pick-and-place objects are drawn (x, y lower and upper bounds): the target lies +0.28 to
+0.38 m in y and -0.05 to +0.05 m in x from them, inside the offsets the demonstrations teach."""


POUR_BOTTLE_RANGE = (np.array([0.40, -0.16]), np.array([0.46, -0.10]))
POUR_GLASS_RANGE = (np.array([0.42, 0.08]), np.array([0.50, 0.14]))
"""Where new pouring bottles and glasses are drawn: the glass lies +0.18 to +0.30 m in y and -0.04 to
+0.10 m in x from the bottle, inside the demonstrations' offsets (+0.18 to +0.38, -0.06 to +0.14)."""


def _identity() -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, 1.0])


def _pick_and_place(object_xy: np.ndarray, target_xy: np.ndarray, seed: int | None) -> Context:
    obj = np.r_[object_xy, TABLE_TOP + OBJECT_HALF[2]]
    target = np.r_[target_xy, TABLE_TOP]
    return Context("pick_and_place", {"object": (obj, _identity()), "target": (target, _identity())}, seed=seed)


def _pouring(bottle_xy: np.ndarray, glass_xy: np.ndarray, seed: int | None) -> Context:
    bottle = np.r_[bottle_xy, TABLE_TOP + BOTTLE_HALF[2]]
    glass = np.r_[glass_xy, TABLE_TOP + GLASS_HALF[2]]
    return Context("pouring", {"bottle": (bottle, _identity()), "glass": (glass, _identity())}, seed=seed)


def _whiteboard(center_yz: np.ndarray, size: tuple[float, float], seed: int | None) -> Context:
    rot = board_rotation()
    w, h = size
    centre = np.array([BOARD_X, center_yz[0], center_yz[1]])
    origin = centre - rot.apply([w / 2, h / 2, 0.0])
    return Context("whiteboard", {"board": (origin, rot.as_quat())}, board_size=(float(w), float(h)), seed=seed)


def default_context(task: str) -> Context:
    """The nominal context of a task (what `dbnimit demo` reproduces in)."""
    _check_task(task)
    if task == "pick_and_place":
        return _pick_and_place(np.array([0.46, -0.17]), PICK_TARGET, None)
    if task == "pouring":
        return _pouring(np.array([0.43, -0.12]), np.array([0.46, 0.08]), None)
    return _whiteboard(np.array([0.0, 1.05]), (0.28, 0.2), None)


def sample_context(task: str, rng: np.random.Generator, seed: int | None = None) -> Context:
    """A random context of ``task`` in Zora's workspace (ranges: docs/tutorial.md, "Contexts")."""
    _check_task(task)
    if task == "pick_and_place":
        return _pick_and_place(rng.uniform(PICK_OBJECT_RANGE[0], PICK_OBJECT_RANGE[1]), PICK_TARGET, seed)
    if task == "pouring":
        return _pouring(rng.uniform(*POUR_BOTTLE_RANGE), rng.uniform(*POUR_GLASS_RANGE), seed)
    size = (float(rng.uniform(0.24, 0.31)), float(rng.uniform(0.18, 0.25)))
    return _whiteboard(rng.uniform([-0.06, 1.0], [0.06, 1.1]), size, seed)


def sample_contexts(task: str, n: int, seed: int = 0) -> list[Context]:
    """``n`` random contexts of ``task``, reproducible from ``seed``."""
    if n < 1:
        raise ConfigError(f"sample_contexts: n: expected at least 1 context, got {n}")
    rng = np.random.default_rng(seed)
    return [sample_context(task, rng, seed=seed * 1000 + k) for k in range(n)]


def _check_task(task: str) -> None:
    if task not in TASKS:
        raise ConfigError(f"task: expected one of {', '.join(TASKS)}, got {task!r}")


HOME_EFFECTOR = {
    "pick_and_place": np.array([0.42, 0.0, 1.2]),
    "pouring": np.array([0.26, -0.20, 0.95]),
    "whiteboard": np.array([0.47, 0.0, 1.05]),
}
"""Where Zora's gripper starts, per task: above the table / beside the bottles / in front of the board (m)."""
HOME_ORIENTATION = {"pouring": np.array([0.5, 0.5, 0.5, 0.5])}
"""The gripper's start orientation (xyzw) where the home is a pose: pouring's side grasp (approach axis
world +x, fingers closing along world y; :func:`dbnimit.execution.synthetic.side_grasp_rotation`)."""

def zora_home_q(task: str = "pick_and_place", robot: str = "zora") -> np.ndarray:
    """The robot's start configuration for ``task``: IK of :data:`HOME_EFFECTOR`, with :data:`HOME_ORIENTATION`
    where given, from the robot profile's bent seed (:func:`dbnimit.robots.home.home_q`; cached)."""
    from ..robots.home import home_q

    _check_task(task)
    return home_q(robot, HOME_EFFECTOR[task], HOME_ORIENTATION.get(task), task)
