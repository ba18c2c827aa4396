"""Task definitions: what a skill is made of, read from YAML into validated dataclasses.

A task names the robot (or ``point`` for a free 2-D/3-D effector), the objects of the scene,
the task-space relations between each object and the effector (thesis §5.2.1), whether joint
constraints are learned (§5.2.2), how demonstrations are aligned (§4.2), the kernel of the
regression (§5.3.1) and the reproduction defaults. The schema is documented in docs/tasks.md.
Every bad value is a :class:`~dbnimit.errors.ConfigError` naming the file, the key and what was
expected; unknown keys are errors too (typo protection).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import ConfigError, key_text, where
from .fileio import load_yaml
from .inference.settings import SOLVERS
from .relation import EFFECTOR, RelationSpec   # the relation spec, here for the task's own users

__all__ = [
    "Task",
    "ObjectSpec",
    "RelationSpec",
    "AlignmentSpec",
    "VarianceFloor",
    "KernelSpec",
    "ObstacleSettings",
    "ReproductionSpec",
    "EFFECTOR",
    "check_robot_name",
]

def _robot_names() -> str:
    """The robot names a task file may give (:func:`dbnimit.robots.robot_names`: the profiles, plug-ins included)."""
    from .robots import robot_names

    return ", ".join(robot_names())

MAX_STEPS = 5000
"""Most time steps a skill may have (``reproduction.steps``); the thesis used 100, and inference
memory and time grow with the steps (100 000 000 ran out of memory at 24 GB)."""

REPRODUCTION_METHODS = ("batch", "incremental", "greedy", "astar", "fusion")
REGRESSIONS = ("nw", "ll", "gp")
COVARIANCES = ("diagonal", "joint")
ALIGNMENT_METHODS = ("dtw", "ddtw", "none")


@dataclass(frozen=True)
class ObjectSpec:
    """A named object of the scene; ``moving`` says it changes pose during the task (e.g. is carried).

    ``body``: its simulated geometry and placement (:class:`dbnimit.task_scene.Body`), ``frame_of``: or a
    frame of another object's body (:class:`dbnimit.task_scene.FrameOf`); ``learn``: false for an object
    the simulator builds but no relation or demonstration needs (docs/tasks.md)."""

    name: str
    moving: bool = False
    learn: bool = True
    body: Any = None
    frame_of: Any = None


@dataclass(frozen=True)
class AlignmentSpec:
    """How demonstrations are brought onto one time axis before learning (thesis §4.2)."""

    method: str = "dtw"
    signals: tuple[str, ...] = ("effector",)
    band: float | None = None


@dataclass(frozen=True)
class VarianceFloor:
    """Smallest variance per dimension kind, so no learned σ is 0 (squared SI units).

    Defaults: (1 mm)² for positions, (0.5°)² for angles (relative rotations and joints), 1e-4 for
    the grasp probability.
    """

    position: float = 1e-6
    angle: float = math.radians(0.5) ** 2
    joint: float = math.radians(0.5) ** 2
    grasp: float = 1e-4


@dataclass(frozen=True)
class KernelSpec:
    """Kernel regression settings (thesis §5.3.1); bandwidth in normalised time [0, 1].

    ``regression``: ``nw`` (Nadaraya–Watson), ``ll`` (local-linear) or ``gp`` (Gaussian process,
    §5.3.2). ``covariance``: ``diagonal`` (each relation on its own) or ``joint`` (also the
    correlations between the relations' position parts, used by fusion), with ``shrinkage`` in
    [0, 1] of those correlations towards zero.
    """

    bandwidth: float = 0.05
    variance_floor: VarianceFloor = field(default_factory=VarianceFloor)
    regression: str = "nw"
    covariance: str = "diagonal"
    shrinkage: float = 0.0


@dataclass(frozen=True)
class ObstacleSettings:
    """Obstacle constraint settings: clearance ``margin`` (m), hinge ``sigma`` (m), greedy ``alpha`` (§5.4.2)."""

    margin: float = 0.02
    sigma: float = 0.01
    alpha: float = 100.0


@dataclass(frozen=True)
class ReproductionSpec:
    """Reproduction defaults: inference ``method``, number of time ``steps`` of the learned skill,
    obstacle settings, ``factors``: extra factor types (module names in :mod:`dbnimit.factors`)
    the inference adds to its default set (docs/new_factor.md), and ``factor_params``: each factor type's typed
    parameters (its module's ``Params``, validated when the task is loaded), ``solver``: the batch engine ("numpy" or
    "gtsam") and ``gtsam_optimizer`` ("dogleg" or "lm", with the gtsam engine)."""

    method: str = "batch"
    steps: int = 100
    solver: str = "numpy"
    gtsam_optimizer: str = "dogleg"
    obstacles: ObstacleSettings = field(default_factory=ObstacleSettings)
    factors: tuple[str, ...] = ()
    factor_params: dict = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class Task:
    """A validated task definition (see docs/tasks.md); build with :meth:`load` or :meth:`from_dict`."""

    name: str
    robot: str
    dim: int
    objects: tuple[ObjectSpec, ...]
    relations: tuple[RelationSpec, ...]
    joint_constraints: bool = False
    alignment: AlignmentSpec = field(default_factory=AlignmentSpec)
    kernel: KernelSpec = field(default_factory=KernelSpec)
    reproduction: ReproductionSpec = field(default_factory=ReproductionSpec)
    source: str | None = None
    layout: Any = None
    start: Any = None
    tool: Any = None
    success: Any = None
    variants: tuple = ()
    demonstrator: Any = None
    plugins: tuple[str, ...] = ()   # the plug-in folders the file names, resolved (absolute)
    subactions: Any = None   # dbnimit.subactions.SubactionsSpec: sub-actions learned apart (docs/tasks.md)

    @property
    def is_point(self) -> bool:
        """True for a free point effector (no kinematics, no joint space)."""
        return self.robot == "point"

    @property
    def object_names(self) -> tuple[str, ...]:
        """Names of the learned objects (``learn`` true), in declaration order."""
        return tuple(o.name for o in self.objects if o.learn)

    @property
    def bodies(self) -> dict[str, Any]:
        """Name -> :class:`~dbnimit.task_scene.Body` of every object the simulator builds."""
        return {o.name: o.body for o in self.objects if o.body is not None}

    @property
    def frames(self) -> dict[str, Any]:
        """Name -> :class:`~dbnimit.task_scene.FrameOf` of every object that is a frame of another's body."""
        return {o.name: o.frame_of for o in self.objects if o.frame_of is not None}

    @property
    def simulated(self) -> bool:
        """True when the file declares what the simulator needs (bodies, a start and success predicates)."""
        return bool(self.bodies) and self.start is not None and self.success is not None

    def for_robot(self, robot: str) -> "Task":
        """This task on another ``robot`` (a name or URDF path): the same file, its start's IK seed the one the
        file gives that robot (``start.ik_seed: {robot: [...]}``), else none (the robot's profile seeds it)."""
        from dataclasses import replace

        if robot == self.robot:
            return self
        if self.is_point or robot == "point":
            raise ConfigError(f"{where(self.source or self.name, 'robot')}: expected a robot for a robot task "
                              f"(not 'point'), got {robot!r}")
        start = self.start
        if start is not None:
            start = replace(start, ik_seed=start.seed_for(robot, self.robot))
        return replace(self, robot=robot, start=start)

    def object_spec(self, name: str) -> ObjectSpec:
        """The declared object ``name`` (ConfigError listing the declared ones if there is none)."""
        for o in self.objects:
            if o.name == name:
                return o
        raise ConfigError(f"{where(self.source or self.name, 'objects')}: no object {name!r}; declared: "
                          f"{', '.join(o.name for o in self.objects) or 'none'}")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Task":
        """Read and validate a task YAML file (``yaml.safe_load``); a bare name without a folder or
        ``.yaml`` (``"pick_and_place"``) is a shipped task (:mod:`dbnimit.tasks`), as the CLI accepts."""
        text = os.fspath(path)
        if isinstance(path, str) and not text.endswith((".yaml", ".yml")) and os.sep not in text \
                and "/" not in text and not Path(text).exists():
            from . import tasks

            path = tasks.path(text)
        path = Path(path)
        return cls.from_dict(load_yaml(path), source=str(path))

    @classmethod
    def from_dict(cls, d: Any, source: str | None = None) -> "Task":
        """Validate a task given as a mapping (as parsed from YAML); ``source`` names it in errors."""
        return _parse_task(d, source)

    def to_dict(self) -> dict[str, Any]:
        """The task as plain data that :meth:`from_dict` reads back (used inside skill files)."""
        floor = self.kernel.variance_floor
        obst = self.reproduction.obstacles
        return {
            "name": self.name,
            "robot": self.robot,
            "dim": self.dim,
            "objects": [_object_dict(o) for o in self.objects],
            "relations": [
                {"object": r.object, "reference": r.reference, "frame": r.frame, "dims": r.dims}
                for r in self.relations
            ],
            "joint_constraints": self.joint_constraints,
            "alignment": {
                "method": self.alignment.method,
                "signals": list(self.alignment.signals),
                "band": self.alignment.band,
            },
            "kernel": {
                "bandwidth": self.kernel.bandwidth,
                "variance_floor": {
                    "position": floor.position,
                    "angle": floor.angle,
                    "joint": floor.joint,
                    "grasp": floor.grasp,
                },
                "regression": self.kernel.regression,
                "covariance": self.kernel.covariance,
                "shrinkage": self.kernel.shrinkage,
            },
            "reproduction": {
                "method": self.reproduction.method,
                "steps": self.reproduction.steps,
                "solver": self.reproduction.solver,
                "gtsam_optimizer": self.reproduction.gtsam_optimizer,
                "obstacles": {"margin": obst.margin, "sigma": obst.sigma, "alpha": obst.alpha},
                "factors": list(self.reproduction.factors),
                "factor_params": {name: dict(vars(p)) for name, p in self.reproduction.factor_params.items()},
            },
            **_scene_dict(self),
            **({"plugins": list(self.plugins)} if self.plugins else {}),
            **({"subactions": self.subactions.to_data()} if self.subactions is not None else {}),
        }


def _object_dict(o: ObjectSpec) -> dict[str, Any]:
    d: dict[str, Any] = {"name": o.name, "moving": o.moving}
    if not o.learn:
        d["learn"] = False
    if o.body is not None:
        d.update(o.body.to_dict())
    if o.frame_of is not None:
        d["frame_of"] = o.frame_of.to_dict()
    return d


def _scene_dict(task: Task) -> dict[str, Any]:
    """The simulator's sections of ``task`` as plain data (only those the file has)."""
    d: dict[str, Any] = {}
    if task.layout is not None:
        d["layout"] = task.layout.to_dict()
    if task.start is not None:
        d["start"] = task.start.to_dict()
    if task.tool is not None and task.tool.to_dict() != {"retreat": 0.12}:
        d["tool"] = task.tool.to_dict()
    if task.success is not None:
        d["success"] = task.success.to_dict()
    if task.variants:
        d["variants"] = [v.to_dict() for v in task.variants]
    if task.demonstrator is not None:
        d["demonstrator"] = task.demonstrator.to_dict()
    return d


# ---------------------------------------------------------------------------------------------
# validation helpers: each names the file and the key path in its message


class _Ctx:
    """Where we are in the document, for error messages."""

    def __init__(self, source: str | None):
        self.source = source

    def fail(self, key: str, expected: str, got: Any = None, show_got: bool = True) -> ConfigError:
        suffix = f", got {got!r}" if show_got else ""
        return ConfigError(f"{where(self.source, key)}: expected {expected}{suffix}")


_MISSING = object()


def _mapping(ctx: _Ctx, value: Any, key: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ctx.fail(key or "<top level>", "a mapping", type(value).__name__)
    unknown = [k for k in value if k not in allowed]
    if unknown:
        prefix = f"{key}." if key else ""
        raise ConfigError(
            f"{where(ctx.source, prefix + key_text(unknown[0]))}: unknown key; expected one of {', '.join(allowed)}"
        )
    return value


def _choice(ctx: _Ctx, value: Any, key: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ctx.fail(key, " or ".join(repr(c) for c in choices), value)
    return value


def _number(ctx: _Ctx, value: Any, key: str, positive: bool = True, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ctx.fail(key, "a finite number", value)
    if positive and (value < 0 or (value == 0 and not allow_zero)):
        raise ctx.fail(key, "a number >= 0" if allow_zero else "a number > 0", value)
    return float(value)


def _bounded(ctx: _Ctx, value: float, key: str, low: float, high: float, why: str) -> float:
    """``value`` if inside [low, high], else a ConfigError saying why the range exists."""
    if not low <= value <= high:
        raise ctx.fail(key, f"a number in [{low:g}, {high:g}] ({why})", value)
    return value


def _switch(ctx: _Ctx, value: Any, key: str) -> bool:
    """``on``/``off`` (YAML 1.1 parses them as booleans) or true/false."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("on", "off"):
        return value.lower() == "on"
    raise ctx.fail(key, "'on' or 'off'", value)


def _parse_robot(ctx: _Ctx, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ctx.fail("robot", f"'point', one of {_robot_names()} or a URDF path", value)
    from .robots import robot_names

    if value == "point" or value in robot_names():
        return value
    if not value.endswith(".urdf"):
        raise ctx.fail("robot", f"'point', one of {_robot_names()} or a path ending in .urdf", value)
    path = Path(value)
    if not path.is_absolute() and ctx.source:
        path = Path(ctx.source).parent / path
    if not path.is_file():
        raise ConfigError(f"{where(ctx.source, 'robot')}: URDF file {str(path)!r} not found")
    return str(path)


def check_robot_name(value: str, field: str = "--robot") -> str:
    """A robot another run is asked for (``--robot``): a name :func:`dbnimit.robots.load` knows or an existing URDF
    file (ConfigError naming ``field`` otherwise)."""
    from . import robots

    names = robots.robot_names()
    if value in names or (value.endswith(".urdf") and Path(value).is_file()):
        return value
    raise ConfigError(f"{field}: expected one of {', '.join(names)} or a URDF file, got {value!r}")


def _parse_objects(ctx: _Ctx, value: Any) -> tuple[ObjectSpec, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ctx.fail("objects", "a list of object names or {name, moving} mappings", type(value).__name__)
    objects: list[ObjectSpec] = []
    for i, item in enumerate(value):
        key = f"objects[{i}]"
        if isinstance(item, str):
            name, moving = item, False
        else:
            from .task_scene import BODY_KEYS

            m = _mapping(ctx, item, key, ("name", "moving", "learn", "frame_of") + BODY_KEYS)
            if "name" not in m:
                raise ctx.fail(f"{key}.name", "an object name", show_got=False)
            name = m["name"]
            moving = m.get("moving", False)
            if not isinstance(moving, bool):
                raise ctx.fail(f"{key}.moving", "true or false", moving)
        if not isinstance(name, str) or not name.isidentifier():
            raise ctx.fail(key if isinstance(item, str) else f"{key}.name", "a name of letters, digits and _", name)
        if name == EFFECTOR:
            raise ctx.fail(key, f"an object name other than the reserved {EFFECTOR!r}", name)
        if name in (o.name for o in objects):
            raise ctx.fail(key, "a name not declared before", name)
        body = frame_of = None
        learn = True
        if not isinstance(item, str):
            from .task_scene import BODY_KEYS, parse_body, parse_frame_of

            learn = m.get("learn", True)
            if not isinstance(learn, bool):
                raise ctx.fail(f"{key}.learn", "true or false", learn)
            geometry = [k for k in BODY_KEYS if k in m]
            if "frame_of" in m:
                if geometry:
                    raise ctx.fail(f"{key}.{geometry[0]}", "no geometry beside frame_of (a frame has no body)",
                                   m[geometry[0]])
                frame_of = parse_frame_of(ctx.source, m["frame_of"], f"{key}.frame_of")
            elif geometry:
                body = parse_body(ctx.source, m, key)
        objects.append(ObjectSpec(name=name, moving=moving, learn=learn, body=body, frame_of=frame_of))
    for i, o in enumerate(objects):
        parent = o.body.placement.attached_to if o.body is not None else None
        if parent is not None and not any(b.name == parent and b.body is not None for b in objects[:i]):
            before = ", ".join(b.name for b in objects[:i] if b.body is not None) or "none"
            raise ctx.fail(f"objects[{i}].at.attached_to", f"a body declared before {o.name!r} (declared: {before})",
                           parent)
        if parent is not None and o.body.fixed and not next(b for b in objects if b.name == parent).body.fixed:
            raise ctx.fail(f"objects[{i}].fixed", f"false for a body attached to the movable {parent!r} (it moves "
                           f"with it)", True)
        if o.frame_of is not None:
            owner = next((b for b in objects if b.name == o.frame_of.object), None)
            if owner is None or owner.body is None:
                with_body = ", ".join(b.name for b in objects if b.body is not None) or "none"
                raise ctx.fail(f"objects[{i}].frame_of.object", f"an object with a body (declared: {with_body})",
                               o.frame_of.object)
    return tuple(objects)


def _parse_relations(ctx: _Ctx, value: Any, objects: tuple[ObjectSpec, ...]) -> tuple[RelationSpec, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ctx.fail("relations", "a list of relations", type(value).__name__)
    names = {o.name for o in objects}
    relations: list[RelationSpec] = []
    for i, item in enumerate(value):
        key = f"relations[{i}]"
        m = _mapping(ctx, item, key, ("object", "reference", "frame", "dims"))
        if "object" not in m:
            raise ctx.fail(f"{key}.object", "the name of a declared object", show_got=False)
        obj = m["object"]
        if not isinstance(obj, str) or (obj != EFFECTOR and obj not in names):
            declared = ", ".join(sorted(names)) or "none"
            raise ctx.fail(f"{key}.object", f"a declared object (declared: {declared}) or {EFFECTOR!r}", obj)
        ref = m.get("reference", "live")
        if isinstance(ref, str):
            ref = _choice(ctx, ref, f"{key}.reference", ("live", "initial"))
        else:
            ref = _number(ctx, ref, f"{key}.reference", positive=True, allow_zero=True)
        if obj == EFFECTOR and ref != "initial":
            raise ctx.fail(f"{key}.reference", f"'initial' for the {EFFECTOR!r} (a relation to its own start)", ref)
        frame = _choice(ctx, m.get("frame", "world"), f"{key}.frame", ("world", "object"))
        dims = _choice(ctx, m.get("dims", "position"), f"{key}.dims", ("position", "pose"))
        rel = RelationSpec(object=obj, reference=ref, frame=frame, dims=dims)
        if rel.key in (r.key for r in relations):
            raise ctx.fail(key, "a relation not listed before", rel.key)
        relations.append(rel)
    return tuple(relations)


def _parse_alignment(ctx: _Ctx, value: Any, objects: tuple[ObjectSpec, ...], is_point: bool) -> AlignmentSpec:
    if value is None:
        return AlignmentSpec()
    m = _mapping(ctx, value, "alignment", ("method", "signals", "band"))
    method = _choice(ctx, m.get("method", "dtw"), "alignment.method", ALIGNMENT_METHODS)
    signals_raw = m.get("signals", ["effector"])
    if isinstance(signals_raw, str):
        signals_raw = [signals_raw]
    allowed = ["effector", *(o.name for o in objects)] + ([] if is_point else ["joints"])
    if not isinstance(signals_raw, list) or not signals_raw:
        raise ctx.fail("alignment.signals", f"a non-empty list of {', '.join(allowed)}", signals_raw)
    for j, s in enumerate(signals_raw):
        if s not in allowed:
            raise ctx.fail(f"alignment.signals[{j}]", " or ".join(repr(a) for a in allowed), s)
    band = m.get("band", None)
    if band is not None:
        band = _number(ctx, band, "alignment.band")
        if band > 1:
            raise ctx.fail("alignment.band", "a fraction in (0, 1] or null", band)
    return AlignmentSpec(method=method, signals=tuple(signals_raw), band=band)


def _parse_kernel(ctx: _Ctx, value: Any) -> KernelSpec:
    if value is None:
        return KernelSpec()
    m = _mapping(ctx, value, "kernel", ("bandwidth", "variance_floor", "regression", "covariance", "shrinkage"))
    bandwidth = _number(ctx, m.get("bandwidth", KernelSpec.bandwidth), "kernel.bandwidth")
    regression = _choice(ctx, m.get("regression", KernelSpec.regression), "kernel.regression", REGRESSIONS)
    covariance = _choice(ctx, m.get("covariance", KernelSpec.covariance), "kernel.covariance", COVARIANCES)
    shrinkage = _number(ctx, m.get("shrinkage", KernelSpec.shrinkage), "kernel.shrinkage", allow_zero=True)
    if shrinkage > 1:
        raise ctx.fail("kernel.shrinkage", "a fraction in [0, 1]", shrinkage)
    floor = VarianceFloor()
    if m.get("variance_floor") is not None:
        f = _mapping(ctx, m["variance_floor"], "kernel.variance_floor", ("position", "angle", "joint", "grasp"))
        floor = VarianceFloor(
            **{k: _bounded(ctx, _number(ctx, v, f"kernel.variance_floor.{k}"), f"kernel.variance_floor.{k}",
                           1e-12, 1e4, "squared SI units; smaller floors overflow the whitened errors")
               for k, v in f.items()}
        )
    return KernelSpec(bandwidth=bandwidth, variance_floor=floor, regression=regression, covariance=covariance,
                      shrinkage=shrinkage)


def _parse_reproduction(ctx: _Ctx, value: Any) -> ReproductionSpec:
    if value is None:
        return ReproductionSpec()
    m = _mapping(ctx, value, "reproduction", ("method", "steps", "obstacles", "factors", "factor_params", "solver",
                                              "gtsam_optimizer"))
    method = _choice(ctx, m.get("method", "batch"), "reproduction.method", REPRODUCTION_METHODS)
    solver = _choice(ctx, m.get("solver", "numpy"), "reproduction.solver", SOLVERS)
    optimizer = _choice(ctx, m.get("gtsam_optimizer", "dogleg"), "reproduction.gtsam_optimizer", ("dogleg", "lm"))
    steps = m.get("steps", ReproductionSpec.steps)
    if isinstance(steps, bool) or not isinstance(steps, int) or not 2 <= steps <= MAX_STEPS:
        raise ctx.fail("reproduction.steps", f"an integer >= 2 and <= {MAX_STEPS}", steps)
    obstacles = ObstacleSettings()
    if m.get("obstacles") is not None:
        o = _mapping(ctx, m["obstacles"], "reproduction.obstacles", ("margin", "sigma", "alpha"))
        key = "reproduction.obstacles"
        obstacles = ObstacleSettings(
            margin=_bounded(ctx, _number(ctx, o.get("margin", obstacles.margin), f"{key}.margin", allow_zero=True),
                            f"{key}.margin", 0.0, 1.0, "metres of clearance"),
            sigma=_bounded(ctx, _number(ctx, o.get("sigma", obstacles.sigma), f"{key}.sigma"), f"{key}.sigma",
                           1e-6, 10.0, "metres; a smaller sigma overflows the obstacle cost"),
            alpha=_bounded(ctx, _number(ctx, o.get("alpha", obstacles.alpha), f"{key}.alpha"), f"{key}.alpha",
                           1e-9, 1e9, "the greedy baseline's obstacle weight"),
        )
    factors = _parse_factor_names(ctx, m.get("factors"))
    return ReproductionSpec(method=method, steps=steps, obstacles=obstacles, factors=factors, solver=solver,
                            gtsam_optimizer=optimizer, factor_params=_parse_factor_params(ctx, m.get("factor_params")))


def _parse_factor_params(ctx: _Ctx, value: Any) -> dict:
    """``reproduction.factor_params``: {factor type: {parameter: value}}, checked by each type's ``Params``."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ctx.fail("reproduction.factor_params", "a mapping of factor type -> parameters", type(value).__name__)
    from .inference.settings import InferenceSettings

    try:
        return dict(InferenceSettings(factor_params=value).factor_params)
    except ConfigError as error:
        raise ConfigError(f"{where(ctx.source, 'reproduction')}: {error}") from None


def _parse_factor_names(ctx: _Ctx, value: Any) -> tuple[str, ...]:
    """``reproduction.factors``: a list of installed factor types (``dbnimit.factors.available()``)."""
    if value is None:
        return ()
    from .factors import available

    known = available()
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list):
        raise ctx.fail("reproduction.factors", f"a list of factor types (available: {', '.join(known)})",
                       type(value).__name__)
    for j, name in enumerate(value):
        if not isinstance(name, str) or name not in known:
            raise ConfigError(f"{where(ctx.source, f'reproduction.factors[{j}]')}: unknown factor type {name!r}; "
                              f"expected one of the available types: {', '.join(known)}")
    return tuple(dict.fromkeys(value))


_TOP_KEYS = (
    "name",
    "robot",
    "dim",
    "objects",
    "relations",
    "joint_constraints",
    "alignment",
    "kernel",
    "reproduction",
    "layout",
    "start",
    "tool",
    "success",
    "variants",
    "demonstrator",
    "plugins",
    "subactions",
)


def _parse_plugins(ctx: _Ctx, value: Any) -> tuple[str, ...]:
    """``plugins``: a folder or a list of folders (relative to the task file) whose plug-ins the task uses."""
    if value is None:
        return ()
    folders = [value] if isinstance(value, str) else value
    if not isinstance(folders, list) or not folders:
        raise ctx.fail("plugins", "a folder or a non-empty list of folders", value)
    from . import plugins

    added = []
    for j, folder in enumerate(folders):
        key = "plugins" if isinstance(value, str) else f"plugins[{j}]"
        if not isinstance(folder, str) or not folder:
            raise ctx.fail(key, "a folder path", folder)
        path = Path(folder).expanduser()
        if ctx.source and not path.is_absolute():
            path = Path(ctx.source).parent / path
        if not path.is_dir():
            raise ctx.fail(key, "a folder of factors/, predicates/ or robots/ (relative to the task file)", folder)
        added.append(str(plugins.add_folder(folder, source=ctx.source)))
    return tuple(added)


def _parse_subactions(ctx: _Ctx, value: Any, objects, relations):
    """``subactions`` (:mod:`dbnimit.subactions.spec`), None when the file has none."""
    if value is None:
        return None
    from .subactions.spec import parse_subactions

    return parse_subactions(ctx.source, value, objects, relations)


def _parse_task(d: Any, source: str | None) -> Task:
    ctx = _Ctx(source)
    m = _mapping(ctx, d, "", _TOP_KEYS)
    if not isinstance(m.get("name"), str) or not m["name"]:
        raise ctx.fail("name", "a non-empty task name", m.get("name"))
    folders = _parse_plugins(ctx, m.get("plugins"))   # first: the factors, predicates, robots below may be its own
    if "robot" not in m:
        raise ctx.fail("robot", f"'point', one of {_robot_names()} or a URDF path", show_got=False)
    robot = _parse_robot(ctx, m["robot"])
    is_point = robot == "point"
    dim = m.get("dim", 3)
    if dim not in (2, 3) or isinstance(dim, bool):
        raise ctx.fail("dim", "2 or 3", dim)
    if not is_point and dim != 3:
        raise ctx.fail("dim", "3 for a robot (2 is for robot: point only)", dim)
    objects = _parse_objects(ctx, m.get("objects"))
    relations = _parse_relations(ctx, m.get("relations"), objects)
    joints = _switch(ctx, m.get("joint_constraints", False), "joint_constraints")
    if joints and is_point:
        raise ctx.fail("joint_constraints", "'off' for robot: point (a point has no joints)", "on")
    if not relations and not joints:
        raise ctx.fail("relations", "at least one relation (or joint_constraints: on)", [])
    scene = _parse_scene_sections(ctx, m, objects, is_point, robot)
    task = Task(
        name=m["name"],
        robot=robot,
        dim=int(dim),
        objects=objects,
        relations=relations,
        joint_constraints=joints,
        alignment=_parse_alignment(ctx, m.get("alignment"), objects, is_point),
        kernel=_parse_kernel(ctx, m.get("kernel")),
        reproduction=_parse_reproduction(ctx, m.get("reproduction")),
        source=source,
        plugins=folders,
        subactions=_parse_subactions(ctx, m.get("subactions"), objects, relations),
        **scene,
    )
    if task.bodies and task.layout is not None:
        from .task_checks import check_task_scene

        check_task_scene(task)       # geometry that would fail only in the simulator: before any work
    return task


def _parse_scene_sections(ctx: _Ctx, m: Mapping[str, Any], objects: tuple[ObjectSpec, ...], is_point: bool,
                          robot: str = "zora") -> dict:
    """``layout``, ``start``, ``tool``, ``success``, ``variants``, ``demonstrator`` (dbnimit.task_scene)."""
    from .task_scene import parse_layout, parse_start, parse_success, parse_tool, parse_variants

    keys = ("layout", "start", "tool", "success", "variants", "demonstrator")
    bodies = {o.name for o in objects if o.body is not None}
    if is_point:
        given = [k for k in keys if m.get(k) is not None] + (["objects[].shape"] if bodies else [])
        if given:
            raise ctx.fail(given[0], "no simulator sections for robot: point (nothing is simulated)", show_got=False)
        return {}
    layout = parse_layout(ctx.source, m.get("layout"))
    if layout is not None and layout.table is None and any(
            o.body.placement.on == "table" for o in objects if o.body is not None):
        raise ctx.fail("layout.table", "a table (an object has 'stands_on: table')", show_got=False)
    if bodies and layout is None and any(o.body.placement.on == "table" for o in objects if o.body is not None):
        raise ctx.fail("layout.table", "a table (an object has 'stands_on: table')", show_got=False)
    names = {o.name for o in objects}
    out = {"layout": layout, "start": parse_start(ctx.source, m.get("start"), robot),
           "tool": parse_tool(ctx.source, m.get("tool")),
           "success": parse_success(ctx.source, m.get("success"), names, bodies),
           "variants": parse_variants(ctx.source, m.get("variants"), bodies)}
    if m.get("demonstrator") is not None:
        from .demonstrator.spec import parse_demonstrator

        out["demonstrator"] = parse_demonstrator(ctx.source, m["demonstrator"], objects)
    return out
