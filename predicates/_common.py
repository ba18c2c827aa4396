"""What the predicates share: the verdict, parameter checks and the object tracks of an execution."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, key_text, where
from ..placement import body_pose

__all__ = ["Verdict", "params", "number", "object_name", "body_name", "track", "tilt_deg", "top_of", "lowest_z",
           "final_box", "extent_in", "moved_m"]


@dataclass
class Verdict:
    """``ok``, the measured quantities (JSON-serialisable) and, when not ok, what failed (readable)."""

    ok: bool
    metrics: dict[str, Any] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)
    failed_by: list[str] = field(default_factory=list)
    """The predicate (its name in the task file) each entry of ``failed`` comes from (set by ``evaluate_tree``)."""


def params(source, value: Any, key: str, allowed: tuple[str, ...], required: tuple[str, ...] = (),
           shorthand: str | None = None) -> dict:
    """``value`` as a mapping of known keys (a bare value is ``{shorthand: value}``), required keys present."""
    if shorthand is not None and not isinstance(value, Mapping):
        value = {shorthand: value}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where(source, key)}: expected a mapping of {', '.join(allowed)}, got {value!r}")
    for k in value:
        if k not in allowed:
            raise ConfigError(f"{where(source, f'{key}.{key_text(k)}')}: unknown key; expected one of {', '.join(allowed)}")
    for k in required:
        if k not in value:
            raise ConfigError(f"{where(source, f'{key}.{k}')}: expected this key ({', '.join(required)} are required)")
    return dict(value)


def finite_list(value: Any, n: int) -> bool:
    """True for a list of ``n`` finite numbers (not booleans)."""
    return isinstance(value, list) and len(value) == n and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)


def number(source, value: Any, key: str, low: float = 0.0, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not low <= value <= high:
        raise ConfigError(f"{where(source, key)}: expected a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def object_name(source, value: Any, key: str, names: set[str]) -> str:
    if not isinstance(value, str) or value not in names:
        raise ConfigError(f"{where(source, key)}: expected an object of the task ({', '.join(sorted(names))}), got {value!r}")
    return value


def body_name(source, value: Any, key: str, bodies: set[str]) -> str:
    if not isinstance(value, str) or value not in bodies:
        raise ConfigError(f"{where(source, key)}: expected an object with a body ({', '.join(sorted(bodies)) or 'none'}), "
                          f"got {value!r}")
    return value


def track(ex, name: str) -> tuple[np.ndarray, Rotation]:
    """Positions (K, 3) and orientations (K) of body ``name``'s frame over the execution (the logged body
    centre moved back by its ``body_at``)."""
    log = ex.objects[name]
    R = Rotation.from_quat(log[:, 3:])
    offset = np.asarray(ex.context.spec.bodies[name].body_at) * ex.context.size(name)
    return log[:, :3] - R.apply(np.tile(offset, (len(log), 1))), R


def tilt_deg(R: Rotation) -> np.ndarray:
    """Angle (deg) between each orientation's z axis and the world vertical."""
    z = R.apply([0.0, 0.0, 1.0])
    return np.degrees(np.arccos(np.clip(np.atleast_2d(z)[:, 2], -1.0, 1.0)))


def _half_z(R: Rotation, size: np.ndarray) -> np.ndarray:
    """Half extent along the world vertical of a box of ``size`` turned by each of ``R``."""
    return np.abs(np.atleast_3d(R.as_matrix()).reshape(-1, 3, 3)[:, 2, :]) @ (np.asarray(size, float) / 2)


def lowest_z(ex, name: str) -> np.ndarray:
    """Height (K,) of the lowest point of body ``name``'s bounding box over the execution."""
    log = ex.objects[name]
    return log[:, 2] - _half_z(Rotation.from_quat(log[:, 3:]), ex.context.size(name))


def top_of(context, name: str) -> np.ndarray:
    """The centre of the top of body ``name``'s bounding box in ``context`` (where something stands on it)."""
    centre, quat = body_pose(context, name)
    return centre + np.array([0.0, 0.0, float(_half_z(Rotation.from_quat(quat), context.size(name))[0])])


def final_box(ex, name: str) -> tuple[np.ndarray, Rotation, np.ndarray]:
    """Centre (3,), orientation and half extents (3,) of body ``name``'s bounding box at the end of the execution."""
    log = ex.objects[name][-1]
    return np.asarray(log[:3], float), Rotation.from_quat(log[3:]), np.asarray(ex.context.size(name), float) / 2


def extent_in(R_frame: Rotation, R_box: Rotation, half: np.ndarray) -> np.ndarray:
    """Half extents (3,) along the axes of ``R_frame`` of a box of ``half`` extents turned by ``R_box``."""
    relative = (R_frame.inv() * R_box).as_matrix()
    return np.abs(relative) @ np.asarray(half, float)


def moved_m(ex, name: str) -> float:
    """How far (m) body ``name``'s centre ended from where it started."""
    log = ex.objects[name]
    return float(np.linalg.norm(log[-1, :3] - log[0, :3]))
