"""The scene file: a YAML description of one reproduction context (objects, board, obstacles, start).

```yaml
format: dbnimit.scene            # optional; format_version 1
task: pick_and_place             # pick_and_place | pouring | whiteboard (what to build in the simulator)
label: column                    # free text
objects:                         # names as in the task file; orientation xyzw optional
  object: {position: [0.47, -0.17, 0.79]}
  target: {position: [0.47, 0.16, 0.75]}
board_size: [0.28, 0.2]          # whiteboard only: width, height (m); `board` is its upper-left corner
patch: [0.1, 0.05, 0.16, 0.11]   # whiteboard only: a forbidden rectangle in board coordinates (m)
obstacles:
  - {sphere: {center: [0.5, 0.0, 0.9], radius: 0.05}}
  - {box: {center: [0.5, 0.0, 1.0], half_extents: [0.1, 0.02, 0.1], orientation: [0, 0, 0, 1]}}
virtual_obstacles: false         # true: obstacles in the robot's model only (not built in the simulator)
start_q: default                 # default | home | free | [6 joint angles]
```
Read with ``yaml.safe_load``; every bad value is a ConfigError naming the file and the key.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ConfigError, DbnimitError, where
from ..fileio import atomic_write_bytes, load_yaml
from ..scene import Box, Sphere
from .contexts import TASKS, Context

__all__ = ["load_scene", "save_scene", "scene_to_dict", "scene_from_dict"]

_KEYS = ("format", "format_version", "task", "label", "objects", "board_size", "patch", "obstacles",
         "virtual_obstacles", "start_q")


def _numbers(src: str, key: str, value: Any, n: int | None) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where(src, key)}: expected numbers, got {value!r}") from None
    if a.ndim != 1 or (n is not None and a.shape[0] != n) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{where(src, key)}: expected {n or 'a list of'} finite numbers, got {value!r}")
    return a


def scene_from_dict(d: Any, source: str | None = None) -> tuple[Context, Any]:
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
    task = d.get("task")
    if task not in TASKS:
        raise ConfigError(f"{where(src, 'task')}: expected one of {', '.join(TASKS)}, got {task!r}")
    raw = d.get("objects")
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"{where(src, 'objects')}: expected a mapping name -> {{position, orientation}}")
    objects = {}
    for name, value in raw.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ConfigError(f"{where(src, 'objects')}: expected object names of letters, digits and _, got {name!r}")
        if not isinstance(value, dict) or "position" not in value:
            raise ConfigError(f"{where(src, f'objects.{name}')}: expected {{position: [x, y, z], orientation: [x, y, z, w]}}")
        p = _numbers(src, f"objects.{name}.position", value["position"], 3)
        q = _numbers(src, f"objects.{name}.orientation", value.get("orientation", [0, 0, 0, 1]), 4)
        if np.linalg.norm(q) < 1e-9:
            raise ConfigError(f"{where(src, f'objects.{name}.orientation')}: expected a non-zero quaternion")
        objects[str(name)] = (p, q / np.linalg.norm(q))
    board_size = patch = None
    if task == "whiteboard":
        if "board" not in objects or d.get("board_size") is None:
            raise ConfigError(f"{where(src, 'board_size')}: expected objects.board and board_size [width, height] for the whiteboard")
        board_size = tuple(_numbers(src, "board_size", d["board_size"], 2).tolist())
        if min(board_size) <= 0:
            raise ConfigError(f"{where(src, 'board_size')}: expected positive sizes, got {list(board_size)}")
        if d.get("patch") is not None:
            patch = tuple(_numbers(src, "patch", d["patch"], 4).tolist())
    obstacles = []
    raw_obstacles = d.get("obstacles") or []
    if not isinstance(raw_obstacles, list):
        raise ConfigError(f"{where(src, 'obstacles')}: expected a list of {{sphere: ...}} or {{box: ...}}, "
                          f"got {raw_obstacles!r}")
    for i, item in enumerate(raw_obstacles):
        key = f"obstacles[{i}]"
        try:
            if isinstance(item, dict) and set(item) == {"sphere"} and isinstance(item["sphere"], dict):
                obstacles.append(Sphere(center=item["sphere"].get("center"), radius=item["sphere"].get("radius")))
            elif isinstance(item, dict) and set(item) == {"box"} and isinstance(item["box"], dict):
                b = item["box"]
                obstacles.append(Box(center=b.get("center"), half_extents=b.get("half_extents"),
                                     orientation=b.get("orientation")))
            else:
                raise ConfigError(f"{where(src, key)}: expected {{sphere: {{center, radius}}}} or {{box: {{center, half_extents}}}}")
        except ConfigError:
            raise
        except DbnimitError as exc:
            raise ConfigError(f"{where(src, key)}: {exc}") from None
        kind = "sphere" if isinstance(obstacles[-1], Sphere) else "box"
        center = np.asarray(obstacles[-1].center)
        if center.shape != (3,):
            raise ConfigError(f"{where(src, f'{key}.{kind}.center')}: expected [x, y, z] (3 numbers), got {center.tolist()}")
    start = d.get("start_q", "default")
    if start == "free":
        start = None
    elif not (start in ("default", "home") or start is None):
        start = _numbers(src, "start_q", start, None)
    virtual = d.get("virtual_obstacles", False)
    if not isinstance(virtual, bool):
        raise ConfigError(f"{where(src, 'virtual_obstacles')}: expected true or false, got {virtual!r}")
    context = Context(task=task, objects=objects, obstacles=tuple(obstacles), board_size=board_size, patch=patch,
                      label=str(d.get("label", "file")), virtual_obstacles=virtual)
    return context, start


def load_scene(path: str | os.PathLike) -> tuple[Context, Any]:
    """Read a scene YAML file (format in the module docstring): (Context, start)."""
    return scene_from_dict(load_yaml(path), source=str(path))


def scene_to_dict(context: Context, start_q: Any = "default") -> dict[str, Any]:
    """The scene file's mapping of ``context``."""
    d: dict[str, Any] = {"format": "dbnimit.scene", "format_version": 1, "task": context.task, "label": context.label,
                         "objects": {n: {"position": [float(v) for v in p], "orientation": [float(v) for v in q]}
                                     for n, (p, q) in context.objects.items()}}
    if context.board_size is not None:
        d["board_size"] = [float(v) for v in context.board_size]
    if context.patch is not None:
        d["patch"] = [float(v) for v in context.patch]
    obstacles = []
    for ob in context.obstacles:
        if isinstance(ob, Sphere):
            obstacles.append({"sphere": {"center": [float(v) for v in ob.center], "radius": float(ob.radius)}})
        else:
            box = {"center": [float(v) for v in ob.center], "half_extents": [float(v) for v in ob.half_extents]}
            if ob.orientation is not None:
                box["orientation"] = [float(v) for v in np.atleast_1d(ob.orientation)]
            obstacles.append({"box": box})
    d["obstacles"] = obstacles
    d["virtual_obstacles"] = bool(context.virtual_obstacles)
    d["start_q"] = "free" if start_q is None else (start_q if isinstance(start_q, str) else [float(v) for v in start_q])
    return d


def save_scene(path: str | os.PathLike, context: Context, start_q: Any = "default") -> Path:
    """Write ``context`` as a scene YAML file, atomically."""
    text = "# dbnimit scene (docs/tutorial.md)\n" + yaml.safe_dump(scene_to_dict(context, start_q), sort_keys=False)
    return atomic_write_bytes(path, text.encode())
