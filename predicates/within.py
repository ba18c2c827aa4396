"""``within``: at the end an object's frame is within ``distance`` of a target: another object, where it
started (``of: start``), a point, or inside a box ``region`` (``{center, half_extents}``); ``axes: xy``
measures horizontally."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, where
from ._common import Verdict, body_name, finite_list, number, object_name, params, track

NAME = "within"
DESCRIPTION = "at the end the object is within a distance of a target object, its own start, a point or a region"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("object", "of", "point", "region", "distance", "axes", "metric"), ("object",))
    body_name(source, p["object"], f"{key}.object", bodies)
    targets = [k for k in ("of", "point", "region") if k in p]
    if len(targets) != 1:
        raise ConfigError(f"{where(source, key)}: expected exactly one of of, point, region, got {targets or 'none'}")
    if "of" in p and p["of"] != "start":
        object_name(source, p["of"], f"{key}.of", names | {"start"})
    if "point" in p:
        pt = p["point"]
        if not finite_list(pt, 3):
            raise ConfigError(f"{where(source, f'{key}.point')}: expected [x, y, z] (m), got {pt!r}")
    if "region" in p:
        r = params(source, p["region"], f"{key}.region", ("center", "half_extents"), ("center", "half_extents"))
        for k in ("center", "half_extents"):
            if not finite_list(r[k], 3):
                raise ConfigError(f"{where(source, f'{key}.region.{k}')}: expected [x, y, z] (m), got {r[k]!r}")
    if "distance" not in p and "region" not in p:
        raise ConfigError(f"{where(source, f'{key}.distance')}: expected the largest distance (m) from the target")
    p["distance"] = number(source, p.get("distance", 0.0), f"{key}.distance", 0.0, 10.0)
    p["axes"] = p.get("axes", "xyz")
    if not isinstance(p["axes"], str) or p["axes"] not in ("xy", "xyz"):
        raise ConfigError(f"{where(source, f'{key}.axes')}: expected 'xy' (horizontal) or 'xyz', got {p['axes']!r}")
    p.setdefault("metric", f"{p['object']}_error_m")
    if not isinstance(p["metric"], str) or not p["metric"]:
        raise ConfigError(f"{where(source, f'{key}.metric')}: expected the name of the measured distance, got {p['metric']!r}")
    return p


def measure(ex, p) -> Verdict:
    final = track(ex, p["object"])[0][-1]
    k = 2 if p["axes"] == "xy" else 3
    if "region" in p:
        c, h = np.asarray(p["region"]["center"], float), np.asarray(p["region"]["half_extents"], float)
        error = float(np.linalg.norm(np.maximum(np.abs(final - c) - h, 0.0)[:k]))
        what = "the region"
    else:
        if "point" in p:
            target, what = np.asarray(p["point"], float), f"{p['point']}"
        elif p["of"] == "start":
            target, what = ex.context.position(p["object"]), "its start"
        else:
            target, what = ex.context.position(p["of"]), p["of"]
        error = float(np.linalg.norm(final[:k] - target[:k]))
    ok = error <= p["distance"]
    return Verdict(ok, {p["metric"]: error}, [] if ok else [f"{p['object']} {error * 100:.1f} cm from {what}"])
