"""Collision sphere model of a robot: rows ``[link, x, y, z, r]`` read from a CSV table.

Each sphere is fixed in one link's frame (centre in that frame, radius in metres). The spheres
cover the link's collision geometry, so the distance from the spheres to an obstacle is a lower
bound of the true distance, and at most ``padding`` below it (the largest gap between a sphere
surface and the geometry it covers). Obstacle factors use the hinge on this signed distance.

A sphere belongs to a gripper state (optional column ``state``): ``any`` (the links themselves),
``open`` (the fingers at their open position: the space between them, the grasped object's
place, is free) or ``closed`` (the fingers swept over their travel: wherever they close on an
object). All spheres together cover the robot at every opening; :meth:`CollisionSpheres.for_gripper`
keeps one state's model and :func:`gripper_masks` says per time slice which spheres act. An ``open``
sphere names the gripper link it covers (optional column ``finger``) and a ``# widths:`` line gives the
width between the fingers from open to closed: :mod:`dbnimit.robots.opening` moves the open spheres
with their links to the opening the gripper has on a grasped object (a closed model as tight as the open one).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RobotModelError
from ..grasping import closed_slices

__all__ = ["CollisionSpheres", "load_spheres_csv", "gripper_masks", "GRIPPER_STATES"]

CSV_HEADER = ["link", "x", "y", "z", "r"]
OPTIONAL_COLUMN = "pad"
STATE_COLUMN = "state"
FINGER_COLUMN = "finger"
GRIPPER_STATES = ("any", "open", "closed")
"""A sphere's gripper state: part of the model always, with the gripper open, or with it closed."""


@dataclass(frozen=True)
class CollisionSpheres:
    """Spheres ``links[s]``, ``centers[s]`` (in the link frame), ``radii[s]``; ``paddings[s]`` (m)
    is the largest distance from sphere s's surface to the robot geometry, ``padding`` their max;
    ``states[s]`` the gripper state the sphere belongs to (:data:`GRIPPER_STATES`; empty: all ``any``);
    ``fingers[s]`` the gripper link a finger sphere covers ("" for the others; empty: none); ``widths`` the width (m)
    between the fingers at evenly spaced gripper positions from open to closed (empty: not recorded)."""

    links: tuple[str, ...]
    centers: np.ndarray
    radii: np.ndarray
    paddings: np.ndarray
    padding: float = 0.0
    source: str = "<memory>"
    states: tuple[str, ...] = ()
    fingers: tuple[str, ...] = ()
    widths: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.states:
            object.__setattr__(self, "states", ("any",) * len(self.links))
        if not self.fingers:
            object.__setattr__(self, "fingers", ("",) * len(self.links))
        if len(self.fingers) != len(self.links):
            raise RobotModelError(f"{self.source}: fingers: expected one gripper link name (or '') per sphere")
        if len(self.states) != len(self.links) or not set(self.states) <= set(GRIPPER_STATES):
            raise RobotModelError(f"{self.source}: states: expected one of {list(GRIPPER_STATES)} per sphere")

    @classmethod
    def empty(cls) -> "CollisionSpheres":
        """No spheres (the robot has no sphere model)."""
        return cls((), np.zeros((0, 3)), np.zeros(0), np.zeros(0), 0.0, "<none>")

    def subset(self, keep: list[int]) -> "CollisionSpheres":
        """The spheres with indices ``keep``."""
        return CollisionSpheres(tuple(self.links[i] for i in keep), self.centers[keep], self.radii[keep],
                                self.paddings[keep], self.padding, self.source, tuple(self.states[i] for i in keep),
                                tuple(self.fingers[i] for i in keep), self.widths)

    def in_state(self, state: str) -> np.ndarray:
        """(S,) bool: the spheres that are part of the model with the gripper ``state`` (``open`` / ``closed``)."""
        if state not in GRIPPER_STATES[1:]:
            raise RobotModelError(f"{self.source}: gripper state {state!r}: expected one of {list(GRIPPER_STATES[1:])}")
        return np.array([s in ("any", state) for s in self.states], dtype=bool)

    def for_gripper(self, state: str) -> "CollisionSpheres":
        """The model with the gripper ``state`` (``open``: fingers open; ``closed``: fingers anywhere in their travel)."""
        return self.subset(list(np.flatnonzero(self.in_state(state))))

    def __len__(self) -> int:
        return len(self.links)

    def rows(self) -> list[tuple[str, float, float, float, float]]:
        """The table as rows ``(link, x, y, z, r)``."""
        return [(l, *map(float, c), float(r)) for l, c, r in zip(self.links, self.centers, self.radii)]


