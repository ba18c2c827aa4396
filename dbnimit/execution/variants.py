"""Obstacle generators a task file's ``variants`` name (docs/tasks.md, "Variants").

Each generator places obstacles relative to the objects of a context: ``column`` (thesis fig 6.7,
four spheres half-way between two points, beside the straight path), ``u_shape`` (fig 6.10, a U
of boxes fitted between them) and ``shelf_clutter`` (``count`` boxes and cylinders standing on the task's
table, kept ``corridor`` m from the pick, the place, the transport and the arm's side of it:
:mod:`dbnimit.execution.clutter`); ``shapes`` lists obstacles of any shape in world coordinates, as scene
files do. The two points are objects of the task (``from``, ``to``), each
moved by an optional ``from_offset`` / ``to_offset`` (m, world), e.g. to where the carried object's
centre is when it stands on the target. The geometry, and building a variant's obstacles, live in
:mod:`dbnimit.execution.obstacle_layouts` (this module only says what a task file may write).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError, key_text, where

__all__ = ["Generator", "Listed", "GENERATORS"]


@dataclass(frozen=True)
class Generator:
    """An obstacle generator: the parameters it takes (name -> default, None = required); the obstacles it
    makes are built by :func:`dbnimit.execution.obstacle_layouts.variant_obstacles`."""

    params: dict[str, Any]
    needs_table: bool = False  # the layout stands on the task's table (it is passed as ``table``)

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
            elif isinstance(default, int) and not isinstance(default, bool) and not (
                    isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 1000):
                raise ConfigError(f"{where(source, f'{key}.{k}')}: expected a whole number 0 … 1000, got {value!r}")


@dataclass(frozen=True)
class Listed(Generator):
    """Obstacles listed in the task file in world coordinates, in the scene files' notation
    (:mod:`dbnimit.execution.obstacle_io`): ``{shapes: {items: [{cylinder: {center, radius, half_length}}, ...]}}``."""

    params: dict[str, Any] = field(default_factory=lambda: {"items": None})

    def check(self, source: str | None, params: Any, key: str, bodies: set[str]) -> None:
        """ConfigError naming the item and its field unless ``params`` is ``{items: [obstacle, ...]}``."""
        if not isinstance(params, dict) or set(params) != {"items"} or not isinstance(params["items"], list) \
                or not params["items"]:
            raise ConfigError(f"{where(source, key)}: expected {{items: [{{sphere | box | cylinder | capsule | "
                              f"convex: {{...}}}}, ...]}}, got {params!r}")
        self.obstacles(source, params, key)

    def obstacles(self, source: str | None, params: dict[str, Any], key: str = "shapes") -> list:
        """The listed obstacles (the same in every context)."""
        from .obstacle_io import obstacle_from_dict

        return [obstacle_from_dict(item, source, f"{key}.items[{i}]") for i, item in enumerate(params["items"])]


_POINTS = {"from": None, "to": None, "from_offset": [0.0, 0.0, 0.0], "to_offset": [0.0, 0.0, 0.0]}
GENERATORS: dict[str, Generator] = {
    "column": Generator({**_POINTS, "offset": 0.06, "radius": 0.045}),
    "u_shape": Generator({**_POINTS, "transport_height": 0.15, "clearance": 0.12, "depth": 0.20}),
    "shelf_clutter": Generator({**_POINTS, "count": 20, "corridor": 0.12, "approach": 0.3, "seed": 0},
                               needs_table=True),
    "shapes": Listed(),
}
"""The obstacle generators by the name a variant uses."""
