"""What an obstacle layout needs to know of the robot it is placed for: its base, its start and its hand.

A task file's variant numbers are for the task's own robot; :mod:`dbnimit.execution.obstacle_layouts` places them
for another one from its :class:`Reach` (docs/benchmarks.md, "Robots"). The scene check uses :func:`open_gripper`
for the start (every run starts with the gripper open).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Reach", "robot_reach", "open_gripper", "HAND_REACH"]

HAND_REACH = 0.12
"""m: the robot's collision spheres whose centre lies this close to the tool point are its hand."""


@dataclass(frozen=True)
class Reach:
    """What a layout needs of a robot: its base (the first joint's origin, (3,)), its collision spheres at the
    task's start configuration with the gripper open (``home_centers`` (S, 3), ``home_radii`` (S,)) and how far its
    hand's spheres reach from the tool point along the tool's x and y (``hand`` (2,), m: across the approach axis)."""

    robot: str
    base: np.ndarray
    home_centers: np.ndarray
    home_radii: np.ndarray
    hand: np.ndarray

    @property
    def sideways(self) -> float:
        """How far (m) the hand reaches sideways from the tool point, in any direction about the approach axis."""
        return float(np.max(self.hand))


def open_gripper(chain: Any) -> np.ndarray:
    """(S,) bool: the robot's collision spheres that act with its gripper open (all of them for a sphere table
    without gripper states)."""
    spheres = getattr(chain, "collision_spheres", None)
    states = getattr(spheres, "states", None)
    if states is None or all(s == "any" for s in states):
        return np.ones(len(chain.sphere_radii), bool)
    return np.asarray(spheres.in_state("open"), bool)


_CACHE: dict[tuple[str, str | None, str], Reach] = {}


def robot_reach(context: Any, robot: str | None = None) -> Reach:
    """The :class:`Reach` of ``robot`` (default: the task's) at the start of ``context``'s task (cached per task
    and robot)."""
    from .. import robots
    from ..placement import start_joints

    task = context.spec
    robot = robot or task.robot
    key = (task.name, task.source, robot)
    if key not in _CACHE:
        chain = robots.load(robot)
        q = start_joints(task, robot)
        tip = np.asarray(chain.fk(q), float)
        acting = open_gripper(chain)
        centers = np.asarray(chain.sphere_centers(q), float)[acting]
        radii = np.asarray(chain.sphere_radii, float)[acting]
        near = np.linalg.norm(centers - tip[:3, 3], axis=1) <= HAND_REACH
        local = (centers[near] - tip[:3, 3]) @ tip[:3, :3]
        hand = np.max(np.abs(local[:, :2]) + radii[near][:, None], axis=0) if near.any() else np.zeros(2)
        zero = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
        base = np.asarray(chain.state(zero[None], spheres=False).joint_origins[0], float).reshape(-1, 3)[0]
        _CACHE[key] = Reach(robot, base, centers, radii, hand)
    return _CACHE[key]
