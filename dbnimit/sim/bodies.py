"""The named bodies of a :class:`~dbnimit.sim.World`: objects, obstacles, tables and the floor,
how they are built (boxes, spheres, cylinders, meshes, URDFs, textured boxes) and their poses (mixed into World)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError, SceneError
from ..fileio import atomic_write_bytes
from ..poses import invert_transform, matrix_to_pose, pose_to_matrix
from .assets import textured_box_obj, write_texture_png
from .values import as_pose, as_vector

__all__ = ["Bodies", "OBJECT_RGBA", "OBSTACLE_RGBA"]

OBJECT_RGBA = (0.85, 0.45, 0.1, 1.0)
OBSTACLE_RGBA = (0.55, 0.55, 0.6, 1.0)


@dataclass
class _Body:
    """A named body of the scene: its PyBullet id and its role (object, obstacle or table)."""

    name: str
    body_id: int
    kind: str  # "object" | "obstacle" | "table" | "floor"


class Bodies:
    """The World's named bodies (``_bodies``: name -> :class:`_Body`), the ``add_*`` builders and the
    object poses. Needs the World's ``client``, ``_pb``, ``_require_open`` and ``_cache_dir``."""

    # ----------------------------------------------------------------- poses
    def _com_pose(self, body_id: int, link: int) -> np.ndarray:
        p = self.client
        if link == -1:
            pos, orn = p.getBasePositionAndOrientation(body_id)
        else:
            pos, orn = p.getLinkState(body_id, link, computeForwardKinematics=True)[:2]
        return pose_to_matrix(np.array(pos), np.array(orn))

    def _base_frame_pose(self, body_id: int) -> np.ndarray:
        """world_T_base of a body's base *link frame* (PyBullet reports its centre-of-mass frame)."""
        info = self.client.getDynamicsInfo(body_id, -1)
        base_T_com = pose_to_matrix(np.array(info[3]), np.array(info[4]))
        return self._com_pose(body_id, -1) @ invert_transform(base_T_com)

    def _body(self, name: str) -> _Body:
        self._require_open()
        if name not in self._bodies:
            raise SceneError(f"unknown object {name!r}; the world has {sorted(self._bodies) or 'no objects'}")
        return self._bodies[name]

    @property
    def body_names(self) -> dict[str, str]:
        """Every named body of the scene and its kind ("object", "obstacle", "table" or "floor")."""
        return {name: body.kind for name, body in self._bodies.items()}

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and xyzw quaternion (4,) of a named body's base link frame in the world."""
        return matrix_to_pose(self._base_frame_pose(self._body(name).body_id))

    def set_object_pose(self, name: str, pose: Any) -> None:
        """Teleport a named body to ``pose`` (its base link frame) at rest."""
        body = self._body(name)
        position, quat = as_pose(f"{name} pose", pose)
        info = self.client.getDynamicsInfo(body.body_id, -1)
        world_T_com = pose_to_matrix(position, quat) @ pose_to_matrix(np.array(info[3]), np.array(info[4]))
        com_p, com_q = matrix_to_pose(world_T_com)
        self.client.resetBasePositionAndOrientation(body.body_id, com_p.tolist(), com_q.tolist())
        self.client.resetBaseVelocity(body.body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    # ----------------------------------------------------------------- scene building
    def _register(self, name: str, body_id: int, kind: str) -> int:
        self._bodies[name] = _Body(name, body_id, kind)
        return body_id

    def _check_name(self, name: str) -> str:
        self._require_open()
        if not isinstance(name, str) or not name:
            raise ConfigError(f"name: expected a non-empty string, got {name!r}")
        if name in self._bodies:
            raise SceneError(f"name: {name!r} is already used by a {self._bodies[name].kind} of this world")
        return name

    def _primitive(
        self,
        shape: int,
        pose: Any,
        field: str,
        mass: float,
        rgba: Any,
        *,
        visual_shape: int | None = None,
        **geometry,
    ) -> int:
        p = self.client
        position, quat = as_pose(f"{field} pose", pose)
        if not (np.isfinite(mass) and mass >= 0):
            raise ConfigError(f"{field} mass: expected a non-negative mass in kg (0 = static), got {mass}")
        collision = p.createCollisionShape(shape, **geometry)
        if visual_shape is None:
            visual_shape = p.createVisualShape(shape, rgbaColor=as_vector(f"{field} rgba", rgba, 4).tolist(), **geometry)
        return p.createMultiBody(
            baseMass=float(mass),
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual_shape,
            basePosition=position.tolist(),
            baseOrientation=quat.tolist(),
        )

    def _half_extents(self, field: str, half_extents: Any) -> np.ndarray:
        half = as_vector(field, half_extents, 3)
        if np.any(half <= 0):
            raise ConfigError(f"{field}: expected three positive half extents in metres, got {half.tolist()}")
        return half

    def _radius(self, field: str, radius: float) -> float:
        if not (np.isfinite(radius) and radius > 0):
            raise ConfigError(f"{field}: expected a positive radius in metres, got {radius}")
        return float(radius)

    def add_box(self, name: str, half_extents: Any, pose: Any, mass: float = 0.1, rgba: Any = OBJECT_RGBA) -> int:
        """Add a named box object (``mass`` 0 makes it static); returns its PyBullet body id."""
        self._check_name(name)
        half = self._half_extents(f"{name} half_extents", half_extents)
        body = self._primitive(self._pb.GEOM_BOX, pose, name, mass, rgba, halfExtents=half.tolist())
        return self._register(name, body, "object")

    def add_sphere(self, name: str, radius: float, position: Any, mass: float = 0.1, rgba: Any = OBJECT_RGBA) -> int:
        """Add a named sphere object at ``position`` (3,); returns its PyBullet body id."""
        self._check_name(name)
        radius = self._radius(f"{name} radius", radius)
        body = self._primitive(self._pb.GEOM_SPHERE, as_vector(f"{name} position", position, 3), name, mass, rgba, radius=radius)
        return self._register(name, body, "object")

    def add_cylinder(self, name: str, radius: float, height: float, pose: Any, mass: float = 0.1,
                     rgba: Any = OBJECT_RGBA) -> int:
        """Add a named upright cylinder (axis along its frame's z) centred at ``pose``; returns its body id."""
        self._check_name(name)
        radius = self._radius(f"{name} radius", radius)
        height = self._radius(f"{name} height", height)
        p = self.client
        position, quat = as_pose(f"{name} pose", pose)
        collision = p.createCollisionShape(self._pb.GEOM_CYLINDER, radius=radius, height=height)
        visual = p.createVisualShape(self._pb.GEOM_CYLINDER, radius=radius, length=height,
                                     rgbaColor=as_vector(f"{name} rgba", rgba, 4).tolist())
        if not (np.isfinite(mass) and mass >= 0):
            raise ConfigError(f"{name} mass: expected a non-negative mass in kg (0 = static), got {mass}")
        body = p.createMultiBody(baseMass=float(mass), baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                                 basePosition=position.tolist(), baseOrientation=quat.tolist())
        return self._register(name, body, "object")

    def add_mesh(self, name: str, path: str | os.PathLike, size: Any, pose: Any, mass: float = 0.1,
                 rgba: Any = OBJECT_RGBA) -> int:
        """Add a named body from a Wavefront OBJ mesh scaled so its bounding box has ``size`` (3,) m and is
        centred at ``pose``; the collision shape is PyBullet's convex hull of the mesh (concave parts filled)."""
        self._check_name(name)
        size = self._half_extents(f"{name} size", size)
        vertices = []
        try:
            with open(path, encoding="utf-8", errors="replace") as f:
                for line in f:
                    if line.startswith("v "):
                        vertices.append([float(v) for v in line.split()[1:4]])
        except (OSError, ValueError) as exc:
            raise SceneError(f"{path}: mesh for object {name!r} could not be read ({exc})") from None
        if len(vertices) < 4:
            raise SceneError(f"{path}: mesh for object {name!r}: expected at least 4 vertices ('v x y z' lines)")
        v = np.asarray(vertices)
        lo, hi = v.min(axis=0), v.max(axis=0)
        extent = np.where(hi - lo > 1e-12, hi - lo, 1.0)
        scale = (size / extent).tolist()
        shift = (-(lo + hi) / 2 * size / extent).tolist()     # the bounding box centred on the body frame
        p = self.client
        position, quat = as_pose(f"{name} pose", pose)
        collision = p.createCollisionShape(self._pb.GEOM_MESH, fileName=str(path), meshScale=scale,
                                           collisionFramePosition=shift)
        visual = p.createVisualShape(self._pb.GEOM_MESH, fileName=str(path), meshScale=scale, visualFramePosition=shift,
                                     rgbaColor=as_vector(f"{name} rgba", rgba, 4).tolist())
        if collision < 0:
            raise SceneError(f"{path}: PyBullet could not make a collision shape of the mesh for object {name!r}")
        body = p.createMultiBody(baseMass=float(mass), baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                                 basePosition=position.tolist(), baseOrientation=quat.tolist())
        return self._register(name, body, "object")

    def add_compound(self, name: str, boxes: Any, pose: Any, mass: float = 0.1, rgba: Any = OBJECT_RGBA) -> int:
        """Add a named rigid body made of boxes (an open bin: its floor and walls), each ``(centre, half_extents)``
        in the body's frame at ``pose``; it collides as those boxes, not as their hull. Returns its body id."""
        self._check_name(name)
        centres, halves = [], []
        for k, box in enumerate(boxes):
            if not isinstance(box, (tuple, list)) or len(box) != 2:
                raise ConfigError(f"{name} boxes[{k}]: expected (centre, half_extents), got {box!r}")
            centres.append(as_vector(f"{name} boxes[{k}] centre", box[0], 3).tolist())
            halves.append(self._half_extents(f"{name} boxes[{k}] half_extents", box[1]).tolist())
        if not centres:
            raise ConfigError(f"{name} boxes: expected at least one (centre, half_extents) box")
        if not (np.isfinite(mass) and mass >= 0):
            raise ConfigError(f"{name} mass: expected a non-negative mass in kg (0 = static), got {mass}")
        p = self.client
        box = self._pb.GEOM_BOX
        collision = p.createCollisionShapeArray([box] * len(centres), halfExtents=halves, collisionFramePositions=centres)
        visual = p.createVisualShapeArray([box] * len(centres), halfExtents=halves, visualFramePositions=centres,
                                          rgbaColors=[as_vector(f"{name} rgba", rgba, 4).tolist()] * len(centres))
        position, quat = as_pose(f"{name} pose", pose)
        body = p.createMultiBody(baseMass=float(mass), baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                                 basePosition=position.tolist(), baseOrientation=quat.tolist())
        return self._register(name, body, "object")

    def attach_bodies(self, child: str, parent: str) -> int:
        """Hold body ``child`` rigidly to body ``parent`` where they are now (a fixed constraint between their
        centres of mass), so they move as one; returns the constraint id."""
        a, b = self._body(parent), self._body(child)
        if a.body_id == b.body_id:
            raise SceneError(f"attach_bodies: {child!r} cannot be attached to itself")
        parent_T_child = invert_transform(self._com_pose(a.body_id, -1)) @ self._com_pose(b.body_id, -1)
        position, quat = matrix_to_pose(parent_T_child)
        return self.client.createConstraint(a.body_id, -1, b.body_id, -1, self._pb.JOINT_FIXED, [0.0, 0.0, 0.0],
                                            position.tolist(), [0.0, 0.0, 0.0], parentFrameOrientation=quat.tolist(),
                                            childFrameOrientation=[0.0, 0.0, 0.0, 1.0])

    def add_urdf(self, name: str, path: str | os.PathLike, pose: Any = None, fixed: bool = False, scale: float = 1.0) -> int:
        """Add a named object from a URDF (absolute path, or relative to pybullet_data, e.g. ``objects/mug.urdf``)."""
        self._check_name(name)
        position, quat = as_pose(f"{name} pose", pose)
        try:
            body = self.client.loadURDF(str(path), position.tolist(), quat.tolist(), useFixedBase=bool(fixed), globalScaling=float(scale))
        except self._pb.error as exc:
            raise SceneError(f"{path}: PyBullet could not load the URDF for object {name!r} ({exc})") from None
        return self._register(name, body, "object")

    def add_mug(self, name: str, pose: Any = None) -> int:
        """Add pybullet_data's mug (``objects/mug.urdf``) as a named object."""
        return self.add_urdf(name, "objects/mug.urdf", pose)

    def add_table(self, position: Any = (0.0, 0.0, 0.0), name: str = "table", half_extents: Any = None) -> float:
        """Add a static table: pybullet_data's ``table/table.urdf`` at ``position`` (its feet), or a box of
        ``half_extents`` standing on the floor there. Returns the height of the table top (m)."""
        self._check_name(name)
        position = as_vector("table position", position, 3)
        if half_extents is None:
            body = self.client.loadURDF("table/table.urdf", position.tolist(), useFixedBase=True)
        else:
            half = self._half_extents("table half_extents", half_extents)
            centre = position + np.array([0.0, 0.0, half[2]])
            body = self._primitive(self._pb.GEOM_BOX, centre, "table", 0.0, (0.6, 0.45, 0.3, 1.0), halfExtents=half.tolist())
        self._register(name, body, "table")
        return float(self.client.getAABB(body, -1)[1][2])

    def add_sphere_obstacle(self, center: Any, radius: float, name: str | None = None) -> int:
        """Add a static spherical obstacle (matches ``dbnimit.Sphere(center, radius)``)."""
        name = self._check_name(name or self._auto_name("obstacle"))
        radius = self._radius(f"{name} radius", radius)
        body = self._primitive(self._pb.GEOM_SPHERE, as_vector(f"{name} center", center, 3), name, 0.0, OBSTACLE_RGBA, radius=radius)
        return self._register(name, body, "obstacle")

    def add_box_obstacle(self, center: Any, half_extents: Any, orientation: Any = None, name: str | None = None) -> int:
        """Add a static box obstacle (matches ``dbnimit.Box(center, half_extents, orientation)``, xyzw)."""
        name = self._check_name(name or self._auto_name("obstacle"))
        half = self._half_extents(f"{name} half_extents", half_extents)
        pose = (as_vector(f"{name} center", center, 3), orientation)
        body = self._primitive(self._pb.GEOM_BOX, pose, name, 0.0, OBSTACLE_RGBA, halfExtents=half.tolist())
        return self._register(name, body, "obstacle")

    def add_obstacles(self, obstacles: Any) -> list[str]:
        """Add every obstacle of a list of Sphere-like (``center``, ``radius``) and Box-like
        (``center``, ``half_extents``, optional ``orientation``) objects; returns their names."""
        names = []
        for k, obstacle in enumerate(obstacles):
            name = self._auto_name("obstacle")
            if getattr(obstacle, "kind", None) in ("cylinder", "capsule", "convex"):
                from .shapes import add_shape_obstacle
                add_shape_obstacle(self, obstacle, name)
            elif hasattr(obstacle, "radius") and hasattr(obstacle, "center"):
                self.add_sphere_obstacle(obstacle.center, obstacle.radius, name=name)
            elif hasattr(obstacle, "half_extents") and hasattr(obstacle, "center"):
                self.add_box_obstacle(obstacle.center, obstacle.half_extents, getattr(obstacle, "orientation", None), name=name)
            else:
                raise SceneError(f"obstacles[{k}]: expected a Sphere(center, radius) or Box(center, half_extents), got {obstacle!r}")
            names.append(name)
        return names

    def _auto_name(self, prefix: str) -> str:
        k = 0
        while f"{prefix}_{k}" in self._bodies:
            k += 1
        return f"{prefix}_{k}"

    def add_textured_box(
        self, name: str, half_extents: Any, pose: Any, texture_rgb_image: np.ndarray, mass: float = 0.0
    ) -> int:
        """Add a named box whose every face shows the whole ``texture_rgb_image`` ((H, W, 3) uint8), upright
        as described in :mod:`dbnimit.sim.assets` (static by default); used for ArUco markers."""
        self._check_name(name)
        half = self._half_extents(f"{name} half_extents", half_extents)
        cache = self._cache_dir()
        mesh = cache / "textured_box.obj"
        if not mesh.exists():
            atomic_write_bytes(mesh, textured_box_obj().encode())
        self._textures += 1
        png = write_texture_png(cache / f"texture_{self._textures}.png", texture_rgb_image)
        p = self.client
        visual = p.createVisualShape(self._pb.GEOM_MESH, fileName=str(mesh), meshScale=(2.0 * half).tolist())
        body = self._primitive(self._pb.GEOM_BOX, pose, name, mass, None, visual_shape=visual, halfExtents=half.tolist())
        texture = p.loadTexture(str(png))
        p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1.0, 1.0, 1.0, 1.0])
        return self._register(name, body, "object")

