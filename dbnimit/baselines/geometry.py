"""The baselines' view of a scene's obstacles: the nearest obstacle of every query point.

The potential field of thesis §5.4.2 pushes each collision sphere along the outward direction
from the nearest obstacle surface; A*'s sphere-model collision check (§5.4.3) compares the
signed distance with the sphere's radius. The signed distance and its gradient (the outward
direction) come from :mod:`dbnimit.geometry`, the implementation the obstacle factors use too;
this module validates the scene's obstacles and reduces over them to the nearest one.
Obstacles are read by attribute (``center`` + ``radius`` for a sphere; ``center`` +
``half_extents`` + optional xyzw ``orientation`` for a box, ``kind`` + ``radius`` + ``half_length`` for a
cylinder or capsule), so any object shaped like :class:`dbnimit.Sphere` / :class:`dbnimit.Box` /
:class:`dbnimit.Cylinder` / :class:`dbnimit.Capsule` works.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import SceneError
from ..geometry import ObstacleArrays, distances

__all__ = ["ObstacleSet", "ClosestObstacle"]


@dataclass(frozen=True)
class ClosestObstacle:
    """Per query point: signed distance to the nearest obstacle surface (negative inside), the
    closest surface point and the unit outward direction (from the surface towards the point)."""

    distance: np.ndarray  # (...,)
    point: np.ndarray  # (..., 3)
    direction: np.ndarray  # (..., 3)
    index: np.ndarray  # (...,) index of the nearest obstacle in the scene's list


def _validated(obstacles: Sequence[Any]) -> list[Any]:
    """The obstacles, checked: a finite 3-D centre and a positive radius or three positive half extents."""
    for k, ob in enumerate(obstacles):
        center = np.asarray(getattr(ob, "center", None), dtype=float)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise SceneError(f"scene.obstacles[{k}].center: expected 3 finite numbers, got {center!r}")
        kind = getattr(ob, "kind", None)
        if kind == "convex":
            verts = np.asarray(getattr(ob, "vertices", None), dtype=float)
            if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) < 4:
                raise SceneError(f"scene.obstacles[{k}].vertices: expected at least 4 [x, y, z] points, got {verts!r}")
        elif kind in ("cylinder", "capsule"):
            for name in ("radius", "half_length"):
                if not float(getattr(ob, name, 0.0) or 0.0) > 0:
                    raise SceneError(f"scene.obstacles[{k}].{name}: expected a positive number, got "
                                     f"{getattr(ob, name, None)!r}")
        elif getattr(ob, "radius", None) is not None and kind != "box":
            if not float(ob.radius) > 0:
                raise SceneError(f"scene.obstacles[{k}].radius: expected a positive radius, got {ob.radius}")
        elif getattr(ob, "half_extents", None) is not None:
            half = np.asarray(ob.half_extents, dtype=float)
            if half.shape != (3,) or not np.all(half > 0):
                raise SceneError(f"scene.obstacles[{k}].half_extents: expected 3 positive numbers, got {half!r}")
        else:
            raise SceneError(
                f"scene.obstacles[{k}]: expected a Sphere (center, radius), a Box (center, half_extents) or a "
                f"Cylinder / Capsule (center, radius, half_length)"
            )
    return list(obstacles)


class ObstacleSet:
    """The obstacles of a scene as arrays (:class:`dbnimit.geometry.ObstacleArrays`), with
    vectorised nearest-obstacle queries."""

    def __init__(self, obstacles: Sequence[Any] = ()):
        self.arrays = ObstacleArrays(_validated(obstacles))

    def __len__(self) -> int:
        return len(self.arrays)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) of every point (..., 3) to the nearest obstacle (+inf with none).

        The fast path of :meth:`closest` for collision checks (no closest points or directions).
        """
        points = np.asarray(points, dtype=float)
        if not len(self):
            return np.full(points.shape[:-1], np.inf)
        return distances(self.arrays, points)[0].min(axis=-1)

    def closest(self, points: np.ndarray) -> ClosestObstacle:
        """Nearest obstacle of every point ``(..., 3)``; with no obstacles, distance is +inf."""
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        if not len(self):
            return ClosestObstacle(np.full(lead, np.inf), np.full(lead + (3,), np.nan), np.zeros(lead + (3,)),
                                   np.full(lead, -1))
        sd, gradient = distances(self.arrays, points)
        best = np.argmin(sd, axis=-1)
        d = np.take_along_axis(sd, best[..., None], axis=-1)[..., 0]
        grads = gradient(np.ones(lead, dtype=bool)).reshape(lead + (len(self), 3))
        u = np.take_along_axis(grads, best[..., None, None], axis=-2)[..., 0, :]
        return ClosestObstacle(d, points - d[..., None] * u, u, best)
