"""Signed distance of points to sphere and (oriented) box obstacles, and its gradient, vectorised.

The one implementation behind the obstacle factors (``dbnimit.factors.obstacle``, the hinge of
GPMP2 on the robot spheres' signed distance) and the baselines (``dbnimit.baselines.geometry``:
the potential field of thesis §5.4.2 and A*'s sphere-model collision check, §5.4.3). Works in
any dimension D (2-D point mode, 3-D arms).

An obstacle is read by attribute: a sphere has ``center`` + ``radius``; a box ``center`` +
``half_extents`` and either a rotation matrix ``R`` (``dbnimit.inference.problem.ObstacleData``)
or an ``orientation`` (xyzw quaternion in 3-D, an angle in 2-D, as ``dbnimit.Box``). The gradient
∇sd is the unit outward direction; at a sphere's exact centre, where any unit vector is a valid
subgradient, it is +z (+y in 2-D), so a point there is still pushed out. The closest surface
point of a point p is p − sd(p)·∇sd(p).
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["ObstacleArrays", "sphere_distance", "box_distance", "signed_distance", "distances", "obstacle_kind",
           "rotation_of"]

_TINY = 1e-12


def obstacle_kind(obstacle: Any) -> str:
    """``"sphere"`` or ``"box"``: an explicit ``kind`` attribute, else sphere when it has a radius."""
    kind = getattr(obstacle, "kind", None)
    if kind is not None:
        return str(kind)
    return "sphere" if getattr(obstacle, "radius", None) is not None else "box"


def rotation_of(obstacle: Any, dim: int) -> np.ndarray:
    """World-from-box rotation (D, D): ``R`` if the obstacle has one, else from its ``orientation``."""
    R = getattr(obstacle, "R", None)
    if R is not None:
        return np.asarray(R, dtype=float)
    o = getattr(obstacle, "orientation", None)
    if o is None:
        return np.eye(dim)
    if dim == 2:
        a = float(np.asarray(o, dtype=float).reshape(-1)[0])
        return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return Rotation.from_quat(np.asarray(o, dtype=float)).as_matrix()


def _fallback_direction(dim: int) -> np.ndarray:
    e = np.zeros(dim)
    e[-1] = 1.0
    return e


def sphere_distance(points: np.ndarray, center: np.ndarray, radius: float,
                    gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (...,) of ``points`` (..., D) to a sphere and, if asked, its gradient (..., D)."""
    diff = np.asarray(points, dtype=float) - center
    norm = np.sqrt(np.einsum("...d,...d->...", diff, diff))
    sd = norm - radius
    if not gradient:
        return sd, None
    ok = (norm > _TINY)[..., None]
    grad = np.where(ok, diff / np.where(ok, norm[..., None], 1.0), _fallback_direction(diff.shape[-1]))
    return sd, grad


