"""``no_contact``: the robot touched none of the obstacles (``with: obstacles``, also the robot model's
clearance to virtual ones, and the carried object's contacts with them) or never came within ``margin`` of a named
body (``with: table``: the scene's table); ``carried: true`` counts the object in the gripper against that body too
(pouring's bottle against the glass; the table is touched by every object that is put down, so it is off by
default)."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, where
from ._common import Verdict, body_name, number, params

NAME = "no_contact"
DESCRIPTION = "the robot touched no obstacle (or never touched a named body)"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("with", "margin", "carried"), ("with",), shorthand="with")
    if not isinstance(p["with"], str) or p["with"] != "obstacles":
        body_name(source, p["with"], f"{key}.with", bodies | {"obstacles", "table"})
    p["margin"] = number(source, p.get("margin", 0.0), f"{key}.margin", 0.0, 1.0)
    carried = p.get("carried", False)
    if not isinstance(carried, bool):
        raise ConfigError(f"{where(source, f'{key}.carried')}: expected true or false (whether the object in the "
                          f"gripper counts too), got {carried!r}")
    if carried and p["with"] == "obstacles":
        raise ConfigError(f"{where(source, f'{key}.carried')}: the carried object always counts against the "
                          f"obstacles; carried is for a named body")
    p["carried"] = carried
    return p


def measure(ex, p) -> Verdict:
    if p["with"] == "obstacles":
        d = ex.obstacle_distance
        ok = not ex.collisions and bool(np.all(d >= p["margin"]))
        return Verdict(ok, {"collision_free": ok}, [] if ok else ["collision"])
    d = ex.body_distance.get(p["with"], np.array([np.inf]))
    closest = float(np.min(d)) if d.size else float("inf")
    metrics = {f"min_distance_to_{p['with']}_m": closest if np.isfinite(closest) else None}
    failed = [] if closest > p["margin"] else [f"touched {p['with']}"]
    if p.get("carried"):
        c = getattr(ex, "carried_distance", {}).get(p["with"], np.array([np.inf]))
        carried = float(np.min(c)) if c.size else float("inf")
        metrics[f"min_carried_distance_to_{p['with']}_m"] = carried if np.isfinite(carried) else None
        if carried <= p["margin"]:
            failed.append(f"carried object touched {p['with']}")
    return Verdict(not failed, metrics, failed)
