"""``tilted_over``: at some moment the object tilts at least ``min_tilt_deg`` with a point of it (``point``:
``{name: [x, y, z]}`` in its frame, units of its size; a bottle's mouth) within ``radius`` of the vertical
axis through the top of body ``over`` and ``height`` [low, high] m above that top; with
``then_upright_deg`` it also ends that upright (a bottle poured into a glass and stood back up)."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, where
from ._common import Verdict, body_name, finite_list, number, params, tilt_deg, top_of, track

NAME = "tilted_over"
DESCRIPTION = "the object tilts at least an angle with one of its points above another body, then (optionally) ends upright"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("object", "point", "over", "min_tilt_deg", "radius", "height", "then_upright_deg"),
               ("object", "point", "over"))
    body_name(source, p["object"], f"{key}.object", bodies)
    body_name(source, p["over"], f"{key}.over", bodies - {p["object"]})
    pt = p["point"]
    if not (isinstance(pt, dict) and len(pt) == 1 and isinstance(next(iter(pt)), str)
            and finite_list(next(iter(pt.values())), 3)):
        raise ConfigError(f"{where(source, f'{key}.point')}: expected {{name: [x, y, z]}} (object frame, units of its "
                          f"size), got {pt!r}")
    p["min_tilt_deg"] = number(source, p.get("min_tilt_deg", 70.0), f"{key}.min_tilt_deg", 0.0, 180.0)
    p["radius"] = number(source, p.get("radius", 0.05), f"{key}.radius", 0.0, 10.0)
    h = p.get("height", [0.0, 0.10])
    if not (finite_list(h, 2) and h[0] <= h[1]):
        raise ConfigError(f"{where(source, f'{key}.height')}: expected [low, high] (m) with low <= high, got {h!r}")
    p["height"] = [float(v) for v in h]
    if p.get("then_upright_deg") is not None:
        p["then_upright_deg"] = number(source, p["then_upright_deg"], f"{key}.then_upright_deg", 0.0, 180.0)
    return p


def measure(ex, p) -> Verdict:
    (label, local), = p["point"].items()
    position, R = track(ex, p["object"])
    tilt = tilt_deg(R)
    point = position + R.apply(np.asarray(local, float) * ex.context.size(p["object"]))
    top = top_of(ex.context, p["over"])
    radial = np.linalg.norm(point[:, :2] - top[:2], axis=1)
    height = point[:, 2] - top[2]
    over = tilt >= p["min_tilt_deg"]
    hit = over & (radial <= p["radius"]) & (height >= p["height"][0]) & (height <= p["height"][1])
    dt = float(np.median(np.diff(ex.t))) if len(ex.t) > 1 else 0.0
    k = int(np.argmax(tilt))
    m = {"max_tilt_deg": float(np.max(tilt)), "tilted_seconds": float(np.sum(hit) * dt),
         f"{label}_radial_m_at_max_tilt": float(radial[k]), f"{label}_height_m_at_max_tilt": float(height[k]),
         f"min_{label}_radial_m_while_tilted": float(np.min(radial[over])) if over.any() else None,
         "final_tilt_deg": float(tilt[-1])}
    failed = [] if hit.any() else [f"no tilt over {p['over']}"]
    if p.get("then_upright_deg") is not None and tilt[-1] > p["then_upright_deg"]:
        failed.append(f"{p['object']} not back upright")
    return Verdict(not failed, m, failed)
