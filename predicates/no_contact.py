"""``no_contact``: the robot touched none of the obstacles (``with: obstacles``, also the robot model's
clearance to virtual ones) or never came within ``margin`` of a named body (``with: table``: the scene's table)."""

from __future__ import annotations

import numpy as np

from ._common import Verdict, body_name, number, params

NAME = "no_contact"
DESCRIPTION = "the robot touched no obstacle (or never touched a named body)"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("with", "margin"), ("with",), shorthand="with")
    if not isinstance(p["with"], str) or p["with"] != "obstacles":
        body_name(source, p["with"], f"{key}.with", bodies | {"obstacles", "table"})
    p["margin"] = number(source, p.get("margin", 0.0), f"{key}.margin", 0.0, 1.0)
    return p


def measure(ex, p) -> Verdict:
    if p["with"] == "obstacles":
        d = ex.obstacle_distance
        ok = not ex.collisions and bool(np.all(d >= p["margin"]))
        return Verdict(ok, {"collision_free": ok}, [] if ok else ["collision"])
    d = ex.body_distance.get(p["with"], np.array([np.inf]))
    closest = float(np.min(d)) if d.size else float("inf")
    ok = closest > p["margin"]
    return Verdict(ok, {f"min_distance_to_{p['with']}_m": closest if np.isfinite(closest) else None},
                   [] if ok else [f"touched {p['with']}"])