def box_distance(points: np.ndarray, center: np.ndarray, half_extents: np.ndarray, R: np.ndarray,
                 gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (...,) of ``points`` (..., D) to an oriented box (negative inside: minus the
    depth below the nearest face) and, if asked, its gradient (..., D) (outward face normal inside)."""
    u = (np.asarray(points, dtype=float) - center) @ R  # box coordinates Rᵀ (p − c)
    e = np.abs(u) - half_extents  # per-axis excess
    outside = np.maximum(e, 0.0)
    out_norm = np.sqrt(np.einsum("...d,...d->...", outside, outside))
    sd = out_norm + np.minimum(e.max(axis=-1), 0.0)
    if not gradient:
        return sd, None
    sign = np.where(u >= 0, 1.0, -1.0)
    is_out = (out_norm > _TINY)[..., None]
    grad_out = outside / np.where(is_out, out_norm[..., None], 1.0)
    grad_in = np.zeros_like(u)
    np.put_along_axis(grad_in, np.argmax(e, axis=-1)[..., None], 1.0, axis=-1)
    return sd, (np.where(is_out, grad_out, grad_in) * sign) @ R.T


def signed_distance(obstacle: Any, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (...,) of ``points`` (..., D) to one obstacle and its gradient (..., D)."""
    center = np.asarray(obstacle.center, dtype=float)
    if obstacle_kind(obstacle) == "sphere":
        return sphere_distance(points, center, float(obstacle.radius))
    return box_distance(points, center, np.asarray(obstacle.half_extents, dtype=float),
                        rotation_of(obstacle, center.shape[0]))


class ObstacleArrays:
    """Obstacles as arrays, prepared once (sphere centres, radii, |c|²; box centres, half extents,
    rotations), for :func:`distances` over many queries."""

    def __init__(self, obstacles: Sequence[Any]) -> None:
        self.obstacles = list(obstacles)
        kinds = [obstacle_kind(o) for o in self.obstacles]
        self.spheres = [j for j, k in enumerate(kinds) if k == "sphere"]
        self.boxes = [j for j, k in enumerate(kinds) if k != "sphere"]
        self.only_spheres = not self.boxes
        if self.spheres:
            self.centers = np.stack([np.asarray(self.obstacles[j].center, dtype=float) for j in self.spheres])
            self.centers_T2 = -2.0 * self.centers.T
            self.radii = np.array([float(self.obstacles[j].radius) for j in self.spheres])
            self.center_sq = np.sum(self.centers**2, axis=1)
        self.box_params = []
        for j in self.boxes:
            c = np.asarray(self.obstacles[j].center, dtype=float)
            self.box_params.append((c, np.asarray(self.obstacles[j].half_extents, dtype=float),
                                    rotation_of(self.obstacles[j], c.shape[0])))

    def __len__(self) -> int:
        return len(self.obstacles)


def distances(obstacles: Sequence[Any] | ObstacleArrays, points: np.ndarray
              ) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
    """Signed distances (..., O) of ``points`` (..., D) to every obstacle (a list or :class:`ObstacleArrays`),
    and ``gradient(mask) -> (P, O, D)``: ∇sd at the points selected by a boolean ``mask`` (...,) only.

    Sphere obstacles go in one pass, |p − c|² = |p|² − 2 p·c + |c|² as one 2-D matrix product (no
    (..., O, D) temporary; a batched product is ~10× slower here); boxes one by one.
    """
    arr = obstacles if isinstance(obstacles, ObstacleArrays) else ObstacleArrays(obstacles)
    points = np.asarray(points, dtype=float)
    O, D = len(arr.obstacles), points.shape[-1]
    if arr.spheres:
        flat = points.reshape(-1, D)
        sq = np.einsum("ij,ij->i", flat, flat)[:, None] + flat @ arr.centers_T2 + arr.center_sq
        sphere_sd = (np.sqrt(np.maximum(sq, 0.0)) - arr.radii).reshape(points.shape[:-1] + (len(arr.spheres),))
    if arr.only_spheres:
        sd = sphere_sd if arr.spheres else np.empty(points.shape[:-1] + (0,))
    else:
        sd = np.empty(points.shape[:-1] + (O,))
        if arr.spheres:
            sd[..., arr.spheres] = sphere_sd
        for j, (c, half, R) in zip(arr.boxes, arr.box_params):
            sd[..., j] = box_distance(points, c, half, R, gradient=False)[0]

    def gradient(mask: np.ndarray) -> np.ndarray:
        selected = points[mask]  # (P, D)
        out = np.empty((len(selected), O, D))
        if arr.spheres:
            g = sphere_distance(selected[:, None, :], arr.centers, arr.radii)[1]  # (P, Os, D)
            if arr.only_spheres:
                return g
            out[:, arr.spheres] = g
        for j, (c, half, R) in zip(arr.boxes, arr.box_params):
            out[:, j] = box_distance(selected, c, half, R)[1]
        return out

    return sd, gradient
