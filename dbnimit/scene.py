"""The scene of a reproduction: where the objects are (constant or over time), obstacles, the start.

``Scene(objects={"mug": [x, y, z] | {"position": ..., "orientation": xyzw} | trajectory}, obstacles=[...],
start_q=None, start_effector=None, supports=[...])``. ``supports`` are the surfaces the objects stand on (a task's
table): obstacles of the arm, not of the object it carries, which rests on them at the grasp and the release;
``arm_obstacles`` obstacles of the arm only, which the carried object may come close to (a glass it pours into).
A trajectory is a :class:`dbnimit.Trajectory` or a mapping
with ``position`` (T, dim), optional ``orientation`` ((T, 4) xyzw in 3-D, (T,) angles in 2-D) and
optional ``t`` (T,) seconds since the start; without ``t`` it spans the reproduction uniformly.
Everything is validated on construction; bad input is a :class:`~dbnimit.errors.SceneError`
naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .demonstration import Trajectory, wrap_angle
from .errors import SceneError
from .relation import EFFECTOR, RelationSpec

__all__ = ["Scene", "SceneObject", "Sphere", "Box", "Cylinder", "Capsule", "Convex", "OBSTACLE_TYPES"]


def _vector(value: Any, field: str, dims: tuple[int, ...] = (2, 3)) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SceneError(f"{field}: expected a vector of {' or '.join(map(str, dims))} numbers, got {value!r}") from None
    if a.ndim != 1 or a.shape[0] not in dims:
        raise SceneError(f"{field}: expected a vector of {' or '.join(map(str, dims))} numbers, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise SceneError(f"{field}: expected finite numbers, got {a.tolist()}")
    return a


def _quaternions(value: Any, field: str, T: int | None = None) -> np.ndarray:
    try:
        q = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SceneError(f"{field}: expected xyzw quaternion(s)") from None
    q2 = q.reshape(-1, 4) if q.ndim in (1, 2) and q.shape[-1] == 4 else None
    if q2 is None or (q.ndim == 2 and T is not None and q.shape[0] != T):
        raise SceneError(f"{field}: expected an xyzw quaternion (4,) or ({T or 'T'}, 4), got shape {q.shape}")
    norms = np.linalg.norm(q2, axis=1)
    if not np.all(np.isfinite(q2)) or np.any(norms < 1e-6):
        raise SceneError(f"{field}: expected finite, non-zero xyzw quaternions")
    return q2 / norms[:, None]


@dataclass(frozen=True, eq=False)
class Sphere:
    """A spherical obstacle (a disc in 2-D): ``center`` (dim,), ``radius`` > 0 (m)."""

    center: np.ndarray
    radius: float
    kind: ClassVar[str] = "sphere"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, "Sphere.center"))
        r = self.radius
        if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not np.isfinite(r) or r <= 0:
            raise SceneError(f"Sphere.radius: expected a number > 0, got {r!r}")
        object.__setattr__(self, "radius", float(r))

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return int(self.center.shape[0])


def _positive(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not np.isfinite(value) or value <= 0:
        raise SceneError(f"{field}: expected a number > 0, got {value!r}")
    return float(value)


def _orientation(o: Any, dim: int, name: str) -> Any:
    """None, an angle (rad) in 2-D or a unit xyzw quaternion (4,) in 3-D."""
    if o is None:
        return None
    if dim == 2:
        if isinstance(o, bool) or not isinstance(o, (int, float, np.floating)) or not np.isfinite(o):
            raise SceneError(f"{name}.orientation: expected an angle (rad) in 2-D, got {o!r}")
        return float(o)
    return _quaternions(o, f"{name}.orientation")[0]


def _rotation(orientation: Any, dim: int) -> np.ndarray:
    if orientation is None:
        return np.eye(dim)
    if dim == 2:
        c, s = np.cos(orientation), np.sin(orientation)
        return np.array([[c, -s], [s, c]])
    return Rotation.from_quat(orientation).as_matrix()


@dataclass(frozen=True, eq=False)
class Box:
    """A box obstacle: ``center`` (dim,), ``half_extents`` (dim,) > 0, ``orientation`` xyzw (3-D) or angle (2-D)."""

    center: np.ndarray
    half_extents: np.ndarray
    orientation: Any = None
    kind: ClassVar[str] = "box"

    def __post_init__(self) -> None:
        center = _vector(self.center, "Box.center")
        half = _vector(self.half_extents, "Box.half_extents", (center.shape[0],))
        if np.any(half <= 0):
            raise SceneError(f"Box.half_extents: expected numbers > 0, got {half.tolist()}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "half_extents", half)
        object.__setattr__(self, "orientation", _orientation(self.orientation, center.shape[0], "Box"))

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return int(self.center.shape[0])

    def rotation_matrix(self) -> np.ndarray:
        """World rotation (dim, dim) of the box (identity without orientation)."""
        return _rotation(self.orientation, self.dim)


@dataclass(frozen=True, eq=False)
class _Axial:
    """A shape about an axis: ``center`` (dim,), ``radius`` > 0, ``half_length`` > 0 (m) along the local z axis
    (y in 2-D) turned by ``orientation`` (xyzw in 3-D, an angle in 2-D; None: the axis is world z / y)."""

    center: np.ndarray
    radius: float
    half_length: float
    orientation: Any = None

    def __post_init__(self) -> None:
        name = type(self).__name__
        center = _vector(self.center, f"{name}.center")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", _positive(self.radius, f"{name}.radius"))
        object.__setattr__(self, "half_length", _positive(self.half_length, f"{name}.half_length"))
        object.__setattr__(self, "orientation", _orientation(self.orientation, center.shape[0], name))

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return int(self.center.shape[0])

    def rotation_matrix(self) -> np.ndarray:
        """World rotation (dim, dim); its last column is the axis."""
        return _rotation(self.orientation, self.dim)

    @property
    def axis(self) -> np.ndarray:
        """The unit axis (dim,) in the world."""
        return self.rotation_matrix()[:, -1]


@dataclass(frozen=True, eq=False)
class Cylinder(_Axial):
    """A solid cylinder obstacle: ``radius``, spanning ± ``half_length`` along its axis (a rectangle in 2-D)."""

    kind: ClassVar[str] = "cylinder"


@dataclass(frozen=True, eq=False)
class Capsule(_Axial):
    """A capsule obstacle: the points within ``radius`` of the segment ± ``half_length`` along its axis."""

    kind: ClassVar[str] = "capsule"


@dataclass(frozen=True, eq=False)
class Convex:
    """A convex polytope obstacle: the convex hull of ``vertices`` (V, 3) in world coordinates (m), V ≥ 4 spanning a
    volume. A mesh enters a scene as its convex pieces, one Convex each. ``center`` is the vertices' mean."""

    vertices: np.ndarray
    center: np.ndarray = field(init=False)
    kind: ClassVar[str] = "convex"

    def __post_init__(self) -> None:
        try:
            v = np.asarray(self.vertices, dtype=float)
        except (TypeError, ValueError):
            raise SceneError(f"Convex.vertices: expected a list of [x, y, z] points, got {self.vertices!r}") from None
        if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4 or not np.all(np.isfinite(v)):
            raise SceneError(f"Convex.vertices: expected at least 4 finite [x, y, z] points, got shape {v.shape}")
        from .shapes import convex_planes_and_triangles

        try:
            convex_planes_and_triangles(v)
        except ValueError as exc:
            raise SceneError(f"Convex.vertices: {exc}; expected points spanning a volume") from None
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "center", v.mean(axis=0))

    @property
    def dim(self) -> int:
        """Spatial dimension (3)."""
        return 3


