"""The simulated side of a task file: bodies, layout, random contexts, start, tool, success, variants.

A task file (docs/tasks.md) says what is learned (objects, relations, kernel, ...) and, in the keys
parsed here, what the simulator builds and measures:

- an object's geometry (``shape``: box, cylinder, sphere, mesh or compound: boxes ``parts`` of one rigid
  body, an open bin; ``size``, ``mass``, ``colour``, ``graspable``, ``fixed``, ``collides``, ``avoid``: the
  planner keeps clear of it), where its body sits in its frame (``body_at``, in units
  of its size) and where it stands (``at``: a nominal position, ``range`` per axis for random
  contexts, ``stands_on: table`` to rest it on the table top, ``attached_to`` another body so contexts
  move them together; ``size_range`` draws its size);
- objects that are frames of another object's body (``frame_of``: the whiteboard's corners);
- ``layout``: the table and the camera of the videos;
- ``start``: the tool pose the robot starts from (its joints by IK);
- ``tool``: its footprint (a wiping sponge) and how far it backs off after a release;
- ``success``: a composition of predicates (:mod:`dbnimit.predicates`) measured in the simulator;
- ``variants``: named changes of a context (obstacles, a forbidden region) the benchmarks run.

Every value is checked here, with a :class:`~dbnimit.errors.ConfigError` naming the file and key.
Points of an object are given in its own frame in units of its size (``[1, 0, 0]`` is one width
along its x axis), so they follow a size drawn per context.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from .errors import ConfigError, key_text, where   # key_text re-exported for older imports

__all__ = ["key_text", "SHAPES", "AXES", "Placement", "Part", "Body", "FrameOf", "Table", "CameraSpec", "Layout", "StartSpec",
           "ToolSpec", "SuccessSpec", "VariantSpec", "parse_body", "parse_frame_of", "parse_layout", "parse_start",
           "parse_tool", "parse_success", "parse_variants"]

SHAPES = ("box", "cylinder", "sphere", "mesh", "compound")
AXES = ("x", "y", "z")
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _fail(source: str | None, key: str, expected: str, got: Any = None, show: bool = True) -> ConfigError:
    return ConfigError(f"{where(source, key)}: expected {expected}" + (f", got {got!r}" if show else ""))


def _mapping(source, value, key, allowed) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(source, key, "a mapping", type(value).__name__)
    unknown = [k for k in value if k not in allowed]
    if unknown:
        raise ConfigError(f"{where(source, f'{key}.{key_text(unknown[0])}')}: unknown key; expected one of "
                          f"{', '.join(allowed)}")
    return value


def _vector(source, value, key, n: int, positive: bool = False) -> tuple[float, ...]:
    ok = isinstance(value, (list, tuple)) and len(value) == n and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok or (positive and min(value) <= 0):
        raise _fail(source, key, f"{n} {'positive ' if positive else ''}finite numbers", value)
    return tuple(float(v) for v in value)


def _number(source, value, key, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not low <= value <= high:
        bounds = f" in [{low:g}, {high:g}]" if math.isfinite(low) or math.isfinite(high) else ""
        raise _fail(source, key, f"a finite number{bounds}", value)
    return float(value)


def _flag(source, value, key) -> bool:
    if not isinstance(value, bool):
        raise _fail(source, key, "true or false", value)
    return value


def _avoid(source, value, key) -> bool | str:
    if value == "arm" or isinstance(value, bool):
        return value
    raise _fail(source, key, "true, false or arm (an obstacle of the arm, not of the object it carries)", value)


def _quaternion(source, value, key) -> tuple[float, ...]:
    q = np.asarray(_vector(source, value, key, 4))
    norm = np.linalg.norm(q)
    if not 1e-9 <= norm < np.inf:       # also a norm that overflows (it would normalise to zeros)
        raise _fail(source, key, "a unit quaternion [x, y, z, w]", value)
    return tuple(float(v) for v in q / norm)


def _ranges(source, value, key) -> dict[str, tuple[float, float]]:
    """``{x: [lo, hi], ...}``: per-axis ranges (lo <= hi), in x, y, z order."""
    m = _mapping(source, value, key, AXES)
    out = {}
    for axis in AXES:
        if axis in m:
            lo, hi = _vector(source, m[axis], f"{key}.{axis}", 2)
            if lo > hi:
                raise _fail(source, f"{key}.{axis}", "[low, high] with low <= high", m[axis])
            out[axis] = (lo, hi)
    return out


@dataclass(frozen=True)
class Placement:
    """Where an object stands: ``position`` of its ``anchor`` point (object frame, units of its size),
    ``ranges`` of that position per axis for random contexts, ``stands_on: table`` (``on``: the body's lowest
    point on the table top; the position's z is then ignored) and a fixed ``orientation`` (xyzw)."""

    position: tuple[float, ...]
    orientation: tuple[float, ...] = IDENTITY
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    on: str | None = None
    anchor: tuple[float, ...] = (0.0, 0.0, 0.0)
    attached_to: str | None = None
    """A body declared before: ``position``, ``orientation`` and ``ranges`` are then in its frame (m), so a
    random context that moves it moves this body with it (a label on a bin)."""

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"position": list(self.position), "orientation": list(self.orientation),
                             "anchor": list(self.anchor)}
        if self.ranges:
            d["range"] = {a: list(r) for a, r in self.ranges.items()}
        if self.on:
            d["stands_on"] = self.on
        if self.attached_to:
            d["attached_to"] = self.attached_to
        return d


