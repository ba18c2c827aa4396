"""Cylinder, capsule and convex obstacles in the PyBullet world (:class:`dbnimit.Cylinder`, :class:`dbnimit.Capsule`,
:class:`dbnimit.Convex`: a mesh's convex piece, built as PyBullet's convex hull of the same points).

PyBullet's cylinder and capsule lie along their local z axis, as ours do; their ``height`` / ``length`` is the full
axis length (2 · ``half_length``; a capsule's caps add its radius beyond it, as ours). Collision shapes take
``height``, visual shapes ``length`` for the same value.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import SceneError

__all__ = ["SHAPES", "add_shape_obstacle", "add_axial_obstacle", "add_convex_obstacle"]

SHAPES = ("cylinder", "capsule", "convex")
"""The obstacle kinds this module builds (spheres and boxes: ``World.add_sphere_obstacle`` / ``add_box_obstacle``)."""

OBSTACLE_RGBA = (0.55, 0.55, 0.6, 1.0)


def add_axial_obstacle(world: Any, obstacle: Any, name: str) -> int:
    """Add a static cylinder or capsule obstacle (``kind``, ``center``, ``radius``, ``half_length``, optional xyzw
    ``orientation``) to ``world`` (a :class:`dbnimit.sim.World`) under ``name``; returns its body id."""
    p = world.client
    kind = getattr(obstacle, "kind", None)
    shape = {"cylinder": p.GEOM_CYLINDER, "capsule": p.GEOM_CAPSULE}.get(kind)
    if shape is None:
        raise SceneError(f"{name}: expected a Cylinder or Capsule, got {obstacle!r}")
    center = np.asarray(obstacle.center, dtype=float).reshape(-1)
    radius, half_length = float(obstacle.radius), float(obstacle.half_length)
    if center.shape != (3,) or not np.all(np.isfinite(center)):
        raise SceneError(f"{name} center: expected 3 finite numbers, got {obstacle.center!r}")
    if not (np.isfinite(radius) and radius > 0 and np.isfinite(half_length) and half_length > 0):
        raise SceneError(f"{name}: expected radius and half_length > 0 (m), got {radius}, {half_length}")
    orientation = getattr(obstacle, "orientation", None)
    quat = [0.0, 0.0, 0.0, 1.0] if orientation is None else [float(v) for v in np.asarray(orientation).reshape(4)]
    collision = p.createCollisionShape(shape, radius=radius, height=2.0 * half_length)
    visual = p.createVisualShape(shape, radius=radius, length=2.0 * half_length, rgbaColor=list(OBSTACLE_RGBA))
    body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                             basePosition=center.tolist(), baseOrientation=quat)
    return world._register(name, body, "obstacle")


def add_convex_obstacle(world: Any, obstacle: Any, name: str) -> int:
    """Add a static convex piece (``vertices`` (V, 3), world) to ``world`` as PyBullet's convex hull of its points
    (placed at their mean); returns its body id."""
    p = world.client
    verts = np.asarray(obstacle.vertices, dtype=float)
    if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) < 4 or not np.all(np.isfinite(verts)):
        raise SceneError(f"{name} vertices: expected at least 4 finite [x, y, z] points, got shape {verts.shape}")
    center = verts.mean(axis=0)
    local = (verts - center).tolist()
    from scipy.spatial import ConvexHull

    faces = ConvexHull(verts).simplices.reshape(-1).tolist()
    collision = p.createCollisionShape(p.GEOM_MESH, vertices=local)
    visual = p.createVisualShape(p.GEOM_MESH, vertices=local, indices=faces, rgbaColor=list(OBSTACLE_RGBA))
    body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                             basePosition=center.tolist())
    return world._register(name, body, "obstacle")


def add_shape_obstacle(world: Any, obstacle: Any, name: str) -> int:
    """Add a cylinder, capsule or convex obstacle (by its ``kind``) to ``world``; returns its body id."""
    if getattr(obstacle, "kind", None) == "convex":
        return add_convex_obstacle(world, obstacle, name)
    return add_axial_obstacle(world, obstacle, name)
