"""``rests_on``: at the end the object rests on the ``surface`` (the table top or another body: a cup on its
saucer, a can on a bin's floor): its centre over the surface's footprint, its lowest point within
``tolerance`` of the surface's top there, and, so that the start cannot pass, moved at least ``moved`` m.

A compound surface's top is that of its highest part under the object's centre (a bin's floor, not its walls)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError, where
from ._common import Verdict, body_name, extent_in, final_box, lowest_z, moved_m, number, params

NAME = "rests_on"
DESCRIPTION = ("at the end the object rests on the table or on another body (its centre over it, its bottom within a "
               "tolerance of the top there) and it has moved")


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("object", "surface", "tolerance", "moved", "metric"), ("object",))
    body_name(source, p["object"], f"{key}.object", bodies)
    p["surface"] = p.get("surface", "table")
    if not isinstance(p["surface"], str) or p["surface"] != "table":
        body_name(source, p["surface"], f"{key}.surface", bodies - {p["object"]})
    p["tolerance"] = number(source, p.get("tolerance", 0.01), f"{key}.tolerance", 0.0, 1.0)
    p["moved"] = number(source, p.get("moved", 0.01), f"{key}.moved", 0.0, 10.0)
    p.setdefault("metric", "rest_error_m")
    if not isinstance(p["metric"], str) or not p["metric"]:
        raise ConfigError(f"{where(source, f'{key}.metric')}: expected the name of the measured error, got {p['metric']!r}")
    return p


def _table_top(ex, xy: np.ndarray) -> tuple[float, float]:
    """The table top's height and how far (m) ``xy`` is outside the table's footprint."""
    table = ex.context.spec.layout.table if ex.context.spec.layout else None
    if table is None:
        raise ConfigError(f"{where(ex.context.spec.source, 'layout.table')}: expected a table (rests_on: table)")
    centre, half = np.asarray(table.center[:2], float), np.asarray(table.size[:2], float) / 2
    return table.top, float(np.linalg.norm(np.maximum(np.abs(xy - centre) - half, 0.0)))


def _body_top(ex, name: str, xy: np.ndarray) -> tuple[float, float]:
    """The height of the highest top of body ``name``'s boxes (as it ends) under ``xy`` (beside them: of all), and
    how far ``xy`` is outside the nearest box's footprint (0 when over one)."""
    centre, R, _ = final_box(ex, name)
    body = ex.context.spec.bodies[name]
    top, outside, highest = None, np.inf, -np.inf
    for c, half in body.boxes(ex.context.size(name)):
        box_centre = centre + R.apply(c)
        ext = extent_in(Rotation.identity(), R, half)                # its world-axis extents
        off = float(np.linalg.norm(np.maximum(np.abs(xy - box_centre[:2]) - ext[:2], 0.0)))
        outside = min(outside, off)
        highest = max(highest, float(box_centre[2] + ext[2]))
        if off <= 1e-9:
            box_top = float(box_centre[2] + ext[2])
            top = box_top if top is None else max(top, box_top)
    return (top, 0.0) if top is not None else (highest, outside)


def measure(ex, p) -> Verdict:
    obj = p["object"]
    xy = np.asarray(ex.objects[obj][-1, :2], float)
    if p["surface"] == "table":
        top, outside = _table_top(ex, xy)
    else:
        top, outside = _body_top(ex, p["surface"], xy)
    moved = moved_m(ex, obj)
    metrics = {p["metric"]: float(abs(lowest_z(ex, obj)[-1] - top)), f"{obj}_moved_m": moved}
    if outside > 0:
        return Verdict(False, metrics, [f"{obj} not over {p['surface']} ({outside * 100:.1f} cm beside it)"])
    failed = []
    if metrics[p["metric"]] > p["tolerance"]:
        failed.append(f"{obj} not resting on {p['surface']} ({metrics[p['metric']] * 100:.1f} cm off its top)")
    if moved < p["moved"]:
        failed.append(f"{obj} did not move (rests_on needs at least {p['moved'] * 100:g} cm; {moved * 100:.1f} cm)")
    return Verdict(not failed, metrics, failed)