@dataclass(frozen=True)
class Part:
    """A box of a compound body: ``center`` and ``size`` in the body's frame, in units of its size (the
    floor of a bin 16 cm wide and 1 cm thick in an 8 cm tall box: center [0, 0, -0.4375], size [1, 1, 0.125])."""

    center: tuple[float, ...]
    size: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"center": list(self.center), "size": list(self.size)}

    def box(self, body_size: Any) -> tuple[np.ndarray, np.ndarray]:
        """(centre, half extents) in metres in the body's frame, for a body of ``body_size``."""
        scale = np.asarray(body_size, float)
        return np.asarray(self.center) * scale, np.asarray(self.size) * scale / 2


@dataclass(frozen=True)
class Body:
    """An object's simulated body (see the module docstring); ``size`` is the full extent along the
    object's axes (a cylinder's x and y are its diameter, a sphere's every axis)."""

    shape: str
    size: tuple[float, ...]
    placement: Placement
    mass: float = 0.1
    colour: tuple[float, ...] = (0.85, 0.45, 0.1, 1.0)
    graspable: bool = False
    fixed: bool = False
    collides: bool = True
    body_at: tuple[float, ...] = (0.0, 0.0, 0.0)
    size_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    mesh: str | None = None
    parts: tuple[Part, ...] = ()
    avoid: bool | str = False
    """The planner keeps the robot clear of it: its box (a compound: each part) is an obstacle of the
    reproduction's scene (:meth:`dbnimit.execution.Context.scene`); ``"arm"``: of the arm only, the carried object may
    come close (a glass it pours into)."""

    def boxes(self, size: Any) -> list[tuple[np.ndarray, np.ndarray]]:
        """(centre, half extents) in metres in the body's centre frame of each box it is made of: a compound's
        parts, or the whole bounding box (a cylinder's or sphere's too)."""
        if self.parts:
            return [part.box(size) for part in self.parts]
        return [(np.zeros(3), np.asarray(size, float) / 2)]

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"shape": self.shape, "size": list(self.size), "mass": self.mass,
                             "colour": list(self.colour), "graspable": self.graspable, "fixed": self.fixed,
                             "collides": self.collides, "body_at": list(self.body_at), "at": self.placement.to_dict()}
        if self.size_ranges:
            d["size_range"] = {a: list(r) for a, r in self.size_ranges.items()}
        if self.mesh:
            d["mesh"] = self.mesh
        if self.parts:
            d["parts"] = [p.to_dict() for p in self.parts]
        if self.avoid:
            d["avoid"] = self.avoid
        return d


@dataclass(frozen=True)
class FrameOf:
    """A named frame of another object's body: ``point`` in that object's frame (units of its size),
    with that object's orientation."""

    object: str
    point: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"object": self.object, "point": list(self.point)}


@dataclass(frozen=True)
class Table:
    """A box table standing on the floor: ``center`` of its footprint (z = 0) and ``size`` (its height is size z)."""

    center: tuple[float, ...]
    size: tuple[float, ...]

    @property
    def top(self) -> float:
        """Height of the table top (m)."""
        return self.center[2] + self.size[2]


@dataclass(frozen=True)
class CameraSpec:
    """A camera looking from ``eye`` at ``target`` with vertical field of view ``fov`` (deg)."""

    eye: tuple[float, ...]
    target: tuple[float, ...]
    fov: float = 50.0