OBSTACLE_TYPES = (Sphere, Box, Cylinder, Capsule, Convex)
"""The obstacle shapes a Scene takes."""


@dataclass(frozen=True, eq=False)
class SceneObject:
    """An object's pose: position (T, dim) (T = 1 when constant), orientation or None, optional times (T,) s."""

    position: np.ndarray
    orientation: np.ndarray | None = None
    t: np.ndarray | None = None

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return int(self.position.shape[1])

    @property
    def constant(self) -> bool:
        """True when the object does not move."""
        return self.position.shape[0] == 1

    def sample(self, seconds: np.ndarray, duration: float) -> Trajectory:
        """The object's pose at ``seconds`` (L,) of a reproduction lasting ``duration`` s, as a Trajectory (L)."""
        seconds = np.asarray(seconds, dtype=float).reshape(-1)
        L, T = len(seconds), self.position.shape[0]
        if T == 1:
            o = None if self.orientation is None else np.repeat(self.orientation, L, axis=0)
            return Trajectory(np.repeat(self.position, L, axis=0), o)
        knots = self.t if self.t is not None else np.linspace(0.0, duration, T)
        query = np.clip(seconds, knots[0], knots[-1])
        pos = np.stack([np.interp(query, knots, self.position[:, k]) for k in range(self.dim)], axis=1)
        o = None
        if self.orientation is not None:
            if self.dim == 2:
                o = np.interp(query, knots, np.unwrap(self.orientation))
            else:
                o = Slerp(knots, Rotation.from_quat(self.orientation))(query).as_quat()
        return Trajectory(pos, o)


