"""The scene file: a YAML description of one reproduction context (objects, sizes, obstacles, start).

```yaml
format: dbnimit.scene            # optional; format_version 1
task: pick_and_place             # a shipped task's name, or its task file (a path relative to this file)
label: column                    # free text
objects:                         # the task's bodies by name (their frames); orientation xyzw optional
  object: {position: [0.47, -0.17, 0.79]}
  target: {position: [0.47, 0.16]}  # [x, y] of a body that stands on the table: z from the task file
sizes: {board: [0.28, 0.2, 0.01]}   # optional: a body's size in this scene (default: the task file's)
forbidden: {surface: board, region: [0.1, 0.05, 0.16, 0.11]}   # optional: a rectangle of a surface (m) not to wipe
obstacles:
  - {sphere: {center: [0.5, 0.0, 0.9], radius: 0.05}}
  - {box: {center: [0.5, 0.0, 1.0], half_extents: [0.1, 0.02, 0.1], orientation: [0, 0, 0, 1]}}
  - {cylinder: {center: [0.6, 0.1, 0.85], radius: 0.03, half_length: 0.08}}   # also capsule (obstacle_io.py)
virtual_obstacles: false         # true: obstacles in the robot's model only (not built in the simulator)
start_q: default                 # default | home | free | [joint angles]
```
Every body of the task must be placed (frames of bodies, such as the whiteboard's corners, follow
their body; a body ``attached_to`` another may be left out: it sits on that one as the task file says); a name the task does not declare is an error. Read with the project's safe YAML loader;
every bad value is a ConfigError (or SceneError for objects that do not fit the task) naming the file
and the key.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ConfigError, SceneError, where
from ..fileio import atomic_write_bytes, load_yaml
from .obstacle_io import obstacle_from_dict, obstacle_to_dict
from .contexts import Context, task_of

__all__ = ["load_scene", "save_scene", "scene_to_dict", "scene_from_dict", "scene_task"]

_KEYS = ("format", "format_version", "task", "label", "objects", "sizes", "forbidden", "obstacles",
         "virtual_obstacles", "start_q")


def _numbers(src: str, key: str, value: Any, n: int | None) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where(src, key)}: expected numbers, got {value!r}") from None
    if a.ndim != 1 or (n is not None and a.shape[0] != n) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{where(src, key)}: expected {n or 'a list of'} finite numbers, got {value!r}")
    return a


def scene_from_dict(d: Any, source: str | None = None, task: Any = None) -> tuple[Context, Any]:
    """(Context, start) from the mapping of a scene file; start is 'default', 'home', None or joint angles."""
    src = source or "scene"
    if not isinstance(d, dict):
        raise ConfigError(f"{where(src, '<top level>')}: expected a mapping")
    unknown = [k for k in d if k not in _KEYS]
    if unknown:
        key = unknown[0] if isinstance(unknown[0], str) and unknown[0].isprintable() and unknown[0] else repr(unknown[0])
        raise ConfigError(f"{where(src, key)}: unknown key; expected one of {', '.join(_KEYS)}")
    if d.get("format", "dbnimit.scene") != "dbnimit.scene" or d.get("format_version", 1) != 1:
        raise ConfigError(f"{where(src, 'format')}: expected dbnimit.scene version 1")
    spec = scene_task(d.get("task"), src, task)
    raw = d.get("objects")
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"{where(src, 'objects')}: expected a mapping name -> {{position, orientation}}")
    sizes = {}
    raw_sizes = d.get("sizes") or {}
    if not isinstance(raw_sizes, dict):
        raise ConfigError(f"{where(src, 'sizes')}: expected a mapping body -> [x, y, z] (m), got {raw_sizes!r}")
    for name, value in raw_sizes.items():
        if not isinstance(name, str) or name not in spec.bodies:
            from ..errors import key_text

            raise SceneError(f"{where(src, f'sizes.{key_text(name)}')}: expected a body of task {spec.name!r} "
                             f"({', '.join(spec.bodies)})")
        size = _numbers(src, f"sizes.{name}", value, 3)
        if size.min() <= 0:
            raise ConfigError(f"{where(src, f'sizes.{name}')}: expected positive sizes, got {size.tolist()}")
        sizes[name] = size
    objects = {}
    for name, value in raw.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ConfigError(f"{where(src, 'objects')}: expected object names of letters, digits and _, got {name!r}")
        if name in spec.frames:
            continue                 # a frame of a body follows its body (save_scene does not write them)
        if name not in spec.bodies:
            raise SceneError(f"{where(src, f'objects.{name}')}: task {spec.name!r} has no object {name!r}; "
                             f"expected its bodies {', '.join(spec.bodies)}")
        if not isinstance(value, dict) or "position" not in value:
            raise ConfigError(f"{where(src, f'objects.{name}')}: expected {{position: [x, y, z], orientation: [x, y, z, w]}}")
        body = spec.bodies[name]
        standing = body.placement.on == "table" and isinstance(value["position"], list) and len(value["position"]) == 2
        p = _numbers(src, f"objects.{name}.position", value["position"], 2 if standing else 3)
        q = _numbers(src, f"objects.{name}.orientation", value.get("orientation", list(body.placement.orientation)), 4)
        if np.linalg.norm(q) < 1e-9:
            raise ConfigError(f"{where(src, f'objects.{name}.orientation')}: expected a non-zero quaternion")
        if standing:       # [x, y] of a body that stands on the table: its frame's height from the task file
            from dataclasses import replace as _replace

            from .contexts import _place

            size = np.asarray(sizes.get(name, body.size), float)
            moved = _replace(body, placement=_replace(body.placement, orientation=tuple(q / np.linalg.norm(q)),
                                                      anchor=(0.0, 0.0, 0.0)))
            p = _place(spec, moved, size, np.r_[p, 0.0])[0]
        objects[str(name)] = (p, q / np.linalg.norm(q))
    for name, body in spec.bodies.items():   # a body attached to another, not placed: where it sits on that one
        parent = body.placement.attached_to
        if name not in objects and parent in objects:
            from .contexts import _place

            size = np.asarray(sizes.get(name, body.size), float)
            objects[name] = _place(spec, body, size, np.asarray(body.placement.position, float), objects[parent])
    missing = [n for n in spec.bodies if n not in objects]
    if missing:
        raise SceneError(f"{where(src, 'objects')}: expected {', '.join(map(repr, missing))} (bodies of task "
                         f"{spec.name!r}), the scene has {', '.join(sorted(raw)) or 'none'}")
    for name, body in spec.bodies.items():
        if body.size_ranges and name not in sizes:
            sizes[name] = np.asarray(body.size, float)
    forbidden = None
    if d.get("forbidden") is not None:
        f = d["forbidden"]
        if not isinstance(f, dict) or set(f) != {"surface", "region"} or not isinstance(f["surface"], str) \
                or f["surface"] not in spec.bodies:
            raise ConfigError(f"{where(src, 'forbidden')}: expected {{surface: a body of {spec.name}, region: "
                              f"[x0, y0, x1, y1] (m)}}, got {f!r}")
        forbidden = (f["surface"], tuple(_numbers(src, "forbidden.region", f["region"], 4).tolist()))
    obstacles = []
    raw_obstacles = d.get("obstacles") or []
    if not isinstance(raw_obstacles, list):
        raise ConfigError(f"{where(src, 'obstacles')}: expected a list of {{sphere | box | cylinder | capsule: ...}}, "
                          f"got {raw_obstacles!r}")
    for i, item in enumerate(raw_obstacles):
        obstacles.append(obstacle_from_dict(item, src, f"obstacles[{i}]"))
    start = d.get("start_q", "default")
    if start == "free":
        start = None
    elif not (start in ("default", "home") or start is None):
        start = _numbers(src, "start_q", start, None)
    virtual = d.get("virtual_obstacles", False)
    if not isinstance(virtual, bool):
        raise ConfigError(f"{where(src, 'virtual_obstacles')}: expected true or false, got {virtual!r}")
    context = Context(task=spec.name, objects=objects, obstacles=tuple(obstacles), sizes=sizes, forbidden=forbidden,
                      label=str(d.get("label", "file")), virtual_obstacles=virtual, spec=spec)
    return context, start


def scene_task(value: Any, source: str, task: Any = None):
    """The task a scene file's ``task`` names: ``task`` (a Task) when given and of that name, else a shipped
    name or a task file path (relative to the scene file)."""
    from ..task import Task

    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where(source, 'task')}: expected a task name or task file, got {value!r}")
    if isinstance(task, Task) and value in (task.name, task.source) and task.simulated:
        return task
    path = Path(value)
    if value.endswith((".yaml", ".yml")) and not path.is_absolute() and source != "scene":
        path = Path(source).parent / path
    try:
        return task_of(Task.load(path if value.endswith((".yaml", ".yml")) else value))
    except ConfigError as exc:
        raise ConfigError(f"{where(source, 'task')}: {exc}") from None


def load_scene(path: str | os.PathLike, task: Any = None) -> tuple[Context, Any]:
    """Read a scene YAML file (format in the module docstring): (Context, start); ``task`` (a Task) is used
    when the file names it."""
    return scene_from_dict(load_yaml(path), source=str(path), task=task)


def _task_reference(context: Context, folder: Path | None) -> str:
    """A shipped task by name; another by its task file, relative to ``folder`` where possible."""
    from .. import tasks

    source = getattr(context.spec, "source", None)
    if not source or Path(source).resolve().parent == tasks.TASKS_DIR:
        return context.task
    if folder is None:
        return str(source)
    return os.path.relpath(Path(source).resolve(), Path(folder).resolve())


def scene_to_dict(context: Context, start_q: Any = "default", folder: str | os.PathLike | None = None) -> dict[str, Any]:
    """The scene file's mapping of ``context`` (a task file path relative to ``folder``)."""
    d: dict[str, Any] = {"format": "dbnimit.scene", "format_version": 1,
                         "task": _task_reference(context, None if folder is None else Path(folder)),
                         "label": context.label,
                         "objects": {n: {"position": [float(v) for v in p], "orientation": [float(v) for v in q]}
                                     for n, (p, q) in context.objects.items()}}
    if context.sizes:
        d["sizes"] = {n: [float(v) for v in s] for n, s in context.sizes.items()}
    if context.forbidden is not None:
        d["forbidden"] = {"surface": context.forbidden[0], "region": [float(v) for v in context.forbidden[1]]}
    obstacles = [obstacle_to_dict(ob) for ob in context.obstacles]
    d["obstacles"] = obstacles
    d["virtual_obstacles"] = bool(context.virtual_obstacles)
    d["start_q"] = "free" if start_q is None else (start_q if isinstance(start_q, str) else [float(v) for v in start_q])
    return d


def save_scene(path: str | os.PathLike, context: Context, start_q: Any = "default") -> Path:
    """Write ``context`` as a scene YAML file, atomically."""
    text = "# dbnimit scene (docs/tutorial.md)\n" + yaml.safe_dump(scene_to_dict(context, start_q, Path(path).parent),
                                                                 sort_keys=False)
    return atomic_write_bytes(path, text.encode())