@dataclass(frozen=True)
class Layout:
    """The scene around the objects: the table (or none) and the camera of reproduction videos."""

    table: Table | None = None
    camera: CameraSpec | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {}
        if self.table:
            d["table"] = {"center": list(self.table.center), "size": list(self.table.size)}
        if self.camera:
            d["camera"] = {"eye": list(self.camera.eye), "target": list(self.camera.target), "fov": self.camera.fov}
        return d


@dataclass(frozen=True)
class StartSpec:
    """Where the robot starts: its tool at ``effector`` (position, and ``orientation`` xyzw when given),
    reached by IK from ``ik_seed`` joint angles (default: the robot's zero pose clipped to its limits).
    ``ik_seeds``: a seed per robot name (the file's ``ik_seed: {zora: [...], panda: [...]}``), so one task file
    starts every robot it names from its own seed; ``ik_seed`` is then the task's robot's."""

    effector: tuple[float, ...]
    orientation: tuple[float, ...] | None = None
    ik_seed: tuple[float, ...] | None = None
    ik_seeds: dict[str, tuple[float, ...]] = field(default_factory=dict)

    def seed_for(self, robot: str, task_robot: str) -> tuple[float, ...] | None:
        """The IK seed of ``robot``: its own from ``ik_seeds``, else ``ik_seed`` when it is the task's robot."""
        if robot in self.ik_seeds:
            return self.ik_seeds[robot]
        return self.ik_seed if robot == task_robot else None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"effector": list(self.effector)}
        if self.orientation is not None:
            d["orientation"] = list(self.orientation)
        if self.ik_seeds:
            d["ik_seed"] = {name: list(seed) for name, seed in self.ik_seeds.items()}
        elif self.ik_seed is not None:
            d["ik_seed"] = list(self.ik_seed)
        return d


@dataclass(frozen=True)
class ToolSpec:
    """The tool: ``footprint`` (width, height) m of what it wipes (None: it wipes nothing), and ``retreat``:
    how far (m) the open gripper backs off along its approach axis after a release (0 = never)."""

    footprint: tuple[float, ...] | None = None
    retreat: float = 0.12

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"retreat": self.retreat}
        if self.footprint is not None:
            d["footprint"] = list(self.footprint)
        return d


@dataclass(frozen=True)
class SuccessSpec:
    """Success in the simulator: ``tree`` a predicate node (``{"all": [...]}``, ``{"any": [...]}`` or
    ``{name: params}``, each validated by its :mod:`dbnimit.predicates` module), ``metric`` the one
    measured quantity a benchmark table shows."""

    tree: Any
    metric: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.tree)
        if self.metric:
            d["metric"] = self.metric
        return d


@dataclass(frozen=True)
class VariantSpec:
    """A named change of a context: ``obstacles`` {generator: params} (:mod:`dbnimit.execution.variants`)
    or a ``forbidden`` region of a surface, shown as ``label`` in benchmark tables."""

    name: str
    label: str
    obstacles: dict[str, Any] = field(default_factory=dict)
    forbidden: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "label": self.label}
        if self.obstacles:
            d["obstacles"] = self.obstacles
        if self.forbidden is not None:
            d["forbidden"] = self.forbidden
        return d


BODY_KEYS = ("shape", "size", "mesh", "parts", "mass", "colour", "graspable", "fixed", "collides", "avoid", "body_at",
             "size_range", "at")
ROUND_SHAPES = {"cylinder": "xy", "sphere": "xyz"}
"""Shapes whose size must be equal along these axes (a cylinder's x and y are its diameter)."""


