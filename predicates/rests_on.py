"""``rests_on``: at the end the object's lowest point is within ``tolerance`` of the ``surface``: the table
top or the top of another body (a cup on its saucer)."""

from __future__ import annotations

from ..errors import ConfigError, where
from ._common import Verdict, body_name, lowest_z, number, params, top_of

NAME = "rests_on"
DESCRIPTION = "at the end the object rests on the table or on another body (its bottom within a tolerance of that top)"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("object", "surface", "tolerance", "metric"), ("object",))
    body_name(source, p["object"], f"{key}.object", bodies)
    p["surface"] = p.get("surface", "table")
    if not isinstance(p["surface"], str) or p["surface"] != "table":
        body_name(source, p["surface"], f"{key}.surface", bodies - {p["object"]})
    p["tolerance"] = number(source, p.get("tolerance", 0.01), f"{key}.tolerance", 0.0, 1.0)
    p.setdefault("metric", "rest_error_m")
    if not isinstance(p["metric"], str) or not p["metric"]:
        raise ConfigError(f"{where(source, f'{key}.metric')}: expected the name of the measured error, got {p['metric']!r}")
    return p

def measure(ex, p) -> Verdict:
    if p["surface"] == "table":
        table = ex.context.spec.layout.table if ex.context.spec.layout else None
        if table is None:
            raise ConfigError(f"{where(ex.context.spec.source, 'layout.table')}: expected a table (rests_on: table)")
        top = table.top
    else:
        top = float(top_of(ex.context, p["surface"])[2])
        # the surface may have moved (pushed): measure against where it ends
        if p["surface"] in ex.objects:
            top += float(ex.objects[p["surface"]][-1, 2] - ex.objects[p["surface"]][0, 2])
    error = float(abs(lowest_z(ex, p["object"])[-1] - top))
    ok = error <= p["tolerance"]
    return Verdict(ok, {p["metric"]: error}, [] if ok else [f"{p['object']} not resting on {p['surface']}"])
