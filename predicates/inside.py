"""``inside``: at the end the object is inside another body's box (a can in an open bin), relative to that
body as it ends: its centre inside the box, and its horizontal footprint within the box's footprint.

The box is the container's size (a compound's bounding box), in its own frame, optionally a ``region`` of it
(``{center, half_extents}`` in units of its size) and shrunk by ``margin`` m on every side."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, where
from ._common import Verdict, body_name, extent_in, final_box, finite_list, number, params

NAME = "inside"
DESCRIPTION = "at the end the object is inside another body's box (its centre, and its footprint horizontally)"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("object", "of", "region", "margin", "metric"), ("object", "of"))
    body_name(source, p["object"], f"{key}.object", bodies)
    body_name(source, p["of"], f"{key}.of", bodies - {p["object"]})
    region = params(source, p.get("region", {"center": [0.0, 0.0, 0.0], "half_extents": [0.5, 0.5, 0.5]}),
                    f"{key}.region", ("center", "half_extents"), ("center", "half_extents"))
    for k in ("center", "half_extents"):
        if not finite_list(region[k], 3):
            raise ConfigError(f"{where(source, f'{key}.region.{k}')}: expected [x, y, z] in units of "
                              f"{p['of']}'s size, got {region[k]!r}")
    if min(region["half_extents"]) <= 0:
        raise ConfigError(f"{where(source, f'{key}.region.half_extents')}: expected positive half extents, "
                          f"got {region['half_extents']!r}")
    p["region"] = {k: [float(v) for v in region[k]] for k in ("center", "half_extents")}
    p["margin"] = number(source, p.get("margin", 0.0), f"{key}.margin", 0.0, 1.0)
    p.setdefault("metric", f"{p['object']}_inside_error_m")
    if not isinstance(p["metric"], str) or not p["metric"]:
        raise ConfigError(f"{where(source, f'{key}.metric')}: expected the name of the measured error, got {p['metric']!r}")
    return p


def region_box(context, p) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half extents (m, in the container's centre frame) of the region the object must end in."""
    size = np.asarray(context.size(p["of"]), float)
    half = np.asarray(p["region"]["half_extents"], float) * size - p["margin"]
    return np.asarray(p["region"]["center"], float) * size, np.maximum(half, 0.0)


def measure(ex, p) -> Verdict:
    centre, R, _ = final_box(ex, p["of"])
    obj, R_obj, obj_half = final_box(ex, p["object"])
    region_centre, half = region_box(ex.context, p)
    local = R.inv().apply(obj - centre) - region_centre                 # the object's centre in the region's frame
    out_centre = np.maximum(np.abs(local) - half, 0.0)
    footprint = extent_in(R, R_obj, obj_half)
    out_footprint = np.maximum(np.abs(local[:2]) + footprint[:2] - half[:2], 0.0)
    error = float(max(np.linalg.norm(out_centre), np.linalg.norm(out_footprint)))
    ok = error <= 1e-9
    return Verdict(ok, {p["metric"]: error}, [] if ok else [f"{p['object']} not inside {p['of']} "
                                                               f"({error * 100:.1f} cm out)"])
