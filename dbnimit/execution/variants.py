"""Obstacle generators a task file's ``variants`` name (docs/tasks.md, "Variants").

Each generator places obstacles relative to the objects of a context: ``column`` (thesis fig 6.7,
four spheres half-way between two points, beside the straight path) and ``u_shape`` (fig 6.10, a U
of boxes fitted between them). The two points are objects of the task (``from``, ``to``), each
moved by an optional ``from_offset`` / ``to_offset`` (m, world), e.g. to where the carried object's
centre is when it stands on the target. The geometry, and building a variant's obstacles, live in
:mod:`dbnimit.execution.obstacle_layouts` (this module only says what a task file may write).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError, key_text, where

__all__ = ["Generator", "GENERATORS"]


@dataclass(frozen=True)
class Generator:
    """An obstacle generator: the parameters it takes (name -> default, None = required); the obstacles it
    makes are built by :func:`dbnimit.execution.obstacle_layouts.variant_obstacles`."""

    params: dict[str, Any]

    def check(self, source: str | None, params: Any, key: str, bodies: set[str]) -> None:
        """ConfigError naming ``key`` unless ``params`` fit (known keys, object names, numbers)."""
        if not isinstance(params, dict):
            raise ConfigError(f"{where(source, key)}: expected a mapping of {', '.join(self.params)}, got {params!r}")
        for k in params:
            if k not in self.params:
                raise ConfigError(f"{where(source, f'{key}.{key_text(k)}')}: unknown key; expected one of "
                                  f"{', '.join(self.params)}")
        for k, default in self.params.items():
            value = params.get(k, default)
            if k in ("from", "to"):
                if not isinstance(value, str) or value not in bodies:
                    raise ConfigError(f"{where(source, f'{key}.{k}')}: expected an object with a body "
                                      f"({', '.join(sorted(bodies))}), got {value!r}")
            elif k.endswith("_offset"):
                if not (isinstance(value, list) and len(value) == 3 and all(
                        isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in value)):
                    raise ConfigError(f"{where(source, f'{key}.{k}')}: expected [x, y, z] (m), got {value!r}")
            elif isinstance(default, float) and not (isinstance(value, (int, float)) and not isinstance(value, bool)
                                                     and np.isfinite(value) and value >= 0):
                raise ConfigError(f"{where(source, f'{key}.{k}')}: expected a finite number >= 0 (m), got {value!r}")


_POINTS = {"from": None, "to": None, "from_offset": [0.0, 0.0, 0.0], "to_offset": [0.0, 0.0, 0.0]}
GENERATORS: dict[str, Generator] = {
    "column": Generator({**_POINTS, "offset": 0.06, "radius": 0.045}),
    "u_shape": Generator({**_POINTS, "transport_height": 0.15, "clearance": 0.12, "depth": 0.20}),
}
"""The obstacle generators by the name a variant uses."""