def _scene_object(name: str, value: Any) -> SceneObject:
    field = f"objects[{name!r}]"
    if isinstance(value, SceneObject):
        return value
    if isinstance(value, Trajectory):
        value = {"position": value.position, "orientation": value.orientation}
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in ("position", "orientation", "t")]
        if unknown:
            raise SceneError(f"{field}.{unknown[0]}: unknown key; expected position, orientation, t")
        if "position" not in value:
            raise SceneError(f"{field}.position: expected a position (dim,) or trajectory (T, dim)")
        raw_p, raw_o, raw_t = value["position"], value.get("orientation"), value.get("t")
    else:
        raw_p, raw_o, raw_t = value, None, None
    try:
        p = np.asarray(raw_p, dtype=float)
    except (TypeError, ValueError):
        raise SceneError(f"{field}.position: expected numbers, got {raw_p!r}") from None
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] not in (2, 3) or p.shape[0] == 0:
        raise SceneError(f"{field}.position: expected shape (2,), (3,), (T, 2) or (T, 3), got {np.shape(raw_p)}")
    if not np.all(np.isfinite(p)):
        raise SceneError(f"{field}.position: expected finite numbers")
    T, dim = p.shape
    o = None
    if raw_o is not None:
        if dim == 2:
            o = np.asarray(raw_o, dtype=float).reshape(-1)
            if o.shape[0] == 1 and T > 1:
                o = np.repeat(o, T)
            if o.shape[0] != T or not np.all(np.isfinite(o)):
                raise SceneError(f"{field}.orientation: expected {T} finite angle(s) (rad) in 2-D, got {np.shape(raw_o)}")
        else:
            o = _quaternions(raw_o, f"{field}.orientation", T)
            if o.shape[0] == 1 and T > 1:
                o = np.repeat(o, T, axis=0)
            if o.shape[0] != T:
                raise SceneError(f"{field}.orientation: expected ({T}, 4) quaternions, got {np.shape(raw_o)}")
    t = None
    if raw_t is not None:
        t = np.asarray(raw_t, dtype=float).reshape(-1)
        if t.shape[0] != T or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise SceneError(f"{field}.t: expected {T} strictly increasing times (s)")
    return SceneObject(position=p, orientation=o, t=t)


def _shapes(field: str, items: Sequence[Any], types: tuple, expected: str) -> list:
    """``items`` as a list, each one of ``types``, else a SceneError naming ``field[i]``."""
    out = []
    for i, ob in enumerate(items):
        if not isinstance(ob, types):
            raise SceneError(f"{field}[{i}]: expected {expected}, got {type(ob).__name__}")
        out.append(ob)
    return out