def parse_body(source: str | None, m: Mapping[str, Any], key: str) -> Body:
    """The body of an object entry ``m`` (keys of :data:`BODY_KEYS`) at ``key`` (e.g. ``objects[0]``)."""
    shape = m.get("shape")
    if not isinstance(shape, str) or shape not in SHAPES:
        raise _fail(source, f"{key}.shape", " or ".join(map(repr, SHAPES)), shape)
    if "size" not in m:
        raise _fail(source, f"{key}.size", "the body's size [x, y, z] in m", show=False)
    size = _vector(source, m["size"], f"{key}.size", 3, positive=True)
    mesh = m.get("mesh")
    if shape == "mesh":
        if not isinstance(mesh, str) or not mesh.lower().endswith(".obj"):
            raise _fail(source, f"{key}.mesh", "the path of a Wavefront .obj file (with shape: mesh)", mesh)
        from pathlib import Path

        path = Path(mesh)
        if not path.is_absolute() and source:
            path = Path(source).parent / path
        if not path.is_file():
            raise ConfigError(f"{where(source, f'{key}.mesh')}: mesh file {str(path)!r} not found")
        mesh = str(path)
    elif mesh is not None:
        raise _fail(source, f"{key}.mesh", "no mesh unless shape: mesh", mesh)
    if shape in ROUND_SHAPES:
        axes = ROUND_SHAPES[shape]
        sizes = [size["xyz".index(a)] for a in axes]
        if max(sizes) - min(sizes) > 1e-9:
            raise _fail(source, f"{key}.size", f"equal {' and '.join(axes)} sizes for a {shape} (its diameter)", list(size))
    parts = _parse_parts(source, m.get("parts"), f"{key}.parts", shape)
    fixed = _flag(source, m.get("fixed", False), f"{key}.fixed")
    mass = 0.0 if fixed else _number(source, m.get("mass", 0.1), f"{key}.mass", 1e-4, 1e3)
    if fixed and "mass" in m and m["mass"] not in (0, 0.0):
        raise _fail(source, f"{key}.mass", "no mass (or 0) for a fixed body", m["mass"])
    colour = m.get("colour", [0.85, 0.45, 0.1])
    if isinstance(colour, (list, tuple)) and len(colour) == 3:
        colour = list(colour) + [1.0]
    colour = _vector(source, colour, f"{key}.colour", 4)
    if min(colour) < 0 or max(colour) > 1:
        raise _fail(source, f"{key}.colour", "red, green, blue (and alpha) in [0, 1]", m.get("colour"))
    graspable = _flag(source, m.get("graspable", False), f"{key}.graspable")
    if graspable and fixed:
        raise _fail(source, f"{key}.graspable", "false for a fixed body (the gripper cannot lift it)", True)
    body_at = _vector(source, m.get("body_at", [0.0, 0.0, 0.0]), f"{key}.body_at", 3)
    size_ranges = _ranges(source, m["size_range"], f"{key}.size_range") if m.get("size_range") is not None else {}
    for axis, (lo, _) in size_ranges.items():
        if lo <= 0:
            raise _fail(source, f"{key}.size_range.{axis}", "positive sizes", list(size_ranges[axis]))
        if axis in ROUND_SHAPES.get(shape, ""):
            raise _fail(source, f"{key}.size_range.{axis}", f"no {axis} range for a {shape} (its diameter would "
                        f"differ between axes)", list(size_ranges[axis]))
    if "at" not in m:
        raise _fail(source, f"{key}.at", "where the object stands: {position: [x, y, z], ...}", show=False)
    return Body(shape=shape, size=size, placement=_parse_placement(source, m["at"], f"{key}.at"), mass=mass,
                colour=colour, graspable=graspable, fixed=fixed,
                collides=_flag(source, m.get("collides", True), f"{key}.collides"), body_at=body_at,
                size_ranges=size_ranges, mesh=mesh, parts=parts,
                avoid=_avoid(source, m.get("avoid", False), f"{key}.avoid"))


def _parse_parts(source, value, key: str, shape: str) -> tuple[Part, ...]:
    """A compound's ``parts``: boxes {center, size} in units of the body's size, inside its box."""
    if shape != "compound":
        if value is not None:
            raise _fail(source, key, "no parts unless shape: compound", value)
        return ()
    if not isinstance(value, list) or not value:
        raise _fail(source, key, "a list of boxes {center: [x, y, z], size: [x, y, z]} in units of the body's size",
                    value)
    parts = []
    for i, item in enumerate(value):
        k = f"{key}[{i}]"
        m = _mapping(source, item, k, ("center", "size"))
        if "size" not in m:
            raise _fail(source, f"{k}.size", "the part's size [x, y, z] in units of the body's size", show=False)
        center = np.asarray(_vector(source, m.get("center", [0.0, 0.0, 0.0]), f"{k}.center", 3))
        part_size = np.asarray(_vector(source, m["size"], f"{k}.size", 3, positive=True))
        if np.any(np.abs(center) + part_size / 2 > 0.5 + 1e-6):
            raise _fail(source, k, "a part inside the body's box (|center| + size / 2 <= 0.5 on every axis, units of "
                        "its size)", {"center": center.tolist(), "size": part_size.tolist()})
        parts.append(Part(center=tuple(center.tolist()), size=tuple(part_size.tolist())))
    return tuple(parts)


