"""``upright``: the object's z axis stays within ``max_deg`` of the vertical (``when: always``) or ends so
(``when: end``)."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, where
from ._common import Verdict, body_name, number, params, tilt_deg, track

NAME = "upright"
DESCRIPTION = "the object stays (or ends) upright: its z axis within an angle of the vertical"


def parse(source, value, key, names, bodies) -> dict:
    p = params(source, value, key, ("object", "max_deg", "when"), ("object",))
    body_name(source, p["object"], f"{key}.object", bodies)
    p["max_deg"] = number(source, p.get("max_deg", 10.0), f"{key}.max_deg", 0.0, 180.0)
    p["when"] = p.get("when", "always")
    if not isinstance(p["when"], str) or p["when"] not in ("always", "end"):
        raise ConfigError(f"{where(source, f'{key}.when')}: expected 'always' or 'end', got {p['when']!r}")
    return p


def measure(ex, p) -> Verdict:
    tilt = tilt_deg(track(ex, p["object"])[1])
    worst = float(tilt[-1] if p["when"] == "end" else np.max(tilt))
    ok = worst <= p["max_deg"]
    name = f"{p['object']}_{'final' if p['when'] == 'end' else 'max'}_tilt_deg"
    return Verdict(ok, {name: worst}, [] if ok else [f"{p['object']} tilted {worst:.0f} deg"])
