"""Obstacles in scene files: one mapping per obstacle, keyed by its shape (docs/tasks.md, "Scene files").

```yaml
obstacles:
  - {sphere: {center: [0.5, 0.0, 0.9], radius: 0.05}}
  - {box: {center: [0.5, 0.0, 1.0], half_extents: [0.1, 0.02, 0.1], orientation: [0, 0, 0, 1]}}
  - {cylinder: {center: [0.6, 0.1, 0.85], radius: 0.03, half_length: 0.08}}      # axis: local z
  - {capsule: {center: [0.6, -0.1, 0.9], radius: 0.02, half_length: 0.05, orientation: [0, 0.7071, 0, 0.7071]}}
  - {convex: {vertices: [[0.5, 0.2, 0.75], [0.6, 0.2, 0.75], [0.55, 0.3, 0.75], [0.55, 0.25, 0.9]]}}  # a mesh piece
```
A mesh is listed as its convex pieces, one ``convex`` entry each (the hull of the given points).
Positions are world metres, orientations xyzw quaternions; a cylinder spans ± ``half_length`` along its axis, a
capsule's caps add ``radius`` beyond that. Every bad value is a ConfigError naming the file and the field.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError, DbnimitError, where
from ..scene import Box, Capsule, Convex, Cylinder, Sphere

__all__ = ["SHAPE_FIELDS", "obstacle_from_dict", "obstacle_to_dict"]

SHAPE_FIELDS: dict[str, tuple[type, tuple[str, ...], tuple[str, ...]]] = {
    "sphere": (Sphere, ("center", "radius"), ()),
    "box": (Box, ("center", "half_extents"), ("orientation",)),
    "cylinder": (Cylinder, ("center", "radius", "half_length"), ("orientation",)),
    "capsule": (Capsule, ("center", "radius", "half_length"), ("orientation",)),
    "convex": (Convex, ("vertices",), ()),
}
"""Shape name → (class, required fields, optional fields)."""


def _expected() -> str:
    return " or ".join(f"{{{name}: {{{', '.join(req)}}}}}" for name, (_, req, _) in SHAPE_FIELDS.items())


def obstacle_from_dict(item: Any, source: str, key: str, dim: int = 3):
    """The obstacle of one scene-file entry ``{shape: {fields}}`` at ``key`` (e.g. ``obstacles[2]``) of ``source``."""
    if not (isinstance(item, dict) and len(item) == 1):
        raise ConfigError(f"{where(source, key)}: expected {_expected()}, got {item!r}")
    (shape, fields), = item.items()
    if shape not in SHAPE_FIELDS:
        raise ConfigError(f"{where(source, key)}: unknown shape {shape!r}; expected one of {', '.join(SHAPE_FIELDS)}")
    cls, required, optional = SHAPE_FIELDS[shape]
    field_key = f"{key}.{shape}"
    if not isinstance(fields, dict):
        raise ConfigError(f"{where(source, field_key)}: expected a mapping of {', '.join(required + optional)}, "
                          f"got {fields!r}")
    for name in fields:
        if name not in required + optional:
            raise ConfigError(f"{where(source, f'{field_key}.{name}')}: unknown field; expected "
                              f"{', '.join(required + optional)}")
    for name in required:
        if fields.get(name) is None:
            raise ConfigError(f"{where(source, f'{field_key}.{name}')}: missing; a {shape} needs "
                              f"{', '.join(required)}")
    center = np.asarray(fields.get("center", [0.0] * dim), dtype=object)
    if center.shape != (dim,):
        raise ConfigError(f"{where(source, f'{field_key}.center')}: expected [x, y, z] ({dim} numbers), "
                          f"got {fields['center']!r}")
    try:
        return cls(**{name: fields[name] for name in required + optional if name in fields})
    except DbnimitError as exc:
        # the class names its own field (e.g. "Cylinder.radius: expected a number > 0"): point at the file's
        text = str(exc)
        field = text.split(":", 1)[0].split(".", 1)[-1] if text.startswith(cls.__name__ + ".") else None
        at = f"{field_key}.{field}" if field else field_key
        raise ConfigError(f"{where(source, at)}: {text.split(': ', 1)[-1] if field else text}") from None


def obstacle_to_dict(obstacle) -> dict[str, Any]:
    """The scene-file entry of ``obstacle`` (the inverse of :func:`obstacle_from_dict`)."""
    kind = getattr(obstacle, "kind", None)
    if kind not in SHAPE_FIELDS:
        raise ConfigError(f"obstacle {obstacle!r}: expected a Sphere, Box, Cylinder or Capsule")
    _, required, optional = SHAPE_FIELDS[kind]
    out: dict[str, Any] = {}
    for name in required + optional:
        value = getattr(obstacle, name)
        if value is None:
            continue
        out[name] = float(value) if np.ndim(value) == 0 else np.asarray(value, dtype=float).tolist()
    return {kind: out}
