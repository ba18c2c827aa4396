"""Obstacles as the inference sees them: spheres, oriented boxes, cylinders, capsules and convex pieces in world
coordinates (:mod:`dbnimit.shapes`).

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
    """A sphere (center, radius), an oriented box (center, half_extents, R), or a cylinder / capsule (center, radius,
    half_length along R's last column) in world coordinates (:mod:`dbnimit.shapes`)."""

    kind: str
    center: np.ndarray
    radius: float = 0.0
    half_extents: np.ndarray | None = None
    R: np.ndarray | None = None
    label: str = "obstacle"
    half_length: float = 0.0
    vertices: np.ndarray | None = None  # a convex piece's points (V, 3), world
    support: bool = False  # a surface objects stand on (the table): the carried object's spheres are exempt from it
    carried_free: bool = False  # an obstacle of the arm only: the carried object may come close (a glass it pours into)


def _obstacle_rotation(orientation, dim: int) -> np.ndarray:
    if orientation is None:
        return np.eye(dim)
    if dim == 2:
        a = float(np.asarray(orientation).reshape(-1)[0])
        return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return Rotation.from_quat(np.asarray(orientation, dtype=float)).as_matrix()


def make_obstacle(obstacle, dim: int, label: str) -> ObstacleData:
    """An ObstacleData from a dbnimit.Sphere/Box/Cylinder/Capsule-like object or a dict {center, radius | half_extents
    | radius + half_length + kind}."""
    get = (lambda k: obstacle.get(k)) if isinstance(obstacle, dict) else (lambda k: getattr(obstacle, k, None))
    kind = get("kind")
    if kind == "convex":
        from ..scene import Convex

        try:
            piece = Convex(vertices=get("vertices"))
        except SceneError as exc:
            raise SceneError(f"scene: obstacles[{label}].{exc}") from None
        if dim != 3:
            raise SceneError(f"scene: obstacles[{label}]: a convex piece is 3-D; the robot is {dim}-D")
        return ObstacleData("convex", piece.center, label=label, vertices=piece.vertices)
    center = get("center")
    expected = ("a Sphere(center, radius), Box(center, half_extents), Cylinder or Capsule(center, radius, half_length) "
                "or Convex(vertices)")
    if center is None:
        raise SceneError(f"scene: obstacles[{label}]: expected {expected}")
    center = np.asarray(center, dtype=float).reshape(-1)
    if center.shape != (dim,):
        raise SceneError(f"scene: obstacles[{label}].center: expected {dim} coordinates, got {center.shape[0]}")
    if kind in ("cylinder", "capsule"):
        radius, half_length = get("radius"), get("half_length")
        for name, value in (("radius", radius), ("half_length", half_length)):
            if value is None or not float(value) > 0:
                raise SceneError(f"scene: obstacles[{label}].{name} = {value}; expected > 0 (a {kind})")
        return ObstacleData(kind, center, radius=float(radius), R=_obstacle_rotation(get("orientation"), dim),
                            label=label, half_length=float(half_length))
    if kind not in (None, "sphere", "box"):
        raise SceneError(f"scene: obstacles[{label}].kind = {kind!r}; expected sphere, box, cylinder, capsule or convex")
    if get("radius") is not None and kind != "box":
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
    return ObstacleData("box", center, half_extents=half, R=_obstacle_rotation(get("orientation"), dim), label=label)
