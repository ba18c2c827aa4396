"""Signed distance from points to a scene's obstacles (spheres and boxes), vectorised.

The baselines need, for every collision sphere of the robot, the closest point on the nearest
obstacle's surface and the outward direction from it: the potential field of thesis §5.4.2
pushes along that direction, and the sphere-model collision check of A* (§5.4.3) compares the
signed distance with the sphere's radius. Obstacles are read by attribute (``center`` +
``radius`` for a sphere; ``center`` + ``half_extents`` + optional xyzw ``orientation`` for a box),
so any object shaped like :class:`dbnimit.Sphere` / :class:`dbnimit.Box` works.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import SceneError

__all__ = ["ObstacleSet", "ClosestObstacle"]


@dataclass(frozen=True)
class ClosestObstacle:
    """Per query point: signed distance to the nearest obstacle surface (negative inside), the
    closest surface point and the unit outward direction (from the surface towards the point)."""

    distance: np.ndarray  # (...,)
    point: np.ndarray  # (..., 3)
    direction: np.ndarray  # (..., 3)
    index: np.ndarray  # (...,) index of the nearest obstacle


class ObstacleSet:
    """The obstacles of a scene as arrays, with a vectorised signed-distance query."""

    def __init__(self, obstacles: Sequence[Any] = ()):
        centers, radii, b_centers, b_half, b_rot = [], [], [], [], []
        self._order: list[tuple[str, int]] = []
        for k, ob in enumerate(obstacles):
            center = np.asarray(getattr(ob, "center", None), dtype=float)
            if center.shape != (3,) or not np.all(np.isfinite(center)):
                raise SceneError(f"scene.obstacles[{k}].center: expected 3 finite numbers, got {center!r}")
            if getattr(ob, "radius", None) is not None:
                radius = float(ob.radius)
                if not radius > 0:
                    raise SceneError(f"scene.obstacles[{k}].radius: expected a positive radius, got {radius}")
                self._order.append(("sphere", len(centers)))
                centers.append(center)
                radii.append(radius)
            elif getattr(ob, "half_extents", None) is not None:
                half = np.asarray(ob.half_extents, dtype=float)
                if half.shape != (3,) or not np.all(half > 0):
                    raise SceneError(f"scene.obstacles[{k}].half_extents: expected 3 positive numbers, got {half!r}")
                quat = getattr(ob, "orientation", None)
                rot = np.eye(3) if quat is None else Rotation.from_quat(np.asarray(quat, float)).as_matrix()
                self._order.append(("box", len(b_centers)))
                b_centers.append(center)
                b_half.append(half)
                b_rot.append(rot)
            else:
                raise SceneError(
                    f"scene.obstacles[{k}]: expected a Sphere (center, radius) or a Box (center, half_extents)"
                )
        self.sphere_centers = np.reshape(np.array(centers, dtype=float), (-1, 3))
        self.sphere_radii = np.array(radii, dtype=float)
        self.box_centers = np.reshape(np.array(b_centers, dtype=float), (-1, 3))
        self.box_half_extents = np.reshape(np.array(b_half, dtype=float), (-1, 3))
        self.box_rotations = np.reshape(np.array(b_rot, dtype=float), (-1, 3, 3))
        # scene index of every obstacle in query order (spheres first, then boxes)
        self._scene_index = np.array(
            [k for kind in ("sphere", "box") for k, (kk, _) in enumerate(self._order) if kk == kind], dtype=int
        )

    def __len__(self) -> int:
        return len(self._order)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (...,) of every point (..., 3) to the nearest obstacle (+inf with none).

        The fast path of :meth:`closest` for collision checks (no closest points or directions).
        """
        points = np.asarray(points, dtype=float)
        best = np.full(points.shape[:-1], np.inf)
        for c, r in zip(self.sphere_centers, self.sphere_radii):
            best = np.minimum(best, np.linalg.norm(points - c, axis=-1) - r)
        for c, half, R in zip(self.box_centers, self.box_half_extents, self.box_rotations):
            excess = np.abs((points - c) @ R) - half
            outside = np.sqrt(np.sum(np.maximum(excess, 0.0) ** 2, axis=-1))
            best = np.minimum(best, outside + np.minimum(excess.max(axis=-1), 0.0))
        return best

    def closest(self, points: np.ndarray) -> ClosestObstacle:
        """Nearest obstacle of every point ``(..., 3)``; with no obstacles, distance is +inf."""
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        p = points.reshape(-1, 3)
        dists, closest, dirs = [], [], []
        if len(self.sphere_radii):
            d, c, u = self._spheres(p)
            dists.append(d), closest.append(c), dirs.append(u)
        if len(self.box_half_extents):
            d, c, u = self._boxes(p)
            dists.append(d), closest.append(c), dirs.append(u)
        if not dists:
            inf = np.full(lead, np.inf)
            return ClosestObstacle(inf, np.full(lead + (3,), np.nan), np.zeros(lead + (3,)), np.full(lead, -1))
        d = np.concatenate(dists, axis=1)  # (P, K)
        c = np.concatenate(closest, axis=1)  # (P, K, 3)
        u = np.concatenate(dirs, axis=1)
        best = np.argmin(d, axis=1)
        rows = np.arange(len(p))
        order = self._scene_index
        return ClosestObstacle(
            d[rows, best].reshape(lead),
            c[rows, best].reshape(lead + (3,)),
            u[rows, best].reshape(lead + (3,)),
            order[best].reshape(lead),
        )

    def _spheres(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        diff = p[:, None, :] - self.sphere_centers[None]  # (P, K, 3)
        norm = np.linalg.norm(diff, axis=-1)
        safe = np.where(norm > 1e-12, norm, 1.0)
        u = np.where(norm[..., None] > 1e-12, diff / safe[..., None], np.array([0.0, 0.0, 1.0]))
        closest = self.sphere_centers[None] + u * self.sphere_radii[None, :, None]
        return norm - self.sphere_radii[None], closest, u

    def _boxes(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # point in each box frame: R^T (p - c)
        local = np.einsum("kji,pkj->pki", self.box_rotations, p[:, None, :] - self.box_centers[None])
        half = self.box_half_extents[None]
        clamped = np.clip(local, -half, half)
        outside = local - clamped
        out_norm = np.linalg.norm(outside, axis=-1)
        # inside: the nearest face gives the (negative) distance and the outward normal
        depth = half - np.abs(local)  # (P, K, 3), >= 0 inside
        face = np.argmin(depth, axis=-1)
        inside = out_norm <= 1e-12
        in_dist = -np.take_along_axis(depth, face[..., None], axis=-1)[..., 0]
        sign = np.where(np.take_along_axis(local, face[..., None], axis=-1)[..., 0] >= 0, 1.0, -1.0)
        in_dir = np.zeros_like(local)
        np.put_along_axis(in_dir, face[..., None], sign[..., None], axis=-1)
        face_half = np.take_along_axis(np.broadcast_to(half, local.shape), face[..., None], axis=-1)
        in_point = local.copy()
        np.put_along_axis(in_point, face[..., None], sign[..., None] * face_half, axis=-1)
        safe = np.where(out_norm > 1e-12, out_norm, 1.0)
        dist = np.where(inside, in_dist, out_norm)
        dir_local = np.where(inside[..., None], in_dir, outside / safe[..., None])
        point_local = np.where(inside[..., None], in_point, clamped)
        to_world = lambda v: np.einsum("kij,pkj->pki", self.box_rotations, v)  # noqa: E731
        return dist, to_world(point_local) + self.box_centers[None], to_world(dir_local)
