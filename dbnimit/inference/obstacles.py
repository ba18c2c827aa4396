"""Obstacles as the inference sees them: a sphere or an oriented box in world coordinates.

Their own module so that factor types (obstacle, grasp approach) read them without importing the problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import SceneError

__all__ = ["ObstacleData", "make_obstacle"]


@dataclass
class ObstacleData:
    """A sphere (center, radius) or an oriented box (center, half_extents, R) in world coordinates."""

    kind: str
    center: np.ndarray
    radius: float = 0.0
    half_extents: np.ndarray | None = None
    R: np.ndarray | None = None
    label: str = "obstacle"


def make_obstacle(obstacle, dim: int, label: str) -> ObstacleData:
    """An ObstacleData from a dbnimit.Sphere/Box-like object or a dict {center, radius | half_extents}."""
    get = (lambda k: obstacle.get(k)) if isinstance(obstacle, dict) else (lambda k: getattr(obstacle, k, None))
    center = get("center")
    if center is None:
        raise SceneError(f"scene: obstacles[{label}]: expected a Sphere(center, radius) or Box(center, half_extents)")
    center = np.asarray(center, dtype=float).reshape(-1)
    if center.shape != (dim,):
        raise SceneError(f"scene: obstacles[{label}].center: expected {dim} coordinates, got {center.shape[0]}")
    if get("radius") is not None:
        radius = float(get("radius"))
        if not radius > 0:
            raise SceneError(f"scene: obstacles[{label}].radius = {radius}; expected > 0")
        return ObstacleData("sphere", center, radius=radius, label=label)
    half = get("half_extents")
    if half is None:
        raise SceneError(f"scene: obstacles[{label}]: expected a radius (sphere) or half_extents (box)")
    half = np.asarray(half, dtype=float).reshape(-1)
    if half.shape != (dim,) or not np.all(half > 0):
        raise SceneError(f"scene: obstacles[{label}].half_extents: expected {dim} positive numbers, got {half}")
    orientation = get("orientation")
    if orientation is None:
        R = np.eye(dim)
    elif dim == 2:
        a = float(np.asarray(orientation).reshape(-1)[0])
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    else:
        R = Rotation.from_quat(np.asarray(orientation, dtype=float)).as_matrix()
    return ObstacleData("box", center, half_extents=half, R=R, label=label)