def load_spheres_csv(path: str | Path) -> CollisionSpheres:
    """Read a sphere table: header ``link,x,y,z,r`` (optional columns ``pad``, per-sphere padding, ``state`` and
    ``finger``, see the module docstring); ``#`` lines are comments, ``# padding: 0.01`` gives the overall padding
    (default: the largest ``pad``), ``# widths: 0.08 ... 0.0`` the gripper's widths. Bad rows raise RobotModelError
    naming the file, line and column."""
    path = Path(path)
    if not path.is_file():
        raise RobotModelError(f"{path}: collision sphere table not found")
    padding = None
    widths: tuple[float, ...] = ()
    lines: list[tuple[int, str]] = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        stripped = line.strip()
        if stripped.startswith("#"):
            key, _, value = stripped[1:].partition(":")
            if key.strip() == "padding":
                try:
                    padding = float(value)
                except ValueError:
                    raise RobotModelError(f"{path}: line {number}: padding {value.strip()!r}: expected a number (m)") from None
            if key.strip() == "widths":
                try:
                    widths = tuple(float(v) for v in value.split())
                except ValueError:
                    widths = ()
                if len(widths) < 2 or not all(np.isfinite(w) and w >= 0 for w in widths):
                    raise RobotModelError(f"{path}: line {number}: widths {value.strip()!r}: expected two or more "
                                          "widths >= 0 (m) from open to closed")
            continue
        if stripped:
            lines.append((number, line))
    header = [c.strip() for c in next(csv.reader([lines[0][1]]))] if lines else []
    optional = [OPTIONAL_COLUMN, STATE_COLUMN, FINGER_COLUMN]
    if header not in [CSV_HEADER + optional[:k] for k in range(4)]:
        raise RobotModelError(f"{path}: expected the header line {','.join(CSV_HEADER)}[,{OPTIONAL_COLUMN}[,{STATE_COLUMN}"
                              f"[,{FINGER_COLUMN}]]], got {header}")
    columns = len(header)
    links, values, states, fingers = [], [], [], []
    for number, line in lines[1:]:
        row = [c.strip() for c in next(csv.reader([line]))]
        if len(row) != columns:
            raise RobotModelError(f"{path}: line {number}: expected {columns} columns {header}, got {len(row)}")
        fingers.append(row.pop() if columns == 8 else "")
        state = row.pop() if columns >= 7 else "any"
        if state not in GRIPPER_STATES:
            raise RobotModelError(f"{path}: line {number}: state {state!r}: expected one of {list(GRIPPER_STATES)}")
        try:
            numbers = [float(v) for v in row[1:]] + ([0.0] if columns == 5 else [])
        except ValueError:
            raise RobotModelError(f"{path}: line {number}: {header[1:6]} must be numbers, got {row[1:]}") from None
        if not numbers[3] > 0 or numbers[4] < 0 or not np.all(np.isfinite(numbers)):
            raise RobotModelError(f"{path}: line {number}: expected finite numbers, radius r > 0 and pad >= 0, got {row[1:]}")
        links.append(row[0])
        values.append(numbers)
        states.append(state)
    array = np.array(values, dtype=float).reshape(-1, 5)
    if padding is None:
        padding = float(array[:, 4].max()) if len(array) else 0.0
    if columns == 5:
        array[:, 4] = padding
    return CollisionSpheres(tuple(links), array[:, :3].copy(), array[:, 3].copy(), array[:, 4].copy(), padding, str(path),
                            tuple(states), tuple(fingers), widths)


def gripper_masks(spheres: CollisionSpheres, grasp) -> np.ndarray:
    """(L, S) bool: the spheres that act at each slice, from the per-slice probability ``grasp`` (L,) that the
    gripper is closed (the skill's learned grasp, ``problem.grasp``): the ``closed`` model where it is >= 0.5,
    the ``open`` one elsewhere; without a grasp signal (None) every sphere acts (the model for every opening)."""
    if grasp is None:
        return np.ones((1, len(spheres)), dtype=bool)
    closed = closed_slices(grasp)
    return np.where(closed[:, None], spheres.in_state("closed")[None], spheres.in_state("open")[None])