def _parse_placement(source, value, key) -> Placement:
    m = _mapping(source, value, key, ("position", "orientation", "range", "stands_on", "anchor", "attached_to"))
    if "position" not in m:
        raise _fail(source, f"{key}.position", "[x, y, z] (m)", show=False)
    on = m.get("stands_on")
    if on is not None and (not isinstance(on, str) or on != "table"):
        raise _fail(source, f"{key}.stands_on", "'table' (or no key)", on)
    attached = m.get("attached_to")
    if attached is not None:
        if not isinstance(attached, str) or not attached:
            raise _fail(source, f"{key}.attached_to", "the name of a body declared before this one", attached)
        if on is not None:
            raise _fail(source, f"{key}.stands_on", "no stands_on beside attached_to (the body it is attached to "
                        "places it)", on)
    position = m["position"]
    if on == "table" and isinstance(position, (list, tuple)) and len(position) == 2:
        position = list(position) + [0.0]          # z follows from the table
    return Placement(position=_vector(source, position, f"{key}.position", 3),
                     orientation=_quaternion(source, m.get("orientation", list(IDENTITY)), f"{key}.orientation"),
                     ranges=_ranges(source, m["range"], f"{key}.range") if m.get("range") is not None else {},
                     on=on, anchor=_vector(source, m.get("anchor", [0.0, 0.0, 0.0]), f"{key}.anchor", 3),
                     attached_to=attached)


def parse_frame_of(source: str | None, value: Any, key: str) -> FrameOf:
    m = _mapping(source, value, key, ("object", "point"))
    if not isinstance(m.get("object"), str):
        raise _fail(source, f"{key}.object", "the name of an object with a body", m.get("object"))
    return FrameOf(object=m["object"], point=_vector(source, m.get("point", [0, 0, 0]), f"{key}.point", 3))


def parse_layout(source: str | None, value: Any) -> Layout | None:
    if value is None:
        return None
    m = _mapping(source, value, "layout", ("table", "camera"))
    table = camera = None
    if m.get("table") is not None:
        t = _mapping(source, m["table"], "layout.table", ("center", "size"))
        center = t.get("center", [0.0, 0.0])
        if isinstance(center, (list, tuple)) and len(center) == 2:
            center = list(center) + [0.0]
        table = Table(center=_vector(source, center, "layout.table.center", 3),
                      size=_vector(source, t.get("size"), "layout.table.size", 3, positive=True))
    if m.get("camera") is not None:
        c = _mapping(source, m["camera"], "layout.camera", ("eye", "target", "fov"))
        camera = CameraSpec(eye=_vector(source, c.get("eye"), "layout.camera.eye", 3),
                            target=_vector(source, c.get("target"), "layout.camera.target", 3),
                            fov=_number(source, c.get("fov", 50.0), "layout.camera.fov", 1.0, 170.0))
    return Layout(table=table, camera=camera)


def _joint_count(robot: str) -> int | None:
    """Joints of a named robot or URDF (None for ``point``)."""
    if robot == "point":
        return None
    from . import robots

    return robots.load(robot, with_spheres=False).n


def _seed(source, value, key: str, robot: str) -> tuple[float, ...]:
    """A list of one joint angle per joint of ``robot`` (a seed of another robot's length is an error)."""
    if not isinstance(value, list) or not value:
        raise _fail(source, key, f"a list of joint angles (rad) for {robot}", value)
    n = _joint_count(robot)
    if n is not None and len(value) != n:
        raise _fail(source, key, f"{n} joint angles for robot {robot!r} (a seed per robot: ik_seed: {{{robot}: "
                    f"[{n} angles], ...}})", value)
    return _vector(source, value, key, len(value))


