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

A scene's supports (the table its objects stand on, :class:`dbnimit.Scene` ``supports``) are boxes of the set too,
marked as the inference marks them (``support``); a query may leave them out for the spheres ``free`` of them
(the hand at a grasp or a release, :mod:`.supports`), as the obstacle factors do.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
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


def _as_support(box: Any, k: int) -> Any:
    """A scene's support as the inference holds it: an oriented box marked ``support`` (:class:`ObstacleData`)."""
    from ..inference.obstacles import make_obstacle

    half = np.asarray(getattr(box, "half_extents", None), dtype=float)
    if getattr(box, "kind", "box") != "box" or half.shape != (3,) or not np.all(half > 0):
        raise SceneError(f"scene.supports[{k}]: expected a Box (center, half_extents > 0), got {box!r}")
    return replace(make_obstacle(box, 3, "table" if k == 0 else f"table{k}"), support=True)


class ObstacleSet:
    """The obstacles of a scene as arrays (:class:`dbnimit.geometry.ObstacleArrays`), with
    vectorised nearest-obstacle queries; ``supports`` (boxes the objects stand on) come after the obstacles."""

    def __init__(self, obstacles: Sequence[Any] = (), supports: Sequence[Any] = ()):
        items = _validated(obstacles)
        self.supports = np.arange(len(items), len(items) + len(supports))
        self.arrays = ObstacleArrays(items + [_as_support(b, k) for k, b in enumerate(supports)])
        self._support_arrays = ObstacleArrays([self.arrays.obstacles[j] for j in self.supports])

    def __len__(self) -> int:
        return len(self.arrays)

    def signed(self, points: np.ndarray, free: np.ndarray | None = None, within: Any = None
               ) -> tuple[np.ndarray, Any]:
        """Signed distances (..., O) of the points (..., 3) to every obstacle and their gradient function
        (:func:`dbnimit.geometry.distances`; ``within`` per point: exact below it, that bound elsewhere); +inf to the
        supports where ``free`` (as in :meth:`distance`)."""
        sd, gradient = distances(self.arrays, points, within)
        if free is not None and len(self.supports):
            free = np.broadcast_to(np.asarray(free, dtype=bool), sd.shape[:-1])
            sd[..., self.supports] = np.where(free[..., None], np.inf, sd[..., self.supports])
        return sd, gradient

    def distance(self, points: np.ndarray, free: np.ndarray | None = None, within: Any = None) -> np.ndarray:
        """Signed distance (...,) of every point (..., 3) to the nearest obstacle (+inf with none); ``free`` (...,)
        bool, broadcast to the points: those points do not count the supports; ``within`` (a number or one per
        point): exact below it, at least it elsewhere (far pairs are not computed).

        The fast path of :meth:`closest` for collision checks (no closest points or directions).
        """
        points = np.asarray(points, dtype=float)
        if not len(self):
            return np.full(points.shape[:-1], np.inf)
        return self.signed(points, free, within)[0].min(axis=-1)

    def support_distance(self, points: np.ndarray, free: np.ndarray | None = None, within: Any = None) -> np.ndarray:
        """Signed distance (...,) of every point (..., 3) to the nearest support (+inf with none, or where ``free``;
        ``within`` as in :meth:`distance`: a support's broad phase is its top face, one product per point)."""
        points = np.asarray(points, dtype=float)
        if not len(self.supports):
            return np.full(points.shape[:-1], np.inf)
        sd = distances(self._support_arrays, points, within)[0].min(axis=-1)
        return sd if free is None else np.where(np.broadcast_to(np.asarray(free, dtype=bool), sd.shape), np.inf, sd)

    def closest(self, points: np.ndarray, free: np.ndarray | None = None, within: Any = None) -> ClosestObstacle:
        """Nearest obstacle of every point ``(..., 3)`` (``free`` as in :meth:`distance`); with no obstacles, a
        point free of the only ones there are, or (``within``: a number or one per point) none nearer than
        ``within``, the distance is +inf (and no closest point or direction is computed for it)."""
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        if not len(self):
            return ClosestObstacle(np.full(lead, np.inf), np.full(lead + (3,), np.nan), np.zeros(lead + (3,)),
                                   np.full(lead, -1))
        sd, gradient = self.signed(points, free, within)
        best = np.argmin(sd, axis=-1)
        d = np.take_along_axis(sd, best[..., None], axis=-1)[..., 0]
        if within is not None:
            d = np.where(d < np.broadcast_to(np.asarray(within, dtype=float), lead), d, np.inf)
        near = np.isfinite(d)
        u = np.zeros(lead + (3,))
        if near.any():
            grads = gradient(near)                                   # (P, O, 3) at the near points only
            u[near] = np.take_along_axis(grads, best[near][:, None, None], axis=-2)[:, 0, :]
        point = np.where(near[..., None], points - np.where(near, d, 0.0)[..., None] * u, np.nan)
        return ClosestObstacle(d, point, u, np.where(near, best, -1))