class Scene:
    """Objects (constant poses or trajectories), obstacles, the start (joint angles or effector pose) and the supports
    (boxes the objects stand on, e.g. the table)."""

    def __init__(
        self,
        objects: Mapping[str, Any] | None = None,
        obstacles: Sequence[Sphere | Box | Cylinder | Capsule | Convex] = (),
        start_q: Any = None,
        start_effector: Any = None,
        supports: Sequence[Box] = (),
        arm_obstacles: Sequence[Sphere | Box | Cylinder | Capsule | Convex] = (),
    ) -> None:
        objects = {} if objects is None else objects
        if not isinstance(objects, Mapping):
            raise SceneError(f"objects: expected a mapping name -> pose, got {type(objects).__name__}")
        self.objects: dict[str, SceneObject] = {}
        for name, value in objects.items():
            if not isinstance(name, str) or not name.isidentifier():
                raise SceneError(f"objects: expected names of letters, digits and _, got {name!r}")
            if name == EFFECTOR:
                raise SceneError(f"objects[{name!r}]: reserved name; give the effector's start as start_effector")
            self.objects[name] = _scene_object(name, value)
        shapes = "a Sphere, Box, Cylinder, Capsule or Convex"
        self.obstacles: list = _shapes("obstacles", obstacles, OBSTACLE_TYPES, shapes)
        self.supports: list[Box] = _shapes("supports", supports, (Box,), "a Box (a table top)")
        self.arm_obstacles: list = _shapes("arm_obstacles", arm_obstacles, OBSTACLE_TYPES, shapes)
        self.start_q = None
        if isinstance(start_q, str):   # a scene file's words mean something only with a task (its start pose)
            raise SceneError(f"start_q: expected joint angles or None, got {start_q!r}; the task's start is "
                             f"Context.scene(start_q={start_q!r}) (dbnimit.execution.default_context(task).scene())")
        if start_q is not None:
            q = np.asarray(start_q, dtype=float)
            if q.ndim != 1 or q.size == 0 or not np.all(np.isfinite(q)):
                raise SceneError(f"start_q: expected a finite vector of joint angles (n,), got shape {q.shape}")
            self.start_q = q
        self.start_effector: np.ndarray | None = None
        self.start_effector_orientation: np.ndarray | None = None
        if start_effector is not None:
            if isinstance(start_effector, Mapping):
                unknown = [k for k in start_effector if k not in ("position", "orientation")]
                if unknown or "position" not in start_effector:
                    raise SceneError("start_effector: expected a position or {position, orientation}")
                se = _scene_object("start_effector", start_effector)
            else:
                se = _scene_object("start_effector", {"position": _vector(start_effector, "start_effector")})
            self.start_effector = se.position[0]
            self.start_effector_orientation = None if se.orientation is None else se.orientation[0]
        dims = {o.dim for o in self.objects.values()} | {o.dim for o in self.obstacles} | {o.dim for o in self.supports} \
            | {o.dim for o in self.arm_obstacles}
        if self.start_effector is not None:
            dims.add(len(self.start_effector))
        if len(dims) > 1:
            raise SceneError(f"objects/obstacles/start_effector: expected one spatial dimension, got {sorted(dims)}")
        self.dim: int | None = dims.pop() if dims else None

    def __repr__(self) -> str:
        return (f"Scene(objects={list(self.objects)}, obstacles={len(self.obstacles)}, supports={len(self.supports)}, "
                f"start_q={'set' if self.start_q is not None else None}, "
                f"start_effector={None if self.start_effector is None else self.start_effector.tolist()})")

    def require(self, names: Sequence[str], dim: int | None = None, what: str = "the skill") -> None:
        """Raise a SceneError unless every named object is present (and the dimension matches)."""
        missing = [n for n in names if n not in self.objects]
        if missing:
            raise SceneError(f"objects: expected {', '.join(map(repr, missing))} (needed by {what}), "
                             f"scene has {', '.join(self.objects) or 'none'}")
        if dim is not None and self.dim is not None and self.dim != dim:
            raise SceneError(f"objects: expected {dim}-D poses (as {what}), got {self.dim}-D")

    def reference_pose(self, relation: RelationSpec, seconds: np.ndarray, duration: float) -> Trajectory:
        """The pose a relation refers to at each of ``seconds`` (L,): live, initial or at a fixed time.

        The reserved object ``effector`` (reference ``initial``) is the scene's ``start_effector``.
        """
        seconds = np.asarray(seconds, dtype=float).reshape(-1)
        L = len(seconds)
        if relation.object == EFFECTOR:
            if self.start_effector is None:
                raise SceneError(f"start_effector: expected the effector's start (needed by relation {relation.key})")
            o = self.start_effector_orientation
            orientation = None if o is None else np.repeat(np.asarray(o)[None], L, axis=0)
            return Trajectory(np.repeat(self.start_effector[None], L, axis=0), orientation)
        self.require([relation.object], what=f"relation {relation.key}")
        obj = self.objects[relation.object]
        if relation.reference == "live":
            return obj.sample(seconds, duration)
        at = 0.0 if relation.reference == "initial" else float(relation.reference)
        if obj.t is not None and relation.reference == "initial":
            at = float(obj.t[0])
        pose = obj.sample(np.array([at]), duration)
        o = None if pose.orientation is None else np.repeat(pose.orientation, L, axis=0)
        return Trajectory(np.repeat(pose.position, L, axis=0), o)