def parse_start(source: str | None, value: Any, robot: str | None = None) -> StartSpec | None:
    """The ``start`` section; ``robot`` is the task's (an ``ik_seed`` list must have one angle per joint of it,
    a mapping gives a seed per robot name)."""
    if value is None:
        return None
    m = _mapping(source, value, "start", ("effector", "orientation", "ik_seed"))
    if "effector" not in m:
        raise _fail(source, "start.effector", "the tool's start position [x, y, z] (m)", show=False)
    orientation = _quaternion(source, m["orientation"], "start.orientation") if m.get("orientation") is not None else None
    seed, seeds = m.get("ik_seed"), {}
    if isinstance(seed, Mapping):
        from . import robots

        known = robots.robot_names()
        for name, value in seed.items():
            if not isinstance(name, str) or name not in known:
                raise _fail(source, f"start.ik_seed.{key_text(name)}", f"a robot name ({', '.join(known)})", name)
            seeds[name] = _seed(source, value, f"start.ik_seed.{name}", name)
        seed = seeds.get(robot)
    elif seed is not None:
        seed = _seed(source, seed, "start.ik_seed", robot) if robot else _vector(source, seed, "start.ik_seed",
                                                                                  len(seed) if isinstance(seed, list) else 0)
    return StartSpec(effector=_vector(source, m["effector"], "start.effector", 3), orientation=orientation, ik_seed=seed,
                     ik_seeds=seeds)


def parse_tool(source: str | None, value: Any) -> ToolSpec:
    if value is None:
        return ToolSpec()
    m = _mapping(source, value, "tool", ("footprint", "retreat"))
    footprint = _vector(source, m["footprint"], "tool.footprint", 2, positive=True) if m.get("footprint") is not None else None
    return ToolSpec(footprint=footprint, retreat=_number(source, m.get("retreat", 0.12), "tool.retreat", 0.0, 1.0))


def parse_success(source: str | None, value: Any, names: set[str], bodies: set[str]) -> SuccessSpec | None:
    """The ``success`` section: a predicate tree (validated by :func:`dbnimit.predicates.parse_tree`)
    and an optional ``metric``."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise _fail(source, "success", "a mapping such as {all: [predicates], metric: name}", type(value).__name__)
    from .predicates import parse_tree

    rest = {k: v for k, v in value.items() if k != "metric"}
    metric = value.get("metric")
    if metric is not None and not isinstance(metric, str):
        raise _fail(source, "success.metric", "the name of a measured quantity", metric)
    return SuccessSpec(tree=parse_tree(source, rest, "success", names, bodies), metric=metric)


def parse_variants(source: str | None, value: Any, bodies: set[str]) -> tuple[VariantSpec, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise _fail(source, "variants", "a list of {name, label, obstacles | forbidden}", type(value).__name__)
    from .execution.variants import GENERATORS

    out: list[VariantSpec] = []
    for i, item in enumerate(value):
        key = f"variants[{i}]"
        m = _mapping(source, item, key, ("name", "label", "obstacles", "forbidden"))
        name = m.get("name")
        if not isinstance(name, str) or not name.isidentifier() or name in (v.name for v in out):
            raise _fail(source, f"{key}.name", "a new name of letters, digits and _", name)
        obstacles = dict(_mapping(source, m.get("obstacles") or {}, f"{key}.obstacles", tuple(GENERATORS)))
        for kind, params in obstacles.items():
            GENERATORS[kind].check(source, params, f"{key}.obstacles.{kind}", bodies)
        forbidden = m.get("forbidden")
        if forbidden is not None:
            f = _mapping(source, forbidden, f"{key}.forbidden", ("surface", "region", "thickness", "grow"))
            if not isinstance(f.get("surface"), str) or f["surface"] not in bodies:
                raise _fail(source, f"{key}.forbidden.surface", f"an object with a body ({', '.join(sorted(bodies))})",
                            f.get("surface"))
            region = _vector(source, f.get("region"), f"{key}.forbidden.region", 4)
            if not (0 <= region[0] < region[2] <= 1 and 0 <= region[1] < region[3] <= 1):
                raise _fail(source, f"{key}.forbidden.region", "fractions [x0, y0, x1, y1] of the surface, x0 < x1, y0 < y1",
                            list(region))
            forbidden = {"surface": f["surface"], "region": list(region),
                         "thickness": _number(source, f.get("thickness", 0.03), f"{key}.forbidden.thickness", 1e-4, 1.0),
                         "grow": _number(source, f.get("grow", 0.03), f"{key}.forbidden.grow", 0.0, 1.0)}
        if not obstacles and forbidden is None:
            raise _fail(source, key, "obstacles or a forbidden region", show=False)
        label = m.get("label", name)
        if not isinstance(label, str):
            raise _fail(source, f"{key}.label", "text", label)
        out.append(VariantSpec(name=name, label=label, obstacles=obstacles, forbidden=forbidden))
    return tuple(out)
